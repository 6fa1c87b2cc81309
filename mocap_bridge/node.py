"""mocap_bridge: motion capture in, the sim_node's output contract out.

Publishes what sim_node publishes, so one launch argument swaps them (``/tf`` under a child
frame of its own, ``<body>_mocap`` by default, since Crazyswarm2's server broadcasts ``<body>``):
``pose`` (geometry_msgs/PoseStamped) and ``odom`` (nav_msgs/Odometry, velocity and body
rates from the VelocityEstimator: a constant-velocity Kalman filter on position and a
low-pass on rotation increments, about 30 ms to 63 % of a velocity step at 100 Hz, see
velocity_estimator.py), ENU, ``frame_id`` ``world``, child frame the body's name, both
written reliable keep-last 10 (any reader matches).

Sources (``source``), each a :class:`PoseSource` delivering :class:`RawPose` samples:

- ``named_pose_array`` (``named_pose_array_v2`` for newer releases' NamedPoseArrayV2): a relay of motion_capture_tracking's ``/poses``
  (motion_capture_tracking_interfaces/NamedPoseArray, sensor-data QoS); the body is picked
  by ``body_name``;
- ``pose_stamped``: a relay of a PoseStamped topic such as vrpn_mocap's
  ``/vrpn_mocap/<body>/pose``;
- ``natnet``: Motive's NatNet stream received directly (mocap_bridge/natnet_source.py).

The seam: a source is a class with the two methods of :class:`PoseSource`
(mocap_bridge/sources.py, the contract every source and this node import), registered
in :data:`SOURCES`. ``start`` receives the node (for its subscriptions and timers: a
socket source polls non-blocking from a node timer, so every callback runs in the node's
thread) and ``deliver``/``reject`` callbacks.

Frames: a source's poses are in the frame their messages name (motion_capture_tracking
says ``mocap`` or ``world``): ``source_frame_id`` ('' = the first pose's) is the only one
accepted, and ``world_from_source_translation``/``_rotation`` place it in ``frame_id``.

Rejected and counted (``counts``; logged, and summarised every ``stats_period_s``), by the
core's :class:`~quadsafe_ros.control.pose_filter.PoseFilter` which this node wires:
frames without the body (``untracked``), poses of other bodies (``other_body``), poses in
another frame (``wrong_frame``), a body seen as a single marker (``position_only``: a NaN
orientation; the frame's other bodies are unaffected), NaN/Inf
(``non_finite``), non-unit quaternions (``non_unit_quaternion``), out-of-order or repeated
stamps (``out_of_order``), and jumps faster than ``max_speed`` (``teleport``; after
``reacquire_after_s`` without an accepted pose the next one is accepted as a re-acquired
track and the velocity estimator restarts). None of them reaches the controller.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np

from mocap_bridge.sources import (
    NAMED_POSE_ARRAY,
    NAMED_POSE_ARRAY_V2,
    NamedPoseArraySource,
    PoseSource,
    PoseStampedSource,
    RawPose,
)
from quadsafe_ros.control.pose_filter import REJECT_REASONS, PoseFilter, PoseFilterParams, RejectedPose
from quadsafe_ros.control.velocity_estimator import VelocityEstimator
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.transport import Node, ParameterReader, default_child_frame, messages, qos, run_node
from quadsafe_ros.transport.shared_parameters import declare_velocity_estimator

__all__ = [
    "NAMED_POSE_ARRAY",
    "REJECT_REASONS",
    "SOURCES",
    "MocapBridge",
    "NamedPoseArraySource",
    "PoseSource",
    "PoseStampedSource",
    "RawPose",
    "main",
]


def _natnet_source(topic: str, body: str) -> PoseSource:
    # Imported on demand: the NatNet parser and sockets are only needed for that source.
    from mocap_bridge.natnet_source import NatNetSource

    return NatNetSource(topic, body)


SOURCES: dict[str, tuple[Callable[[str, str], PoseSource], str]] = {
    "named_pose_array": (NamedPoseArraySource, "/poses"),
    "named_pose_array_v2": (lambda topic, body: NamedPoseArraySource(topic, body, NAMED_POSE_ARRAY_V2), "/poses"),
    "pose_stamped": (PoseStampedSource, "/vrpn_mocap/{body}/pose"),
    "natnet": (_natnet_source, ""),
}
"""source name -> (factory(topic, body), default topic). ``natnet`` (OptiTrack Motive directly,
mocap_bridge/natnet_source.py) declares its own ``natnet_*`` parameters when selected."""


class MocapBridge:
    """Validates mocap poses, estimates velocity, publishes pose and odom."""

    def __init__(self, node: Node, source: PoseSource | None = None) -> None:
        self.node = node
        param = ParameterReader(node)
        self.params = param
        kind: str = param("source", "named_pose_array", f"one of {sorted(SOURCES)}", choices=tuple(SOURCES))
        topic: str = param("topic", "", "source topic ('' = the source's default)")
        body: str = param("body_name", "", "rigid body name ('' = the namespace's last token)")
        self.frame_id: str = param("frame_id", "world", "world frame (ENU) of the output")
        source_frame: str = param(
            "source_frame_id",
            "",
            "frame_id the source's poses must carry ('' = the first pose's, then only that one)",
        )
        offset: list[float] = param(
            "world_from_source_translation", [0.0, 0.0, 0.0], "world <- source translation [m]", length=3
        )
        rotation: list[float] = param(
            "world_from_source_rotation", [0.0, 0.0, 0.0, 1.0], "world <- source rotation (x, y, z, w)", length=4
        )
        child: str = param("child_frame_id", "", "body frame of the output ('' = body_name)")
        tf_child: str = param(
            "tf_child_frame_id",
            "",
            "child frame of the /tf it broadcasts ('' = <body>_mocap: Crazyswarm2's server broadcasts <body>)",
        )
        publish_tf: bool = param("publish_tf", True, "broadcast the accepted pose on /tf")
        self.up_axis: str = param(
            "up_axis", "z_up", "the source's world: 'z_up' (ENU) or 'y_up' (Motive's default)", choices=("z_up", "y_up")
        )
        self.max_speed: float = param(
            "max_speed", 5.0, "faster apparent motion is a teleport [m/s]", exclusive_minimum=0.0
        )
        self.reacquire_after: float = param(
            "reacquire_after_s", 0.5, "accept a new track after this long without poses [s]", exclusive_minimum=0.0
        )
        self.stamp_source: str = param(
            "stamp_source",
            "message",
            "'message' (the source's stamp) or 'receipt' (this node's clock)",
            choices=("message", "receipt"),
        )
        self.quat_tol: float = param(
            "quaternion_tolerance",
            messages.QUATERNION_TOL,
            "| ||q|| - 1 | above this is rejected",
            exclusive_minimum=0.0,
        )
        stats_period: float = param(
            "stats_period_s", 5.0, "period of the rejection summary log [s]", exclusive_minimum=0.0
        )
        est = declare_velocity_estimator(param)
        self.body = body or default_child_frame(node.namespace)
        self.child_frame_id = child or self.body
        if source is None:
            factory, default_topic = SOURCES[kind]
            source = factory(topic or default_topic.format(body=self.body), self.body)
        self.source = source
        self.estimator = VelocityEstimator(est)
        self.filter = PoseFilter(
            PoseFilterParams(
                max_speed=self.max_speed,
                reacquire_after=self.reacquire_after,
                quaternion_tol=self.quat_tol,
                up_axis=self.up_axis,
                source_frame=source_frame,
                world_from_source_translation=(offset[0], offset[1], offset[2]),
                world_from_source_rotation=(rotation[0], rotation[1], rotation[2], rotation[3]),
            )
        )
        self.counts = {"accepted": 0, **dict.fromkeys(REJECT_REASONS, 0)}
        self._reported: dict[str, int] = {}
        self._last_log: dict[str, float] = {}
        self.pub_pose = node.create_publisher(messages.POSE, "pose", qos.DEFAULT)
        self.pub_odom = node.create_publisher(messages.ODOM, "odom", qos.DEFAULT)
        self.tf_child_frame_id = tf_child or f"{self.body}_mocap"
        self.pub_tf = node.create_publisher(messages.TF, "/tf", qos.TF) if publish_tf else None
        source.start(node, self.on_raw, self.reject)
        node.create_timer(stats_period, self.log_stats)
        node.logger.info(f"mocap bridge up: {source.description} -> pose, odom (up axis {self.up_axis})")

    def reject(self, reason: str, detail: str) -> None:
        """Count a rejected sample; log it, at most once per second per reason (the periodic
        summary gives the totals), so a persistent fault at 100 Hz does not flood the log."""
        self.counts[reason] = self.counts.get(reason, 0) + 1
        if reason == "other_body":
            return  # normal for a multi-body frame: counted, not logged
        now = time.monotonic()
        if now - self._last_log.get(reason, -math.inf) >= 1.0:
            self._last_log[reason] = now
            self.node.logger.warning(f"rejected pose ({reason}): {detail}")

    def on_raw(self, raw: RawPose) -> None:
        t = self.node.now() if self.stamp_source == "receipt" else raw.t
        known = self.filter.frame
        verdict = self.filter.judge(t, raw.p, raw.q, raw.body, raw.frame)
        if not known and self.filter.frame:
            self.node.logger.info(
                f"poses arrive in frame {self.filter.frame!r}; published in {self.frame_id!r} "
                "(world <- source by world_from_source_translation/rotation)"
            )
        if isinstance(verdict, RejectedPose):
            self.reject(verdict.reason, verdict.detail)
            return
        p, R = verdict.p, verdict.R
        if verdict.reacquired_after is not None:
            self.node.logger.warning(
                f"track re-acquired after {verdict.reacquired_after:.3f} s at {np.round(p, 3).tolist()}: "
                "filter restarted"
            )
            self.estimator.reset()
        self.counts["accepted"] += 1
        e = self.estimator.update(t, p, R)
        self.pub_pose.publish(messages.pose_stamped_msg(self.node, t, p, R, self.frame_id))
        state = QuadState(e.p[None], e.v[None], e.R[None], e.w[None])
        self.pub_odom.publish(messages.odometry_msg(self.node, t, state, self.frame_id, self.child_frame_id))
        if self.pub_tf is not None:
            self.pub_tf.publish(messages.transform_msg(self.node, t, p, R, self.frame_id, self.tf_child_frame_id))

    def log_stats(self) -> None:
        if self.counts != self._reported:
            rejected = {k: v for k, v in self.counts.items() if k != "accepted" and v}
            self.node.logger.info(f"mocap: {self.counts['accepted']} poses accepted, rejected {rejected or 'none'}")
            self._reported = dict(self.counts)


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run quadsafe_ros mocap_bridge [--ros-args ...]`` / ``quadsafe node mocap_bridge``."""
    return run_node("mocap_bridge", MocapBridge, argv, on_exit=lambda bridge: bridge.source.close())


if __name__ == "__main__":
    sys.exit(main())
