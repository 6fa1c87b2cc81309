"""Piecewise Bezier curves (thesis 3.2, eqs 3.9-3.11): the planner's desired trajectory p_d.

A segment with control points c_0..c_n (``Np = n + 1`` points, degree n) is
p(eta) = sum_k c_k b_k^n(eta) with the Bernstein basis (3.10)
b_k^n(eta) = C(n, k) (1 - eta)^(n - k) eta^k, eta = (t - t_{i-1}) / delta_i (3.11).
Its r-th time derivative is again a Bezier curve, of degree n - r, whose control
points are the r-th forward differences of the c_k scaled by
n! / (n - r)! / delta_i^r. Those derivative control points serve twice: the
controller evaluates p_d and its derivatives up to snap from them, and the
trajectory LP bounds velocity and acceleration on them (by the convex hull
property, a bound on the control points bounds the whole segment).

:class:`PiecewiseBezier` implements :class:`~quadsafe_ros.trajectories.flat_output.DesiredTrajectory`.
It is evaluated at every control step, so a single time costs a few tens of
microseconds and an array of times is evaluated with one ``searchsorted`` and
one batched product per derivative order.
"""

from __future__ import annotations

import bisect
import math
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.values import Array

__all__ = [
    "MAX_ORDER",
    "PiecewiseBezier",
    "bernstein_basis",
    "derivative_control_points",
    "difference_matrix",
    "falling_factorial",
]

MAX_ORDER = 4
"""Highest derivative the controller needs: snap, for omega_d_dot through (2.26)-(2.27)."""


@lru_cache(maxsize=64)
def _binomials(n: int) -> Array:
    """C(n, k) for k = 0..n."""
    return np.array([math.comb(n, k) for k in range(n + 1)], dtype=float)


def falling_factorial(n: int, r: int) -> float:
    """n! / (n - r)! = n (n - 1) ... (n - r + 1): the scale of the r-th derivative of a degree-n curve."""
    return float(math.perm(n, r))


def bernstein_basis(n: int, eta: ArrayLike) -> Array:
    """Bernstein basis (3.10) of degree n at parameters eta in [0, 1]: shape (K, n + 1).

    Computed from powers of eta and 1 - eta (every term is non-negative, so there
    is no cancellation, unlike a conversion to the monomial basis).
    """
    if n < 0:
        raise ParameterError("bezier.degree", f"must be >= 0, got {n}")
    e = np.atleast_1d(np.asarray(eta, dtype=float))
    k = np.arange(n + 1, dtype=float)
    return _binomials(n) * e[:, None] ** k * (1.0 - e)[:, None] ** (n - k)


@lru_cache(maxsize=64)
def _difference_matrix(n_points: int, order: int) -> Array:
    d = np.eye(n_points)
    for _ in range(order):
        d = d[1:] - d[:-1]
    d.setflags(write=False)
    return d


def difference_matrix(n_points: int, order: int) -> Array:
    """The r-th forward difference as a matrix of shape (n_points - r, n_points).

    Row k holds sum_j (-1)^(r - j) C(r, j) at columns k..k + r, so that
    ``difference_matrix(Np, r) @ c`` are the r-th differences of control points c.
    """
    if not 0 <= order < n_points:
        raise ParameterError(
            "bezier.order", f"must be in [0, {n_points - 1}] for {n_points} control points, got {order}"
        )
    return _difference_matrix(n_points, order)


def derivative_control_points(control_points: ArrayLike, durations: ArrayLike, order: int) -> Array:
    """Control points of the ``order``-th time derivative of each segment.

    ``control_points`` has shape (S, Np, 3) and ``durations`` shape (S,); the result
    has shape (S, Np - order, 3) and equals n!/(n - r)! / delta_i^r times the r-th
    forward differences (derivative of 3.9 with eta = (t - t_{i-1}) / delta_i).
    """
    c = np.asarray(control_points, dtype=float)
    d = np.asarray(durations, dtype=float)
    n = c.shape[1] - 1
    if not 0 <= order <= n:
        raise ParameterError("bezier.order", f"must be in [0, {n}], got {order}")
    diff = np.diff(c, n=order, axis=1) if order else c.copy()
    return np.asarray(diff * (falling_factorial(n, order) / d**order)[:, None, None])


class PiecewiseBezier:
    """The piecewise Bezier curve (3.11) with constant yaw psi.

    Parameters
    ----------
    control_points:
        Shape (S, Np, 3): S segments with Np control points each (degree Np - 1).
    durations:
        Shape (S,): delta_i > 0, the duration of segment i (s).
    psi:
        Constant desired yaw (rad); the thesis plans with psi = 0 (chapter 3).

    Outside [0, T] the curve is held at its endpoints at rest (zero derivatives):
    before the mission the vehicle hovers at the start, after it at the final point.
    """

    def __init__(self, control_points: ArrayLike, durations: ArrayLike, psi: float = 0.0) -> None:
        c = np.array(control_points, dtype=float)
        d = np.array(durations, dtype=float).reshape(-1)
        if c.ndim != 3 or c.shape[2] != 3:
            raise ParameterError("trajectory.control_points", f"must have shape (segments, points, 3), got {c.shape}")
        if c.shape[0] < 1:
            raise ParameterError("trajectory.control_points", "needs at least one segment")
        if c.shape[1] < 2:
            raise ParameterError("trajectory.control_points", f"needs at least 2 points per segment, got {c.shape[1]}")
        if not np.all(np.isfinite(c)):
            raise ParameterError("trajectory.control_points", "contains a non-finite value")
        if d.shape != (c.shape[0],):
            raise ParameterError(
                "trajectory.durations", f"must have one entry per segment ({c.shape[0]}), got {d.shape[0]}"
            )
        if not np.all(np.isfinite(d)) or np.any(d <= 0.0):
            raise ParameterError("trajectory.durations", "every duration must be finite and > 0")
        if not math.isfinite(psi):
            raise ParameterError("trajectory.psi", f"must be finite, got {psi}")
        c.setflags(write=False)
        d.setflags(write=False)
        self._c = c
        self._d = d
        self._psi = float(psi)
        self._knots = np.concatenate(([0.0], np.cumsum(d)))
        self._T = float(self._knots[-1])
        self._knots_list = [float(x) for x in self._knots]
        self._d_list = [float(x) for x in d]
        n = c.shape[1] - 1
        self._n = n
        orders = min(MAX_ORDER, n)
        # Derivative control points, one (S, Np - r, 3) array per order r, padded with
        # zero orders beyond the degree (a degree < 4 curve has zero snap).
        self._dcp = [derivative_control_points(c, d, r) for r in range(orders + 1)]
        # Per order: the binomials and exponents of the Bernstein basis of degree n - r.
        self._basis_k = [np.arange(n - r + 1, dtype=float) for r in range(orders + 1)]
        self._basis_binom = [_binomials(n - r) for r in range(orders + 1)]
        self._p_start = c[0, 0].copy()
        self._p_end = c[-1, -1].copy()

    # -- DesiredTrajectory protocol ------------------------------------------------
    @property
    def duration(self) -> float:
        """Total time T = sum_i delta_i (s)."""
        return self._T

    def flat_output(self, t: ArrayLike) -> FlatOutput:
        """p_d and its derivatives up to snap at time(s) t (scalar or 1-D array), vectorised.

        Each time is located by ``searchsorted`` among the knots t_i; within its
        segment every derivative order r is the Bernstein basis of degree n - r
        dotted with the r-th derivative control points.
        """
        if isinstance(t, (float, int)) and not isinstance(t, bool):
            return self._flat_output_scalar(float(t))
        ta = np.asarray(t, dtype=float)
        if ta.ndim == 0:
            return self._flat_output_scalar(float(ta))
        if ta.ndim > 1:
            raise ParameterError("t", f"must be a scalar or a 1-D array, got shape {ta.shape}")
        ta = np.atleast_1d(ta)
        if not np.all(np.isfinite(ta)):
            raise ParameterError("t", "contains a non-finite time")
        k = ta.shape[0]
        seg = np.searchsorted(self._knots, ta, side="right") - 1
        np.clip(seg, 0, self._c.shape[0] - 1, out=seg)
        eta = (ta - self._knots[seg]) / self._d[seg]
        np.clip(eta, 0.0, 1.0, out=eta)
        one_m = 1.0 - eta
        out: list[Array] = []
        for r, dcp in enumerate(self._dcp):
            kk = self._basis_k[r]
            basis = self._basis_binom[r] * eta[:, None] ** kk * one_m[:, None] ** (kk[-1] - kk)
            out.append(np.einsum("kj,kjd->kd", basis, dcp[seg]))
        while len(out) < MAX_ORDER + 1:
            out.append(np.zeros((k, 3)))
        # Outside [0, T]: hold the endpoint at rest.
        before = ta < 0.0
        after = ta > self._T
        if before.any() or after.any():
            out[0][before] = self._p_start
            out[0][after] = self._p_end
            rest = before | after
            for r in range(1, MAX_ORDER + 1):
                out[r][rest] = 0.0
        z = np.zeros(k)
        return FlatOutput(out[0], out[1], out[2], out[3], out[4], np.full(k, self._psi), z, z.copy())

    def _flat_output_scalar(self, t: float) -> FlatOutput:
        """One time: the control-loop path, without the batched gathers (a few microseconds per order)."""
        if not math.isfinite(t):
            raise ParameterError("t", "contains a non-finite time")
        if t < 0.0 or t > self._T:
            return FlatOutput.constant(self._p_start if t < 0.0 else self._p_end, self._psi)
        seg = min(bisect.bisect_right(self._knots_list, t) - 1, len(self._knots_list) - 2)
        eta = min(max((t - self._knots_list[seg]) / self._d_list[seg], 0.0), 1.0)
        n = self._n
        e_pow = eta ** self._basis_k[0]  # eta^0..eta^n
        om_pow = (1.0 - eta) ** self._basis_k[0]  # (1 - eta)^0..(1 - eta)^n
        out: list[Array] = []
        for r, dcp in enumerate(self._dcp):
            m = n - r
            basis = self._basis_binom[r] * e_pow[: m + 1] * om_pow[m::-1]
            out.append((basis @ dcp[seg])[None, :])
        while len(out) < MAX_ORDER + 1:
            out.append(np.zeros((1, 3)))
        z = np.zeros(1)
        return FlatOutput(out[0], out[1], out[2], out[3], out[4], np.full(1, self._psi), z, z.copy())

    # -- accessors ------------------------------------------------------------------
    @property
    def control_points(self) -> Array:
        """Control points, shape (S, Np, 3) (read-only)."""
        return self._c

    @property
    def durations(self) -> Array:
        """Segment durations delta_i, shape (S,) (read-only)."""
        return self._d

    @property
    def knots(self) -> Array:
        """Junction times t_0 = 0 < t_1 < ... < t_S = T, shape (S + 1,)."""
        return self._knots.copy()

    @property
    def psi(self) -> float:
        return self._psi

    @property
    def segment_count(self) -> int:
        return int(self._c.shape[0])

    @property
    def degree(self) -> int:
        """Polynomial degree n = Np - 1 of every segment."""
        return self._n

    def derivative_control_points(self, order: int) -> Array:
        """Control points of d^r p_d / dt^r per segment, shape (S, Np - r, 3)."""
        if order < len(self._dcp):
            return self._dcp[order].copy()
        return derivative_control_points(self._c, self._d, order)

    def positions(self, t: ArrayLike) -> Array:
        """p_d(t) only, shape (K, 3)."""
        return self.flat_output(t).p

    def sample(self, per_segment: int = 50) -> tuple[Array, Array]:
        """Times (including every knot) and positions for plotting: ``per_segment`` samples per segment."""
        if per_segment < 1:
            raise ParameterError("per_segment", f"must be >= 1, got {per_segment}")
        u = np.linspace(0.0, 1.0, per_segment + 1)[:-1]
        t = (self._knots[:-1, None] + self._d[:, None] * u[None, :]).reshape(-1)
        t = np.append(t, self._T)
        return t, self.positions(t)

    def __repr__(self) -> str:
        return f"PiecewiseBezier(segments={self.segment_count}, points={self._n + 1}, T={self._T:.3f} s)"
