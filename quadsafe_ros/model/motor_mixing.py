"""Motor mixing (thesis 2.1, eqs 2.1-2.4) and the Crazyflie PWM command (thesis 5.3.3).

Frames and motor numbering
--------------------------
- Coordinate system 1, the "+" frame (2.1)-(2.2), is the thesis's control and
  simulation frame: the arms lie along the body axes. Its motors, read off the
  signs of (2.1), sit at 1: -x, 2: -y, 3: +x, 4: +y.
- Coordinate system 2, the "x" frame (2.3)-(2.4), has the axes 45 degrees from
  the arms; its motors sit at 1: (-x,-y), 2: (+x,-y), 3: (+x,+y), 4: (-x,+y).
- The Crazyflie's own body frame is an x frame (x forward, y left, z up) with
  the firmware's numbering M1 front-right, M2 back-right, M3 back-left,
  M4 front-left; M1 and M3 spin counter-clockwise seen from above (bitcraze/
  crazyflie-firmware ``src/modules/src/power_distribution_quadrotor.c``, whose
  force-torque mode computes exactly :func:`crazyflie_mixing_inverse`). So
  thesis x-frame motor i is Crazyflie motor (2, 1, 4, 3)[i].
- Rotating the "+" frame by +45 degrees about z gives the x frame: a vector
  with components v1 in frame 1 has components v2 = Rz(45 deg) v1 in frame 2
  (the "+" x axis points along the front-left arm M4, its y axis along M3).
  This is the 2x2 block of T2 T1^-1; (2.1) and (2.3) also give opposite spin
  directions to corresponding motors, hence that product's -1 on yaw (below).

The PWM command
---------------
The firmware's legacy power distribution takes (thrust, roll, pitch, yaw) in
PWM units and mixes them as (``powerDistributionLegacy``, with r = roll/2,
p = pitch/2):

    m1 = thrust - r + p + yaw,   m2 = thrust - r - p - yaw,
    m3 = thrust + r - p + yaw,   m4 = thrust + r + p - yaw.

The thrust map of thesis 5.3.3 is PWM = kappa f (kappa = 1.2e5 PWM/N, the fit of
Bitcraze's Table 5.1: collective thrust with all four motors at the same PWM,
valid to about 0.5 N / 60000). The physical motor model used here is therefore
linear per motor: f_i = pwm_i / (4 kappa), with the torques of the Crazyflie
geometry (arm d / sqrt(2) in each axis, torque/thrust ratio c_tf, spins as
above). With a = d / sqrt(2) and tau2 the torque in the Crazyflie frame it gives

    legacy = (kappa f,  (2 kappa / a) tau2_x,  -(2 kappa / a) tau2_y,  -(kappa / c_tf) tau2_z),

(the signs match the firmware's PID path, which feeds -gyro.y to pitch and negates
yaw: controller_pid.c). ``mapping="physical"`` (the default) is this model, and
:func:`pwm_to_wrench` is its exact inverse, the map a simulator applies to a
PWM command.

seed-facts.md writes the thesis's command as kappa T2 T1^-1 (f, tau), i.e.
legacy = kappa (f, (tau_x - tau_y)/sqrt 2, (tau_x + tau_y)/sqrt 2, -tau_z):
right for thrust and for the frame rotation, but it drops the factors 2/a
(about 61 for the Crazyflie) and 1/c_tf (about 143) on the torques and has the
opposite pitch sign to the firmware's legacy convention. It is available as
``mapping="thesis"`` to reproduce the thesis's numbers, never for flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.values import Array

__all__ = [
    "mixing_plus",
    "mixing_plus_inverse",
    "mixing_x",
    "mixing_x_inverse",
    "crazyflie_mixing",
    "crazyflie_mixing_inverse",
    "plus_to_x",
    "LEGACY_MIX",
    "PwmCommand",
    "pwm_command",
    "pwm_to_wrench",
    "legacy_input_matrix",
    "motor_forces",
    "wrench_from_motor_forces",
    "fit_kappa",
    "TABLE_5_1_PWM_PERCENT",
    "TABLE_5_1_THRUST_GRAMS",
]

Frame = Literal["plus", "x"]
Mapping = Literal["physical", "thesis"]

_S2 = math.sqrt(2.0)


def _check_geometry(d: float, c_tf: float) -> None:
    for name, v in (("arm_length", d), ("torque_to_thrust", c_tf)):
        if not (math.isfinite(v) and v > 0.0):
            raise ParameterError(f"vehicle.{name}", f"must be finite and > 0, got {v}")


def mixing_plus(d: float, c_tf: float) -> Array:
    """(f, tau) = T1 (f1..f4) for the "+" frame, eq (2.1)."""
    _check_geometry(d, c_tf)
    c = c_tf
    return np.array([[1.0, 1.0, 1.0, 1.0], [0.0, -d, 0.0, d], [d, 0.0, -d, 0.0], [-c, c, -c, c]])


def mixing_plus_inverse(d: float, c_tf: float) -> Array:
    """(f1..f4) = T1^-1 (f, tau), eq (2.2)."""
    _check_geometry(d, c_tf)
    a, b, c = 0.25, 0.5 / d, 0.25 / c_tf
    return np.array([[a, 0.0, b, -c], [a, -b, 0.0, c], [a, 0.0, -b, -c], [a, b, 0.0, c]])


def mixing_x(d: float, c_tf: float) -> Array:
    """(f, tau) = T2 (f1..f4) for the x frame with the thesis's numbering, eq (2.3)."""
    _check_geometry(d, c_tf)
    a, c = d / _S2, c_tf
    return np.array([[1.0, 1.0, 1.0, 1.0], [-a, -a, a, a], [a, -a, -a, a], [c, -c, c, -c]])


def mixing_x_inverse(d: float, c_tf: float) -> Array:
    """(f1..f4) = T2^-1 (f, tau), eq (2.4)."""
    _check_geometry(d, c_tf)
    a, b, c = 0.25, _S2 / (4.0 * d), 0.25 / c_tf
    return np.array([[a, -b, b, c], [a, -b, -b, -c], [a, b, -b, c], [a, b, b, -c]])


def crazyflie_mixing(d: float, c_tf: float) -> Array:
    """(f, tau) in the Crazyflie frame from the forces of M1..M4 (firmware numbering and spins)."""
    _check_geometry(d, c_tf)
    a, c = d / _S2, c_tf
    # M1 (+a,-a) CCW, M2 (-a,-a) CW, M3 (-a,+a) CCW, M4 (+a,+a) CW: tau_x = sum y_i f_i,
    # tau_y = -sum x_i f_i, tau_z = c (sum over CW - sum over CCW).
    return np.array([[1.0, 1.0, 1.0, 1.0], [-a, -a, a, a], [-a, a, a, -a], [-c, c, -c, c]])


def crazyflie_mixing_inverse(d: float, c_tf: float) -> Array:
    """Forces of M1..M4 from (f, tau) in the Crazyflie frame; the firmware's
    ``powerDistributionForceTorque`` (arm = d / sqrt 2, yaw part tau_z / (4 THRUST2TORQUE))."""
    _check_geometry(d, c_tf)
    a, b, c = 0.25, _S2 / (4.0 * d), 0.25 / c_tf
    return np.array([[a, -b, -b, -c], [a, -b, b, c], [a, b, b, -c], [a, b, -b, c]])


def plus_to_x() -> Array:
    """The physical change of frame of a wrench (f, tau), "+" frame -> x frame: diag(1, Rz(45 deg), 1)."""
    r = 1.0 / _S2
    return np.array([[1.0, 0.0, 0.0, 0.0], [0.0, r, -r, 0.0], [0.0, r, r, 0.0], [0.0, 0.0, 0.0, 1.0]])


def motor_forces(f: ArrayLike, tau: ArrayLike, vehicle: VehicleParams, frame: Frame = "plus") -> Array:
    """Per-motor thrusts (..., 4) of the Crazyflie M1..M4 for a wrench given in ``frame``."""
    w = _wrench(f, tau)
    M = crazyflie_mixing_inverse(vehicle.arm_length, vehicle.torque_to_thrust) @ _frame_matrix(frame)
    return w @ M.T  # type: ignore[no-any-return]


def wrench_from_motor_forces(forces: ArrayLike, vehicle: VehicleParams, frame: Frame = "plus") -> tuple[Array, Array]:
    """(f, tau in ``frame``) from the forces of M1..M4: the inverse of :func:`motor_forces`."""
    fa = np.asarray(forces, dtype=float)
    M = np.linalg.inv(_frame_matrix(frame)) @ crazyflie_mixing(vehicle.arm_length, vehicle.torque_to_thrust)
    w = fa @ M.T
    return w[..., 0], w[..., 1:]


LEGACY_MIX = np.array([[1.0, -0.5, 0.5, 1.0], [1.0, -0.5, -0.5, -1.0], [1.0, 0.5, -0.5, 1.0], [1.0, 0.5, 0.5, -1.0]])
"""Motor PWM (m1..m4) = LEGACY_MIX @ (thrust, roll, pitch, yaw): the firmware's legacy power distribution."""

_LEGACY_UNMIX = np.linalg.inv(LEGACY_MIX)
_LEGACY_MIX_T = np.ascontiguousarray(LEGACY_MIX.T)
_LEGACY_UNMIX_T = np.ascontiguousarray(_LEGACY_UNMIX.T)


def _frame_matrix(frame: str) -> Array:
    if frame == "plus":
        return plus_to_x()
    if frame == "x":
        return np.eye(4)
    raise ParameterError(
        "frame", f"must be 'plus' (thesis coordinate system 1) or 'x' (Crazyflie body frame), got {frame!r}"
    )


_CACHE: dict[tuple[int, str, str], tuple[VehicleParams, Array, Array]] = {}


def _matrices(vehicle: VehicleParams, frame: str, mapping: str) -> tuple[Array, Array]:
    """(K^T, (K^-1)^T) for row-vector products, computed once per (vehicle, frame, mapping)."""
    key = (id(vehicle), frame, mapping)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is vehicle:
        return hit[1], hit[2]
    K = legacy_input_matrix(vehicle, frame, mapping)  # type: ignore[arg-type]
    if len(_CACHE) > 64:
        _CACHE.clear()
    _CACHE[key] = (vehicle, np.ascontiguousarray(K.T), np.ascontiguousarray(np.linalg.inv(K).T))
    return _CACHE[key][1], _CACHE[key][2]


def legacy_input_matrix(vehicle: VehicleParams, frame: Frame = "plus", mapping: Mapping = "physical") -> Array:
    """The 4x4 matrix K with legacy (thrust, roll, pitch, yaw) = K (f, tau); see the module docstring."""
    kappa = vehicle.kappa_pwm
    if mapping == "physical":
        # pwm_i = 4 kappa f_i with f_i from the Crazyflie's physical mixing, then un-mix the legacy inputs.
        per_motor = 4.0 * kappa * crazyflie_mixing_inverse(vehicle.arm_length, vehicle.torque_to_thrust)
        return _LEGACY_UNMIX @ per_motor @ _frame_matrix(frame)  # type: ignore[no-any-return]
    if mapping == "thesis":
        if frame != "plus":
            raise ParameterError("frame", "mapping='thesis' is defined for the '+' frame only (kappa T2 T1^-1)")
        d, c = vehicle.arm_length, vehicle.torque_to_thrust
        return kappa * mixing_x(d, c) @ mixing_plus_inverse(d, c)  # type: ignore[no-any-return]
    raise ParameterError("mapping", f"must be 'physical' or 'thesis', got {mapping!r}")


def _wrench(f: ArrayLike, tau: ArrayLike) -> Array:
    fa = np.asarray(f, dtype=float)
    ta = np.asarray(tau, dtype=float)
    if ta.shape[-1:] != (3,) or fa.shape != ta.shape[:-1]:
        raise ParameterError("tau", f"expected f of shape S and tau of shape S + (3,), got {fa.shape} and {ta.shape}")
    if not np.all(np.isfinite(fa)):
        raise ParameterError("f", "contains a non-finite value; refusing to command the motors")
    if not np.all(np.isfinite(ta)):
        raise ParameterError("tau", "contains a non-finite value; refusing to command the motors")
    return np.concatenate([fa[..., None], ta], axis=-1)


@dataclass
class PwmCommand:
    """Four motor commands for the Crazyflie (M1..M4, firmware order).

    ``pwm`` uint16 (..., 4) after capping to 0..pwm_max; ``saturated`` (...,) True
    where a motor had to be capped; ``legacy`` the firmware's legacy input
    (thrust, roll, pitch, yaw) in PWM units; ``pwm_exact`` the uncapped, unrounded
    motor values (what the wrench asked for).
    """

    pwm: NDArray[np.uint16]
    saturated: NDArray[np.bool_]
    legacy: Array
    pwm_exact: Array


def pwm_command(
    f: ArrayLike,
    tau: ArrayLike,
    vehicle: VehicleParams,
    *,
    frame: Frame = "plus",
    mapping: Mapping = "physical",
    cap: Literal["clip", "firmware"] = "clip",
) -> PwmCommand:
    """Thrust f (N) and torque tau (N m, in ``frame``) to the Crazyflie's four motor PWM values.

    f has shape S (a scalar or (N,)) and tau S + (3,). ``cap="clip"`` clamps each
    motor to [0, pwm_max]; ``cap="firmware"`` does what ``powerDistributionCap``
    does: shift all four down by the excess of the largest over pwm_max (keeping
    the torque), then clamp at 0. A non-finite input raises ParameterError.
    """
    w = _wrench(f, tau)
    legacy = w @ _matrices(vehicle, frame, mapping)[0]
    exact = legacy @ _LEGACY_MIX_T
    top = float(vehicle.pwm_max)
    if cap == "clip":
        capped = exact
    elif cap == "firmware":
        excess = np.maximum(exact.max(axis=-1, keepdims=True) - top, 0.0)
        capped = exact - excess
    else:
        raise ParameterError("cap", f"must be 'clip' or 'firmware', got {cap!r}")
    rounded = np.rint(capped)
    saturated = np.any((rounded < 0.0) | (rounded > top), axis=-1) | np.any(capped != exact, axis=-1)
    pwm = np.clip(rounded, 0.0, top).astype(np.uint16)
    return PwmCommand(pwm, np.asarray(saturated), legacy, exact)


def pwm_to_wrench(
    pwm: ArrayLike, vehicle: VehicleParams, *, frame: Frame = "plus", mapping: Mapping = "physical"
) -> tuple[Array, Array]:
    """(f, tau in ``frame``) produced by motor PWM values (..., 4): the inverse of :func:`pwm_command`.

    With ``mapping="physical"`` this is the motor model f_i = pwm_i / (4 kappa) and the
    Crazyflie's mixing (module docstring); pwm_to_wrench(pwm_command(f, tau).pwm_exact)
    returns (f, tau) exactly, and the uint16 ``pwm`` up to its rounding.
    """
    p = np.asarray(pwm, dtype=float)
    if p.shape[-1:] != (4,):
        raise ParameterError("pwm", f"expected shape (..., 4), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ParameterError("pwm", "contains a non-finite value")
    legacy = p @ _LEGACY_UNMIX_T
    w = legacy @ _matrices(vehicle, frame, mapping)[1]
    return w[..., 0], w[..., 1:]


# Table 5.1 (Bitcraze's measurement, thesis 5.3.3): PWM duty in percent of 65535
# and the collective thrust in grams.
TABLE_5_1_PWM_PERCENT = np.array(
    [0.0, 6.25, 12.5, 18.75, 25.0, 31.25, 37.5, 43.25, 50.0, 56.25, 62.5, 68.75, 75.0, 81.25, 87.5, 93.75]
)
TABLE_5_1_THRUST_GRAMS = np.array(
    [0.0, 1.6, 4.8, 7.9, 10.9, 13.9, 17.3, 21.0, 24.4, 28.6, 32.8, 37.3, 41.7, 46.0, 51.9, 57.9]
)


def fit_kappa(
    pwm_percent: ArrayLike = TABLE_5_1_PWM_PERCENT,
    thrust_grams: ArrayLike = TABLE_5_1_THRUST_GRAMS,
    *,
    pwm_max: int = 65535,
    gravity: float = 9.81,
) -> float:
    """Least-squares slope through the origin of PWM = kappa * thrust (thesis 5.3.3).

    PWM = percent / 100 * pwm_max, thrust = grams * 1e-3 * gravity (N); the slope
    minimising sum (PWM - kappa thrust)^2 is sum(thrust PWM) / sum(thrust^2).
    """
    pwm = np.asarray(pwm_percent, dtype=float) / 100.0 * pwm_max
    thrust = np.asarray(thrust_grams, dtype=float) * 1e-3 * gravity
    if pwm.shape != thrust.shape or pwm.ndim != 1 or pwm.size < 1:
        raise ParameterError("thrust_grams", "needs one thrust per PWM value")
    if not (np.all(np.isfinite(pwm)) and np.all(np.isfinite(thrust))):
        raise ParameterError("thrust_grams", "contains a non-finite value")
    denom = float(thrust @ thrust)
    if denom <= 0.0:
        raise ParameterError("thrust_grams", "all thrusts are zero: no slope")
    return float(thrust @ pwm) / denom
