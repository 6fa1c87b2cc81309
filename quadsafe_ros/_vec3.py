"""Small, fast 3-vector helpers for batched (..., 3) arrays.

The controller runs once per control step on a single state as well as on a
batch of thousands of runs; numpy's general routines (np.cross, np.einsum,
ndarray.sum) carry several microseconds of fixed overhead on tiny arrays, so
these helpers use the cheapest primitives that still vectorise over runs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["dot", "cross", "unit_with_derivatives", "unit_rows_with_derivatives"]

_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])
_add_reduce = np.add.reduce


def dot(a: Array, b: Array) -> Array:
    """Row-wise dot product of (..., 3) arrays -> (...,)."""
    return _add_reduce(a * b, -1)  # type: ignore[no-any-return]


def cross(a: Array, b: Array) -> Array:
    """Row-wise cross product a x b of (..., 3) arrays (broadcasting)."""
    return a[..., _I1] * b[..., _I2] - a[..., _I2] * b[..., _I1]  # type: ignore[no-any-return]


def unit_with_derivatives(x: Array, x_dot: Array, x_ddot: Array) -> tuple[Array, Array, Array, Array]:
    """u = x / ||x|| and its first two time derivatives, plus ||x||.

    With n = ||x||, x = n u, u . u_dot = 0 and u . u_ddot = -||u_dot||^2:
        n_dot  = u . x_dot
        u_dot  = (x_dot - n_dot u) / n
        u_ddot = (x_ddot - (u . x_ddot) u - 2 n_dot u_dot) / n - ||u_dot||^2 u
    The caller guarantees n > 0.
    """
    n = np.sqrt(dot(x, x))
    inv = (1.0 / n)[..., None]
    u = x * inv
    n_dot = dot(u, x_dot)[..., None]
    u_dot = (x_dot - n_dot * u) * inv
    u_ddot = (x_ddot - dot(u, x_ddot)[..., None] * u - 2.0 * n_dot * u_dot) * inv - dot(u_dot, u_dot)[..., None] * u
    return u, u_dot, u_ddot, n


def unit_rows_with_derivatives(S: Array) -> tuple[Array, Array]:
    """The rows (u, u_dot, u_ddot) of u = x / ||x|| from the rows S = (x, x_dot, x_ddot), and ||x||^2.

    ``S`` has shape (..., 3, 3). The same identities as :func:`unit_with_derivatives`
    make every row a combination of the rows of S; with n = ||x||,
    a = x.x_dot / n^2, b = x.x_ddot / n^2, c = x_dot.x_dot / n^2:
        u = x / n,  u_dot = (x_dot - a x) / n,
        u_ddot = (x_ddot - 2 a x_dot + (3 a^2 - b - c) x) / n,
    so one Gram matrix S S^T and one product C S give all three (few numpy calls,
    which is what a single-state control step pays for). The caller guarantees n > 0.
    """
    G = S @ S.swapaxes(-1, -2)
    n2 = G[..., 0, 0]
    inv_n2 = 1.0 / n2
    a = G[..., 0, 1] * inv_n2
    inv_n = np.sqrt(inv_n2)
    C = np.empty(S.shape)
    C[..., 0, 0] = inv_n
    C[..., 0, 1:] = 0.0
    C[..., 1, 0] = -a * inv_n
    C[..., 1, 1] = inv_n
    C[..., 1, 2] = 0.0
    C[..., 2, 0] = (3.0 * a * a - (G[..., 0, 2] + G[..., 1, 1]) * inv_n2) * inv_n
    C[..., 2, 1] = 2.0 * C[..., 1, 0]  # -2 a / n
    C[..., 2, 2] = inv_n
    return C @ S, n2
