"""What a flown fleet achieved between its vehicles: how close any two came, against what was kept.

Each vehicle's own reach-avoid verdict is :func:`~quadsafe_ros.validation.flight_verdict.summarize`'s.
Between vehicles, :func:`closest_approach` reads two ground-truth tracks (``odom``: sim time,
positions) and finds the instant they were closest: both the Euclidean and the infinity-norm
distance, on the instants both were recorded (a fleet's sim shares one clock, so the stamps
coincide; elsewhere the second track is interpolated linearly onto the first's stamps within its
recorded span). The plan's separation (:mod:`~quadsafe_ros.planning.fleet`) promises an
infinity-norm distance >= the roster's clearance while both vehicles are in their tubes; the
report prints the two side by side (``apart`` when the distance is at least the clearance).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError

__all__ = ["Approach", "closest_approach", "format_approach"]


@dataclass(frozen=True)
class Approach:
    """The closest two vehicles came: sim time, Euclidean and infinity-norm distance; NaN if never both recorded."""

    a: str
    b: str
    t: float
    distance: float
    distance_inf: float
    clearance: float
    samples: int

    @property
    def apart(self) -> bool:
        """The infinity-norm distance never went below the clearance (False with no common samples)."""
        return bool(self.samples > 0 and self.distance_inf >= self.clearance)


def _track(name: str, t: ArrayLike, p: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    ta = np.asarray(t, dtype=float).reshape(-1)
    pa = np.asarray(p, dtype=float).reshape(-1, 3)
    if ta.shape[0] != pa.shape[0]:
        raise ParameterError(name, f"{ta.shape[0]} stamps for {pa.shape[0]} positions")
    if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(pa))):
        raise ParameterError(name, "holds a NaN or an infinite value")
    order = np.argsort(ta, kind="stable")
    return ta[order], pa[order]


def closest_approach(
    a: str, t_a: ArrayLike, p_a: ArrayLike, b: str, t_b: ArrayLike, p_b: ArrayLike, clearance: float = 0.0
) -> Approach:
    """The closest approach of tracks ``a`` and ``b`` (module docstring)."""
    ta, pa = _track(f"{a}.odom", t_a, p_a)
    tb, pb = _track(f"{b}.odom", t_b, p_b)
    nan = float("nan")
    if ta.size == 0 or tb.size == 0:
        return Approach(a, b, nan, nan, nan, float(clearance), 0)
    inside = (ta >= tb[0]) & (ta <= tb[-1])
    if not inside.any():
        return Approach(a, b, nan, nan, nan, float(clearance), 0)
    t = ta[inside]
    q = np.column_stack([np.interp(t, tb, pb[:, k]) for k in range(3)])
    d = pa[inside] - q
    dist = np.linalg.norm(d, axis=1)
    dinf = np.max(np.abs(d), axis=1)
    k = int(np.argmin(dinf))
    return Approach(a, b, float(t[k]), float(dist.min()), float(dinf[k]), float(clearance), int(t.size))


def format_approach(x: Approach) -> str:
    """One summary line: ``cf1-cf2  closest 0.812 m (inf-norm 0.655 m) at t = 3.20 s; clearance 0.05 m: apart``."""
    if x.samples == 0:
        return f"  {x.a}-{x.b:<14} never recorded at the same time"
    verdict = "apart" if x.apart else "TOO CLOSE"
    return (
        f"  {x.a}-{x.b:<14} closest {x.distance:.3f} m (inf-norm {x.distance_inf:.3f} m at t = {x.t:.2f} s) "
        f"over {x.samples} samples; kept clearance {x.clearance:g} m: {verdict}"
    )
