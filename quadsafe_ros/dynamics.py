"""Rigid-body flight model of the quadrotor, eqs (2.5)-(2.8) of the thesis.

    p_dot = v                                   (2.5)
    v_dot = -g e3 + f R e3 / m                   (2.6)
    R_dot = R hat(omega)                         (2.7)
    w_dot = J^-1 (tau - omega x J omega)         (2.8)

omega is the body-frame angular velocity (2.15). Everything is batched over a
leading run axis so that the simulator integrates N runs in one call, with no
Python loop over runs. The flat layout is :meth:`QuadState.to_vector`: p, v, R
(row-major), omega.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ParameterError
from .state import STATE_DIM, QuadState
from .vehicle import VehicleParams

Array = NDArray[np.float64]

__all__ = ["dynamics", "dynamics_state", "rotation_rate", "angular_acceleration"]


def rotation_rate(R: Array, w: Array) -> Array:
    """R_dot = R hat(omega) (2.7) for R (N,3,3), omega (N,3).

    Column k of R hat(w) is R (w x e_k); with r_i the columns of R this is
    [w3 r2 - w2 r3, w1 r3 - w3 r1, w2 r1 - w1 r2], which avoids building hat(w)
    and a batched 3x3 product.
    """
    r1, r2, r3 = R[..., :, 0], R[..., :, 1], R[..., :, 2]
    w1, w2, w3 = w[..., 0:1], w[..., 1:2], w[..., 2:3]
    out = np.empty(R.shape)
    out[..., :, 0] = w3 * r2 - w2 * r3
    out[..., :, 1] = w1 * r3 - w3 * r1
    out[..., :, 2] = w2 * r1 - w1 * r2
    return out


def angular_acceleration(w: Array, tau: Array, vehicle: VehicleParams) -> Array:
    """omega_dot = J^-1 (tau - omega x (J omega)) (2.8, i.e. 2.16) for w, tau (N,3)."""
    J = vehicle.J
    Jw = w @ J.T
    return (tau - np.cross(w, Jw)) @ vehicle.J_inv.T


def dynamics_state(
    state: QuadState, f: ArrayLike, tau: ArrayLike, vehicle: VehicleParams
) -> tuple[Array, Array, Array, Array]:
    """Time derivatives (p_dot, v_dot, R_dot, omega_dot) of a batched state, eqs (2.5)-(2.8).

    ``f`` is the collective thrust (N,) in newtons along b3 = R e3, ``tau`` the
    body torque (N,3) in N m. Shapes: (N,3), (N,3), (N,3,3), (N,3).
    """
    n = state.n
    f_a = np.broadcast_to(np.asarray(f, dtype=float), (n,))
    tau_a = np.broadcast_to(np.asarray(tau, dtype=float), (n, 3))
    p_dot = state.v.copy()
    # (2.6): f R e3 / m is the third column of R scaled by f / m.
    v_dot = state.R[:, :, 2] * (f_a / vehicle.mass)[:, None]
    v_dot[:, 2] -= vehicle.gravity
    R_dot = rotation_rate(state.R, state.w)
    w_dot = angular_acceleration(state.w, tau_a, vehicle)
    return p_dot, v_dot, R_dot, w_dot


def dynamics(x: ArrayLike, f: ArrayLike, tau: ArrayLike, vehicle: VehicleParams) -> Array:
    """x_dot of the 18-dimensional state, eqs (2.5)-(2.8).

    ``x`` is (N,18) in the order of :meth:`QuadState.to_vector` (a single
    18-vector is taken as N = 1), ``f`` (N,) and ``tau`` (N,3). Returns (N,18).
    Integrating this with a general-purpose ODE solver does not keep R on SO(3)
    exactly (thesis 5.1.5, footnote 2): the simulator reports that drift.
    """
    xa = np.asarray(x, dtype=float)
    if xa.ndim == 1:
        xa = xa[None]
    if xa.ndim != 2 or xa.shape[1] != STATE_DIM:
        raise ParameterError("x", f"expected shape (N, {STATE_DIM}), got {np.shape(x)}")
    pd, vd, Rd, wd = dynamics_state(QuadState.from_vector(xa), f, tau, vehicle)
    out = np.empty_like(xa)
    out[:, 0:3] = pd
    out[:, 3:6] = vd
    out[:, 6:15] = Rd.reshape(-1, 9)
    out[:, 15:18] = wd
    return out
