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
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.vectors import fast_hat
from quadsafe_ros.model.state import STATE_DIM, QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.values import Array

__all__ = ["dynamics", "dynamics_state", "rotation_rate", "angular_acceleration"]


def rotation_rate(R: Array, w: Array) -> Array:
    """R_dot = R hat(omega) (2.7) for R (N,3,3), omega (N,3)."""
    return R @ fast_hat(w)  # type: ignore[no-any-return]


_INERTIA: dict[int, tuple[VehicleParams, Array, Array]] = {}


def _inertia(vehicle: VehicleParams) -> tuple[Array, Array]:
    """(J^T, J^-T) for row-vector products, computed once per vehicle (VehicleParams.J_inv inverts per call)."""
    hit = _INERTIA.get(id(vehicle))
    if hit is not None and hit[0] is vehicle:
        return hit[1], hit[2]
    J = vehicle.J
    if len(_INERTIA) > 64:
        _INERTIA.clear()
    _INERTIA[id(vehicle)] = (vehicle, np.ascontiguousarray(J.T), np.ascontiguousarray(np.linalg.inv(J).T))
    return _INERTIA[id(vehicle)][1], _INERTIA[id(vehicle)][2]


def angular_acceleration(w: Array, tau: Array, vehicle: VehicleParams) -> Array:
    """omega_dot = J^-1 (tau - omega x (J omega)) (2.8, i.e. 2.16) for w, tau (N,3)."""
    J_T, J_inv_T = _inertia(vehicle)
    return (tau - (fast_hat(w) @ (w @ J_T)[..., None])[..., 0]) @ J_inv_T  # type: ignore[no-any-return]


def _fill(v: Array, R: Array, w: Array, f: ArrayLike, tau: ArrayLike, vehicle: VehicleParams, out: Array) -> None:
    """Write x_dot = (v, -g e3 + f R e3 / m, R hat(w), J^-1 (tau - w x Jw)) into out (N,18)."""
    J_T, J_inv_T = _inertia(vehicle)
    out[:, 0:3] = v  # (2.5)
    # (2.6): f R e3 / m is the third column of R scaled by f / m.
    np.multiply(R[:, :, 2], np.reshape(f, (-1, 1)) * (1.0 / vehicle.mass), out=out[:, 3:6])
    out[:, 5] -= vehicle.gravity
    H = fast_hat(w)
    np.matmul(R, H, out=out[:, 6:15].reshape(-1, 3, 3))  # (2.7); a view: each row's 9 entries are contiguous
    np.matmul(np.asarray(tau, dtype=float) - (H @ (w @ J_T)[:, :, None])[:, :, 0], J_inv_T, out=out[:, 15:18])  # (2.8)


def dynamics_state(
    state: QuadState, f: ArrayLike, tau: ArrayLike, vehicle: VehicleParams
) -> tuple[Array, Array, Array, Array]:
    """Time derivatives (p_dot, v_dot, R_dot, omega_dot) of a batched state, eqs (2.5)-(2.8).

    ``f`` is the collective thrust (N,) in newtons along b3 = R e3, ``tau`` the
    body torque (N,3) in N m. Shapes: (N,3), (N,3), (N,3,3), (N,3).
    """
    out = np.empty((state.n, STATE_DIM))
    _fill(state.v, state.R, state.w, f, tau, vehicle, out)
    return out[:, 0:3], out[:, 3:6], out[:, 6:15].reshape(-1, 3, 3), out[:, 15:18]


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
    out = np.empty(xa.shape)
    _fill(xa[:, 3:6], xa[:, 6:15].reshape(-1, 3, 3), xa[:, 15:18], f, tau, vehicle, out)
    return out
