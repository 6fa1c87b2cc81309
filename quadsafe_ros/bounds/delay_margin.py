"""Delay margin of the sampled, delayed loop: the lifted linearisation of (2.23) on (2.5)-(2.8) about hover.

Theorem 4.3.1 is proven for the ideal loop (continuous time, exact state). The loop that
is flown (:class:`~quadsafe_ros.parameters.LoopParams`) holds each command for a sample
period h and computes it from a pose that is ``latency`` old; this module asks the first
question about that loop: is it still stable, and up to which latency?

**Linearisation about hover** (R = I, w = 0, f = m g, reference at rest; thesis 2.4
and Proposition 2.4.1). With R = exp(hat(theta)) and b3 = R e3 = e3 + theta x e3, the
rigid body (2.5)-(2.8) splits into four decoupled axes:

- x-pitch: (x, v_x, theta_2, w_2) with  x' = v_x, v_x' = g theta_2, theta_2' = w_2, J_yy w_2' = tau_2;
- y-roll: the same with (y, v_y, -theta_1, -w_1) and J_xx;
- z: (z, v_z) with m v_z' = f - m g;
- yaw: (theta_3, w_3) with J_zz w_3' = tau_3.

The geometric controller (2.23), linearised with the measured state (x^, v^, theta^, w^)
and the model-based omega_d, omega_d_dot (2.26)-(2.27) it computes from them (see
:mod:`quadsafe_ros.control.geometric_controller`): theta_d = -(kp x^ + kv v^) / (m g) (2.28),
w_d = -(kp v^ + kv g theta^) / (m g), w_d_dot = -(kp theta^ + kv w^) / m, so

    tau_2 = -kR (theta^ - theta_d) - kw (w^ - w_d) + J_yy w_d_dot                 (offboard, 2.23)
    f - m g = -kp z^ - kv v_z^,      tau_3 = -kR theta_3^ - kw w_3^

(products of inertia are neglected: the per-axis inertias are J's diagonal). At zero delay
and with the exact state, this is the error dynamics of Proposition 2.4.1: J e_R'' + kw
e_R' + kR e_R = 0 and m e_v' = -kp e_p - kv e_v + m g e_R. The firmware's Lee controller
(``mode: onboard``, :mod:`quadsafe_ros.crazyflie.firmware_gains`) has no omega_d
feed-forward: tau_2 = -kR (theta - theta_d) - kw w.

**The loop as flown** (``LoopParams``): commands change at t_k = k h,
h = 1 / min(control_rate, pose_rate) (a command can only react to a new pose), and are held
in between (zero-order hold). The command acting from t_k is computed from the pose taken at
t_k - tau (``latency``, the pose-to-command latency). What the controller measures:

- ``mode: offboard, rate_source: mocap``: position and velocity from the Kalman filter of
  :class:`~quadsafe_ros.control.velocity_estimator.VelocityEstimator` on the delayed
  positions (its steady-state gain, from the discrete Riccati equation, as a linear filter),
  attitude the delayed pose, body rates the estimator's differences of successive delayed
  attitudes through its low-pass (``rate_time_constant``, 20 ms by default);
- ``mode: offboard, rate_source: gyro``: the same, except that body rates are measured at
  t_k, without the mocap latency;
- ``mode: onboard``: the firmware closes the attitude loop itself at ``firmware_rate``, on its
  own attitude estimate and the gyro (no mocap latency, whatever ``rate_source`` says: the
  firmware's Lee reads the gyro); only its position loop runs on the delayed poses
  (position and velocity ``latency`` old, modelled exact), at h; theta_d and the thrust are
  held between updates. The firmware's attitude loop restarts its phase at each t_k (exact
  when firmware_rate / control_rate is an integer, as for 500 / 100 Hz);
- ``measurement="exact"``: the exact state, all of it ``latency`` old (the reference case:
  what latency alone, with the hold, does to the geometric controller).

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
from typing import Literal

import numpy as np
import scipy.linalg

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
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

MEASUREMENTS = ("loop", "exact")
"""What the controller measures: as ``LoopParams`` says (``loop``), or the exact state, delayed (``exact``)."""

Measurement = Literal["loop", "exact"]

_DEFAULT_ESTIMATOR = VelocityEstimatorParams()

# Latencies within this fraction of a hold period of a multiple of it count as that multiple.
_GRID_TOL = 1e-9


@dataclass(frozen=True)
class _Axis:
    """One decoupled axis: plant, where its measurements come from, and the controller (before lifting).

    Continuous plant x' = A x + B v. The input v held over a fine step is
    v = -K_in x_j + G_in u (``K_in``/``G_in`` given: a sampled inner loop at ``h_inner``,
    the firmware's attitude loop; else v = u over the whole hold). Measurements: delayed
    y_d = C_d x(t_k - tau), fresh y_f = C_f x(t_k). Controller (discrete, at h):
    xi_{k+1} = Ac xi_k + Bc [y_d; y_f], u_k = Cc xi_k + Dc [y_d; y_f].
    """

    name: str
    states: tuple[str, ...]
    A: Array
    B: Array
    C_d: Array
    C_f: Array
    Ac: Array
    Bc: Array
    Cc: Array
    Dc: Array
    K_in: Array | None = None
    G_in: Array | None = None
    h_inner: float | None = None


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


def kalman_gain(hold: float, estimator: VelocityEstimatorParams | None = None) -> Array:
    """Steady-state gain (K_p, K_v) of the velocity estimator's constant-velocity Kalman filter at period ``hold``.

    The filter of :class:`~quadsafe_ros.control.velocity_estimator.VelocityEstimator`
    (F = [[1, h], [0, 1]], white acceleration of density ``accel_noise``, position
    measurement of std ``position_noise``) converges to x^_k = (I - K H) F x^_{k-1} + K y_k
    with this K, from the discrete algebraic Riccati equation of the prior covariance.
    """
    cfg = estimator or _DEFAULT_ESTIMATOR
    return np.array(_kalman_gain(float(hold), cfg.position_noise, cfg.accel_noise))


@functools.lru_cache(maxsize=64)
def _kalman_gain(h: float, position_noise: float, accel_noise: float) -> tuple[float, float]:
    F = np.array([[1.0, h], [0.0, 1.0]])
    Q = accel_noise**2 * np.array([[h**3 / 3.0, h**2 / 2.0], [h**2 / 2.0, h]])
    H = np.array([[1.0, 0.0]])
    R = np.array([[position_noise**2]])
    P = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    k = (P @ H.T / (H @ P @ H.T + R)).ravel()
    return float(k[0]), float(k[1])


# ---------------------------------------------------------------------------
# The axes of the linearised loop
# ---------------------------------------------------------------------------


def linear_torque(gains: ControlGains, vehicle: VehicleParams, inertia: float, mode: str = "offboard") -> Array:
    """The torque about a horizontal axis, linearised about hover, on that axis's (p, v, theta, w): (4,).

    ``offboard``: (2.23) with its model-based omega_d and omega_d_dot (2.26)-(2.27),
    tau = -kR (theta - theta_d) - kw (w - w_d) + J w_d_dot. ``onboard``: the firmware's Lee
    (no omega_d feed-forward), tau = -kR (theta - theta_d) - kw w; both with
    theta_d = -(kp p + kv v) / (m g). For the x-pitch axis theta = theta_2, w = w_2,
    inertia J_yy; for y-roll theta = -theta_1, w = -w_1, tau = -tau_1, J_xx.
    """
    m, g = vehicle.mass, vehicle.gravity
    kp, kv, kR, kw = gains.kp, gains.kv, gains.kR, gains.kw
    if mode == "onboard":
        return np.array([-kR * kp / (m * g), -kR * kv / (m * g), -kR, -kw])
    if mode != "offboard":
        raise ParameterError("loop.mode", f"must be onboard or offboard, got {mode!r}")
    J = float(inertia)
    return np.array(
        [-kR * kp / (m * g), -(kR * kv + kw * kp) / (m * g), -(kR + kw * kv / m + J * kp / m), -(kw + J * kv / m)]
    )


def _kf_filter(h: float, estimator: VelocityEstimatorParams | None) -> tuple[Array, Array, Array, Array]:
    """The Kalman filter as (Ac, Bc, Cc, Dc): state the previous posterior, output the new one (p^, v^)."""
    k = kalman_gain(h, estimator).reshape(2, 1)
    F = np.array([[1.0, h], [0.0, 1.0]])
    M = (np.eye(2) - k @ np.array([[1.0, 0.0]])) @ F
    return M, k, M, k


def _rate_filter(h: float, estimator: VelocityEstimatorParams | None) -> tuple[Array, Array, Array, Array]:
    """The estimator's body rate (difference of successive attitudes / h, first-order low-pass) as (Ac, Bc, Cc, Dc).

    State (w^_{k-1}, theta_{k-1}); w^_k = (1 - a) w^_{k-1} + a (theta_k - theta_{k-1}) / h,
    a = 1 - exp(-h / rate_time_constant).
    """
    cfg = estimator or _DEFAULT_ESTIMATOR
    a = 1.0 - math.exp(-h / cfg.rate_time_constant)
    C = np.array([[1.0 - a, -a / h]])
    D = np.array([[a / h]])
    Ac = np.vstack([C, [0.0, 0.0]])
    Bc = np.vstack([D, [1.0]])
    return Ac, Bc, C, D


def _block_diag(*mats: Array) -> Array:
    """scipy.linalg.block_diag for the two small blocks here, without its generality's cost (a tuner calls it often)."""
    rows = sum(m.shape[0] for m in mats)
    cols = sum(m.shape[1] for m in mats)
    out = np.zeros((rows, cols))
    r = c = 0
    for m in mats:
        out[r : r + m.shape[0], c : c + m.shape[1]] = m
        r, c = r + m.shape[0], c + m.shape[1]
    return out


def _horizontal_axis(
    name: str,
    J: float,
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    h: float,
    measurement: Measurement,
    estimator: VelocityEstimatorParams | None,
) -> _Axis:
    """x-pitch (or y-roll): states (e, v, theta, w)."""
    m, g = vehicle.mass, vehicle.gravity
    kp, kv, kR, kw = gains.kp, gains.kv, gains.kR, gains.kw
    states = ("p", "v", "theta", "w")
    A = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, g, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    B = np.array([[0.0], [0.0], [0.0], [1.0 / J]])
    eye = np.eye(4)
    empty = np.zeros((0, 4))
    if loop.mode == "onboard" and measurement == "loop":
        # The firmware's Lee: theta_d from the delayed position loop, held; attitude loop onboard.
        K_in = np.array([[0.0, 0.0, kR, kw]])
        G_in = np.array([[kR]])
        Dc = np.array([[-kp / (m * g), -kv / (m * g)]])
        z = np.zeros((0, 0))
        return _Axis(
            name, states, A, B, eye[:2], empty, z, np.zeros((0, 2)), np.zeros((1, 0)), Dc,
            K_in=K_in, G_in=G_in, h_inner=1.0 / loop.firmware_rate,
        )  # fmt: skip
    K = linear_torque(gains, vehicle, J, "offboard")[None, :]
    if measurement == "exact":
        return _Axis(name, states, A, B, eye, empty, np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((1, 0)), K)
    # Delayed (position, attitude); the Kalman filter makes (p^, v^) of the position.
    kA, kB, kC, kD = _kf_filter(h, estimator)
    if loop.rate_source == "gyro":
        # y = (p_del, theta_del, w_fresh); xi = the filter's posterior.
        C_d = eye[[0, 2]]
        C_f = eye[[3]]
        Bc = np.hstack([kB, np.zeros((2, 2))])
        Cc = K[:, :2] @ kC
        Dc = np.hstack([K[:, :2] @ kD, K[:, 2:3], K[:, 3:4]])
        return _Axis(name, states, A, B, C_d, C_f, kA, Bc, Cc, Dc)
    # mocap: y = (p_del, theta_del); xi = (filter posterior, w^_{k-1}, theta_{k-1}).
    rA, rB, rC, rD = _rate_filter(h, estimator)
    C_d = eye[[0, 2]]
    Ac = _block_diag(kA, rA)
    Bc = _block_diag(kB, rB)
    Cc = np.hstack([K[:, :2] @ kC, K[:, 3:4] @ rC])
    Dc = np.hstack([K[:, :2] @ kD, K[:, 2:3] + K[:, 3:4] @ rD])
    return _Axis(name, states, A, B, C_d, empty, Ac, Bc, Cc, Dc)


def _vertical_axis(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    h: float,
    measurement: Measurement,
    estimator: VelocityEstimatorParams | None,
) -> _Axis:
    """z: states (e, v); f - m g = -kp z^ - kv v^ (offboard and the firmware alike)."""
    kp, kv = gains.kp, gains.kv
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0 / vehicle.mass]])
    eye = np.eye(2)
    K = np.array([[-kp, -kv]])
    if measurement == "exact" or loop.mode == "onboard":
        return _Axis("z", ("p", "v"), A, B, eye, np.zeros((0, 2)), np.zeros((0, 0)), np.zeros((0, 2)),
                     np.zeros((1, 0)), K)  # fmt: skip
    kA, kB, kC, kD = _kf_filter(h, estimator)
    return _Axis("z", ("p", "v"), A, B, eye[[0]], np.zeros((0, 2)), kA, kB, K @ kC, K @ kD)


def _yaw_axis(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    h: float,
    measurement: Measurement,
    estimator: VelocityEstimatorParams | None,
) -> _Axis:
    """yaw: states (theta_3, w_3); tau_3 = -kR theta_3^ - kw w_3^."""
    kR, kw = gains.kR, gains.kw
    J = float(vehicle.J[2, 2])
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0 / J]])
    eye = np.eye(2)
    K = np.array([[-kR, -kw]])
    states = ("theta", "w")
    none = np.zeros((0, 0))
    if loop.mode == "onboard" and measurement == "loop":
        # Entirely onboard: no delayed measurement, the firmware's loop at firmware_rate.
        return _Axis("yaw", states, A, B, np.zeros((0, 2)), np.zeros((0, 2)), none, np.zeros((0, 0)),
                     np.zeros((1, 0)), np.zeros((1, 0)), K_in=-K, G_in=np.zeros((1, 1)),
                     h_inner=1.0 / loop.firmware_rate)  # fmt: skip
    if measurement == "exact":
        return _Axis("yaw", states, A, B, eye, np.zeros((0, 2)), none, np.zeros((0, 2)), np.zeros((1, 0)), K)
    if loop.rate_source == "gyro":
        return _Axis("yaw", states, A, B, eye[[0]], eye[[1]], none, np.zeros((0, 2)), np.zeros((1, 0)), K)
    rA, rB, rC, rD = _rate_filter(h, estimator)
    return _Axis("yaw", states, A, B, eye[[0]], np.zeros((0, 2)), rA, rB, K[:, 1:] @ rC, K[:, :1] + K[:, 1:] @ rD)


def _axes(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    h: float,
    measurement: Measurement,
    estimator: VelocityEstimatorParams | None,
) -> list[_Axis]:
    J = vehicle.J
    axes = [_horizontal_axis("x-pitch", float(J[1, 1]), gains, vehicle, loop, h, measurement, estimator)]
    if not math.isclose(float(J[0, 0]), float(J[1, 1]), rel_tol=1e-12):
        axes.append(_horizontal_axis("y-roll", float(J[0, 0]), gains, vehicle, loop, h, measurement, estimator))
    # (with J_xx = J_yy the y-roll axis is the x-pitch axis: computed once)
    axes.append(_yaw_axis(gains, vehicle, loop, h, measurement, estimator))
    axes.append(_vertical_axis(gains, vehicle, loop, h, measurement, estimator))
    return axes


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

    def __init__(self, axis: _Axis, h: float) -> None:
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


def _lift(axis: _Axis, prop: _Propagator, latency: float) -> AxisLoop:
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


def _hold(loop: LoopParams) -> float:
    return 1.0 / min(loop.control_rate, loop.pose_rate)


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
        self.h = _hold(loop)
        self.axes = _axes(gains, vehicle, loop, self.h, measurement, estimator)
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
    return _Model(gains, vehicle, loop, _measurement(measurement), estimator).lift(_latency(latency, loop))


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
    model = _Model(gains, vehicle, loop, _measurement(measurement), estimator)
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


def _measurement(measurement: str) -> Measurement:
    if measurement not in MEASUREMENTS:
        raise ParameterError("measurement", f"must be one of {', '.join(MEASUREMENTS)}, got {measurement!r}")
    return "exact" if measurement == "exact" else "loop"
