"""Desired trajectories as flat outputs (thesis 2.5): p_d and its derivatives up to snap, and yaw.

Every desired trajectory in the project (hover, circle, polynomial, the
planner's piecewise Bezier curve) implements :class:`DesiredTrajectory`: a
``duration`` and a vectorised ``flat_output(t)``. The controller (2.23) needs
p_d, its first four derivatives (for omega_d and omega_d_dot through 2.26-2.27)
and psi_d with two derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.values import Array

__all__ = ["FlatOutput", "DesiredTrajectory"]


@dataclass
class FlatOutput:
    """Flat output and derivatives at K times: p, v, a, j, s of shape (K, 3);
    yaw psi, psi_dot, psi_ddot of shape (K,)."""

    p: Array
    v: Array
    a: Array
    j: Array
    s: Array
    psi: Array
    psi_dot: Array
    psi_ddot: Array

    @classmethod
    def constant(cls, p: ArrayLike, psi: float = 0.0, k: int = 1) -> FlatOutput:
        pa = np.broadcast_to(np.asarray(p, dtype=float), (k, 3)).copy()
        z = np.zeros((k, 3))
        zk = np.zeros(k)
        return cls(pa, z, z.copy(), z.copy(), z.copy(), np.full(k, float(psi)), zk, zk.copy())

    def __getitem__(self, idx: int | slice | NDArray[np.intp]) -> FlatOutput:
        if isinstance(idx, int):
            idx = slice(idx, idx + 1 if idx != -1 else None)
        return FlatOutput(
            self.p[idx],
            self.v[idx],
            self.a[idx],
            self.j[idx],
            self.s[idx],
            self.psi[idx],
            self.psi_dot[idx],
            self.psi_ddot[idx],
        )

    @property
    def k(self) -> int:
        return int(self.p.shape[0])


@runtime_checkable
class DesiredTrajectory(Protocol):
    """A C^4 desired trajectory p_d: [0, duration] -> R^3 with yaw psi_d.

    ``flat_output(t)`` takes a scalar or a 1-D array of times and returns a
    :class:`FlatOutput` with one row per time. Times beyond ``duration`` hold
    the final point at rest (the mission is over); times before 0 hold the start.
    """

    @property
    def duration(self) -> float: ...

    def flat_output(self, t: ArrayLike) -> FlatOutput: ...
