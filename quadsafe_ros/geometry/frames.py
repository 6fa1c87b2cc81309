"""Frame changes of poses: a motion-capture world (Z-up or Y-up) to ENU (REP 103).

Motive's default world frame is Y-up (x, y up, z); ENU (Z-up) = a +90 deg rotation about x:
(x, y, z)_ENU = (x, -z, y)_Y-up. A rigid body created aligned with that world frame has
its body axes converted by the same rotation, so R_ENU = C R C^T.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import rotation_from_quaternion
from quadsafe_ros.values import Array

__all__ = ["QUATERNION_TOL", "Y_UP_TO_ENU", "mocap_to_enu"]

QUATERNION_TOL = 1e-3
"""| ||q|| - 1 | above this is a corrupted pose, never silently normalised (so3.rotation_from_quaternion)."""

Y_UP_TO_ENU = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def mocap_to_enu(p: ArrayLike, q: ArrayLike, up_axis: str = "z_up", tol: float = QUATERNION_TOL) -> tuple[Array, Array]:
    """A mocap pose (position, quaternion x, y, z, w) in a Z-up or Y-up world -> (p, R) in ENU.

    The values are 'z_up' / 'y_up', not 'z' / 'y': ROS parameters are typed as YAML, where
    a bare y (like yes/on) is the boolean true.
    """
    pa = np.asarray(p, dtype=float).reshape(3)
    qa = np.asarray(q, dtype=float).reshape(4)
    try:
        R = rotation_from_quaternion(qa, tol=tol)
    except ValueError as exc:
        raise ParameterError("pose.orientation", f"{exc} (x, y, z, w) = {qa.tolist()}") from None
    if up_axis == "z_up":
        return pa, R
    if up_axis == "y_up":
        C = Y_UP_TO_ENU
        return C @ pa, C @ R @ C.T
    raise ParameterError("up_axis", f"must be 'z_up' or 'y_up', got {up_axis!r}")
