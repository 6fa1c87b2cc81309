"""Poses: geometry_msgs/Pose, PoseStamped and nav_msgs/Odometry <-> (p, R) and QuadState.

Frames (REP 103/105): the world frame is ENU, metres, ``frame_id`` (default ``world``);
the body frame is the Crazyflie's FLU frame (x forward, y left, z up), ``child_frame_id``
the vehicle's name. Poses carry p (world) and the attitude R (body -> world) of
(2.5)-(2.7) as a unit quaternion in ROS order (x, y, z, w).

``nav_msgs/Odometry``: the pose in ``header.frame_id``, the twist in ``child_frame_id``
(the nav_msgs convention): ``twist.linear`` = R^T v (body-frame velocity),
``twist.angular`` = omega, the body rates of (2.7).

Bad input raises :class:`~quadsafe_ros.errors.ParameterError` naming the field (a
non-unit quaternion, a frame other than the expected one).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import quaternion_from_rotation, rotation_from_quaternion
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.transport.messages.common import (
    ODOM,
    POSE,
    QUATERNION_TOL,
    TF,
    MessageFactory,
    check_frame,
    read_vec3,
    set_header,
    stamp_seconds,
    write_vec3,
)
from quadsafe_ros.values import Array

__all__ = [
    "PoseMeasurement",
    "fill_pose",
    "odometry_from_msg",
    "odometry_msg",
    "pose_from_msg",
    "pose_stamped_from_msg",
    "pose_stamped_msg",
    "transform_msg",
]


@dataclass(frozen=True)
class PoseMeasurement:
    """One pose sample: time t (s, the message stamp), p (3,) in the world frame, R (3,3) body -> world."""

    t: float
    p: Array
    R: Array
    frame_id: str


def pose_from_msg(pose: Any, where: str = "pose", tol: float = QUATERNION_TOL) -> tuple[Array, Array]:
    """geometry_msgs/Pose -> (p, R); a quaternion whose norm is not 1 (within ``tol``) is refused."""
    p = read_vec3(pose.position)
    o = pose.orientation
    q = np.array([o.x, o.y, o.z, o.w], dtype=float)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise ParameterError(where, "contains a non-finite value")
    try:
        R = rotation_from_quaternion(q, tol=tol)
    except ValueError as exc:
        raise ParameterError(f"{where}.orientation", f"{exc} (x, y, z, w) = {q.tolist()}") from None
    return p, R


def pose_stamped_from_msg(
    msg: Any, *, expected_frame: str | None = None, where: str = "pose", tol: float = QUATERNION_TOL
) -> PoseMeasurement:
    """geometry_msgs/PoseStamped -> PoseMeasurement (frame checked when ``expected_frame`` is given)."""
    check_frame(where, msg.header.frame_id, expected_frame)
    p, R = pose_from_msg(msg.pose, f"{where}.pose", tol)
    return PoseMeasurement(stamp_seconds(msg.header.stamp), p, R, msg.header.frame_id)


def fill_pose(pose: Any, p: ArrayLike, R: ArrayLike) -> None:
    """Set a geometry_msgs/Pose to position p and attitude R."""
    write_vec3(pose.position, p)
    q = quaternion_from_rotation(np.asarray(R, dtype=float))
    o = pose.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in q)


def pose_stamped_msg(node: MessageFactory, t: float, p: ArrayLike, R: ArrayLike, frame_id: str) -> Any:
    """PoseStamped at time t of position p and attitude R."""
    msg = node.message(POSE)()
    set_header(node, msg, t, frame_id)
    fill_pose(msg.pose, p, R)
    return msg


def odometry_msg(
    node: MessageFactory,
    t: float,
    state: QuadState,
    frame_id: str,
    child_frame_id: str,
) -> Any:
    """nav_msgs/Odometry of the first state of ``state`` (twist in the body frame, see module docstring)."""
    msg = node.message(ODOM)()
    set_header(node, msg, t, frame_id)
    msg.child_frame_id = child_frame_id
    R = state.R[0]
    fill_pose(msg.pose.pose, state.p[0], R)
    write_vec3(msg.twist.twist.linear, R.T @ state.v[0])
    write_vec3(msg.twist.twist.angular, state.w[0])
    return msg


def odometry_from_msg(
    msg: Any, *, expected_frame: str | None = None, where: str = "odom", tol: float = QUATERNION_TOL
) -> tuple[float, QuadState]:
    """nav_msgs/Odometry -> (t, QuadState with one run): v = R twist.linear, omega = twist.angular."""
    check_frame(where, msg.header.frame_id, expected_frame)
    p, R = pose_from_msg(msg.pose.pose, f"{where}.pose.pose", tol)
    v = R @ read_vec3(msg.twist.twist.linear)
    w = read_vec3(msg.twist.twist.angular)
    return stamp_seconds(msg.header.stamp), QuadState(p[None], v[None], R[None], w[None])


def transform_msg(
    node: MessageFactory, t: float, p: ArrayLike, R: ArrayLike, frame_id: str, child_frame_id: str
) -> Any:
    """tf2_msgs/TFMessage of one transform ``frame_id -> child_frame_id`` (the body's pose) at t,
    what tf2_ros's TransformBroadcaster sends on ``/tf`` (RViz's TF and RobotModel read it)."""
    tf = node.message(TF)()
    ts = node.message("geometry_msgs/msg/TransformStamped")()
    set_header(node, ts, t, frame_id)
    ts.child_frame_id = child_frame_id
    write_vec3(ts.transform.translation, p)
    q = quaternion_from_rotation(np.asarray(R, dtype=float))
    o = ts.transform.rotation
    o.x, o.y, o.z, o.w = (float(x) for x in q)
    tf.transforms = [ts]
    return tf
