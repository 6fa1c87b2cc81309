"""Certified SI gains (2.23) -> the Crazyflie firmware's onboard Lee controller (``ctrlLee``).

The firmware's controller (bitcraze/crazyflie-firmware
``src/modules/src/controller/controller_lee.c``, selected with ``stabilizer.controller = 5``)
computes, with its position errors taken as desired minus actual and ``acc_d`` including
gravity (``setpoint->acceleration.z + GRAVITY_MAGNITUDE``):

    F_d     = acc_d + Kpos_D o (v_d - v) + Kpos_P o (p_d - p) + Kpos_I o int(p_d - p)
    thrust  = mass * F_d . R e3                                     (``control->thrustSi``)
    eR      = 1/2 vee(R_des^T R - R^T R_des)
    omega_r = R^T R_des omega_des
    M       = -KR o eR - Komega o (omega - omega_r) - KI o int(eR) + omega x J omega

(``o`` is the element-wise product ``veltmul``). The thesis's controller (2.23) is

    F_d = -kp e_p - kv e_v + m g e3 + m a_d,   f = F_d . R e3,
    M   = -kR e_R - kw e_w + w x J w - J (hat(w) R^T R_d w_d - R^T R_d w_d_dot),

with e_p = p - p_d and e_v = v - v_d (2.17, 2.18), e_R, e_w as above (2.19, 2.20).

So the firmware **multiplies the position loop by the mass itself** (its Kpos gains are
accelerations per metre), while its **attitude gains are torques** (it does not
multiply by the inertia). Matching the two term by term:

    Kpos_P = kp / m   [1/s^2]      Kpos_D = kv / m   [1/s]
    KR     = kR       [N m]        Komega = kw       [N m s]     (ctrlLee.Kw_*)
    Kpos_I = KI = 0   (the certificate has no integral action)
    mass   = m,  J_x, J_y, J_z = diag(J)   (used in thrust and in w x J w)

The same value goes to the x, y and z entries (the thesis's gains are scalars).

What the onboard controller does *not* reproduce of (2.23), so the certificate of
Theorem 4.3.1 holds for it only approximately (see README.md, "Flying a real Crazyflie"):

- the feed-forward ``-J (hat(w) R^T R_d w_d - R^T R_d w_d_dot)`` is absent;
- omega_des has only the yaw-rate component of the setpoint plus a jerk term, and the
  full-state setpoint carries no jerk (``crtp_commander_generic.c`` sets it to 0), so
  the roll and pitch rates of the flat trajectory (2.53, 2.54) are not fed forward;
- R_des projects x_C (Lee et al.) where the flatness attitude (2.45) projects y_C;
- position and velocity errors are clamped per axis to ``Kpos_P_limit`` and
  ``Kpos_D_limit``: harmless only while those exceed the certified L_p and L_v (checked).

:func:`lee_firmware_control` is a numpy transcription of that C function (without the
integral terms, which are zero here), used by the tests to check the conversion against
:func:`quadsafe_ros.control.geometric_controller.geometric_controller`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.vectors import cross, dot
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.values import Array, finite_number

__all__ = [
    "LEE_CONTROLLER",
    "FIRMWARE_GRAVITY",
    "LeeFirmwareGains",
    "LeeFirmwareOutput",
    "lee_firmware_gains",
    "certified_gains_from_lee",
    "lee_firmware_control",
]

LEE_CONTROLLER = 5
"""``stabilizer.controller`` value of the Lee controller (firmware ``controller.c``: ControllerTypeLee)."""

FIRMWARE_GRAVITY = 9.81
"""GRAVITY_MAGNITUDE the firmware adds to the desired acceleration (``physicalConstants.h``)."""

_AXES = ("x", "y", "z")
_FLOAT32_RTOL = 2e-7  # the firmware stores its parameters as float32


Vec3 = tuple[float, float, float]


def _vec3(v: float) -> Vec3:
    return (float(v), float(v), float(v))


@dataclass(frozen=True)
class LeeFirmwareGains:
    """Values for the firmware's ``ctrlLee`` parameter group (per axis x, y, z).

    Units: Kpos_P 1/s^2, Kpos_D 1/s, Kpos_I 1/s^3, KR N m, Komega N m s, KI N m / s,
    mass kg, J kg m^2, Kpos_P_limit m, Kpos_D_limit m/s, Kpos_I_limit m s.
    """

    Kpos_P: Vec3
    Kpos_D: Vec3
    Kpos_I: Vec3
    KR: Vec3
    Komega: Vec3
    KI: Vec3
    mass: float
    J: Vec3
    Kpos_P_limit: float
    Kpos_D_limit: float
    Kpos_I_limit: float

    def parameters(self) -> dict[str, float]:
        """``{'ctrlLee.<name>': value}`` with the firmware's parameter names (PARAM_ADD in controller_lee.c).

        Order matters on a live vehicle: the integral gains are zeroed and the mass and
        inertia written before the proportional and derivative gains change.
        """
        out: dict[str, float] = {}
        for group, vec in (("Kpos_I", self.Kpos_I), ("KI", self.KI)):
            for axis, value in zip(_AXES, vec, strict=True):
                out[f"ctrlLee.{group}{'' if group == 'Kpos_I' else '_'}{axis}"] = value
        out["ctrlLee.mass"] = self.mass
        for axis, value in zip(_AXES, self.J, strict=True):
            out[f"ctrlLee.J_{axis}"] = value
        out["ctrlLee.Kpos_P_limit"] = self.Kpos_P_limit
        out["ctrlLee.Kpos_D_limit"] = self.Kpos_D_limit
        out["ctrlLee.Kpos_I_limit"] = self.Kpos_I_limit
        for name, vec in (("Kpos_P", self.Kpos_P), ("Kpos_D", self.Kpos_D)):
            for axis, value in zip(_AXES, vec, strict=True):
                out[f"ctrlLee.{name}{axis}"] = value
        for name, vec in (("KR", self.KR), ("Kw", self.Komega)):
            for axis, value in zip(_AXES, vec, strict=True):
                out[f"ctrlLee.{name}_{axis}"] = value
        return out


def lee_firmware_gains(
    gains: ControlGains,
    vehicle: VehicleParams,
    *,
    position_error_limit: float = 100.0,
    velocity_error_limit: float = 100.0,
    L_p: float | None = None,
    L_v: float | None = None,
) -> LeeFirmwareGains:
    """The ``ctrlLee`` values equivalent to the certified gains (module docstring).

    ``position_error_limit`` / ``velocity_error_limit`` become Kpos_P_limit / Kpos_D_limit
    (firmware default 100). With the certified bounds L_p (4.58) and L_v (4.59) given,
    a limit that could clamp an error inside the certified set is refused, since the
    clamp changes the control law there. A non-diagonal inertia is refused: the
    firmware's w x J w uses a diagonal J.
    """
    m = vehicle.mass
    J = vehicle.J
    off = J - np.diag(np.diag(J))
    if np.any(np.abs(off) > 1e-9 * float(np.abs(np.diag(J)).max())):
        raise ParameterError(
            "vehicle.inertia",
            "the firmware's Lee controller models a diagonal inertia (J_x, J_y, J_z); got off-diagonals",
        )
    if not math.isclose(vehicle.gravity, FIRMWARE_GRAVITY, rel_tol=1e-6):
        raise ParameterError(
            "vehicle.gravity",
            f"the firmware adds g = {FIRMWARE_GRAVITY} m/s^2 onboard; certified for {vehicle.gravity} m/s^2",
        )
    p_lim = finite_number("position_error_limit", position_error_limit, positive=True)
    v_lim = finite_number("velocity_error_limit", velocity_error_limit, positive=True)
    for name, lim, bound in (("position_error_limit", p_lim, L_p), ("velocity_error_limit", v_lim, L_v)):
        if bound is not None and not lim > finite_number(name.replace("error_limit", "bound"), bound, positive=True):
            raise ParameterError(
                name, f"{lim:g} would clamp errors inside the certified bound {bound:g}: the clamp changes (2.23)"
            )
    diag = np.diag(J)
    return LeeFirmwareGains(
        Kpos_P=_vec3(gains.kp / m),
        Kpos_D=_vec3(gains.kv / m),
        Kpos_I=_vec3(0.0),
        KR=_vec3(gains.kR),
        Komega=_vec3(gains.kw),
        KI=_vec3(0.0),
        mass=float(m),
        J=(float(diag[0]), float(diag[1]), float(diag[2])),
        Kpos_P_limit=p_lim,
        Kpos_D_limit=v_lim,
        Kpos_I_limit=0.0,
    )


def certified_gains_from_lee(params: Mapping[str, float]) -> tuple[ControlGains, float, Array]:
    """Inverse of :meth:`LeeFirmwareGains.parameters`: (kp, kv, kR, kw), mass and diag(J) from
    ``ctrlLee`` values (e.g. read back from the vehicle). Refuses per-axis gains that differ
    (beyond float32 rounding) or non-zero integral gains: those are not the certified law."""

    def get(name: str) -> float:
        key = f"ctrlLee.{name}"
        if key not in params:
            raise ParameterError(key, "missing")
        v = float(params[key])
        if not math.isfinite(v):
            raise ParameterError(key, f"not finite: {v}")
        return v

    def uniform(prefix: str, sep: str) -> float:
        vals = [get(f"{prefix}{sep}{a}") for a in _AXES]
        if not all(math.isclose(v, vals[0], rel_tol=4 * _FLOAT32_RTOL, abs_tol=0.0) for v in vals):
            raise ParameterError(f"ctrlLee.{prefix}", f"differs per axis {vals}: the certified gains are scalars")
        return vals[0]

    for prefix, sep in (("Kpos_I", ""), ("KI", "_")):
        for a in _AXES:
            if get(f"{prefix}{sep}{a}") != 0.0:
                raise ParameterError(f"ctrlLee.{prefix}{sep}{a}", "integral gain is not zero: not the certified law")
    mass = get("mass")
    gains = ControlGains(
        kp=uniform("Kpos_P", "") * mass, kv=uniform("Kpos_D", "") * mass, kR=uniform("KR", "_"), kw=uniform("Kw", "_")
    )
    return gains, mass, np.array([get(f"J_{a}") for a in _AXES])


@dataclass(frozen=True)
class LeeFirmwareOutput:
    """What controller_lee.c computes for N states: thrust (N,), torque (N,3), the desired
    acceleration F_d incl. gravity (N,3), R_des (N,3,3) and omega_r (N,3)."""

    thrust: Array
    torque: Array
    F_d: Array
    R_des: Array
    omega_r: Array


def _rows(x: ArrayLike, n: int, name: str) -> Array:
    a = np.asarray(x, dtype=float)
    a = np.broadcast_to(a, (n, 3)) if a.shape in ((3,), (1, 3), (n, 3)) else a
    if a.shape != (n, 3):
        raise ParameterError(name, f"expected shape (3,) or ({n}, 3), got {np.shape(x)}")
    return a


def lee_firmware_control(
    state: QuadState,
    fw: LeeFirmwareGains,
    p_d: ArrayLike,
    v_d: ArrayLike,
    a_d: ArrayLike,
    yaw_d: ArrayLike,
    yaw_rate_d: ArrayLike = 0.0,
    jerk_d: ArrayLike = (0.0, 0.0, 0.0),
    *,
    R_des: ArrayLike | None = None,
    omega_des: ArrayLike | None = None,
) -> LeeFirmwareOutput:
    """controller_lee.c's ``controllerLee`` (position branch, integral terms zero) in numpy.

    ``yaw_d`` is the setpoint's yaw (rad, from its quaternion), ``yaw_rate_d`` its yaw rate
    (rad/s). ``R_des`` / ``omega_des`` override the firmware's own construction of the
    desired attitude and rates, so the attitude law can be compared with (2.23) for the
    same R_d and omega_d.
    """
    n = state.n
    p_e = np.clip(_rows(p_d, n, "p_d") - state.p, -fw.Kpos_P_limit, fw.Kpos_P_limit)
    v_e = np.clip(_rows(v_d, n, "v_d") - state.v, -fw.Kpos_D_limit, fw.Kpos_D_limit)
    acc = _rows(a_d, n, "a_d") + np.array([0.0, 0.0, FIRMWARE_GRAVITY])
    F_d = acc + np.asarray(fw.Kpos_D) * v_e + np.asarray(fw.Kpos_P) * p_e
    b3 = state.R[..., :, 2]
    thrust = fw.mass * dot(F_d, b3)
    if R_des is None:
        yaw = np.broadcast_to(np.asarray(yaw_d, dtype=float), (n,))
        nF = np.linalg.norm(F_d, axis=-1, keepdims=True)
        z = np.where(thrust[:, None] > 0.0, F_d / np.where(nF > 0.0, nF, 1.0), [0.0, 0.0, 1.0])
        x_c = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(n)], axis=-1)
        zx = cross(z, x_c)
        nzx = np.linalg.norm(zx, axis=-1, keepdims=True)
        y = np.where(nzx > 0.0, zx / np.where(nzx > 0.0, nzx, 1.0), [0.0, 1.0, 0.0])
        Rd = np.stack([cross(y, z), y, z], axis=-1)
    else:
        Rd = np.broadcast_to(np.asarray(R_des, dtype=float), (n, 3, 3))
    if omega_des is None:
        zdes = Rd[..., :, 2]
        jerk = _rows(jerk_d, n, "jerk_d")
        hw = np.zeros((n, 3))
        nz = thrust != 0.0
        tmp = jerk - dot(zdes, jerk)[:, None] * zdes
        hw[nz] = (fw.mass / thrust[nz])[:, None] * tmp[nz]
        yaw_rate = np.broadcast_to(np.asarray(yaw_rate_d, dtype=float), (n,)) * zdes[:, 2]
        w_des = np.stack([-dot(hw, Rd[..., :, 1]), dot(hw, Rd[..., :, 0]), yaw_rate], axis=-1)
    else:
        w_des = _rows(omega_des, n, "omega_des")
    R = state.R
    Rt = np.swapaxes(R, -1, -2)
    eRM = np.swapaxes(Rd, -1, -2) @ R - Rt @ Rd
    eR = 0.5 * np.stack([eRM[:, 2, 1], eRM[:, 0, 2], eRM[:, 1, 0]], axis=-1)
    omega_r = ((Rt @ Rd) @ w_des[..., None])[..., 0]
    w = state.w
    J = np.asarray(fw.J)
    torque = -np.asarray(fw.KR) * eR - np.asarray(fw.Komega) * (w - omega_r) + cross(w, J * w)
    return LeeFirmwareOutput(thrust, torque, F_d, Rd, omega_r)
