"""3D figure of a plan: environment, safe tube and trajectory (thesis figures 5.1-5.3).

Obstacles are drawn as solid grey boxes, their inflation by p_safe (3.2) as faint
wireframes, the target (3.4) in green, the tube boxes (3.7) as translucent blue
boxes and the Bezier trajectory (3.11) as a red curve from the start (black dot)
to the final point (green dot).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: never open a window (CI, ssh, nodes)

import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.files.plan_file import Plan
from quadsafe_ros.files.scenario import Scenario
from quadsafe_ros.geometry.boxes import Box

__all__ = ["plot_plan", "save_plan_plot"]

# Faces of a box as indices into its 8 corners (corner k has bit 0 = x, bit 1 = y, bit 2 = z).
_FACES = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
_EDGES = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]


def _corners(lo: ArrayLike, hi: ArrayLike) -> NDArray[np.float64]:
    lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    return np.array([[(hi_a if k & (1 << a) else lo_a)[a] for a in range(3)] for k in range(8)])


def draw_solid_boxes(ax: Any, boxes: list[tuple[Any, Any]], color: str, alpha: float, edge: str | None = None) -> None:
    faces = []
    for lo, hi in boxes:
        c = _corners(lo, hi)
        faces += [c[f] for f in _FACES]
    if faces:
        ax.add_collection3d(
            Poly3DCollection(faces, facecolor=color, alpha=alpha, edgecolor=edge or color, linewidths=0.3)
        )


def draw_wire_boxes(ax: Any, boxes: list[tuple[Any, Any]], color: str, alpha: float, lw: float = 0.5) -> None:
    segs = []
    for lo, hi in boxes:
        c = _corners(lo, hi)
        segs += [[c[i], c[j]] for i, j in _EDGES]
    if segs:
        ax.add_collection3d(Line3DCollection(segs, colors=color, alpha=alpha, linewidths=lw))


def plot_plan(plan: Plan, scenario: Scenario | None = None, *, title: str | None = None, samples: int = 60) -> Any:
    """A matplotlib Figure of the plan in 3D (the caller saves or closes it)."""
    sc = plan.load_scenario() if scenario is None else scenario
    fig = plt.figure(figsize=(9, 8))
    ax = fig.add_subplot(projection="3d")
    obstacles: list[Box] = list(sc.obstacles)
    draw_solid_boxes(ax, [(o.lo, o.hi) for o in obstacles], "0.45", 0.55, edge="0.3")
    draw_wire_boxes(
        ax, [(o.inflate(plan.margin).lo, o.inflate(plan.margin).hi) for o in obstacles], "0.4", 0.25, lw=0.4
    )
    draw_solid_boxes(ax, [(sc.target.lo, sc.target.hi)], "tab:green", 0.12)
    lo, hi = plan.tube_bounds()
    draw_solid_boxes(ax, list(zip(lo, hi, strict=True)), "tab:blue", 0.08, edge="tab:blue")
    traj = plan.trajectory
    _t, p = traj.sample(samples)
    ax.plot(p[:, 0], p[:, 1], p[:, 2], color="tab:red", lw=2.0, label=f"trajectory (T = {traj.duration:.1f} s)")
    ax.scatter(*plan.tube_centers.T, color="tab:blue", s=8, label=f"waypoints ({plan.n_boxes} boxes)")
    ax.scatter(*p[0], color="black", s=40, label="start")
    ax.scatter(*p[-1], color="tab:green", s=40, label="final point")
    d = sc.domain
    ax.set_xlim(d.lo[0], d.hi[0])
    ax.set_ylim(d.lo[1], d.hi[1])
    ax.set_zlim(d.lo[2], d.hi[2])
    ax.set_box_aspect(tuple(np.maximum(d.hi - d.lo, 1e-9)))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title or f"{sc.name}: safe tube and trajectory (p_safe = {plan.margin:.3f} m)")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig


def save_plan_plot(path: str | os.PathLike[str], plan: Plan, scenario: Any | None = None, **kwargs: Any) -> Path:
    """Draw :func:`plot_plan` into ``path`` (format from the suffix, e.g. .png, .pdf)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig = plot_plan(plan, scenario, **kwargs)
    try:
        fig.savefig(out, dpi=130)
    finally:
        plt.close(fig)
    return out
