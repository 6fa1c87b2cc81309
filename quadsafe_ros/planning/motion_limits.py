"""Derivative bounds of the trajectory LP: v_max - L_v, (4.34), Corollary 3, and optional jerk/snap limits.

:func:`derivative_bounds` turns the scenario's limits and the certified uniform bounds L_v, L_f
(4.59)-(4.60) into the componentwise bounds that :class:`~quadsafe_ros.planning.bezier_lp.BezierLP`
imposes on the derivative control points (thesis 3.2, seed-facts.md "Trajectory constraints"),
and refuses limits that no trajectory can meet for any T. No cvxpy here: the verifier and the
nodes read these without paying for its import.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.parameters import Limits
from quadsafe_ros.values import Array

__all__ = [
    "WELL_DEFINED_EPS",
    "DerivativeBounds",
    "TrajectoryInfeasibleError",
    "derivative_bounds",
    "stop_and_go_times",
]


WELL_DEFINED_EPS = 1e-4
"""epsilon of Corollary 3 (N): m p_dd_3 >= L_f - m g + eps keeps the thrust direction well defined."""


class TrajectoryInfeasibleError(QuadsafeError):
    """No trajectory meets the constraints of thesis 3.2 (for any T, or up to the cap)."""


@dataclass(frozen=True)
class DerivativeBounds:
    """Componentwise bounds on p_dot_d and p_dd_d imposed by the LP.

    ``v_bound`` = v_max - L_v; ``a_lower`` / ``a_upper`` combine (4.34)
    |g e3 + p_dd| <= a_max with Corollary 3's m p_dd_3 >= L_f - m g + eps.
    """

    v_bound: tuple[float, float, float]
    a_lower: tuple[float, float, float]
    a_upper: tuple[float, float, float]
    j_bound: tuple[float, float, float] | None = None
    s_bound: tuple[float, float, float] | None = None

    @property
    def v(self) -> Array:
        return np.asarray(self.v_bound, dtype=float)

    @property
    def lo(self) -> Array:
        return np.asarray(self.a_lower, dtype=float)

    @property
    def hi(self) -> Array:
        return np.asarray(self.a_upper, dtype=float)

    @property
    def higher(self) -> dict[int, Array]:
        """The set bounds on the derivatives of order 3 (jerk) and 4 (snap): {order: bound (3,)}."""
        out: dict[int, Array] = {}
        for order, b in ((3, self.j_bound), (4, self.s_bound)):
            if b is not None:
                out[order] = np.asarray(b, dtype=float)
        return out

    def to_dict(self) -> dict[str, list[float]]:
        """The PLAN.json record (``jerk_bound`` / ``snap_bound`` only when set)."""
        out = {"v_bound": list(self.v_bound), "a_lower": list(self.a_lower), "a_upper": list(self.a_upper)}
        if self.j_bound is not None:
            out["jerk_bound"] = list(self.j_bound)
        if self.s_bound is not None:
            out["snap_bound"] = list(self.s_bound)
        return out


def derivative_bounds(
    limits: Limits,
    L_v: float,
    L_f: float,
    mass: float,
    gravity: float = 9.81,
    eps: float = WELL_DEFINED_EPS,
) -> DerivativeBounds:
    """The LP's derivative bounds from the limits and the uniform bounds L_v, L_f (4.59)-(4.60).

    Raises :class:`TrajectoryInfeasibleError` when no trajectory can meet them for any T:
    v_max <= L_v on some axis (no speed left for p_d), or zero acceleration (hover,
    which p_d has at t = 0) not strictly inside the acceleration interval of some axis,
    e.g. a_max_3 <= g (4.34) or L_f + eps >= m g (Corollary 3).
    """
    for name, value in (("L_v", L_v), ("L_f", L_f), ("mass", mass), ("gravity", gravity), ("eps", eps)):
        positive = name in ("mass", "gravity")
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0 or (positive and value == 0):
            raise ParameterError(f"bounds.{name}", f"must be finite and {'> 0' if positive else '>= 0'}, got {value!r}")
    v_max = limits.v_max_arr
    a_max = limits.a_max_arr
    vb = v_max - L_v
    if np.any(vb <= 0):
        ax = int(np.argmin(vb))
        raise TrajectoryInfeasibleError(
            f"limits.v_max: v_max[{'xyz'[ax]}] = {v_max[ax]:g} m/s <= L_v = {L_v:g} m/s, so no desired velocity "
            "keeps the real one under v_max (|p_dot_d| <= v_max - L_v); use a larger v_max or gains with a smaller L_v"
        )
    g3 = np.array([0.0, 0.0, gravity])
    lo = -a_max - g3
    hi = a_max - g3
    lo[2] = max(lo[2], (L_f + eps) / mass - gravity)
    for ax in range(3):
        if not lo[ax] < 0.0 < hi[ax]:
            if ax == 2 and hi[2] <= 0.0:
                why = (
                    f"a_max[z] = {a_max[2]:g} m/s^2 <= g = {gravity:g}: hovering violates |g e3 + p_dd| <= a_max (4.34)"
                )
            elif ax == 2:
                why = (
                    f"L_f + eps = {L_f + eps:g} N >= m g = {mass * gravity:g} N: the well-definedness condition of "
                    "Corollary 3 (m p_dd_3 >= L_f - m g + eps) excludes hovering"
                )
            else:
                why = f"the acceleration interval [{lo[ax]:g}, {hi[ax]:g}] of axis {'xyz'[ax]} does not contain 0"
            raise TrajectoryInfeasibleError(f"limits.a_max: no trajectory for any T: {why}")
    jerk, snap = limits.jerk_max, limits.snap_max
    return DerivativeBounds(
        (float(vb[0]), float(vb[1]), float(vb[2])),
        (float(lo[0]), float(lo[1]), float(lo[2])),
        (float(hi[0]), float(hi[1]), float(hi[2])),
        None if jerk is None else (float(jerk[0]), float(jerk[1]), float(jerk[2])),
        None if snap is None else (float(snap[0]), float(snap[1]), float(snap[2])),
    )


def stop_and_go_times(waypoints: ArrayLike, bounds: DerivativeBounds) -> Array:
    """Per segment and axis, the rest-to-rest time of the straight line p_{i-1} -> p_i under the bounds, shape (S, 3).

    A double integrator on one axis covering |dp| from rest to rest with |p_dot| <= v and the
    acceleration in [a_lower, a_upper] (bang-bang, and cruising at v where the distance allows):
    t = v_peak (1/a_1 + 1/a_2) with v_peak = min(v, sqrt(2 |dp| / (1/a_1 + 1/a_2))), plus
    (|dp| - v^2 (1/a_1 + 1/a_2) / 2) / v of cruise, where a_1 speeds up along dp and a_2 slows down.
    Jerk and snap limits are ignored. No LP: the candidate tubes' cheap ranking
    (:mod:`~quadsafe_ros.planning.tube_search`) sums max over axes per segment, the time of flying
    the polyline stopping at every waypoint, and reads the axis that needs the most time.
    """
    w = np.asarray(waypoints, dtype=float)
    dp = np.diff(w, axis=0)
    dist = np.abs(dp)
    k = 1.0 / bounds.hi[None, :] - 1.0 / bounds.lo[None, :]  # speeding up and slowing down, either direction
    v = bounds.v[None, :]
    v_peak = np.minimum(v, np.sqrt(2.0 * dist / k))
    cruise = np.maximum(dist - 0.5 * v**2 * k, 0.0) / v
    return np.asarray(v_peak * k + cruise)
