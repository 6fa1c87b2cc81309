"""The closed loop (2.23) on (2.5)-(2.8) linearised about hover, per axis, as the loop flies it.

The model behind :mod:`quadsafe_ros.bounds.delay_margin` (beyond the thesis): each axis is
a continuous plant, what the controller measures of it (delayed by the pose-to-command
latency, or fresh), and the controller, a discrete linear system at the hold period.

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
h = ``loop.feedback_period`` = 1 / min(control_rate, pose_rate) (a command can only react to a
new pose), and are held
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
  own attitude estimate and the gyro (no mocap latency; LoopParams allows only
  ``rate_source: gyro`` onboard, since the firmware's Lee reads the gyro); only its position loop runs on the delayed poses
  (position and velocity ``latency`` old, modelled exact), at h; theta_d and the thrust are
  held between updates. The firmware's attitude loop restarts its phase at each t_k (exact
  when firmware_rate / control_rate is an integer, as for 500 / 100 Hz);
- ``measurement="exact"``: the exact state, all of it ``latency`` old (the reference case:
  what latency alone, with the hold, does to the geometric controller).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.values import Array

__all__ = [
    "MEASUREMENTS",
    "LoopAxis",
    "Measurement",
    "check_measurement",
    "describe_loop",
    "kalman_gain",
    "linear_torque",
    "loop_axes",
]

MEASUREMENTS = ("loop", "exact")
"""What the controller measures: as ``LoopParams`` says (``loop``), or the exact state, delayed (``exact``)."""

Measurement = Literal["loop", "exact"]

_DEFAULT_ESTIMATOR = VelocityEstimatorParams()


@dataclass(frozen=True)
class LoopAxis:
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
) -> LoopAxis:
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
        return LoopAxis(
            name, states, A, B, eye[:2], empty, z, np.zeros((0, 2)), np.zeros((1, 0)), Dc,
            K_in=K_in, G_in=G_in, h_inner=1.0 / loop.firmware_rate,
        )  # fmt: skip
    K = linear_torque(gains, vehicle, J, "offboard")[None, :]
    if measurement == "exact":
        return LoopAxis(name, states, A, B, eye, empty, np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((1, 0)), K)
    # Delayed (position, attitude); the Kalman filter makes (p^, v^) of the position.
    kA, kB, kC, kD = _kf_filter(h, estimator)
    if loop.rate_source == "gyro":
        # y = (p_del, theta_del, w_fresh); xi = the filter's posterior.
        C_d = eye[[0, 2]]
        C_f = eye[[3]]
        Bc = np.hstack([kB, np.zeros((2, 2))])
        Cc = K[:, :2] @ kC
        Dc = np.hstack([K[:, :2] @ kD, K[:, 2:3], K[:, 3:4]])
        return LoopAxis(name, states, A, B, C_d, C_f, kA, Bc, Cc, Dc)
    # mocap: y = (p_del, theta_del); xi = (filter posterior, w^_{k-1}, theta_{k-1}).
    rA, rB, rC, rD = _rate_filter(h, estimator)
    C_d = eye[[0, 2]]
    Ac = _block_diag(kA, rA)
    Bc = _block_diag(kB, rB)
    Cc = np.hstack([K[:, :2] @ kC, K[:, 3:4] @ rC])
    Dc = np.hstack([K[:, :2] @ kD, K[:, 2:3] + K[:, 3:4] @ rD])
    return LoopAxis(name, states, A, B, C_d, empty, Ac, Bc, Cc, Dc)


def _vertical_axis(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    h: float,
    measurement: Measurement,
    estimator: VelocityEstimatorParams | None,
) -> LoopAxis:
    """z: states (e, v); f - m g = -kp z^ - kv v^ (offboard and the firmware alike)."""
    kp, kv = gains.kp, gains.kv
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0 / vehicle.mass]])
    eye = np.eye(2)
    K = np.array([[-kp, -kv]])
    if measurement == "exact" or loop.mode == "onboard":
        return LoopAxis("z", ("p", "v"), A, B, eye, np.zeros((0, 2)), np.zeros((0, 0)), np.zeros((0, 2)),
                     np.zeros((1, 0)), K)  # fmt: skip
    kA, kB, kC, kD = _kf_filter(h, estimator)
    return LoopAxis("z", ("p", "v"), A, B, eye[[0]], np.zeros((0, 2)), kA, kB, K @ kC, K @ kD)


def _yaw_axis(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    h: float,
    measurement: Measurement,
    estimator: VelocityEstimatorParams | None,
) -> LoopAxis:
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
        return LoopAxis("yaw", states, A, B, np.zeros((0, 2)), np.zeros((0, 2)), none, np.zeros((0, 0)),
                     np.zeros((1, 0)), np.zeros((1, 0)), K_in=-K, G_in=np.zeros((1, 1)),
                     h_inner=1.0 / loop.firmware_rate)  # fmt: skip
    if measurement == "exact":
        return LoopAxis("yaw", states, A, B, eye, np.zeros((0, 2)), none, np.zeros((0, 2)), np.zeros((1, 0)), K)
    if loop.rate_source == "gyro":
        return LoopAxis("yaw", states, A, B, eye[[0]], eye[[1]], none, np.zeros((0, 2)), np.zeros((1, 0)), K)
    rA, rB, rC, rD = _rate_filter(h, estimator)
    return LoopAxis("yaw", states, A, B, eye[[0]], np.zeros((0, 2)), rA, rB, K[:, 1:] @ rC, K[:, :1] + K[:, 1:] @ rD)


def loop_axes(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    h: float,
    measurement: Measurement,
    estimator: VelocityEstimatorParams | None,
) -> list[LoopAxis]:
    J = vehicle.J
    axes = [_horizontal_axis("x-pitch", float(J[1, 1]), gains, vehicle, loop, h, measurement, estimator)]
    if not math.isclose(float(J[0, 0]), float(J[1, 1]), rel_tol=1e-12):
        axes.append(_horizontal_axis("y-roll", float(J[0, 0]), gains, vehicle, loop, h, measurement, estimator))
    # (with J_xx = J_yy the y-roll axis is the x-pitch axis: computed once)
    axes.append(_yaw_axis(gains, vehicle, loop, h, measurement, estimator))
    axes.append(_vertical_axis(gains, vehicle, loop, h, measurement, estimator))
    return axes


def describe_loop(loop: LoopParams) -> str:
    """One phrase for messages: who closes which loop, at what rate, on what rates."""
    rate = min(loop.control_rate, loop.pose_rate)
    if loop.mode == "onboard":
        return (
            f"onboard: the firmware's attitude loop at {loop.firmware_rate:g} Hz on the gyro, position at {rate:g} Hz"
        )
    return f"offboard at {rate:g} Hz, body rates from {'the gyro' if loop.rate_source == 'gyro' else 'mocap poses'}"


def check_measurement(measurement: str) -> Measurement:
    if measurement not in MEASUREMENTS:
        raise ParameterError("measurement", f"must be one of {', '.join(MEASUREMENTS)}, got {measurement!r}")
    return "exact" if measurement == "exact" else "loop"
