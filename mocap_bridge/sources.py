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
from quadsafe_ros.transport import Node, messages, qos

__all__ = [
    "NAMED_POSE_ARRAY",
    "Deliver",
    "NamedPoseArraySource",
    "PoseSource",
    "PoseStampedSource",
    "RawPose",
    "Reject",
]

NAMED_POSE_ARRAY = "motion_capture_tracking_interfaces/msg/NamedPoseArray"


@dataclass(frozen=True)
class RawPose:
    """One pose from a source: stamp t (s), body name, position (3,) and quaternion (x, y, z, w) in the
    source's world frame (converted to ENU by the bridge according to ``up_axis``)."""

    t: float
    body: str
    p: np.ndarray
    q: np.ndarray


Deliver = Callable[[RawPose], None]
Reject = Callable[[str, str], None]  # (reason, detail)


class PoseSource(Protocol):
    """Where poses come from; see the module docstring."""

    description: str

    def start(self, node: Node, deliver: Deliver, reject: Reject) -> None: ...

    def close(self) -> None: ...


def _raw(t: float, body: str, pose: Any) -> RawPose:
    o = pose.orientation
    return RawPose(
        t,
        body,
        np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float),
        np.array([o.x, o.y, o.z, o.w], dtype=float),
    )


class PoseStampedSource:
    """A PoseStamped topic that carries one body (vrpn_mocap: ``/vrpn_mocap/<body>/pose``)."""

    def __init__(self, topic: str, body: str) -> None:
        self.topic, self.body = topic, body
        self.description = f"PoseStamped relay of {topic}"

    def start(self, node: Node, deliver: Deliver, reject: Reject) -> None:
        def on_msg(msg: Any) -> None:
            deliver(_raw(messages.stamp_seconds(msg.header.stamp), self.body, msg.pose))

        node.create_subscription(messages.POSE, self.topic, on_msg, qos.SENSOR_DATA)

    def close(self) -> None:
        pass


class NamedPoseArraySource:
    """motion_capture_tracking's NamedPoseArray (every tracked body of a frame); picks ``body``."""

    def __init__(self, topic: str, body: str) -> None:
        self.topic, self.body = topic, body
        self.description = f"NamedPoseArray relay of {topic}, body {body!r}"

    def start(self, node: Node, deliver: Deliver, reject: Reject) -> None:
        messages.ensure_message_type(node, NAMED_POSE_ARRAY)

        def on_msg(msg: Any) -> None:
            t = messages.stamp_seconds(msg.header.stamp)
            poses = list(msg.poses)
            picked, rejected = select_body([named.name for named in poses], self.body, t)
            for i in picked:
                deliver(_raw(t, self.body, poses[i].pose))
            for r in rejected:
                reject(r.reason, r.detail)

        node.create_subscription(NAMED_POSE_ARRAY, self.topic, on_msg, qos.SENSOR_DATA)

    def close(self) -> None:
        pass
