"""Small, fast 3-vector helpers for batched (..., 3) arrays.

The controller runs once per control step on a single state as well as on a
batch of thousands of runs; numpy's general routines (np.cross, np.einsum,
ndarray.sum) carry several microseconds of fixed overhead on tiny arrays, so
these helpers use the cheapest primitives that still vectorise over runs.
"""

from __future__ import annotations

import numpy as np

from quadsafe_ros.values import Array

__all__ = ["dot", "cross", "fast_hat", "HAT_MAP"]

_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])
_add_reduce = np.add.reduce


def dot(a: Array, b: Array) -> Array:
    """Row-wise dot product of (..., 3) arrays -> (...,)."""
    return _add_reduce(a * b, -1)  # type: ignore[no-any-return]


def cross(a: Array, b: Array) -> Array:
    """Row-wise cross product a x b of (..., 3) arrays (broadcasting)."""
    return a[..., _I1] * b[..., _I2] - a[..., _I2] * b[..., _I1]  # type: ignore[no-any-return]


HAT_MAP = np.zeros((3, 9))
"""hat(w) flattened row-major = w @ HAT_MAP (thesis 2.2, below 2.8)."""
HAT_MAP[2, 1], HAT_MAP[1, 2], HAT_MAP[2, 3], HAT_MAP[0, 5], HAT_MAP[1, 6], HAT_MAP[0, 7] = (
    -1.0,
    1.0,
    1.0,
    -1.0,
    -1.0,
    1.0,
)


def fast_hat(x: Array) -> Array:
    """hat(x) for (..., 3) arrays in one product (so3.hat builds it entry by entry)."""
    return (x @ HAT_MAP).reshape(x.shape + (3,))  # type: ignore[no-any-return]
