"""What every message family shares: type names, time stamps, vectors, headers, frames, third-party types.

Messages are built with ``node.message(type_name)()`` (a zero message of the running
backend, see :class:`MessageFactory`) and filled attribute by attribute; arrays are read
with ``numpy.asarray``, which accepts rclpy's ``array.array``/numpy fields and the DDS
backend's lists alike.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

import msg_defs
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.geometry.frames import QUATERNION_TOL
from quadsafe_ros.values import Array

__all__ = [
    "CLOCK",
    "FULL_STATE",
    "MARKER",
    "MARKER_ARRAY",
    "MOTOR_PWM",
    "ODOM",
    "PATH",
    "POINT",
    "POSE",
    "QUATERNION_TOL",
    "SAFE_TUBE",
    "THIRD_PARTY_MSG_DIR",
    "THRUST_TORQUE",
    "TRACKING_STATUS",
    "TRAJECTORY",
    "VECTOR3",
    "MessageFactory",
    "check_frame",
    "ensure_message_type",
    "read_vec3",
    "set_header",
    "stamp_seconds",
    "write_vec3",
]

POSE = "geometry_msgs/msg/PoseStamped"
ODOM = "nav_msgs/msg/Odometry"
PATH = "nav_msgs/msg/Path"
MARKER = "visualization_msgs/msg/Marker"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
POINT = "geometry_msgs/msg/Point"
CLOCK = "rosgraph_msgs/msg/Clock"
TF = "tf2_msgs/msg/TFMessage"
THRUST_TORQUE = "quadsafe_msgs/msg/ThrustTorque"
MOTOR_PWM = "quadsafe_msgs/msg/MotorPwm"
SAFE_TUBE = "quadsafe_msgs/msg/SafeTube"
TRAJECTORY = "quadsafe_msgs/msg/BezierTrajectory"
TRACKING_STATUS = "quadsafe_msgs/msg/TrackingStatus"
VECTOR3 = "geometry_msgs/msg/Vector3"
FULL_STATE = "crazyflie_interfaces/msg/FullState"
"""Crazyswarm2's full-state setpoint (a third-party type: msg_defs/third_party/crazyflie_interfaces)."""

THIRD_PARTY_MSG_DIR = Path(msg_defs.__file__).resolve().parent / "third_party"
"""``.msg`` definitions of third-party types the DDS backend must know (motion_capture_tracking)."""


class MessageFactory(Protocol):
    """What conversions need from a node: its message classes and time stamps."""

    def message(self, type_name: str) -> type: ...

    def time_msg(self, t: float) -> Any: ...


def stamp_seconds(stamp: Any) -> float:
    """builtin_interfaces/Time -> seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def read_vec3(msg: Any) -> Array:
    """(x, y, z) of a Point/Vector3 as a float array."""
    return np.array([msg.x, msg.y, msg.z], dtype=float)


def write_vec3(msg: Any, v: ArrayLike) -> None:
    """Set a Point/Vector3 to the 3 values of ``v``."""
    a = np.asarray(v, dtype=float).reshape(3)
    msg.x, msg.y, msg.z = float(a[0]), float(a[1]), float(a[2])


def set_header(node: MessageFactory, msg: Any, t: float, frame_id: str) -> None:
    """Stamp ``msg.header`` with time ``t`` and ``frame_id``."""
    msg.header.stamp = node.time_msg(t)
    msg.header.frame_id = frame_id


def check_frame(where: str, got: str, expected: str | None) -> None:
    """Refuse a header frame other than ``expected`` (no check when None)."""
    if expected is not None and got != expected:
        raise ParameterError(f"{where}.header.frame_id", f"is {got!r}, expected {expected!r} (ENU world frame)")


def ensure_message_type(node: MessageFactory, type_name: str) -> type:
    """``node.message(type_name)``, registering a third-party type from msg_defs/third_party if needed.

    On a Jazzy machine rclpy imports the real package (install it, e.g.
    ros-jazzy-motion-capture-tracking-interfaces). The DDS backend knows only Jazzy's
    standard types and quadsafe_msgs; a type defined under ``msg_defs/third_party/<pkg>/msg``
    is parsed from its ``.msg`` file into the backend's typestore on first use (the RIHS01
    hash then follows from the same definition as the real package's).
    """
    try:
        return node.message(type_name)
    except (QuadsafeError, ImportError, ModuleNotFoundError, AttributeError) as first:
        parts = type_name.strip("/").split("/")
        pkg, short = parts[0], parts[-1]
        folder = THIRD_PARTY_MSG_DIR / pkg / "msg"
        if not (folder / f"{short}.msg").is_file():
            raise QuadsafeError(f"message type {type_name!r} is not available: {first}") from None
        try:
            from rosbags.typesys import get_types_from_msg

            from quadsafe_ros.transport.messages.types import typestore
        except ImportError:  # a ROS machine without rosbags: the real package is the only source
            raise QuadsafeError(f"message type {type_name!r} is not available: {first}") from None

        store = typestore()
        defs: dict[str, Any] = {}
        for path in sorted(folder.glob("*.msg")):
            name = f"{pkg}/msg/{path.stem}"
            if name not in store.fielddefs:
                defs.update(get_types_from_msg(path.read_text(encoding="utf-8"), name))
        if defs:
            store.register(defs)
        return node.message(type_name)
