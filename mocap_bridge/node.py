"""mocap_bridge: motion capture in, the sim_node's output contract out.

Publishes exactly what sim_node publishes, so one launch argument swaps them:
``pose`` (geometry_msgs/PoseStamped) and ``odom`` (nav_msgs/Odometry, velocity and body
rates from the VelocityEstimator: a constant-velocity Kalman filter on position and a
low-pass on rotation increments, about 30 ms to 63 % of a velocity step at 100 Hz, see
velocity_estimator.py), ENU, ``frame_id`` ``world``, child frame the body's name, both
written reliable keep-last 10 (any reader matches).

Sources (``source``), each a :class:`PoseSource` delivering :class:`RawPose` samples:

- ``named_pose_array``: a relay of motion_capture_tracking's ``/poses``
  (motion_capture_tracking_interfaces/NamedPoseArray, sensor-data QoS); the body is picked
  by ``body_name``;
- ``pose_stamped``: a relay of a PoseStamped topic such as vrpn_mocap's
  ``/vrpn_mocap/<body>/pose``;
- ``natnet``: Motive's NatNet stream received directly (mocap_bridge/natnet_source.py).

The seam: a source is a class with the two methods of :class:`PoseSource`, registered
in :data:`SOURCES`. ``start`` receives the node (for its
subscriptions and timers: a socket source polls non-blocking from a node timer, so every
callback runs in the node's thread) and ``deliver``/``reject`` callbacks.

Rejected and counted (``counts``; logged, and summarised every ``stats_period_s``):
frames without the body (``untracked``), poses of other bodies (``other_body``), NaN/Inf
(``non_finite``), non-unit quaternions (``non_unit_quaternion``), out-of-order or repeated
stamps (``out_of_order``), and jumps faster than ``max_speed`` (``teleport``; after
``reacquire_after_s`` without an accepted pose the next one is accepted as a re-acquired
track and the filter restarts). None of them reaches the controller.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from quadsafe_ros.control.velocity_estimator import VelocityEstimator, VelocityEstimatorConfig
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.frames import mocap_to_enu
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.transport import Node, ParameterReader, default_child_frame, messages, qos, run_node

__all__ = ["SOURCES", "MocapBridge", "NamedPoseArraySource", "PoseSource", "PoseStampedSource", "RawPose", "main"]

NAMED_POSE_ARRAY = "motion_capture_tracking_interfaces/msg/NamedPoseArray"
REJECT_REASONS = ("untracked", "other_body", "non_finite", "non_unit_quaternion", "out_of_order", "teleport")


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
    return RawPose(t, body, np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float),
                   np.array([o.x, o.y, o.z, o.w], dtype=float))  # fmt: skip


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
            found = False
            for named in msg.poses:
                if named.name == self.body:
                    found = True
                    deliver(_raw(t, self.body, named.pose))
                else:
                    reject("other_body", f"pose of {named.name!r}")
            if not found:
                reject("untracked", f"frame at {t:.6f} s has no pose of {self.body!r}")

        node.create_subscription(NAMED_POSE_ARRAY, self.topic, on_msg, qos.SENSOR_DATA)

    def close(self) -> None:
        pass


def _natnet_source(topic: str, body: str) -> PoseSource:
    # Imported on demand: the NatNet parser and sockets are only needed for that source.
    from mocap_bridge.natnet_source import NatNetSource

    return NatNetSource(topic, body)


SOURCES: dict[str, tuple[Callable[[str, str], PoseSource], str]] = {
    "named_pose_array": (NamedPoseArraySource, "/poses"),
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
        child: str = param("child_frame_id", "", "body frame of the output ('' = body_name)")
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
        est = VelocityEstimatorConfig(
            position_noise=param("estimator_position_noise", 1e-3, "mocap position noise std [m]", exclusive_minimum=0.0),
            accel_noise=param("estimator_accel_noise", 0.5, "white-acceleration density [m/s^2/sqrt(Hz)]", exclusive_minimum=0.0),
            rate_time_constant=param("estimator_rate_time_constant", 0.02, "body-rate low-pass [s]", exclusive_minimum=0.0),
        )  # fmt: skip
        self.body = body or default_child_frame(node.namespace)
        self.child_frame_id = child or self.body
        if source is None:
            factory, default_topic = SOURCES[kind]
            source = factory(topic or default_topic.format(body=self.body), self.body)
        self.source = source
        self.estimator = VelocityEstimator(est)
        self.counts = {"accepted": 0, **dict.fromkeys(REJECT_REASONS, 0)}
        self._last: tuple[float, np.ndarray] | None = None
        self._reported: dict[str, int] = {}
        self._last_log: dict[str, float] = {}
        self.pub_pose = node.create_publisher(messages.POSE, "pose", qos.DEFAULT)
        self.pub_odom = node.create_publisher(messages.ODOM, "odom", qos.DEFAULT)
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
        if not (np.all(np.isfinite(raw.p)) and np.all(np.isfinite(raw.q)) and np.isfinite(t)):
            self.reject("non_finite", f"NaN/Inf in the pose of {raw.body!r} at {t}")
            return
        try:
            p, R = mocap_to_enu(raw.p, raw.q, self.up_axis, tol=self.quat_tol)
        except ParameterError as exc:
            self.reject("non_unit_quaternion", str(exc))
            return
        if self._last is not None:
            t_last, p_last = self._last
            dt = t - t_last
            if dt <= 0.0:
                self.reject("out_of_order", f"stamp {t:.6f} s is not after {t_last:.6f} s")
                return
            speed = float(np.linalg.norm(p - p_last)) / dt
            if speed > self.max_speed:
                if dt <= self.reacquire_after:
                    self.reject(
                        "teleport", f"{speed:.2f} m/s over {dt * 1e3:.1f} ms > max_speed {self.max_speed:g} m/s"
                    )
                    return
                self.node.logger.warning(
                    f"track re-acquired after {dt:.3f} s at {np.round(p, 3).tolist()}: filter restarted"
                )
                self.estimator.reset()
        self._last = (t, p)
        self.counts["accepted"] += 1
        e = self.estimator.update(t, p, R)
        self.pub_pose.publish(messages.pose_stamped_msg(self.node, t, p, R, self.frame_id))
        state = QuadState(e.p[None], e.v[None], e.R[None], e.w[None])
        self.pub_odom.publish(messages.odometry_msg(self.node, t, state, self.frame_id, self.child_frame_id))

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
