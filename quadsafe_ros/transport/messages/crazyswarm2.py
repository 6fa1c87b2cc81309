"""Crazyswarm2's and motion_capture_tracking's messages: Status, NamedPoseArray, and the service requests.

- crazyflie_interfaces/Status: what ``crazyflie_server`` publishes on ``<name>/status``
  (``on_logging_status``: header stamped now, ``frame_id`` the vehicle's name,
  ``supervisor_info`` the firmware supervisor's bits, battery voltage in V);
- motion_capture_tracking_interfaces/NamedPoseArray on ``/poses``: every tracked body of a
  frame by name; one element's NaN orientation means "position only" (a single-marker body)
  and concerns that element alone (:func:`named_pose_measurement` picks one body);
- the requests of the server's ``arm``, ``land``, ``takeoff``, ``notify_setpoints_stop``
  (crazyflie_interfaces/srv) and ``emergency`` (std_srvs/srv/Empty) services, filled on the
  backend's request classes (``node.service_types``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport.messages.common import MessageFactory, check_frame, set_header, stamp_seconds
from quadsafe_ros.transport.messages.poses import PoseMeasurement, fill_pose, pose_from_msg

__all__ = [
    "ARM_SRV",
    "EMPTY_SRV",
    "LAND_SRV",
    "NAMED_POSE_ARRAY",
    "NOTIFY_SETPOINTS_STOP_SRV",
    "STATUS",
    "TAKEOFF_SRV",
    "duration_seconds",
    "fill_arm_request",
    "fill_land_request",
    "fill_notify_request",
    "named_pose_array_msg",
    "named_pose_measurement",
    "status_msg",
]

STATUS = "crazyflie_interfaces/msg/Status"
NAMED_POSE_ARRAY = "motion_capture_tracking_interfaces/msg/NamedPoseArray"
ARM_SRV = "crazyflie_interfaces/srv/Arm"
LAND_SRV = "crazyflie_interfaces/srv/Land"
TAKEOFF_SRV = "crazyflie_interfaces/srv/Takeoff"
NOTIFY_SETPOINTS_STOP_SRV = "crazyflie_interfaces/srv/NotifySetpointsStop"
EMPTY_SRV = "std_srvs/srv/Empty"
"""The server's ``emergency`` service type (crazyflie_server.cpp: ``std_srvs::srv::Empty``)."""


def status_msg(
    node: MessageFactory,
    t: float,
    name: str,
    supervisor_info: int,
    *,
    battery_voltage: float = 4.0,
    pm_state: int = 0,
) -> Any:
    """crazyflie_interfaces/Status stamped t, frame_id the vehicle's name (as the server fills it)."""
    if not 0 <= int(supervisor_info) <= 0xFFFF:
        raise ParameterError("status.supervisor_info", f"must fit uint16, got {supervisor_info}")
    msg = node.message(STATUS)()
    set_header(node, msg, t, name)
    msg.supervisor_info = int(supervisor_info)
    msg.battery_voltage = float(battery_voltage)
    msg.pm_state = int(pm_state)
    return msg


def named_pose_array_msg(
    node: MessageFactory, t: float, frame_id: str, bodies: Sequence[tuple[str, ArrayLike, ArrayLike]]
) -> Any:
    """NamedPoseArray stamped t in ``frame_id`` of ``(name, p, R)`` bodies (what motion_capture_tracking sends)."""
    msg = node.message(NAMED_POSE_ARRAY)()
    set_header(node, msg, t, frame_id)
    element = node.message("motion_capture_tracking_interfaces/msg/NamedPose")
    poses = []
    for name, p, R in bodies:
        named = element()
        named.name = str(name)
        fill_pose(named.pose, p, R)
        poses.append(named)
    msg.poses = poses
    return msg


def named_pose_measurement(
    msg: Any, body: str, *, expected_frame: str | None = None, tol: float = 1e-3, where: str = "/poses"
) -> PoseMeasurement | None:
    """The pose of ``body`` in a NamedPoseArray (None: not in this frame), refused naming the field when
    its frame is not ``expected_frame``, it is tracked as position only (NaN orientation), it appears
    twice, or its quaternion is not unit. Other bodies, NaN or not, are not looked at."""
    check_frame(where, str(msg.header.frame_id), expected_frame)
    found = [i for i, named in enumerate(msg.poses) if str(named.name) == body]
    if not found:
        return None
    if len(found) > 1:
        raise ParameterError(f"{where}.poses", f"body {body!r} appears {len(found)} times in one frame")
    i = found[0]
    pose = msg.poses[i].pose
    o = pose.orientation
    if any(math.isnan(float(c)) for c in (o.x, o.y, o.z, o.w)):
        raise ParameterError(
            f"{where}.poses[{i}].pose.orientation",
            f"is NaN: {body!r} is tracked as position only (single marker); the controller needs its attitude",
        )
    p, R = pose_from_msg(pose, f"{where}.poses[{i}].pose", tol)
    return PoseMeasurement(stamp_seconds(msg.header.stamp), p, R, str(msg.header.frame_id))


def duration_seconds(d: Any) -> float:
    """builtin_interfaces/Duration -> seconds."""
    return float(d.sec) + float(d.nanosec) * 1e-9


def _fill_duration(d: Any, seconds: float) -> None:
    if not (math.isfinite(seconds) and 0.0 <= seconds < 2**31):
        raise ParameterError("duration", f"must be a finite number of seconds >= 0, got {seconds}")
    ns = round(seconds * 1e9)
    d.sec, d.nanosec = ns // 1_000_000_000, ns % 1_000_000_000


def fill_arm_request(request: Any, arm: bool = True) -> Any:
    """crazyflie_interfaces/srv/Arm request: ``arm`` (true arms a Brushless)."""
    request.arm = bool(arm)
    return request


def fill_land_request(request: Any, height: float, duration: float, group_mask: int = 0) -> Any:
    """crazyflie_interfaces/srv/Land (or Takeoff) request: to ``height`` [m] over ``duration`` [s]."""
    h = float(height)
    if not math.isfinite(h):
        raise ParameterError("land.height", f"must be finite, got {height}")
    request.group_mask = int(group_mask)
    request.height = h
    _fill_duration(request.duration, float(duration))
    return request


def fill_notify_request(request: Any, remain_valid_ms: int, group_mask: int = 0) -> Any:
    """crazyflie_interfaces/srv/NotifySetpointsStop request."""
    ms = int(remain_valid_ms)
    if not 0 <= ms <= 0xFFFFFFFF:
        raise ParameterError("notify_setpoints_stop.remain_valid_millisecs", f"must fit uint32, got {ms}")
    request.group_mask = int(group_mask)
    request.remain_valid_millisecs = ms
    return request
