"""The 18-dimensional quadrotor state (p, v, R, omega) of thesis 2.2, batched.

A :class:`QuadState` holds N states (N >= 1) as arrays with a leading run axis:
p, v, omega of shape (N, 3) and R of shape (N, 3, 3). The flat 18-vector order
is p, v, R (row-major), omega, as in the thesis's state space.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import orthogonality_error, project_to_so3
from quadsafe_ros.values import Array

__all__ = ["QuadState", "STATE_DIM"]

STATE_DIM = 18


@dataclass
class QuadState:
    """Batched state; see the module docstring for shapes."""

    p: Array
    v: Array
    R: Array
    w: Array

    @property
    def n(self) -> int:
        return int(self.p.shape[0])

    @classmethod
    def from_arrays(
        cls,
        p: ArrayLike,
        v: ArrayLike | None = None,
        R: ArrayLike | None = None,
        w: ArrayLike | None = None,
        *,
        orthogonality_tol: float = 1e-6,
        project: bool = True,
    ) -> QuadState:
        """Validate and batch. A non-orthogonal R is projected back onto SO(3)
        when its error ||R^T R - I||_F is below 1e-2 and ``project`` is set; a
        worse one (or any when ``project`` is false) is rejected: never silently used.
        """
        p_a = np.atleast_2d(np.asarray(p, dtype=float))
        n = p_a.shape[0]
        v_a = np.zeros((n, 3)) if v is None else np.atleast_2d(np.asarray(v, dtype=float))
        w_a = np.zeros((n, 3)) if w is None else np.atleast_2d(np.asarray(w, dtype=float))
        if R is None:
            r_a = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        else:
            r_a = np.asarray(R, dtype=float)
            if r_a.ndim == 2:
                r_a = r_a[None]
        for name, arr, shape in (("p", p_a, (n, 3)), ("v", v_a, (n, 3)), ("w", w_a, (n, 3)), ("R", r_a, (n, 3, 3))):
            if arr.shape != shape:
                raise ParameterError(f"state.{name}", f"expected shape {shape}, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ParameterError(f"state.{name}", "contains a non-finite value")
        err = orthogonality_error(r_a)
        if np.any(err > orthogonality_tol) or np.any(np.linalg.det(r_a) <= 0.0):
            if not project or np.any(err > 1e-2) or np.any(np.linalg.det(r_a) <= 0.0):
                raise ParameterError(
                    "state.R", f"not a rotation matrix (||R^T R - I|| = {float(err.max()):.3g}, det > 0 required)"
                )
            r_a = project_to_so3(r_a)
        return cls(p_a, v_a, r_a, w_a)

    def to_vector(self) -> Array:
        """(N, 18) array in the order p, v, R (row-major), omega."""
        return np.concatenate([self.p, self.v, self.R.reshape(self.n, 9), self.w], axis=1)

    @classmethod
    def from_vector(cls, x: ArrayLike) -> QuadState:
        """Inverse of :meth:`to_vector`; no validation (hot path of the integrators)."""
        xa = np.atleast_2d(np.asarray(x, dtype=float))
        return cls(xa[:, 0:3], xa[:, 3:6], xa[:, 6:15].reshape(-1, 3, 3), xa[:, 15:18])

    def copy(self) -> QuadState:
        return QuadState(self.p.copy(), self.v.copy(), self.R.copy(), self.w.copy())

    def __getitem__(self, idx: int | slice | NDArray[np.intp] | NDArray[np.bool_]) -> QuadState:
        if isinstance(idx, int):
            idx = slice(idx, idx + 1)
        return QuadState(self.p[idx], self.v[idx], self.R[idx], self.w[idx])
