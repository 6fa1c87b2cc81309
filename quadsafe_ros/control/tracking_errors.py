"""Tracking errors (2.17)-(2.20) and the configuration error Psi (2.39).

    e_p = p - p_d                                   (2.17)
    e_v = v - v_d                                   (2.18)
    e_R = (R_d^T R - R^T R_d)^vee / 2               (2.19)
    e_w = omega - R^T R_d omega_d                   (2.20)
    Psi = tr(I - R_d^T R) / 2                       (2.39)

Batched over runs: state has N rows; the desired quantities have N rows or one
row (broadcast).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.model.state import QuadState
from quadsafe_ros.values import Array

__all__ = ["TrackingErrors", "tracking_errors", "attitude_errors", "rotation_errors"]


@dataclass
class TrackingErrors:
    """e_p, e_v, e_R, e_w of shape (N,3) and Psi of shape (N,)."""

    e_p: Array
    e_v: Array
    e_R: Array
    e_w: Array
    Psi: Array

    def __getitem__(self, idx: int | slice | NDArray[np.intp] | NDArray[np.bool_]) -> TrackingErrors:
        if isinstance(idx, int):
            idx = slice(idx, idx + 1 if idx != -1 else None)
        return TrackingErrors(self.e_p[idx], self.e_v[idx], self.e_R[idx], self.e_w[idx], self.Psi[idx])


# For Q = R^T R_d flattened row-major: Q @ _ERR = (e_R, Psi - 3/2), with e_R = (Q^T - Q)^vee / 2
# (2.19) and Psi = (3 - tr Q) / 2 (2.39). One product instead of index gymnastics: the
# controller runs this once per step on a single state.
_ERR = np.zeros((9, 4))
_ERR[5, 0], _ERR[7, 0] = 0.5, -0.5
_ERR[6, 1], _ERR[2, 1] = 0.5, -0.5
_ERR[1, 2], _ERR[3, 2] = 0.5, -0.5
_ERR[[0, 4, 8], 3] = -0.5


def rotation_errors(RtRd: Array) -> tuple[Array, Array]:
    """(e_R, Psi) from Q = R^T R_d (..., 3, 3): e_R = (Q^T - Q)^vee / 2 (2.19), Psi = (3 - tr Q) / 2 (2.39)."""
    E = RtRd.reshape(RtRd.shape[:-2] + (9,)) @ _ERR
    return E[..., :3], E[..., 3] + 1.5


def attitude_errors(R: Array, R_d: Array, w: Array, omega_d: Array) -> tuple[Array, Array, Array, Array]:
    """(e_R, e_w, Psi, R^T R_d) for R, R_d (N,3,3), omega, omega_d (N,3); (2.19), (2.20), (2.39).

    R^T R_d is returned because the controller (2.23) reuses it.
    """
    RtRd = R.swapaxes(-1, -2) @ R_d
    e_R, Psi = rotation_errors(RtRd)
    e_w = w - (RtRd @ omega_d[..., None])[..., 0]
    return e_R, e_w, Psi, RtRd


def tracking_errors(
    state: QuadState, p_d: ArrayLike, v_d: ArrayLike, R_d: ArrayLike, omega_d: ArrayLike
) -> TrackingErrors:
    """The errors (2.17)-(2.20) and Psi (2.39) of a batched state against a desired one."""
    n = state.n
    p_d_a = np.broadcast_to(np.asarray(p_d, dtype=float), (n, 3))
    v_d_a = np.broadcast_to(np.asarray(v_d, dtype=float), (n, 3))
    R_d_a = np.broadcast_to(np.asarray(R_d, dtype=float), (n, 3, 3))
    w_d_a = np.broadcast_to(np.asarray(omega_d, dtype=float), (n, 3))
    e_R, e_w, Psi, _ = attitude_errors(state.R, R_d_a, state.w, w_d_a)
    return TrackingErrors(state.p - p_d_a, state.v - v_d_a, e_R, e_w, Psi)
