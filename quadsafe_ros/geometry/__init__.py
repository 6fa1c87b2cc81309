"""Geometry: rotations on SO(3), fast batched 3-vectors and axis-aligned boxes.

The vocabulary every chapter uses: the attitude R in SO(3) with the hat/vee maps of
thesis 2.2 and the conversions of appendix A, and the boxes [[a, b]] of thesis 3.1.2
that describe the domain, the target, the obstacles and the safe tube.

SO(3) (:mod:`~quadsafe_ros.geometry.so3`)
    hat, vee                    the maps R^3 <-> so(3) (2.2)
    exp_so3, log_so3            exponential and logarithm (Rodrigues)
    psi                         the configuration error Psi(R, R_d) (2.39)
    project_to_so3, is_rotation, orthogonality_error
    euler_zyx_from_rotation, rotation_from_euler_zyx, axis_angle_from_rotation,
    rotation_from_axis_angle, quaternion_from_rotation, rotation_from_quaternion
                                the conversions of appendix A
Batched 3-vectors (:mod:`~quadsafe_ros.geometry.vectors`)
    dot, cross, fast_hat, HAT_MAP
Frames (:mod:`~quadsafe_ros.geometry.frames`)
    mocap_to_enu, Y_UP_TO_ENU   a mocap system's frame (Z up or Y up) -> the world's ENU
    QUATERNION_TOL              how far from unit norm a measured quaternion may be
Boxes (:mod:`~quadsafe_ros.geometry.boxes`)
    Box                         [[a, b]] with shrink, inflate, intersection (3.1)-(3.6)
"""

from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.geometry.frames import QUATERNION_TOL, Y_UP_TO_ENU, mocap_to_enu
from quadsafe_ros.geometry.so3 import (
    axis_angle_from_rotation,
    euler_zyx_from_rotation,
    exp_so3,
    hat,
    is_rotation,
    log_so3,
    orthogonality_error,
    project_to_so3,
    psi,
    quaternion_from_rotation,
    rotation_from_axis_angle,
    rotation_from_euler_zyx,
    rotation_from_quaternion,
    vee,
)
from quadsafe_ros.geometry.vectors import HAT_MAP, cross, dot, fast_hat

__all__ = [
    "QUATERNION_TOL",
    "Y_UP_TO_ENU",
    "mocap_to_enu",
    "Box",
    "HAT_MAP",
    "axis_angle_from_rotation",
    "cross",
    "dot",
    "euler_zyx_from_rotation",
    "exp_so3",
    "fast_hat",
    "hat",
    "is_rotation",
    "log_so3",
    "orthogonality_error",
    "project_to_so3",
    "psi",
    "quaternion_from_rotation",
    "rotation_from_axis_angle",
    "rotation_from_euler_zyx",
    "rotation_from_quaternion",
    "vee",
]
