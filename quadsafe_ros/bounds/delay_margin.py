"""Delay margin of the sampled, delayed loop: the lifted linearisation of (2.23) on (2.5)-(2.8) about hover.

Theorem 4.3.1 is proven for the ideal loop (continuous time, exact state). The loop that
is flown (:class:`~quadsafe_ros.parameters.LoopParams`) holds each command for a sample
period h and computes it from a pose that is ``latency`` old; this module asks the first
question about that loop: is it still stable, and up to which latency?

The model is :mod:`quadsafe_ros.bounds.hover_loop`: (2.23), or the firmware's Lee, on the
rigid body (2.5)-(2.8) linearised about hover, per axis (x-pitch, y-roll, yaw, z), with
what the controller measures (delayed poses through the estimator, a fresh gyro, or the
firmware's own attitude loop onboard) and the hold period h = ``loop.feedback_period``
= 1 / min(control_rate, pose_rate) (a command can only react to a new pose).

**The lifted model** (Astrom and Wittenmark, *Computer-Controlled Systems*, 3rd ed., 2.3:
sampling with a time delay, extended to a fractional measurement delay). Write
tau = d h + tau_f with d an integer and 0 <= tau_f < h. Over one hold the plant gives

    x(t_k + s) = Psi(s) x_k + Lambda(s) u_k,    0 <= s <= h,

with [[Psi, Lambda], [0, I]] = expm([[A, B], [0, 0]] s) (offboard; onboard, the firmware's
sampled attitude loop at firmware_rate is stepped inside the hold the same way). The pose
that the command at t_k uses is C_d x(t_k - tau) = q_{k-d}, where
q_{k+1} = C_d x(t_{k+1} - tau_f) = C_d (Psi(h - tau_f) x_k + Lambda(h - tau_f) u_k). The
controller (its own state xi: the estimator, the rate filter) is linear, and only delayed
measurements drive xi, so it may run d periods early on q_k: v_k = Cc xi_k + Dd q_k,
xi_{k+1} = Ac xi_k + Bd q_k, and u_k = Df y_fresh,k + v_{k-d}. The state
z_k = (x_k, q_k, xi_k, v_{k-1}, ..., v_{k-d}) obeys z_{k+1} = Phi(tau) z_k exactly (the
classical augmentation by the d commands under way, plus the fractional part through
Psi(h - tau_f)), and the sampled, delayed loop is (exponentially) stable if and only if the
spectral radius of Phi(tau) is < 1.

:func:`spectral_radius` returns that radius (the largest over the axes), and
:func:`delay_margin` the largest latency with radius < 1 (a scan in steps of at most h/4,
growing by 10 % past 2.5 h, then bisection to 1 microsecond), capped at ``max_latency``.
Both take well under 10 ms for the latencies a lab meets.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from quadsafe_ros.bounds.hover_loop import (
    MEASUREMENTS,
    LoopAxis,
    Measurement,
    check_measurement,
    kalman_gain,
    linear_torque,
    loop_axes,
)
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.values import Array, finite_number

__all__ = [
    "MAX_LATENCY",
    "MEASUREMENTS",
    "AxisLoop",
    "SampledLoop",
    "delay_margin",
    "kalman_gain",
    "linear_torque",
    "sampled_loop",
    "spectral_radius",
]

MAX_LATENCY = 1.0
"""s: :func:`delay_margin` reports at most this (a loop still stable there counts as ``MAX_LATENCY``)."""

# Latencies within this fraction of a hold period of a multiple of it count as that multiple.
_GRID_TOL = 1e-9


@dataclass(frozen=True)
class AxisLoop:
    """The lifted closed loop of one axis at one latency: z_{k+1} = matrix z_k.

    z = (x_k, q_k, xi_k, v_{k-1}, ..., v_{k-d}) (see :func:`_lift`): the plant's state
    ``states`` at t_k (the first ``n`` entries), the newest delayed measurement
    q_k = C_d x(t_k - tau_f) (``measured`` entries), the controller's state
    (``controller_states``), and the register of the ``delay_steps`` = d commands under way.
    """

    name: str
    states: tuple[str, ...]
    matrix: Array
    n: int
    delay_steps: int
    measured: int
    controller_states: int
    C_delayed: Array  # (measured, n): what the delayed pose measures of the plant's state
    fraction: float  # tau_f = latency - d h

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.matrix)))) if self.matrix.size else 0.0

    def initial_state(self, x0: Array) -> Array:
        """z_0 for a loop at rest at the origin before t_0 whose plant state jumps to ``x0`` at t_0 (a kick).

        Every memory is zero, except q_0 = C_d x_0 when tau_f = 0 (the pose taken at t_0 is after the jump).
        """
        z = np.zeros(self.matrix.shape[0])
        z[: self.n] = x0
        if self.fraction == 0.0 and self.measured:
            z[self.n : self.n + self.measured] = self.C_delayed @ np.asarray(x0, dtype=float)
        return z

    def response(self, x0: Array, steps: int) -> Array:
        """(steps + 1, n): the plant's state at t_0 .. t_steps after the kick of :meth:`initial_state`."""
        z = self.initial_state(x0)
        out = np.empty((steps + 1, self.n))
        out[0] = z[: self.n]
        for k in range(steps):
            z = self.matrix @ z
            out[k + 1] = z[: self.n]
        return out


@dataclass(frozen=True)
class SampledLoop:
    """The lifted closed loop of every axis at one latency (see the module docstring)."""

    latency: float
    hold: float
    axes: tuple[AxisLoop, ...]

    @property
    def spectral_radius(self) -> float:
        return max(a.spectral_radius for a in self.axes)

    def axis(self, name: str) -> AxisLoop:
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(name)


# ---------------------------------------------------------------------------
# Sampling and lifting
# ---------------------------------------------------------------------------


def _zoh(A: Array, B: Array, s: float) -> tuple[Array, Array]:
    """(Phi, Gamma) = (e^{A s}, int_0^s e^{A r} dr B): the zero-order-hold discretisation over s.

    One :func:`scipy.linalg.expm` of the augmented matrix [[A, B], [0, 0]] s; B is scaled to
    unit norm first (1/J is 4e4 for a Crazyflie) and Gamma scaled back, which is exact.
    The plants do not depend on the gains, so a tuner's thousands of evaluations share a
    handful of these (cached on A, B and s; the arrays returned are read-only).
    """
    A = np.ascontiguousarray(A, dtype=float)
    B = np.ascontiguousarray(B, dtype=float)
    return _zoh_cached(A.tobytes(), B.tobytes(), A.shape[0], B.shape[1], float(s))


@functools.lru_cache(maxsize=512)
def _zoh_cached(a: bytes, b: bytes, n: int, m: int, s: float) -> tuple[Array, Array]:
    A = np.frombuffer(a, dtype=float).reshape(n, n)
    B = np.frombuffer(b, dtype=float).reshape(n, m)
    scale = float(np.linalg.norm(B)) or 1.0
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * s
    M[:n, n:] = B * (s / scale)
    E = scipy.linalg.expm(M)
    Phi, Gamma = E[:n, :n].copy(), E[:n, n:] * scale
    Phi.setflags(write=False)
    Gamma.setflags(write=False)
    return Phi, Gamma


class _Propagator:
    """x(t_k + s) = Psi(s) x_k + Lambda(s) u_k for 0 <= s <= h, the input u_k held from t_k (cached by s)."""

    def __init__(self, axis: LoopAxis, h: float) -> None:
        self.axis = axis
        self.h = h
        n = axis.A.shape[0]
        m = axis.Dc.shape[0]
        self.n, self.m = n, m
        self._cache: dict[float, tuple[Array, Array]] = {}
        self._inner = axis.K_in is not None
        if self._inner:
            assert axis.h_inner is not None and axis.G_in is not None and axis.K_in is not None
            self.h_inner = min(axis.h_inner, h)
            Pf, Gf = _zoh(axis.A, axis.B, self.h_inner)
            # one fine step of the firmware's loop on (x, u): x' = (Pf - Gf K_in) x + Gf G_in u
            self._step_x = Pf - Gf @ axis.K_in
            self._step_u = Gf @ axis.G_in
        self.full = self(h)

    def __call__(self, s: float) -> tuple[Array, Array]:
        hit = self._cache.get(s)
        if hit is None:
            hit = self._cache[s] = self._compute(s)
        return hit

    def _compute(self, s: float) -> tuple[Array, Array]:
        ax = self.axis
        if not self._inner:
            return _zoh(ax.A, ax.B, s)
        assert ax.K_in is not None and ax.G_in is not None
        j = math.floor(s / self.h_inner + _GRID_TOL)
        rest = s - j * self.h_inner
        Psi = np.eye(self.n)
        Lam = np.zeros((self.n, self.m))
        for _ in range(j):  # Lambda_j = sum_{i<j} step_x^i step_u
            Psi, Lam = self._step_x @ Psi, self._step_x @ Lam + self._step_u
        if rest > _GRID_TOL * self.h_inner:
            Pp, Gp = _zoh(ax.A, ax.B, rest)
            Sx = Pp - Gp @ ax.K_in
            Psi, Lam = Sx @ Psi, Sx @ Lam + Gp @ ax.G_in
        return Psi, Lam


def _split(latency: float, h: float) -> tuple[int, float]:
    """latency = d h + tau_f with 0 <= tau_f < h (within _GRID_TOL h of a multiple counts as it)."""
    r = latency / h
    d = math.floor(r + _GRID_TOL)
    frac = (r - d) * h
    if frac < _GRID_TOL * h:
        frac = 0.0
    return d, frac


def _lift(axis: LoopAxis, prop: _Propagator, latency: float) -> AxisLoop:
    """Phi(latency) of one axis (see the module docstring).

    The controller's state is driven by the delayed measurements only (Bc's fresh columns
    are zero for every axis here), so it can run d periods early on q_k = C_d x(t_k - tau_f)
    and its delayed part v_k = Cc xi_k + Dd q_k wait d periods in a register:
    u_k = Df C_f x_k + v_{k-d}. State z = (x_k, q_k, xi_k, v_{k-1}, ..., v_{k-d}): the same
    loop as a register of d + 1 delayed measurements, with m d entries instead of p (d + 1).
    """
    h = prop.h
    n, m = prop.n, prop.m
    p = axis.C_d.shape[0]
    nc = axis.Ac.shape[0]
    Dd, Df = axis.Dc[:, :p], axis.Dc[:, p:]
    Bd, Bf = axis.Bc[:, :p], axis.Bc[:, p:]
    if Bf.size and np.any(Bf):
        raise AssertionError(f"{axis.name}: a fresh measurement drives the controller's state")
    d, frac = _split(latency, h) if p else (0, 0.0)
    i_q, i_c, i_r = n, n + p, n + p + nc
    N = i_r + d * m
    # v_k (the controller's delayed part, computed now) = V z; u_k = U z
    V = np.zeros((m, N))
    V[:, i_q:i_c] = Dd
    V[:, i_c:i_r] = axis.Cc
    U = np.zeros((m, N))
    U[:, :n] = Df @ axis.C_f
    if d:
        U[:, N - m :] += np.eye(m)
    else:
        U += V
    Phi = np.zeros((N, N))
    Psi_h, Lam_h = prop.full
    Phi[:n, :n] = Psi_h
    Phi[:n] += Lam_h @ U
    if p:
        Psi_f, Lam_f = prop(h - frac)
        Phi[i_q:i_c, :n] = axis.C_d @ Psi_f
        Phi[i_q:i_c] += axis.C_d @ Lam_f @ U
    if nc:
        Phi[i_c:i_r, i_q:i_c] = Bd
        Phi[i_c:i_r, i_c:i_r] = axis.Ac
    if d:
        Phi[i_r : i_r + m] = V
        Phi[i_r + m :, i_r : N - m] = np.eye((d - 1) * m)
    return AxisLoop(axis.name, axis.states, Phi, n, d, p, nc, axis.C_d, frac)


def _latency(latency: float | None, loop: LoopParams) -> float:
    return loop.latency if latency is None else finite_number("latency", latency, nonneg=True)


class _Model:
    """The axes and their propagators for one (gains, vehicle, loop): lift at any latency."""

    def __init__(
        self,
        gains: ControlGains,
        vehicle: VehicleParams,
        loop: LoopParams,
        measurement: Measurement,
        estimator: VelocityEstimatorParams | None,
    ) -> None:
        self.h = loop.feedback_period
        self.axes = loop_axes(gains, vehicle, loop, self.h, measurement, estimator)
        self.props = [_Propagator(a, self.h) for a in self.axes]

    def lift(self, latency: float) -> SampledLoop:
        return SampledLoop(
            latency, self.h, tuple(_lift(a, p, latency) for a, p in zip(self.axes, self.props, strict=True))
        )

    def radius(self, i: int, latency: float) -> float:
        return _lift(self.axes[i], self.props[i], latency).spectral_radius

    def delayed(self, i: int) -> bool:
        return self.axes[i].C_d.shape[0] > 0


def sampled_loop(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    latency: float | None = None,
    *,
    measurement: Measurement = "loop",
    estimator: VelocityEstimatorParams | None = None,
) -> SampledLoop:
    """The lifted linearised loop of every axis at ``latency`` (default ``loop.latency``)."""
    return _Model(gains, vehicle, loop, check_measurement(measurement), estimator).lift(_latency(latency, loop))


def spectral_radius(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    latency: float | None = None,
    *,
    measurement: Measurement = "loop",
    estimator: VelocityEstimatorParams | None = None,
) -> float:
    """Spectral radius of the lifted loop at ``latency`` (default ``loop.latency``): < 1 iff stable."""
    return sampled_loop(gains, vehicle, loop, latency, measurement=measurement, estimator=estimator).spectral_radius


def _first_unstable(model: _Model, i: int, upto: float, resolution: float) -> float:
    """The smallest latency in [0, upto] where axis i's radius reaches 1, or +inf if the scan finds none.

    Scan: steps of h/4 to 2.5 h, then steps of about 10 % of the latency, every scan point a
    multiple of h/4 (so that the scan needs four fractional hold matrices in all). Then the
    first unstable step is narrowed by bisection, with the Illinois variant of regula falsi
    on rho - 1 taking the place of the midpoint while it shrinks the bracket fast (the
    radius is smooth in the latency near a crossing), to ``resolution``.
    """
    q = model.h / 4.0
    if model.radius(i, 0.0) >= 1.0:
        return 0.0
    lo, f_lo = 0.0, model.radius(i, 0.0) - 1.0
    k = 0
    while lo < upto:
        k += max(1, round(0.1 * k)) if k > 10 else 1
        hi = min(k * q, upto)
        f_hi = model.radius(i, hi) - 1.0
        if f_hi >= 0.0:
            return _bracket(lambda t: model.radius(i, t) - 1.0, lo, f_lo, hi, f_hi, resolution)
        lo, f_lo = hi, f_hi
    return math.inf


def _bracket(f: Callable[[float], float], lo: float, f_lo: float, hi: float, f_hi: float, tol: float) -> float:
    """The largest t in [lo, hi] known to have f(t) < 0, to ``tol``, given f(lo) < 0 <= f(hi).

    Illinois regula falsi (the secant point of the bracket, the retained end's value halved
    when the same end is kept twice running), kept at least tol / 2 inside the bracket so
    that it closes, with a bisection step whenever three steps have not halved the bracket.
    """
    side = 0
    ref, count = hi - lo, 0
    while hi - lo > tol:
        width = hi - lo
        if count >= 3:
            t = 0.5 * (lo + hi)
            ref, count = width / 2.0, 0
        else:
            t = hi - f_hi * width / (f_hi - f_lo)
        t = min(max(t, lo + 0.5 * tol), hi - 0.5 * tol)
        ft = f(t)
        if ft >= 0.0:
            hi, f_hi = t, ft
            if side == 1:
                f_lo *= 0.5
            side = 1
        else:
            lo, f_lo = t, ft
            if side == -1:
                f_hi *= 0.5
            side = -1
        if hi - lo <= 0.5 * ref:
            ref, count = hi - lo, 0
        else:
            count += 1
    return lo


def delay_margin(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    *,
    measurement: Measurement = "loop",
    estimator: VelocityEstimatorParams | None = None,
    max_latency: float = MAX_LATENCY,
    resolution: float = 1e-6,
) -> float:
    """The largest latency (s) up to which the lifted loop is stable (spectral radius < 1), at most ``max_latency``.

    0.0 if the loop is unstable even without latency. Scans each axis from 0 in steps
    of h/4 (growing by 10 % of the latency past 2.5 h), then bisects the first unstable
    step to ``resolution``; the margin is the smallest over the axes. An axis whose
    measurements are all fresh (the yaw loop onboard) has no margin to lose: it counts
    as stable at every latency if it is stable at all.
    """
    cap = finite_number("max_latency", max_latency, positive=True)
    res = finite_number("resolution", resolution, positive=True)
    model = _Model(gains, vehicle, loop, check_measurement(measurement), estimator)
    best = cap
    for i in range(len(model.axes)):
        if not model.delayed(i):
            if model.radius(i, 0.0) >= 1.0:
                return 0.0
            continue
        best = min(best, _first_unstable(model, i, best, res))
        if best == 0.0:
            break
    return best
