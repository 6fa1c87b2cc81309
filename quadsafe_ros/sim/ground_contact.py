"""Ground contact of the simulated vehicle: it never goes below the floor z = ground_z.

A run that ends a physics step below the floor (world frame, ENU) is put back on it:
same x and y, z = ground_z, level (roll = pitch = 0) with its yaw, at rest (v = omega =
0). The contact is no force model, it only removes the penetration and the motion; so
a vehicle whose thrust cannot lift it (f < m g, for instance motors off) rests on the
floor, put back there step after step, and a thrust above its weight lifts it off at
the next step.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.geometry.so3 import euler_zyx_from_rotation, rotation_from_euler_zyx
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.values import finite_number

__all__ = ["GroundContact"]


class GroundContact:
    """The floor z = ``ground_z`` [m] (module docstring)."""

    def __init__(self, ground_z: float = 0.0) -> None:
        self.ground_z = finite_number("ground_z", ground_z)

    def apply(self, state: QuadState) -> tuple[QuadState, NDArray[np.bool_]]:
        """(the state with every run below the floor at rest on it, which runs were below).

        Runs at or above the floor are left as they are; when none is below, ``state``
        itself is returned.
        """
        z0 = self.ground_z
        below = np.asarray(state.p[:, 2] < z0)
        if not np.any(below):
            return state, below
        out = state.copy()
        euler = np.zeros((int(below.sum()), 3))
        euler[:, 2] = euler_zyx_from_rotation(state.R[below])[:, 2]  # keep the yaw, level the rest
        out.p[below, 2] = z0
        out.v[below] = 0.0
        out.R[below] = rotation_from_euler_zyx(euler)
        out.w[below] = 0.0
        return out, below
