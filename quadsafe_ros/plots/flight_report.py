"""Figures of a flown mission (a SIL run or a recorded flight), from its :class:`FlightLog`.

- :func:`plot_flight` (after thesis figures 5.6 and 5.9): the flown path (ground truth)
  inside the safe tube (3.7), with the obstacles X_u (solid), their inflation by p_safe
  (3.2, wireframe), the target X_t and the desired trajectory p_d (3.11); a 3D view and
  the top view.
- :func:`plot_errors` (thesis figure 5.8): ||e_p(t)|| against the uniform bound L_p (4.58)
  and the time-varying bound norm_p L(V1(0), V2(0), t) (4.48) the monitor evaluates, and
  ||e_v(t)|| against L_v (4.59), over the trajectory time.
- :func:`plot_pwm`: the four motor commands (thesis 5.3.3) with the PWM range.

Figures are :class:`matplotlib.figure.Figure` objects on the Agg canvas (no pyplot
state, no display).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from quadsafe_ros.control.supervisor import FlightMode

# The box drawing of the plan figure (thesis 5.1-5.3), shared so both figures look alike.
from quadsafe_ros.plots.plan_plot import draw_solid_boxes, draw_wire_boxes
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.validation.flight_verdict import FlightLog, Mission

__all__ = ["plot_errors", "plot_flight", "plot_pwm", "save_flight_report"]

PWM_MAX = 65535


def _tracking_start(log: FlightLog) -> float | None:
    rows = log.monitor_tt >= 0.0
    if not rows.any():
        return None
    return float(log.monitor_t[rows][0] - log.monitor_tt[rows][0])


def plot_flight(
    log: FlightLog,
    mission: Mission,
    trajectory: PiecewiseBezier | None = None,
    tube_lower: ArrayLike | None = None,
    tube_upper: ArrayLike | None = None,
) -> Figure:
    """The flight in the tube: 3D view (left) and top view (right)."""
    fig = Figure(figsize=(14, 6.5), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    top = fig.add_subplot(1, 2, 2)
    obstacles = list(mission.obstacles)
    margin = mission.margin
    draw_solid_boxes(ax, [(o.lo, o.hi) for o in obstacles], "0.45", 0.55, edge="0.3")
    if margin:
        draw_wire_boxes(ax, [(o.lo - margin, o.hi + margin) for o in obstacles], "0.4", 0.25, lw=0.4)
    draw_solid_boxes(ax, [(mission.target.lo, mission.target.hi)], "tab:green", 0.15)
    lo = np.zeros((0, 3)) if tube_lower is None else np.asarray(tube_lower, dtype=float).reshape(-1, 3)
    hi = np.zeros((0, 3)) if tube_upper is None else np.asarray(tube_upper, dtype=float).reshape(-1, 3)
    draw_solid_boxes(ax, list(zip(lo, hi, strict=True)), "tab:blue", 0.06, edge="tab:blue")

    def rect(a: ArrayLike, b: ArrayLike, **kw: object) -> None:
        a_, b_ = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        xs = [a_[0], b_[0], b_[0], a_[0], a_[0]]
        ys = [a_[1], a_[1], b_[1], b_[1], a_[1]]
        if kw.pop("fill", False):
            top.fill(xs, ys, **kw)  # type: ignore[arg-type]
        else:
            top.plot(xs, ys, **kw)  # type: ignore[arg-type]

    for i, o in enumerate(obstacles):
        # Seen from above, an obstacle under or over the path looks crossed: hence "any height".
        rect(o.lo, o.hi, fill=True, color="0.45", alpha=0.5, label="obstacles (any height)" if i == 0 else None)
        if margin:
            rect(
                o.lo - margin,
                o.hi + margin,
                color="0.4",
                lw=0.6,
                ls=":",
                label="inflated by p_safe" if i == 0 else None,
            )
    for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
        rect(a, b, color="tab:blue", lw=0.7, alpha=0.6, label="safe tube" if i == 0 else None)
    rect(mission.target.lo, mission.target.hi, fill=True, color="tab:green", alpha=0.3, label="target")

    if trajectory is not None:
        _t, pd = trajectory.sample(60)
        # Under the flown path, wide and pale: where tracking is good the two coincide.
        ax.plot(pd[:, 0], pd[:, 1], pd[:, 2], color="tab:red", lw=5.0, alpha=0.35, label="desired p_d")
        top.plot(pd[:, 0], pd[:, 1], color="tab:red", lw=5.0, alpha=0.35, label="desired p_d")
    p = log.position
    if len(p):
        t0 = _tracking_start(log)
        flying = log.odom_t >= t0 if t0 is not None else np.zeros(len(p), dtype=bool)
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color="black", lw=1.2, label="flown (ground truth)")
        top.plot(p[:, 0], p[:, 1], color="black", lw=1.2, label="flown (ground truth)")
        ax.scatter(*p[0], color="tab:blue", s=40, label="start")
        ax.scatter(*p[-1], color="tab:green", s=40, edgecolor="black", label="end")
        top.scatter(p[0, 0], p[0, 1], color="tab:blue", s=40, zorder=5)
        top.scatter(p[-1, 0], p[-1, 1], color="tab:green", s=40, edgecolor="black", zorder=5)
        if flying.any():
            k = int(np.argmax(flying))
            ax.scatter(*p[k], color="tab:orange", s=25, marker="^", label="armed: tracking starts")
    d = mission.domain
    if d is not None:
        ax.set_xlim(d.lo[0], d.hi[0])
        ax.set_ylim(d.lo[1], d.hi[1])
        ax.set_zlim(d.lo[2], d.hi[2])
        ax.set_box_aspect(tuple(np.maximum(d.hi - d.lo, 1e-9)))
        top.set_xlim(d.lo[0], d.hi[0])
        top.set_ylim(d.lo[1], d.hi[1])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(loc="upper left", fontsize=8)
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view")
    top.grid(alpha=0.3)
    top.legend(loc="best", fontsize=8)
    title = f"{mission.name}: flight in the safe tube" if mission.name else "flight in the safe tube"
    if margin:
        title += f" (p_safe = {margin:.3f} m)"
    fig.suptitle(title)
    return fig


def plot_errors(log: FlightLog, mission: Mission, *, t_show: float | None = None) -> Figure:
    """Figure 5.8 of one flight: ||e_p|| vs L_p and L(t), ||e_v|| vs L_v, over the trajectory time."""
    rows = log.monitor_tt >= 0.0
    if t_show is not None:
        rows &= log.monitor_tt <= t_show
    tt = log.monitor_tt[rows]
    fig = Figure(figsize=(10, 6.5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    ax_p, ax_v = axes
    # Log scale: from a certified start at rest the errors are millimetres against a bound of
    # decimetres; on a linear axis they would be a flat line on zero.
    ax_p.plot(tt, log.e_p[rows], color="tab:blue", lw=1.0, label=r"$\|e_p\|$")
    ax_p.plot(
        tt,
        log.bound[rows],
        color="tab:purple",
        lw=1.2,
        label=r"$\|\cdot\|_p\, L(V_1(0), V_2(0), t)$ (4.48, continuous time)",
    )
    ax_p.axhline(mission.L_p, color="tab:red", ls="--", lw=1.5, label=rf"$L_p$ = {mission.L_p:.4f} m (4.58)")
    ax_v.plot(tt, log.e_v[rows], color="tab:blue", lw=1.0, label=r"$\|e_v\|$")
    ax_v.axhline(mission.L_v, color="tab:red", ls="--", lw=1.5, label=rf"$L_v$ = {mission.L_v:.4f} m/s (4.59)")
    viol = rows & (log.monitor_state == FlightMode.VIOLATION)
    if viol.any():
        ax_p.scatter(log.monitor_tt[viol], log.e_p[viol], color="tab:red", s=10, zorder=5, label="VIOLATION")
    panels = (
        (ax_p, (log.e_p[rows], log.bound[rows]), mission.L_p, "m"),
        (ax_v, (log.e_v[rows],), mission.L_v, "m/s"),
    )
    for ax, series, bound, unit in panels:
        values = np.concatenate([np.ravel(v) for v in series])
        positive = values[values > 0.0]
        highest = max(bound, float(values.max()) if values.size else 0.0)
        lowest = max(float(positive.min()) if positive.size else bound * 1e-4, highest * 1e-7)
        ax.set_yscale("log")
        ax.set_ylim(0.5 * lowest, 2.0 * highest)
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="lower right", fontsize=8)
        ax.set_ylabel(f"({unit}, log scale)")
    ax_p.set_title("position error")
    ax_v.set_title("velocity error")
    ax_v.set_xlabel("trajectory time t (s)")
    if tt.size and tt.max() >= mission.duration:
        for ax in axes:
            ax.axvline(mission.duration, color="0.5", lw=0.8, ls=":")  # T: the trajectory ends, p_d holds
    ratio = float(log.e_p[rows].max()) / mission.L_p if tt.size else float("nan")
    fig.suptitle(
        f"{mission.name + ': ' if mission.name else ''}errors against their bounds (thesis figure 5.8); "
        f"max ||e_p|| / L_p = {ratio:.3f}" + (f", first {t_show:g} s" if t_show else "")
    )
    return fig


def plot_pwm(log: FlightLog) -> Figure:
    """The four motor PWM commands over time, with 0..65535 and the saturated commands marked."""
    fig = Figure(figsize=(10, 4.5), layout="constrained")
    ax = fig.subplots()
    t = log.pwm_t - (log.pwm_t[0] if len(log.pwm_t) else 0.0)
    for i in range(4):
        ax.plot(t, log.pwm[:, i], lw=0.8, label=f"M{i + 1}")
    sat = log.pwm_saturated
    if sat.any():
        ax.scatter(t[sat], np.full(int(sat.sum()), PWM_MAX), color="tab:red", s=6, label="saturated")
    ax.axhline(PWM_MAX, color="0.3", ls="--", lw=0.8)
    ax.axhline(0, color="0.3", ls="--", lw=0.8)
    ax.set_ylim(-0.03 * PWM_MAX, 1.05 * PWM_MAX)
    ax.set_xlabel("time since the first command (s)")
    ax.set_ylabel("PWM (0..65535)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=5)
    ax.set_title(f"motor commands: {len(t)} commands, {int(sat.sum())} saturated")
    return fig


def save_flight_report(
    directory: str | os.PathLike[str],
    log: FlightLog,
    mission: Mission,
    trajectory: PiecewiseBezier | None = None,
    tube_lower: ArrayLike | None = None,
    tube_upper: ArrayLike | None = None,
    *,
    t_show: float | None = None,
    dpi: int = 120,
    prefix: str = "",
) -> list[Path]:
    """Write flight_3d.png, errors.png and pwm.png (each name after ``prefix``: ``cf1_errors.png``
    for one vehicle of a fleet) into ``directory``; returns their paths."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    figures = [("flight_3d.png", plot_flight(log, mission, trajectory, tube_lower, tube_upper))]
    figures.append(("errors.png", plot_errors(log, mission, t_show=t_show)))
    if len(log.pwm_t):
        figures.append(("pwm.png", plot_pwm(log)))
    paths = []
    for name, fig in figures:
        path = out / f"{prefix}{name}"
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths
