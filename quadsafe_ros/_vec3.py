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

__all__ = ["dot", "cross", "unit_with_derivatives"]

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
