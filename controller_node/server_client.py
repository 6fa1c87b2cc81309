"""The controller's Crazyswarm2 client-mode wiring (issue 13): poses from ``/poses``, the server link.

Everything judged here is judged by the transport's :class:`~quadsafe_ros.transport.crazyswarm2.ServerLink`
and the core's supervisor; this module only connects them to the controller:

- ``pose_source: named_pose_array``: motion_capture_tracking's ``poses_topic`` (default
  ``/poses``, NamedPoseArray, sensor-data QoS), the body named ``vehicle_name`` ('' = the
  namespace's last token); its pose goes through the controller's usual intake (a position-only
  body, a wrong frame or a non-unit quaternion is refused and counted; other bodies are ignored);
- ``server: crazyswarm2``: at go (the supervisor arms) the link writes the Lee parameters
  of the certified gains to ``server_node`` and calls ``arm``; no cmd_full_state goes out
  until both succeeded, and a failure (refused parameter, missing service, ``server_timeout_s``
  passed) fails safe with its reason (nothing was streamed, so nothing lands); a failsafe
  calls ``notify_setpoints_stop`` and ``land`` (the setpoint landing goes on until the stop is
  acknowledged), an emergency calls ``emergency``.
"""

from __future__ import annotations

from typing import Any, Protocol

from quadsafe_ros.control.supervisor import AIRBORNE, FlightMode, Supervisor
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.transport import Node, ParameterReader, default_child_frame, messages, qos
from quadsafe_ros.transport.crazyswarm2 import POSES_TOPIC, SERVER_NODE, ServerLink
from quadsafe_ros.transport.messages.crazyswarm2 import NAMED_POSE_ARRAY, named_pose_measurement

__all__ = ["ControllerServerClient", "subscribe_named_poses"]


class _Controller(Protocol):
    node: Node
    supervisor: Supervisor
    floor_z: float
    frame_id: str
    quat_tol: float
    pose_source: str
    intake: Any
    _last_state: QuadState | None

    def on_measurement(self, now: float, meas: messages.PoseMeasurement) -> None: ...


def subscribe_named_poses(owner: _Controller, topic: str, body: str) -> None:
    """``pose_source: named_pose_array``: the body's pose from motion_capture_tracking's NamedPoseArray."""
    messages.ensure_message_type(owner.node, NAMED_POSE_ARRAY)

    def on_poses(msg: Any) -> None:
        now = owner.node.now()
        try:
            meas = named_pose_measurement(msg, body, expected_frame=owner.frame_id, tol=owner.quat_tol, where=topic)
        except ParameterError as exc:
            owner.intake.malformed(now, str(exc))
            return
        if meas is not None:
            owner.on_measurement(now, meas)

    owner.node.create_subscription(NAMED_POSE_ARRAY, topic, on_poses, qos.SENSOR_DATA)


class ControllerServerClient:
    """The controller's ServerLink (module docstring); None from :meth:`declare` unless ``server`` is set."""

    def __init__(self, owner: _Controller, link: ServerLink) -> None:
        self.owner, self.link = owner, link

    @classmethod
    def declare(cls, owner: _Controller, param: ParameterReader, onboard: bool) -> ControllerServerClient | None:
        """Declare the client mode's parameters, subscribe /poses (pose_source named_pose_array) and make the link."""
        name: str = param(
            "vehicle_name", "", "the vehicle's name at the server and in /poses ('' = the namespace's last token)"
        )
        name = name or default_child_frame(owner.node.namespace)
        topic: str = param("poses_topic", POSES_TOPIC, "pose_source named_pose_array: the NamedPoseArray topic")
        if owner.pose_source == "named_pose_array":
            subscribe_named_poses(owner, topic, name)
        server: str = param(
            "server",
            "",
            "'crazyswarm2': fly through a running crazyflie_server (client mode); '' = none",
            choices=("", "crazyswarm2"),
        )
        node_name: str = param("server_node", SERVER_NODE, "client mode: the server node holding the parameters")
        timeout: float = param(
            "server_timeout_s", 2.0, "client mode: a server call unanswered this long fails [s]", exclusive_minimum=0.0
        )
        arm: bool = param("server_arm", True, "client mode: call arm after the parameters (Crazyflie 2.1 Brushless)")
        if not server:
            return None
        if not onboard:
            param._reject("server", "the client mode streams full-state setpoints: it needs mode:=onboard", "")
            return None
        link = ServerLink(owner.node, name, server_node=node_name, timeout_s=timeout, arm=arm)
        owner.node.logger.info(f"client mode: crazyflie_server {node_name} for {link.vehicle} (parameters, arm, land)")
        return cls(owner, link)

    def on_flight(self, mode: FlightMode, bounds: Any) -> str | None:
        """Each control step: start the link at go; its failure as a failsafe reason (None: fly on)."""
        if mode in AIRBORNE:
            self.link.start(bounds)
        if self.link.failed:
            return f"crazyflie_server: {self.link.reason}"
        return None

    def allows_setpoint(self) -> bool:
        return self.link.streaming

    def on_failsafe(self) -> None:
        s = self.owner._last_state
        z = float(s.p[0, 2]) if s is not None and bool(abs(float(s.p[0, 2])) < 1e6) else self.owner.floor_z
        self.link.failsafe(z, self.owner.floor_z, self.owner.supervisor.config.failsafe_descent_s)

    def on_emergency(self) -> None:
        self.link.emergency()
