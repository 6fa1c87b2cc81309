"""Wiring of the operator's commands and the heartbeats onto a node (issue 12); no judgement here.

- :class:`OperatorInbox`: subscribes ``<ns>/operator`` and the global ``/all/operator``
  (quadsafe_msgs/OperatorCommand, :data:`OPERATOR_QOS`) and offers ``<ns>/go``,
  ``<ns>/abort``, ``<ns>/emergency`` (std_srvs/srv/Trigger, on both backends; one that cannot
  be offered is logged and left out of ``services``, the topics carry the same commands;
  ``service_prefix`` renames them, e.g. ``quadsafe_go`` beside Crazyswarm2's server). Each
  command reaches ``handle`` once: a nonce already seen on a topic is ignored (a
  duplicated or replayed delivery), an unknown command is logged and refused.
  ``all/`` follows Crazyswarm2 (its crazyflie_server takes ``all/cmd_full_state`` and
  ``all/<service>`` for every vehicle): here ``all/`` is a topic only, since several
  controllers cannot each serve one ROS service name.
- :class:`HeartbeatPublisher`: ``<ns>/heartbeat`` (quadsafe_msgs/Heartbeat,
  :data:`HEARTBEAT_QOS`) at :data:`~quadsafe_ros.control.liveness.HEARTBEAT_RATE_HZ` on a
  steady timer, so that it keeps coming while ``/clock`` stands still.
- :func:`watch_heartbeats`: calls back with the steady receipt time of each heartbeat of
  one role (the receiver's clock, never the sender's stamp); :class:`PeerWatch` feeds them
  to a :class:`~quadsafe_ros.control.liveness.SilenceWatch` checked on a steady timer and
  calls back on each change (silent / heard again).

QoS, chosen deliberately: operator commands are reliable (a lost go or emergency would
be silent), volatile (a controller that starts later must never act on an old go) and
keep-last 10; heartbeats are reliable (a reliable writer serves best-effort readers too)
and keep-last 1 (only the newest matters).
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable
from typing import Any

from quadsafe_ros.control.liveness import HEARTBEAT_RATE_HZ, SilenceWatch
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport.interface import Node, Subscription
from quadsafe_ros.transport.messages.operator import (
    HEARTBEAT,
    OPERATOR_COMMAND,
    OperatorRequest,
    heartbeat_msg,
    operator_command_from_msg,
)
from quadsafe_ros.transport.qos import QosProfile

__all__ = [
    "ALL_OPERATOR_TOPIC",
    "HEARTBEAT_QOS",
    "HEARTBEAT_TOPIC",
    "OPERATOR_QOS",
    "OPERATOR_SERVICES",
    "OPERATOR_TOPIC",
    "HeartbeatPublisher",
    "OperatorInbox",
    "PeerWatch",
    "watch_heartbeats",
]

OPERATOR_TOPIC = "operator"
ALL_OPERATOR_TOPIC = "/all/operator"
HEARTBEAT_TOPIC = "heartbeat"
OPERATOR_SERVICES = ("go", "abort", "emergency")
OPERATOR_QOS = QosProfile("reliable", "volatile", 10)
HEARTBEAT_QOS = QosProfile("reliable", "volatile", 1)
SEEN_NONCES = 1024  # nonces remembered for the duplicate check


class OperatorInbox:
    """The operator's commands for one controller: topics and Trigger services (both backends)."""

    def __init__(
        self, node: Node, handle: Callable[[OperatorRequest], tuple[bool, str]], service_prefix: str = ""
    ) -> None:
        """``service_prefix`` goes before each service name (the Crazyswarm2 client mode's ``quadsafe_``:
        the server offers ``<name>/emergency`` itself)."""
        self.node = node
        self._handle = handle
        self._seen: collections.deque[int] = collections.deque(maxlen=SEEN_NONCES)
        self.counts = {"commands": 0, "duplicates": 0, "refused": 0}
        node.create_subscription(OPERATOR_COMMAND, OPERATOR_TOPIC, self._on_msg, OPERATOR_QOS)
        node.create_subscription(OPERATOR_COMMAND, ALL_OPERATOR_TOPIC, self._on_msg, OPERATOR_QOS)
        self.services = [
            f"{service_prefix}{name}"
            for name in OPERATOR_SERVICES
            if node.create_trigger_service(f"{service_prefix}{name}", lambda name=name: self._on_service(name))  # type: ignore[misc]
        ]
        self._service_prefix = service_prefix

    def _on_msg(self, msg: Any) -> None:
        try:
            req = operator_command_from_msg(msg)
        except ParameterError as exc:
            self.counts["refused"] += 1
            self.node.logger.error(f"refused an operator command: {exc}")
            return
        if req.nonce in self._seen:
            self.counts["duplicates"] += 1
            return
        self._seen.append(req.nonce)
        self._dispatch(req)

    def _on_service(self, name: str) -> tuple[bool, str]:
        service = f"{self.node.namespace.rstrip('/')}/{self._service_prefix}{name}"  # as the caller named it
        return self._dispatch(OperatorRequest(name, 0, f"service {service}"))

    def _dispatch(self, req: OperatorRequest) -> tuple[bool, str]:
        self.counts["commands"] += 1
        ok, text = self._handle(req)
        line = f"operator {req.command} from {req.sender or '?'} (nonce {req.nonce}): {text}"
        # One severity per call site: rclpy's logger refuses a call site whose severity changes.
        if ok:
            self.node.logger.info(line)
        else:
            self.node.logger.warning(line)
        return ok, text


class HeartbeatPublisher:
    """``heartbeat`` at ``rate_hz`` on a steady timer, with the node's role and ``state()``."""

    def __init__(self, node: Node, role: str, state: Callable[[], int], rate_hz: float = HEARTBEAT_RATE_HZ) -> None:
        self.node = node
        self.role = role
        self._state = state
        self.sequence = 0
        self.pub = node.create_publisher(HEARTBEAT, HEARTBEAT_TOPIC, HEARTBEAT_QOS)
        self.timer = node.create_steady_timer(1.0 / rate_hz, self.beat)

    def beat(self) -> None:
        msg = heartbeat_msg(
            self.node,
            max(self.node.now(), 0.0),
            role=self.role,
            node_name=self.node.fully_qualified_name,
            state=self._state(),
            sequence=self.sequence,
        )
        self.pub.publish(msg)
        self.sequence += 1


def watch_heartbeats(node: Node, role: str, on_beat: Callable[[float], None]) -> Subscription:
    """Call ``on_beat(time.monotonic())`` for each heartbeat from a node in ``role``."""

    def receive(msg: Any) -> None:
        if str(msg.role) == role:
            on_beat(time.monotonic())

    return node.create_subscription(HEARTBEAT, HEARTBEAT_TOPIC, receive, HEARTBEAT_QOS.with_depth(10))


class PeerWatch:
    """One peer role's heartbeats against ``timeout_s`` of wall time; ``on_change(alive, silent_s)`` on each change."""

    def __init__(
        self,
        node: Node,
        role: str,
        timeout_s: float,
        on_change: Callable[[bool, float], None],
        period_s: float = 1.0 / HEARTBEAT_RATE_HZ,
    ) -> None:
        self.watch = SilenceWatch(timeout_s)
        self._on_change = on_change
        watch_heartbeats(node, role, self.watch.heard)
        self.timer = node.create_steady_timer(period_s, self.check)

    def check(self) -> None:
        now = time.monotonic()
        alive = self.watch.changed(now)
        if alive is not None:
            self._on_change(alive, self.watch.silent_for(now))
