"""The fleet's figure: every vehicle's tube and flown path in one top view and one side view.

:func:`plot_fleet` draws, per vehicle (one colour each), its safe-tube boxes (3.7, solid
outline), the boxes inflated by its margin p_safe (dashed: where the vehicle may be, the sets
the fleet planner keeps apart, planning/fleet.py), its target and its flown path (ground
truth), over the room's obstacles. Two dashed outlines that do not overlap are the static
separation seen from above (x-y) and from the side (x-z); boxes overlapping in one view are
apart in the other.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from quadsafe_ros.validation.flight_verdict import FlightLog, Mission

__all__ = ["FleetMemberView", "plot_fleet", "save_fleet_figure"]

COLOURS = ("tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:red")


@dataclass(frozen=True)
class FleetMemberView:
    """What the figure shows of one vehicle."""

    name: str
    log: FlightLog
    mission: Mission
    tube_lower: np.ndarray
    tube_upper: np.ndarray


def _rect(ax: Any, axes: tuple[int, int], lo: np.ndarray, hi: np.ndarray, fill: bool = False, **kw: object) -> None:
    """The box [lo, hi] projected on the plane of ``axes`` (outline, or filled)."""
    i, j = axes
    xs = [lo[i], hi[i], hi[i], lo[i], lo[i]]
    ys = [lo[j], lo[j], hi[j], hi[j], lo[j]]
    if fill:
        ax.fill(xs, ys, **kw)
    else:
        ax.plot(xs, ys, **kw)


def plot_fleet(members: Sequence[FleetMemberView], title: str = "") -> Figure:
    """Top (x-y) and side (x-z) views of every vehicle's tube, margin and path."""
    fig = Figure(figsize=(14, 6.5), layout="constrained")
    views = ((fig.add_subplot(1, 2, 1), (0, 1), "top view"), (fig.add_subplot(1, 2, 2), (0, 2), "side view"))
    for ax, (i, j), name in views:
        rect = functools.partial(_rect, ax, (i, j))
        if members:
            for k, o in enumerate(members[0].mission.obstacles):
                rect(o.lo, o.hi, fill=True, color="0.45", alpha=0.5, label="obstacles" if k == 0 else None)
            dom = members[0].mission.domain
            if dom is not None:
                rect(dom.lo, dom.hi, color="0.2", lw=0.8, label="domain")
        for n, m in enumerate(members):
            c = COLOURS[n % len(COLOURS)]
            margin = m.mission.margin or 0.0
            rect(m.mission.target.lo, m.mission.target.hi, fill=True, color=c, alpha=0.12)
            for k, (lo, hi) in enumerate(zip(m.tube_lower, m.tube_upper, strict=True)):
                rect(lo, hi, color=c, lw=0.9, label=f"{m.name}: tube" if k == 0 else None)
                rect(lo - margin, hi + margin, color=c, lw=0.7, ls="--", alpha=0.7,
                     label=f"{m.name}: tube + p_safe ({margin:.3f} m)" if k == 0 else None)  # fmt: skip
            p = m.log.position
            if len(p):
                ax.plot(p[:, i], p[:, j], color=c, lw=1.6, label=f"{m.name}: flown")
                ax.scatter(p[0, i], p[0, j], color=c, s=40, edgecolor="black", zorder=5)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{'xyz'[i]} (m)")
        ax.set_ylabel(f"{'xyz'[j]} (m)")
        ax.set_title(name)
        ax.grid(alpha=0.3)
    views[0][0].legend(loc="upper left", fontsize=7, ncol=1)
    fig.suptitle(title or f"fleet: {', '.join(m.name for m in members)}")
    return fig


def save_fleet_figure(
    directory: str | os.PathLike[str], members: Sequence[FleetMemberView], title: str = "", dpi: int = 120
) -> Path:
    """Write ``fleet.png`` into ``directory``; returns its path."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "fleet.png"
    plot_fleet(members, title).savefig(path, dpi=dpi)
    return path
