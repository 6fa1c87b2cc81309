"""Figures of the certificate, after thesis figures 5.4, 5.7 and 5.8.

- :func:`plot_initial_points` (Figure 5.4): Psi(0), the e_w(0) energy
  e_w^T J e_w / 2 and V1(0) of every initial point against its threshold of (4.62).
- :func:`plot_initial_set` (Figure 5.7): the certified set of initial position
  errors, e_p(0) ~ U(0.08 [-1,1]^3) with the other errors zero, safe points red
  and unsafe blue; left a 3D view (a subsample), right the cross-section e_p2 ~ 0.
- :func:`plot_errors` (Figure 5.8): ||e_p(t)|| and ||e_v(t)|| of the kept runs
  against L_p and L_v (the thesis shows the first 13 s).

Figures are built with :class:`matplotlib.figure.Figure` (no pyplot state, Agg
canvas), so they can be drawn from any thread or process without a display.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadsafe_ros.bounds.initial_set import classify_position_errors
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.validation.certificate import loop_text
from quadsafe_ros.validation.monte_carlo import Certificate

__all__ = ["plot_initial_points", "plot_initial_set", "plot_errors", "save_certificate_plots"]


def plot_initial_points(cert: Certificate) -> Figure:
    """Figure 5.4: the (4.62) quantities of each initial point and their thresholds."""
    m = cert.initial
    idx = np.arange(cert.runs)
    fig = Figure(figsize=(11, 3.6), layout="constrained")
    axes = fig.subplots(1, 3)
    panels = (
        (m.psi, m.psi_max, r"$\Psi(0)$", r"$\alpha_\psi \bar\Psi$"),
        (m.ew_energy, m.ew_energy_max, r"$\frac{1}{2} e_\omega(0)^T J e_\omega(0)$", r"$k_R (1-\alpha_\psi) \bar\Psi$"),
        (m.V1, m.V1_max, r"$V_1(0)$", r"$\bar{\mathcal{V}}_1$"),
    )
    for ax, (values, limit, name, limit_name) in zip(axes, panels, strict=True):
        ax.plot(idx, values, ".", color="tab:blue", ms=4, label=name)
        ax.axhline(limit, color="tab:red", lw=1.5, label=f"{limit_name} = {limit:.3g}")
        ax.set_xlabel("initial point")
        ax.set_title(name)
        ax.set_ylim(bottom=0.0, top=1.15 * max(limit, float(np.nanmax(values)) if values.size else limit))
        ax.legend(loc="best", fontsize=8, framealpha=0.9)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{cert.runs} certified initial points (4.62), {cert.draws} drawn")
    return fig


def plot_initial_set(
    bounds: UniformBounds, *, n: int = 1_000_000, half_width: float = 0.08, seed: int = 0, max_3d: int = 20_000
) -> Figure:
    """Figure 5.7: classification of ``n`` sampled e_p(0) by (4.62) (other errors zero)."""
    e_p, safe = classify_position_errors(bounds, np.random.default_rng(seed), n=n, half_width=half_width)
    fig = Figure(figsize=(11, 5), layout="constrained")
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    rng = np.random.default_rng(seed + 1)
    # A 3D scatter of a million points is unreadable (and slow): draw a subsample of each class.
    for mask, color, label in ((safe, "tab:red", "safe"), (~safe, "tab:blue", "unsafe")):
        pts = e_p[mask]
        if pts.shape[0] > max_3d:
            pts = pts[rng.choice(pts.shape[0], max_3d, replace=False)]
        ax3.scatter(
            pts[:, 0], pts[:, 1], pts[:, 2], s=0.5, c=color, alpha=0.25 if label == "unsafe" else 0.6, label=label
        )
    ax3.set_xlabel(r"$e_{p,1}$ (m)")
    ax3.set_ylabel(r"$e_{p,2}$ (m)")
    ax3.set_zlabel(r"$e_{p,3}$ (m)")
    ax3.set_title(f"{int(safe.sum())} of {n} points safe")
    ax = fig.add_subplot(1, 2, 2)
    slab = np.abs(e_p[:, 1]) <= 0.01 * half_width
    ax.scatter(e_p[slab & ~safe, 0], e_p[slab & ~safe, 2], s=1, c="tab:blue", label="unsafe")
    ax.scatter(e_p[slab & safe, 0], e_p[slab & safe, 2], s=1, c="tab:red", label="safe")
    ax.set_aspect("equal")
    ax.set_xlabel(r"$e_{p,1}$ (m)")
    ax.set_ylabel(r"$e_{p,3}$ (m)")
    ax.set_title(rf"cross-section $|e_{{p,2}}| \leq {0.01 * half_width:.4g}$ m")
    ax.legend(loc="upper right", markerscale=6)
    fig.suptitle(r"Initial position errors meeting (4.62), $e_v = e_R = e_\omega = 0$")
    return fig


def plot_errors(cert: Certificate, *, t_show: float | None = 13.0) -> Figure:
    """Figure 5.8: ||e_p||, ||e_v|| of the kept runs against the L_p, L_v checked (first ``t_show`` s; None: all)."""
    if cert.series is None or cert.series.e_p.shape[1] == 0:
        raise ValueError("the certificate kept no time series (keep_series = 0)")
    s = cert.series
    b = cert.checked_bounds
    fig = Figure(figsize=(9, 6), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    shown = s.t <= (t_show if t_show is not None else np.inf)
    for ax, values, bound, name, unit in (
        (axes[0], s.e_p, b.L_p, r"\|e_p\|", "m"),
        (axes[1], s.e_v, b.L_v, r"\|e_v\|", "m/s"),
    ):
        ax.plot(s.t[shown], values[shown], color="tab:blue", lw=0.8, alpha=0.8)
        ax.axhline(bound, color="tab:red", lw=1.5, ls="--", label=rf"bound {bound:.4f} {unit}")
        ax.set_ylabel(rf"${name}$ ({unit})")
        ax.set_ylim(0.0, 1.1 * bound)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right")
    axes[1].set_xlabel("t (s)")
    verdict = "certified" if cert.certified else "NOT certified"
    fig.suptitle(
        f"{s.e_p.shape[1]} of {cert.runs} runs, {verdict}; "
        f"worst ||e_p||/L_p = {cert.worst()['e_p']:.3f}"
        + (f", first {t_show:g} s shown" if t_show else "")
        + f"\n{loop_text(cert.loop)} ({cert.method}), {b.kind} bounds"
    )
    return fig


def save_certificate_plots(
    directory: str | os.PathLike[str], cert: Certificate, *, n_points: int = 1_000_000, seed: int = 0, dpi: int = 120
) -> list[Path]:
    """Write the three figures as PNG into ``directory`` (created if needed); returns their paths."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    figures = [
        ("fig_5_4_initial_points.png", plot_initial_points(cert)),
        ("fig_5_7_initial_set.png", plot_initial_set(cert.bounds, n=n_points, seed=seed)),
    ]
    if cert.series is not None and cert.series.e_p.shape[1] > 0:
        figures.append(("fig_5_8_errors.png", plot_errors(cert)))
    paths = []
    for name, fig in figures:
        path = out / name
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths
