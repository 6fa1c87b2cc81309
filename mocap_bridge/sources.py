"""The mocap bridge's source contract, and the two relay sources.

A source is a class with the two methods of :class:`PoseSource`. ``start`` receives the
node (for its subscriptions and timers: a socket source polls non-blocking from a node
timer, so every callback runs in the node's thread) and the bridge's ``deliver`` /
``reject`` callbacks; it hands every pose of its body to ``deliver`` as a
:class:`RawPose` in the source's world frame, and what it cannot hand over to ``reject``
(reason, detail). The bridge (mocap_bridge/node.py) judges each pose with the core's
:class:`~quadsafe_ros.control.pose_filter.PoseFilter` and publishes the accepted ones.

- :class:`NamedPoseArraySource`: motion_capture_tracking's ``/poses``
  (motion_capture_tracking_interfaces/NamedPoseArray, sensor-data QoS); the body is
  picked by name (:func:`~quadsafe_ros.control.pose_filter.select_body`);
- :class:`PoseStampedSource`: a PoseStamped topic such as vrpn_mocap's
  ``/vrpn_mocap/<body>/pose``;
- the NatNet source (OptiTrack Motive directly) is mocap_bridge/natnet_source.py.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from quadsafe_ros.control.pose_filter import select_body
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport import Node, messages, qos

__all__ = [
    "NAMED_POSE_ARRAY",
    "NAMED_POSE_ARRAY_TYPES",
    "NAMED_POSE_ARRAY_V2",
    "Deliver",
    "NamedPoseArraySource",
    "PoseSource",
    "PoseStampedSource",
    "RawPose",
    "Reject",
]

NAMED_POSE_ARRAY = "motion_capture_tracking_interfaces/msg/NamedPoseArray"
NAMED_POSE_ARRAY_V2 = "motion_capture_tracking_interfaces/msg/NamedPoseArrayV2"
NAMED_POSE_ARRAY_TYPES = (NAMED_POSE_ARRAY, NAMED_POSE_ARRAY_V2)


@dataclass(frozen=True)
class RawPose:
    """One pose from a source: stamp t (s), body name, position (3,) and quaternion (x, y, z, w) in the
    source's world frame (converted to ENU by the bridge according to ``up_axis``)."""

    t: float
    body: str
    p: np.ndarray
    q: np.ndarray
    frame: str | None = None  # the frame_id the source gave it (None: the source has none, as NatNet)


Deliver = Callable[[RawPose], None]
Reject = Callable[[str, str], None]  # (reason, detail)


class PoseSource(Protocol):
    """Where poses come from; see the module docstring."""

    description: str

    def start(self, node: Node, deliver: Deliver, reject: Reject) -> None: ...

    def close(self) -> None: ...


def _raw(t: float, body: str, pose: Any, frame: str | None) -> RawPose:
    o = pose.orientation
    return RawPose(
        t,
        body,
        np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float),
        np.array([o.x, o.y, o.z, o.w], dtype=float),
        frame,
    )


class PoseStampedSource:
    """A PoseStamped topic that carries one body (vrpn_mocap: ``/vrpn_mocap/<body>/pose``)."""

    def __init__(self, topic: str, body: str) -> None:
        self.topic, self.body = topic, body
        self.description = f"PoseStamped relay of {topic}"

    def start(self, node: Node, deliver: Deliver, reject: Reject) -> None:
        def on_msg(msg: Any) -> None:
            deliver(_raw(messages.stamp_seconds(msg.header.stamp), self.body, msg.pose, msg.header.frame_id))

        node.create_subscription(messages.POSE, self.topic, on_msg, qos.SENSOR_DATA)

    def close(self) -> None:
        pass


class NamedPoseArraySource:
    """motion_capture_tracking's NamedPoseArray (every tracked body of a frame); picks ``body``.

    ``type_name`` is :data:`NAMED_POSE_ARRAY` or the newer releases' :data:`NAMED_POSE_ARRAY_V2`
    (the same frame plus the vendor's timestamp and latencies). A NaN in another body's pose
    (motion_capture_tracking's "position only" for a single-marker body) never costs this
    body its pose: the transport hands these types over with their NaNs
    (guards.NAN_CARRIES_MEANING) and only ``body``'s element is judged.
    """

    def __init__(self, topic: str, body: str, type_name: str = NAMED_POSE_ARRAY) -> None:
        if type_name not in NAMED_POSE_ARRAY_TYPES:
            raise ParameterError(
                "named_pose_array_type", f"must be one of {list(NAMED_POSE_ARRAY_TYPES)}, got {type_name!r}"
            )
        self.topic, self.body, self.type_name = topic, body, type_name
        self.description = f"{type_name.rsplit('/', 1)[-1]} relay of {topic}, body {body!r}"

    def start(self, node: Node, deliver: Deliver, reject: Reject) -> None:
        messages.ensure_message_type(node, self.type_name)

        def on_msg(msg: Any) -> None:
            t = messages.stamp_seconds(msg.header.stamp)
            poses = list(msg.poses)
            picked, rejected = select_body([named.name for named in poses], self.body, t)
            for i in picked:
                deliver(_raw(t, self.body, poses[i].pose, msg.header.frame_id))
            for r in rejected:
                reject(r.reason, r.detail)

        node.create_subscription(self.type_name, self.topic, on_msg, qos.SENSOR_DATA)

    def close(self) -> None:
        pass
