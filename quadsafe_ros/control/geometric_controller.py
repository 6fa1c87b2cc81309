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
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.tracking_errors import TrackingErrors, rotation_errors
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.geometry.vectors import HAT_MAP, fast_hat
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.values import Array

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


# Constant linear maps. A control step on one state costs what its numpy calls cost
# (each a fraction of a microsecond on tiny arrays), so index gymnastics (fancy
# indexing, stacking, many element writes) are replaced by products with constant
# matrices: one call each, and they vectorise over runs just as well.

_HAT = HAT_MAP  # hat(w) flattened row-major = w @ _HAT (2.2, below 2.8)
_ROT90 = np.array([[0.0, 1.0], [-1.0, 0.0]])

# Minimal desired attitude (2.28, with b2d's misprint fixed), s = 1 / (1 + u3):
#   b1d = (1 - s u1^2, -s u1 u2, -u1), b2d = (-s u1 u2, 1 - s u2^2, -u2), b3d = u,
# next to k = e3 x u = (-u2, u1, 0) and e3: A = [b1d b2d b3d k e3] (3x5). Its part linear
# in u, flattened row-major, is u @ _MIN_A + _MIN_A0; the -s u12 u12^T block is added after.
_MIN_A = np.zeros((3, 15))
_MIN_A0 = np.zeros(15)
_MIN_A0[[0, 6, 14]] = 1.0
for (_row, _col), (_comp, _coef) in {
    (0, 2): (0, 1.0),
    (0, 3): (1, -1.0),
    (1, 2): (1, 1.0),
    (1, 3): (0, 1.0),
    (2, 0): (0, -1.0),
    (2, 1): (1, -1.0),
    (2, 2): (2, 1.0),
}.items():
    _MIN_A[_comp, 5 * _row + _col] = _coef

# hat(x_C) and hat(y_C) flattened, from (cos psi, sin psi): x_C = (c, s, 0), y_C = (-s, c, 0).
_HAT_XY = np.zeros((2, 9))
_HAT_XY[0] = _HAT[0]
_HAT_XY[1] = _HAT[1]
_HAT_YX = np.zeros((2, 9))
_HAT_YX[0] = _HAT[1]
_HAT_YX[1] = -_HAT[0]

# K = [hat(w) | e3] (3x4) flattened row-major = w @ _HAT_E3 + _HAT_E3_0: hat(w) for the
# cross products of (2.23), and K[:, 2:4] = [hat(w) e3, e3] so that R K[:, 2:4] = [b3_dot, b3].
_HAT_E3 = np.zeros((3, 12))
_HAT_E3_0 = np.zeros(12)
for _i in range(3):
    _HAT_E3[:, 4 * _i : 4 * _i + 3] = _HAT[:, 3 * _i : 3 * _i + 3]
_HAT_E3_0[11] = 1.0


class _Plan(NamedTuple):
    """Constants of one (vehicle, gains) pair, computed once."""

    # Scalars are 0-d arrays: ndarray * 0-d array is cheaper than ndarray * Python float.
    kp_m: Array  # kp / m
    kv_m: Array  # kv / m
    kR: Array
    kw: Array
    J_T: Array  # J^T: row vectors times J_T are (J x)^T
    g_e3: Array  # (0, 0, g)
    M1: Array  # (3,5): rows (F_d, K1, K2) from rows (e_p, e_v, a_d + g e3, j_d, s_d); see geometric_controller
    M_tau: (
        Array  # (15,3): tau from (w x Jw, w x q interleaved; e_R; e_w; R^T R_d omega_d_dot); see geometric_controller
    )
    force_tol2: float  # (FORCE_TOL m g)^2


_PLANS: dict[tuple[int, int], tuple[VehicleParams, ControlGains, _Plan]] = {}


def _plan(vehicle: VehicleParams, gains: ControlGains) -> _Plan:
    hit = _PLANS.get((id(vehicle), id(gains)))
    if hit is not None and hit[0] is vehicle and hit[1] is gains:
        return hit[2]
    m, kp, kv = float(vehicle.mass), gains.kp, gains.kv
    M1 = np.array([[-kp, -kv, m, 0.0, 0.0], [0.0, -kp, kv, m, 0.0], [0.0, 0.0, kp, kv, m]])
    J_T = np.ascontiguousarray(vehicle.J.T)
    # tau = (w x Jw) - (w x q) J^T - kR e_R - kw e_w + qd J^T as one product (rows of J_T act on row vectors).
    M_tau = np.zeros((15, 3))
    M_tau[0:6:2] = np.eye(3)
    M_tau[1:6:2] = -J_T
    M_tau[6:9] = -gains.kR * np.eye(3)
    M_tau[9:12] = -gains.kw * np.eye(3)
    M_tau[12:15] = J_T
    plan = _Plan(
        np.array(kp / m),
        np.array(kv / m),
        np.array(gains.kR),
        np.array(gains.kw),
        J_T,
        np.array([0.0, 0.0, float(vehicle.gravity)]),
        M1,
        M_tau,
        _force_tol(vehicle) ** 2,
    )
    if len(_PLANS) > 64:  # gains change during tuning: keep the cache small
        _PLANS.clear()
    _PLANS[(id(vehicle), id(gains))] = (vehicle, gains, plan)
    return plan


def _force_tol(vehicle: VehicleParams | None) -> float:
    m, g = (0.033, 9.81) if vehicle is None else (vehicle.mass, vehicle.gravity)
    return FORCE_TOL * m * g


def _runs(mask: NDArray[np.bool_]) -> tuple[NDArray[np.intp], str]:
    idx = np.flatnonzero(mask)
    where = f"run {idx[0]}" if idx.size == 1 else f"{idx.size} runs (first: run {idx[0]})"
    return idx, where


def _unit_rows(S: Array, G: Array) -> Array:
    """Rows (u, u_dot, u_ddot) of u = x / ||x|| from the rows S = (x, x_dot, x_ddot) and G = S S^T.

    With n = ||x||, a = x.x_dot / n^2, b = x.x_ddot / n^2, c = x_dot.x_dot / n^2 (using
    u.u_dot = 0 and u.u_ddot = -||u_dot||^2):
        u = x / n,  u_dot = (x_dot - a x) / n,  u_ddot = (x_ddot - 2 a x_dot + (3 a^2 - b - c) x) / n.
    """
    inv_n2 = 1.0 / G[..., 0, 0]
    a = (G[..., 0, 1] * inv_n2)[..., None]
    c = (3.0 * a[..., 0] * a[..., 0] - (G[..., 0, 2] + G[..., 1, 1]) * inv_n2)[..., None]
    x = S[..., 0, :]
    U = S.copy()
    U[..., 1, :] -= a * x
    U[..., 2, :] += c * x - 2.0 * a * S[..., 1, :]
    U *= np.sqrt(inv_n2)[..., None, None]
    return U


def _yaw_frame(Urows: Array, psi: Array, psi_dot: Array, psi_ddot: Array) -> tuple[Array, Array, Array, Array]:
    """The yaw-following frame of (2.45): x_B = unit(y_C x u), y_B = u x x_B, z_B = u.

    ``Urows`` holds the rows (u, u_dot, u_ddot). Returns (R_d, w3, y_B . x_B_ddot,
    ||y_C x u||) with w3 = y_B . x_B_dot; the caller adds -w1 w2 to the third to get
    w3_dot. With y_C_dot = -psi_dot x_C and y_C_ddot = -psi_ddot x_C - psi_dot^2 y_C (2.60),
    x~ = y_C x u has  x~_dot = y_C x u_dot - psi_dot x_C x u,
    x~_ddot = y_C x u_ddot - 2 psi_dot x_C x u_dot - (psi_ddot x_C + psi_dot^2 y_C) x u.
    """
    cs = np.empty(psi.shape + (2,))
    cs[..., 0] = np.cos(psi)
    cs[..., 1] = np.sin(psi)
    # Rows (c, s, 0) = x_C and (-s, c, 0) = y_C; then the cross products of both with u, u_dot, u_ddot:
    # row j of Urows @ hat(a)^T is a x u^(j).
    hat_xc = (cs @ _HAT_XY).reshape(psi.shape + (3, 3))
    hat_yc = (cs @ _HAT_YX).reshape(psi.shape + (3, 3))
    Xc = Urows @ hat_xc.swapaxes(-1, -2)
    Yc = Urows @ hat_yc.swapaxes(-1, -2)
    pd = psi_dot[..., None]
    St = np.empty(Urows.shape)
    St[..., 0, :] = Yc[..., 0, :]
    St[..., 1, :] = Yc[..., 1, :] - pd * Xc[..., 0, :]
    St[..., 2, :] = (
        Yc[..., 2, :] - 2.0 * pd * Xc[..., 1, :] - psi_ddot[..., None] * Xc[..., 0, :] - (pd * pd) * Yc[..., 0, :]
    )
    G = St @ St.swapaxes(-1, -2)
    norm_xt = np.sqrt(G[..., 0, 0])
    # Keep the arithmetic finite where x~ = 0; the caller refuses those runs.
    G[..., 0, 0] = np.where(norm_xt > 0.0, G[..., 0, 0], 1.0)
    B1 = _unit_rows(St, G)  # rows x_B, x_B_dot, x_B_ddot
    u = Urows[..., 0, :]
    b1 = B1[..., 0, :]
    b2 = (fast_hat(u) @ b1[..., None])[..., 0]  # y_B = z_B x x_B
    R_d = np.empty(Urows.shape)
    R_d[..., :, 0] = b1
    R_d[..., :, 1] = b2
    R_d[..., :, 2] = u
    proj = (B1[..., 1:, :] @ b2[..., None])[..., 0]  # (y_B . x_B_dot, y_B . x_B_ddot)
    return R_d, proj[..., 0], proj[..., 1], norm_xt


def desired_attitude(
    F_d: ArrayLike,
    F_d_dot: ArrayLike,
    F_d_ddot: ArrayLike,
    *,
    attitude: AttitudeMode | str = "minimal",
    psi: ArrayLike | None = None,
    psi_dot: ArrayLike | None = None,
    psi_ddot: ArrayLike | None = None,
    vehicle: VehicleParams | None = None,
) -> tuple[Array, Array, Array]:
    """R_d (2.25 with 2.28 or 2.45), omega_d (2.26) and omega_d_dot (2.27) from F_d and two derivatives.

    F_d, F_d_dot, F_d_ddot are (N,3) (or one 3-vector); psi and its derivatives
    (N,) or scalars, needed for ``attitude="yaw"``. ``vehicle`` sets the scale of
    "||F_d|| is zero" (FORCE_TOL * m g; default the Crazyflie's m g). Raises
    ControllerSingularity, naming the run, where R_d is undefined.
    """
    S = np.stack([np.atleast_2d(np.asarray(x, dtype=float)) for x in (F_d, F_d_dot, F_d_ddot)], axis=-2)
    yaw = None
    if attitude == "yaw":
        if psi is None or psi_dot is None or psi_ddot is None:
            raise ParameterError("psi", "attitude='yaw' needs psi, psi_dot and psi_ddot")
        yaw = tuple(np.atleast_1d(np.asarray(x, dtype=float)) for x in (psi, psi_dot, psi_ddot))
    R_d, W = _desired_attitude(S, attitude, yaw, _force_tol(vehicle) ** 2)
    return R_d, W[..., 0], W[..., 1]


def _desired_attitude(S: Array, attitude: str, yaw: tuple[Array, ...] | None, force_tol2: float) -> tuple[Array, Array]:
    """R_d and W = [omega_d omega_d_dot] (..., 3, 2) from the rows S = (F_d, F_d_dot, F_d_ddot).

    For any frame with third column b3d = u the body rates (2.26)-(2.27) are
        w_d     = (-b2d . u_dot, b1d . u_dot, w3),
        w_d_dot = (w2 w3 - b2d . u_ddot, -w1 w3 + b1d . u_ddot, w3_dot),
    (from R_d^T R_d_dot = hat(w_d) and b1d_dot = w3 b2d - w2 b3d, b2d_dot = -w3 b1d + w1 b3d);
    only (w3, w3_dot) depend on the heading. For the minimal rotation (2.28), with
    s = 1 / (1 + u3) and k = e3 x u: w3 = -s k . u_dot, w3_dot = -s (k . u_ddot + u3_dot w3).
    """
    G = S @ S.swapaxes(-1, -2)
    n2 = G[..., 0, 0]
    # np.minimum.reduce: the cheapest test on tiny arrays; the mask only when it fails.
    if np.minimum.reduce(n2, axis=None) <= force_tol2:
        idx, where = _runs(n2 <= force_tol2)
        raise ControllerSingularity(
            f"||F_d|| = {np.sqrt(n2[idx[0]]):.3g} N at {where}: the desired thrust direction "
            "b3d = F_d/||F_d|| (2.28) is undefined (the commanded acceleration cancels gravity)",
            idx,
        )
    Urows = _unit_rows(S, G)
    u = Urows[..., 0, :]
    U2 = Urows[..., 1:, :]  # rows u_dot, u_ddot
    if attitude == "minimal":
        margin = 1.0 + u[..., 2]
        if np.minimum.reduce(margin, axis=None) <= SINGULAR_TOL:
            idx, where = _runs(margin <= SINGULAR_TOL)
            raise ControllerSingularity(
                f"F_d points straight down at {where} ((||F_d|| + F_d3)/||F_d|| = {margin[idx[0]]:.3g}): "
                "the minimal desired attitude (2.28) is singular there; use attitude='yaw' or a trajectory "
                "that keeps the thrust pointing up",
                idx,
            )
        ms = -1.0 / margin  # -s
        # A = [b1d b2d b3d k e3]: the part linear in u, then the top-left block's -s u12 u12^T.
        A = (u @ _MIN_A + _MIN_A0).reshape(u.shape[:-1] + (3, 5))
        u12 = u[..., :2]
        A[..., :2, :2] += (u12 * ms[..., None])[..., :, None] * u12[..., None, :]
        Z = U2 @ A  # Z[k, i] = u^(k) . A_i; Z[0, 4] = u3_dot
        w3 = ms * Z[..., 0, 3]
        w3_dot = ms * (Z[..., 1, 3] + Z[..., 0, 4] * w3)
        R_d = A[..., :3]
    elif attitude == "yaw":
        if yaw is None:
            raise ParameterError("psi", "attitude='yaw' needs psi, psi_dot and psi_ddot")
        R_d, w3, b2_b1dd, norm_xt = _yaw_frame(Urows, *yaw)
        if np.minimum.reduce(norm_xt, axis=None) <= SINGULAR_TOL:
            idx, where = _runs(norm_xt <= SINGULAR_TOL)
            raise ControllerSingularity(
                f"F_d is parallel to y_C = (-sin psi_d, cos psi_d, 0) at {where} (||y_C x b3d|| = "
                f"{norm_xt[idx[0]]:.3g}): the yaw-following desired attitude (2.45) is undefined there",
                idx,
            )
        Z = U2 @ R_d
        w3_dot = b2_b1dd + Z[..., 0, 1] * Z[..., 0, 0]  # - w1 w2 with w1 = -Z01, w2 = Z00
    else:
        raise ParameterError("attitude", f"must be one of {ATTITUDE_MODES}, got {attitude!r}")
    # With z_k = (b1d . u^(k), b2d . u^(k)) = Z[k, :2] and P = [[0, 1], [-1, 0]] (z P = (-z_2, z_1)):
    # (w1, w2) = z_0 P and (w1_dot, w2_dot) = z_1 P + w3 z_0, the formulas above.
    Wxy = Z[..., :, :2] @ _ROT90
    Wxy[..., 1, :] += w3[..., None] * Z[..., 0, :2]
    W = np.empty(u.shape + (2,))
    W[..., :2, :] = Wxy.swapaxes(-1, -2)
    W[..., 2, 0] = w3
    W[..., 2, 1] = w3_dot
    return R_d, W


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

    From (2.23) and the model (2.6) with the commanded f (b3 = R e3):
        F_d      = m a_g - kp e_p - kv e_v,   a_g = a_d + g e3,      f = F_d . b3
        e_v_dot  = f b3 / m - a_g
        F_d_dot  = m j_d - kp e_v - kv e_v_dot = K1 - c1 b3,          c1 = kv f / m
        f_dot    = F_d_dot . b3 + F_d . b3_dot = K1 . b3 - c1 + F_d . b3_dot
        e_v_ddot = (f_dot b3 + f b3_dot) / m - j_d
        F_d_ddot = m s_d - kp e_v_dot - kv e_v_ddot = K2 - c2 b3 - c1 b3_dot,   c2 = (kp f + kv f_dot) / m
    with K1 = m j_d + kv a_g - kp e_v, K2 = m s_d + kp a_g + kv j_d (independent of f) and
    b3_dot = R hat(w) e3 = w2 b1 - w1 b2.
    """
    c = _plan(vehicle, gains)
    p = state.p
    n = p.shape[0]
    if desired.p.shape[0] != 1 and desired.p.shape[0] != n:
        raise ParameterError("desired", f"must have 1 row or one per run ({n}), got {desired.p.shape[0]}")
    R, w = state.R, state.w
    # Y rows: e_p (2.17), e_v (2.18), a_g, j_d, s_d; X = M1 Y has rows F_d, K1, K2.
    Y = np.empty(p.shape[:-1] + (5, 3))
    e_p = np.subtract(p, desired.p, out=Y[..., 0, :])
    e_v = np.subtract(state.v, desired.v, out=Y[..., 1, :])
    np.add(desired.a, c.g_e3, out=Y[..., 2, :])
    Y[..., 3, :] = desired.j
    Y[..., 4, :] = desired.s
    X = c.M1 @ Y
    # B2 = [b3, b3_dot] with b3_dot = R hat(w) e3; XB[i, k] = X_i . B2_k.
    K = (w @ _HAT_E3 + _HAT_E3_0).reshape(w.shape + (4,))
    B2 = R @ K[..., 2:]  # columns b3_dot, b3
    XB = X @ B2  # XB[i, 0] = X_i . b3_dot, XB[i, 1] = X_i . b3
    f = XB[..., 0, 1]
    c1 = f * c.kv_m
    f_dot = XB[..., 1, 1] + XB[..., 0, 0] - c1
    # S = X - Coef B2^T, Coef = [[0, 0], [0, c1], [c1, c2]]: rows F_d, F_d_dot, F_d_ddot.
    Coef = np.zeros(XB.shape)
    Coef[..., 1, 1] = c1
    Coef[..., 2, 0] = c1
    Coef[..., 2, 1] = f * c.kp_m + f_dot * c.kv_m
    S = X - Coef @ B2.swapaxes(-1, -2)
    R_d, W = _desired_attitude(
        S, attitude, (desired.psi, desired.psi_dot, desired.psi_ddot) if attitude == "yaw" else None, c.force_tol2
    )
    RtRd = R.swapaxes(-1, -2) @ R_d
    e_R, Psi = rotation_errors(RtRd)  # (2.19), (2.39)
    Q = RtRd @ W  # columns R^T R_d omega_d, R^T R_d omega_d_dot
    q = Q[..., 0]
    e_w = w - q  # (2.20)
    # tau = -kR e_R - kw e_w + w x Jw - J (w x q) + J R^T R_d omega_d_dot   (2.23, hat(w) q = w x q)
    H = K[..., :3]  # hat(w)
    V = np.empty(w.shape + (2,))
    V[..., 0] = w @ c.J_T
    V[..., 1] = q
    T = H @ V  # columns w x Jw, w x q
    tau = np.concatenate([T.reshape(w.shape[:-1] + (6,)), e_R, e_w, Q[..., 1]], axis=-1) @ c.M_tau
    # A non-finite input makes tau non-finite (f enters it through R_d), so one sum checks all.
    if not math.isfinite(np.add.reduce(tau, None)):
        _raise_non_finite(state, desired)
    errors = TrackingErrors(e_p, e_v, e_R, e_w, Psi)
    return ControlOutput(f, tau, S[..., 0, :], R_d, W[..., 0], W[..., 1], errors)


def _raise_non_finite(state: QuadState, desired: FlatOutput) -> None:
    for name, arr in (("state.p", state.p), ("state.v", state.v), ("state.R", state.R), ("state.w", state.w)):
        if not np.all(np.isfinite(arr)):
            raise ParameterError(name, "contains a non-finite value; refusing to command the vehicle")
    for fld in ("p", "v", "a", "j", "s", "psi", "psi_dot", "psi_ddot"):
        if not np.all(np.isfinite(getattr(desired, fld))):
            raise ParameterError(f"desired.{fld}", "contains a non-finite value; refusing to command the vehicle")
    raise QuadsafeError("geometric_controller: non-finite output from finite inputs (overflow); refusing to command")
