"""The geometric tracking controller on SO(3), thesis 2.4 (after Lee, Leok and McClamroch).

    F_d = -kp e_p - kv e_v + m g e3 + m a_d                                   (2.23)
    f   = F_d . R e3
    tau = -kR e_R - kw e_w + w x J w - J hat(w) R^T R_d w_d + J R^T R_d w_d_dot

R_d has b3d = F_d / ||F_d|| and, by default, the minimal rotation taking e3 to
b3d (2.28, with the misprint of b2d's second entry fixed: F_d3 + F_d1^2 / (||F_d|| + F_d3)).
``attitude="yaw"`` instead follows the desired yaw psi_d with the construction of
the flatness section (2.45): x_B = y_C x b3d / ||y_C x b3d||, y_B = b3d x x_B, so
that the ZYX yaw of R_d is psi_d and, at zero tracking error, R_d equals the
flat attitude (Mellinger-Kumar; Lee et al. project b1d instead, which agrees
with this up to the choice of which horizontal axis stays in a vertical plane).

omega_d and omega_d_dot are the exact derivatives (2.26)-(2.27). They need
F_d_dot and F_d_ddot, hence e_v_dot and e_v_ddot, which come from the model
(2.6) with the thrust f being commanded:
    e_v_dot  = -g e3 + f b3 / m - a_d,          b3 = R e3
    f_dot    = F_d_dot . b3 + F_d . b3_dot,      b3_dot = R hat(w) e3
    e_v_ddot = (f_dot b3 + f b3_dot) / m - j_d
    F_d_dot  = -kp e_v - kv e_v_dot + m j_d
    F_d_ddot = -kp e_v_dot - kv e_v_ddot + m s_d
so the desired trajectory is needed up to snap. With these, the closed loop obeys
the error dynamics of Proposition 2.4.1 exactly, in particular (2.32).

For any frame with third column b3d = u the body rates reduce to
    w_d = (-b2d . u_dot, b1d . u_dot, w3),
    w_d_dot = (w2 w3 - b2d . u_ddot, -w1 w3 + b1d . u_ddot, w3_dot),
where only (w3, w3_dot) depend on how the heading is chosen. For the minimal
rotation (2.28), w3 = (u2 u1_dot - u1 u2_dot) / (1 + u3).

The same code serves one state and a batch of N runs: every array has a
leading run axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._vec3 import cross, dot, unit_with_derivatives
from .errors import ParameterError, QuadsafeError
from .flat_output import FlatOutput
from .gains import ControlGains
from .state import QuadState
from .tracking_errors import TrackingErrors, attitude_errors
from .vehicle import VehicleParams

Array = NDArray[np.float64]

__all__ = [
    "ControllerSingularity",
    "ControlOutput",
    "geometric_controller",
    "desired_attitude",
    "ATTITUDE_MODES",
    "FORCE_TOL",
    "SINGULAR_TOL",
]

ATTITUDE_MODES = ("minimal", "yaw")
AttitudeMode = Literal["minimal", "yaw"]

FORCE_TOL = 1e-6
"""||F_d|| below FORCE_TOL * m g counts as zero: b3d = F_d / ||F_d|| is undefined."""

SINGULAR_TOL = 1e-6
"""Refuse when (||F_d|| + F_d3) / ||F_d|| (minimal R_d, 2.28) or ||y_C x b3d|| (yaw R_d, 2.45)
is below this: the formulas divide by it (to the third power in omega_d_dot)."""


class ControllerSingularity(QuadsafeError):  # noqa: N818 (name fixed by the API contract)
    """The desired attitude (2.28 or 2.45) is undefined for the desired force F_d.

    ``runs`` lists the offending run indices of the batch.
    """

    def __init__(self, message: str, runs: NDArray[np.intp]) -> None:
        super().__init__(message)
        self.runs = runs


@dataclass
class ControlOutput:
    """Controller output for N runs: thrust f (N,), torque tau (N,3), desired force
    F_d (N,3), desired attitude R_d (N,3,3), omega_d and omega_d_dot (N,3), and the
    tracking errors (2.17)-(2.20) with Psi (2.39)."""

    f: Array
    tau: Array
    F_d: Array
    R_d: Array
    omega_d: Array
    omega_d_dot: Array
    errors: TrackingErrors


class _VehicleConstants(NamedTuple):
    m: float
    g: float
    J: Array
    J_T: Array  # J transposed, for row-vector products w @ J^T = (J w)^T
    force_tol: float


_CONSTANTS: dict[int, tuple[VehicleParams, _VehicleConstants]] = {}


def _constants(vehicle: VehicleParams) -> _VehicleConstants:
    """Per-vehicle constants, computed once (VehicleParams.J builds a new array per call)."""
    hit = _CONSTANTS.get(id(vehicle))
    if hit is not None and hit[0] is vehicle:
        return hit[1]
    J = vehicle.J
    c = _VehicleConstants(
        float(vehicle.mass),
        float(vehicle.gravity),
        J,
        np.ascontiguousarray(J.T),
        FORCE_TOL * vehicle.mass * vehicle.gravity,
    )
    _CONSTANTS[id(vehicle)] = (vehicle, c)
    return c


def _runs(mask: NDArray[np.bool_]) -> tuple[NDArray[np.intp], str]:
    idx = np.flatnonzero(mask)
    where = f"run {idx[0]}" if idx.size == 1 else f"{idx.size} runs (first: run {idx[0]})"
    return idx, where


def _minimal_heading(u: Array, u_dot: Array, u_ddot: Array, R_d: Array) -> tuple[Array, Array]:
    """Fill R_d with the minimal rotation e3 -> u (2.28, fixed) and return (w3, w3_dot).

    With s = 1 / (1 + u3): b1d = (1 - u1^2 s, -u1 u2 s, -u1), b2d = (-u1 u2 s, 1 - u2^2 s, -u2),
    w3 = s (u2 u1_dot - u1 u2_dot), w3_dot = s ((u2 u1_ddot - u1 u2_ddot) - u3_dot w3).
    """
    u1, u2, u3 = u[..., 0], u[..., 1], u[..., 2]
    s = 1.0 / (1.0 + u3)
    B = u1 * u2 * s
    R_d[..., 0, 0] = 1.0 - u1 * u1 * s
    R_d[..., 1, 0] = -B
    R_d[..., 2, 0] = -u1
    R_d[..., 0, 1] = -B
    R_d[..., 1, 1] = 1.0 - u2 * u2 * s
    R_d[..., 2, 1] = -u2
    R_d[..., :, 2] = u
    w3 = s * (u2 * u_dot[..., 0] - u1 * u_dot[..., 1])
    w3_dot = s * ((u2 * u_ddot[..., 0] - u1 * u_ddot[..., 1]) - u_dot[..., 2] * w3)
    return w3, w3_dot


def _yaw_heading(
    u: Array, u_dot: Array, u_ddot: Array, psi: Array, psi_dot: Array, psi_ddot: Array, R_d: Array
) -> tuple[Array, Array, Array]:
    """Fill R_d with the yaw-following frame of (2.45) and return (w3, w3_dot, ||y_C x u||).

    x_B = unit(y_C x u), y_B = u x x_B; w3 = y_B . x_B_dot and w3_dot = -w1 w2 + y_B . x_B_ddot
    (the -w1 w2 term is added by the caller, which knows w1, w2).
    """
    c, s = np.cos(psi), np.sin(psi)
    shape = np.broadcast_shapes(u.shape, c.shape + (3,))
    x_c = np.zeros(shape)
    x_c[..., 0] = c
    x_c[..., 1] = s
    y_c = np.zeros(shape)
    y_c[..., 0] = -s
    y_c[..., 1] = c
    pd = psi_dot[..., None]
    # y_C_dot = -psi_dot x_C, y_C_ddot = -psi_ddot x_C - psi_dot^2 y_C (2.60).
    y_c_dot = -pd * x_c
    y_c_ddot = -psi_ddot[..., None] * x_c - (pd * pd) * y_c
    xt = cross(y_c, u)
    xt_dot = cross(y_c_dot, u) + cross(y_c, u_dot)
    xt_ddot = cross(y_c_ddot, u) + 2.0 * cross(y_c_dot, u_dot) + cross(y_c, u_ddot)
    norm_xt = np.sqrt(dot(xt, xt))
    safe = np.where((norm_xt > 0.0)[..., None], xt, 1.0)  # keep the arithmetic finite; the caller refuses these runs
    b1, b1_dot, b1_ddot, _ = unit_with_derivatives(safe, xt_dot, xt_ddot)
    b2 = cross(u, b1)
    R_d[..., :, 0] = b1
    R_d[..., :, 1] = b2
    R_d[..., :, 2] = u
    return dot(b2, b1_dot), dot(b2, b1_ddot), norm_xt


def desired_attitude(
    F_d: Array,
    F_d_dot: Array,
    F_d_ddot: Array,
    *,
    attitude: AttitudeMode | str = "minimal",
    psi: Array | None = None,
    psi_dot: Array | None = None,
    psi_ddot: Array | None = None,
    vehicle: VehicleParams | None = None,
) -> tuple[Array, Array, Array]:
    """R_d (2.25, 2.28 or 2.45), omega_d (2.26) and omega_d_dot (2.27) from F_d and two derivatives.

    Arrays have a leading run axis: F_d, F_d_dot, F_d_ddot (N,3); psi and its
    derivatives (N,) or (1,), needed for ``attitude="yaw"``. ``vehicle`` sets the
    scale of "||F_d|| is zero" (FORCE_TOL * m g; default the Crazyflie's m g).
    Raises ControllerSingularity, naming the run, where R_d is undefined.
    """
    tol = _constants(vehicle).force_tol if vehicle is not None else FORCE_TOL * 0.033 * 9.81
    F_d = np.asarray(F_d, dtype=float)
    if F_d.ndim == 1:
        F_d, F_d_dot, F_d_ddot = (
            F_d[None],
            np.asarray(F_d_dot, dtype=float)[None],
            np.asarray(F_d_ddot, dtype=float)[None],
        )
    return _desired_attitude(
        F_d, np.asarray(F_d_dot, float), np.asarray(F_d_ddot, float), attitude, psi, psi_dot, psi_ddot, tol
    )


def _desired_attitude(
    F_d: Array,
    F_d_dot: Array,
    F_d_ddot: Array,
    attitude: str,
    psi: Array | None,
    psi_dot: Array | None,
    psi_ddot: Array | None,
    force_tol: float,
) -> tuple[Array, Array, Array]:
    n = np.sqrt(dot(F_d, F_d))
    small = n <= force_tol
    if small.any():
        idx, where = _runs(small)
        raise ControllerSingularity(
            f"||F_d|| = {n[idx[0]]:.3g} N at {where}: the desired thrust direction b3d = F_d/||F_d|| "
            "(2.28) is undefined (commanded acceleration cancels gravity)",
            idx,
        )
    u, u_dot, u_ddot, _ = unit_with_derivatives(F_d, F_d_dot, F_d_ddot)
    R_d = np.empty(u.shape + (3,))
    if attitude == "minimal":
        margin = 1.0 + u[..., 2]
        bad = margin <= SINGULAR_TOL
        if bad.any():
            idx, where = _runs(bad)
            raise ControllerSingularity(
                f"F_d points straight down at {where} ((||F_d|| + F_d3)/||F_d|| = {margin[idx[0]]:.3g}): "
                "the minimal desired attitude (2.28) is singular there; use attitude='yaw' or a trajectory "
                "that keeps the thrust pointing up",
                idx,
            )
        w3, w3_dot = _minimal_heading(u, u_dot, u_ddot, R_d)
        yaw = False
    elif attitude == "yaw":
        if psi is None or psi_dot is None or psi_ddot is None:
            raise ParameterError("psi", "attitude='yaw' needs psi, psi_dot and psi_ddot")
        w3, w3_dot, norm_xt = _yaw_heading(u, u_dot, u_ddot, psi, psi_dot, psi_ddot, R_d)
        bad = norm_xt <= SINGULAR_TOL
        if bad.any():
            idx, where = _runs(bad)
            raise ControllerSingularity(
                f"F_d is parallel to y_C = (-sin psi_d, cos psi_d, 0) at {where} (||y_C x b3d|| = "
                f"{norm_xt[idx[0]]:.3g}): the yaw-following desired attitude (2.45) is undefined there",
                idx,
            )
        yaw = True
    else:
        raise ParameterError("attitude", f"must be one of {ATTITUDE_MODES}, got {attitude!r}")
    # r[..., i, k] = b_i . (u_dot, u_ddot)[k]: one batched product gives all four projections.
    r = np.swapaxes(R_d, -1, -2) @ np.stack([u_dot, u_ddot], axis=-1)
    omega_d = np.empty(u.shape)
    omega_d_dot = np.empty(u.shape)
    w1 = -r[..., 1, 0]
    w2 = r[..., 0, 0]
    omega_d[..., 0] = w1
    omega_d[..., 1] = w2
    omega_d[..., 2] = w3
    omega_d_dot[..., 0] = w2 * w3 - r[..., 1, 1]
    omega_d_dot[..., 1] = r[..., 0, 1] - w1 * w3
    omega_d_dot[..., 2] = w3_dot - w1 * w2 if yaw else w3_dot
    return R_d, omega_d, omega_d_dot


def geometric_controller(
    state: QuadState,
    desired: FlatOutput,
    gains: ControlGains,
    vehicle: VehicleParams,
    attitude: AttitudeMode | str = "minimal",
) -> ControlOutput:
    """The geometric controller (2.23) for N runs at once.

    ``desired`` holds one row (the same desired point for every run) or N rows.
    Raises ControllerSingularity (naming the run) where R_d is undefined, and
    ParameterError if an input is not finite: the output is never NaN.
    """
    c = _constants(vehicle)
    m, g = c.m, c.g
    kp, kv, kR, kw = gains.kp, gains.kv, gains.kR, gains.kw
    n = state.p.shape[0]
    k = desired.p.shape[0]
    if k != 1 and k != n:
        raise ParameterError("desired", f"must have 1 row or one per run ({n}), got {k}")
    R, w = state.R, state.w
    a_d = desired.a
    e_p = state.p - desired.p
    e_v = state.v - desired.v
    # (2.23): F_d = -kp e_p - kv e_v + m g e3 + m a_d
    F_d = m * a_d - kp * e_p - kv * e_v
    F_d[..., 2] += m * g
    b3 = R[..., :, 2]
    f = dot(F_d, b3)
    # Model (2.6) with the commanded f gives e_v_dot; b3_dot = R hat(w) e3 = w2 b1 - w1 b2.
    e_v_dot = (f / m)[..., None] * b3 - a_d
    e_v_dot[..., 2] -= g
    F_d_dot = m * desired.j - kp * e_v - kv * e_v_dot
    b3_dot = w[..., 1:2] * R[..., :, 0] - w[..., 0:1] * R[..., :, 1]
    f_dot = dot(F_d_dot, b3) + dot(F_d, b3_dot)
    e_v_ddot = (f_dot[..., None] * b3 + f[..., None] * b3_dot) * (1.0 / m) - desired.j
    F_d_ddot = m * desired.s - kp * e_v_dot - kv * e_v_ddot
    R_d, omega_d, omega_d_dot = _desired_attitude(
        F_d, F_d_dot, F_d_ddot, attitude, desired.psi, desired.psi_dot, desired.psi_ddot, c.force_tol
    )
    e_R, e_w, Psi, RtRd = attitude_errors(R, R_d, w, omega_d)
    # tau = -kR e_R - kw e_w + w x Jw + J (R^T R_d w_d_dot - w x R^T R_d w_d)     (2.23)
    q = w - e_w  # = R^T R_d omega_d
    qd = (RtRd @ omega_d_dot[..., None])[..., 0]
    tau = (cross(w, w @ c.J_T) - kR * e_R - kw * e_w) + (qd - cross(w, q)) @ c.J_T
    if not math.isfinite(float(np.add.reduce(tau, None)) + float(np.add.reduce(f, None))):
        _raise_non_finite(state, desired)
    return ControlOutput(f, tau, F_d, R_d, omega_d, omega_d_dot, TrackingErrors(e_p, e_v, e_R, e_w, Psi))


def _raise_non_finite(state: QuadState, desired: FlatOutput) -> None:
    for name, arr in (("state.p", state.p), ("state.v", state.v), ("state.R", state.R), ("state.w", state.w)):
        if not np.all(np.isfinite(arr)):
            raise ParameterError(name, "contains a non-finite value; refusing to command the vehicle")
    for fld in ("p", "v", "a", "j", "s", "psi", "psi_dot", "psi_ddot"):
        if not np.all(np.isfinite(getattr(desired, fld))):
            raise ParameterError(f"desired.{fld}", "contains a non-finite value; refusing to command the vehicle")
    raise QuadsafeError("geometric_controller: non-finite output from finite inputs (overflow); refusing to command")
