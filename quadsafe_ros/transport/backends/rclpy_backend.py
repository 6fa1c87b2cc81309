"""rclpy backend: a thin adapter from interface.Node onto the real rclpy API (ROS 2 Jazzy).

Every rclpy call here follows rclpy's Jazzy sources/documentation:

- ``rclpy.init(*, args=None, context=None, domain_id=None, signal_handler_options=None)``
  (installs SIGINT/SIGTERM handlers), ``rclpy.ok()``, ``rclpy.try_shutdown()``;
- ``rclpy.node.Node(node_name, *, context=None, cli_args=None, namespace=None, ...)``;
  rclpy's TimeSource declares ``use_sim_time`` itself and follows /clock;
- ``Node.declare_parameter(name, value=None, descriptor=None, ignore_override=False)
  -> Parameter`` with ``rcl_interfaces.msg.ParameterDescriptor(description=...)``;
- ``Node.create_publisher(msg_type, topic, qos_profile, *, ...)``,
  ``Node.create_subscription(msg_type, topic, callback, qos_profile, *, ...)``,
  ``Node.create_timer(timer_period_sec, callback, callback_group=None, clock=None,
  autostart=True)``, ``Node.count_publishers(topic_name)``,
  ``Node.resolve_topic_name(topic, *, only_expand=False)``, ``Node.destroy_node()``;
- ``rclpy.qos.QoSProfile(history=, depth=, reliability=, durability=)`` with
  HistoryPolicy / ReliabilityPolicy / DurabilityPolicy;
- ``Publisher.publish(msg)``, ``Publisher.get_subscription_count()``,
  ``Publisher.wait_for_all_acked(timeout=Duration(seconds=-1)) -> bool``;
- ``rclpy.spin(node, executor=None)``, ``rclpy.spin_once(node, *, executor=None,
  timeout_sec=None)``; Ctrl-C / SIGTERM surface as KeyboardInterrupt or
  ``rclpy.executors.ExternalShutdownException``;
- ``node.get_clock().now()`` -> rclpy.time.Time (``.nanoseconds``, ``.to_msg()``);
- ``rosidl_runtime_py.utilities.get_message('pkg/msg/Name')`` for message classes.

This module must import without ROS (CI has no rclpy): rclpy is imported inside the
functions that need it. Parameter typing, the unknown-parameter check and the
NaN guards reuse the shared code so both backends behave the same.
"""

from __future__ import annotations

import math
import signal
import threading
from collections.abc import Callable, Sequence
from typing import Any

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.transport.clock import seconds_to_stamp
from quadsafe_ros.transport.guards import (
    DropLog,
    guarded_subscription_callback,
    guarded_timer_callback,
    refuse_non_finite,
)
from quadsafe_ros.transport.messages.types import normalize_type_name
from quadsafe_ros.transport.params import parse_ros_args
from quadsafe_ros.transport.qos import QosProfile

__all__ = ["RclpyNode", "to_rclpy_qos"]

_live_nodes = 0


def to_rclpy_qos(profile: QosProfile) -> Any:
    """Our profile as an rclpy.qos.QoSProfile (keep-last, reliability, durability)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=profile.depth,
        reliability=ReliabilityPolicy.RELIABLE if profile.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if profile.durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


class _RclpyPublisher:
    def __init__(self, owner: RclpyNode, msg_type: type, topic: str, qos: QosProfile) -> None:
        self._owner = owner
        self._msg_type = msg_type
        self._pub = owner._node.create_publisher(msg_type, topic, to_rclpy_qos(qos))
        self.topic = owner._node.resolve_topic_name(topic)

    def publish(self, msg: Any) -> bool:
        if not isinstance(msg, self._msg_type):
            raise QuadsafeError(
                f"publish on {self.topic}: expected {self._msg_type.__name__}, got {type(msg).__name__}"
            )
        if not refuse_non_finite(self.topic, msg, self._owner.logger):
            return False
        self._pub.publish(msg)
        return True

    def get_subscription_count(self) -> int:
        return int(self._pub.get_subscription_count())

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        from rclpy.duration import Duration

        return bool(self._pub.wait_for_all_acked(timeout=Duration(seconds=max(0.0, timeout_s))))


class _RclpySubscription:
    def __init__(
        self, owner: RclpyNode, msg_type: type, topic: str, callback: Callable[[Any], None], qos: QosProfile
    ) -> None:
        self._owner = owner
        self.topic = owner._node.resolve_topic_name(topic)
        deliver = guarded_subscription_callback(self.topic, callback, owner.logger, owner._drops)
        self._sub = owner._node.create_subscription(msg_type, topic, deliver, to_rclpy_qos(qos))

    def get_publisher_count(self) -> int:
        return int(self._owner._node.count_publishers(self.topic))


class _RclpyTimer:
    def __init__(self, owner: RclpyNode, period_s: float, callback: Callable[[], None]) -> None:
        if isinstance(period_s, bool) or not isinstance(period_s, (int, float)) or not math.isfinite(period_s):
            raise ParameterError("timer period", f"must be a finite number of seconds, got {period_s!r}")
        if period_s <= 0:
            raise ParameterError("timer period", f"must be > 0 s, got {period_s}")
        fire = guarded_timer_callback(f"{period_s:g} s on {owner.fully_qualified_name}", callback, owner.logger)
        self._timer = owner._node.create_timer(float(period_s), fire)

    def cancel(self) -> None:
        self._timer.cancel()


def _raise_keyboard_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


class RclpyNode:
    """interface.Node on rclpy (a sourced ROS 2 Jazzy environment)."""

    backend = "rclpy"

    def __init__(self, name: str, *, namespace: str = "", argv: Sequence[str] | None = None) -> None:
        global _live_nodes
        import rclpy
        from rclpy.node import Node

        args = list(argv or [])
        # Our own parse gives the same errors as the DDS backend for a bad --ros-args
        # section, and the overrides for the unknown-parameter check below.
        self._ros_args = parse_ros_args(args)
        if not rclpy.ok():
            from rclpy.signals import SignalHandlerOptions

            # No rclpy signal handlers: they shut the context down on Ctrl-C before spin()
            # returns, after which nothing can be published - not even the controller's final
            # stop command. Ctrl-C then surfaces as KeyboardInterrupt from spin(), and spin()
            # turns SIGTERM into the same, as the DDS backend does.
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        self._node = Node(name, namespace=namespace or None)
        _live_nodes += 1
        self.name = self._node.get_name()
        self.namespace = self._node.get_namespace()
        self.fully_qualified_name = self._node.get_fully_qualified_name()
        self.logger = self._node.get_logger()
        self._drops = DropLog(self.logger)
        self._params_checked = False
        self._shutdown = False

    # ------------------------------------------------------------------ parameters

    def declare_parameter(
        self, name: str, default: Any, description: str = "", *, ignore_override: bool = False
    ) -> Any:
        from rcl_interfaces.msg import ParameterDescriptor
        from rclpy.exceptions import InvalidParameterTypeException

        from quadsafe_ros.transport.params import param_type

        where = f"parameter '{name}' of {self.fully_qualified_name}"
        param_type(default, where=where)  # same "empty list"/unsupported-type errors as on DDS
        if isinstance(default, tuple):
            default = list(default)
        if name == "use_sim_time" and self._node.has_parameter(name):
            return self._node.get_parameter(name).value  # declared by rclpy's TimeSource
        try:
            param = self._node.declare_parameter(
                name, default, ParameterDescriptor(description=description), ignore_override=ignore_override
            )
        except InvalidParameterTypeException as exc:
            raise ParameterError(where, f"an override has the wrong type: {exc}") from None
        return param.value

    def get_parameter(self, name: str) -> Any:
        if not self._node.has_parameter(name):
            raise ParameterError(f"parameter '{name}' of {self.fully_qualified_name}", "not declared")
        return self._node.get_parameter(name).value

    def _check_unknown_parameters(self) -> None:
        if self._params_checked:
            return
        self._params_checked = True
        for pname, (_, source) in self._ros_args.overrides_for(self.fully_qualified_name).items():
            if not self._node.has_parameter(pname):
                raise ParameterError(
                    f"parameter '{pname}' ({source})", f"node {self.fully_qualified_name} has no such parameter"
                )

    # ------------------------------------------------------------------ endpoints

    def message(self, type_name: str) -> type:
        from rosidl_runtime_py.utilities import get_message

        return get_message(normalize_type_name(type_name))

    def create_publisher(self, type_name: str, topic: str, qos: QosProfile) -> _RclpyPublisher:
        return _RclpyPublisher(self, self.message(type_name), topic, qos)

    def create_subscription(
        self, type_name: str, topic: str, callback: Callable[[Any], None], qos: QosProfile
    ) -> _RclpySubscription:
        return _RclpySubscription(self, self.message(type_name), topic, callback, qos)

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> _RclpyTimer:
        return _RclpyTimer(self, period_s, callback)

    # ------------------------------------------------------------------ time

    def now(self) -> float:
        return self._node.get_clock().now().nanoseconds / 1e9

    def now_msg(self) -> Any:
        return self._node.get_clock().now().to_msg()

    def time_msg(self, t: float) -> Any:
        from builtin_interfaces.msg import Time

        sec, nanosec = seconds_to_stamp(t)
        return Time(sec=sec, nanosec=nanosec)

    # ------------------------------------------------------------------ executor

    def ok(self) -> bool:
        import rclpy

        return not self._shutdown and rclpy.ok()

    def spin_once(self, timeout_s: float = 0.1) -> None:
        import rclpy

        self._check_unknown_parameters()
        rclpy.spin_once(self._node, timeout_sec=max(0.0, timeout_s))

    def spin(self) -> None:
        import rclpy
        from rclpy.executors import ExternalShutdownException

        self._check_unknown_parameters()
        in_main = threading.current_thread() is threading.main_thread()
        previous = signal.getsignal(signal.SIGTERM) if in_main else None
        if in_main:
            signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
        try:
            rclpy.spin(self._node)
        except (KeyboardInterrupt, ExternalShutdownException):
            # The node stays usable: the caller may publish a last command, then shutdown().
            self.logger.info("interrupted, shutting down")
        finally:
            if in_main and previous is not None:
                signal.signal(signal.SIGTERM, previous)

    def shutdown(self) -> None:
        global _live_nodes
        import rclpy

        if self._shutdown:
            return
        self._shutdown = True
        self._node.destroy_node()
        _live_nodes -= 1
        if _live_nodes == 0:
            rclpy.try_shutdown()
