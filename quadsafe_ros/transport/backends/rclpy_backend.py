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
  autostart=True)`` (``clock=rclpy.clock.Clock(clock_type=ClockType.STEADY_TIME)`` for a
  timer on the steady clock, whatever use_sim_time says), ``Node.count_publishers(topic_name)``,
  ``Node.create_service(srv_type, srv_name, callback)`` (``callback(request, response)
  -> response``), ``Node.resolve_service_name(service)``, clients in ``rclpy_services.py``,
  ``Node.resolve_topic_name(topic, *, only_expand=False)``, ``Node.destroy_node()``;
- ``rclpy.qos.QoSProfile(history=, depth=, reliability=, durability=)`` with
  HistoryPolicy / ReliabilityPolicy / DurabilityPolicy;
- ``Publisher.publish(msg)``, ``Publisher.get_subscription_count()``,
  ``Publisher.wait_for_all_acked(timeout=Duration(seconds=-1)) -> bool``;
- ``rclpy.executors.SingleThreadedExecutor(*, context=None)`` with ``add_node(node)``,
  ``spin_once(timeout_sec=None)``, ``remove_node(node)``, ``shutdown(timeout_sec=None)``:
  one executor per node, waited on with a timeout so that a signal is acted on within
  it (``rclpy.spin`` blocks in ``rcl_wait`` with none: a node without timers or traffic
  would never see Ctrl-C); Ctrl-C / SIGTERM surface as KeyboardInterrupt (stopping.py)
  or ``rclpy.executors.ExternalShutdownException``;
- parameters: ``ParameterDescriptor(description=, additional_constraints=, read_only=,
  floating_point_range=, integer_range=)`` with ``FloatingPointRange`` / ``IntegerRange
  (from_value=, to_value=, step=)``, ``Node.add_on_set_parameters_callback(callback)``
  (the callback returns ``SetParametersResult(successful=, reason=)``; rclpy calls it at
  declaration too, and ``declare_parameter`` then raises InvalidParameterValueException),
  ``Node.describe_parameter(name)``, ``Node.set_descriptor(name, descriptor)`` (read-only
  once the node spins),
  ``Node.set_parameters([rclpy.parameter.Parameter(name, value=)])``;
- ``node.get_clock().now()`` -> rclpy.time.Time (``.nanoseconds``, ``.to_msg()``);
- ``rosidl_runtime_py.utilities.get_message('pkg/msg/Name')`` for message classes.

This module must import without ROS (CI has no rclpy): rclpy is imported inside the
functions that need it. Parameter typing, the unknown-parameter check and the
NaN guards reuse the shared code so both backends behave the same.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.transport.backends.rclpy_services import RclpyClient, service_class
from quadsafe_ros.transport.clock import seconds_to_stamp
from quadsafe_ros.transport.guards import (
    DropLog,
    guarded_service_callback,
    guarded_subscription_callback,
    guarded_timer_callback,
    refuse_non_finite,
    trigger_callback,
)
from quadsafe_ros.transport.messages.types import normalize_type_name
from quadsafe_ros.transport.parameter_rules import LiveParameters, ParameterConstraints, plain_value
from quadsafe_ros.transport.params import ParameterRejectedError, param_type, parse_ros_args
from quadsafe_ros.transport.qos import QosProfile
from quadsafe_ros.transport.stopping import StopSignals

__all__ = ["RclpyNode", "to_rclpy_qos"]

_live_nodes = 0
# spin() waits in rcl_wait for at most this long, so that Python runs a pending signal's handler.
_MAX_WAIT_S = 0.1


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
    def __init__(self, owner: RclpyNode, type_name: str, topic: str, qos: QosProfile) -> None:
        self._owner = owner
        self.type_name = normalize_type_name(type_name)
        msg_type = owner.message(type_name)
        self._msg_type = msg_type
        self._pub = owner._node.create_publisher(msg_type, topic, to_rclpy_qos(qos))
        self.topic = owner._node.resolve_topic_name(topic)

    def publish(self, msg: Any) -> bool:
        if not isinstance(msg, self._msg_type):
            raise QuadsafeError(
                f"publish on {self.topic}: expected {self._msg_type.__name__}, got {type(msg).__name__}"
            )
        if not refuse_non_finite(self.topic, msg, self._owner.logger, self.type_name):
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
        self,
        owner: RclpyNode,
        type_name: str,
        topic: str,
        callback: Callable[[Any], None],
        qos: QosProfile,
    ) -> None:
        self._owner = owner
        self.topic = owner._node.resolve_topic_name(topic)
        msg_type = owner.message(type_name)
        deliver = guarded_subscription_callback(
            self.topic, callback, owner.logger, owner._drops, normalize_type_name(type_name)
        )
        self._sub = owner._node.create_subscription(msg_type, topic, deliver, to_rclpy_qos(qos))

    def get_publisher_count(self) -> int:
        return int(self._owner._node.count_publishers(self.topic))


class _RclpyTimer:
    def __init__(
        self, owner: RclpyNode, period_s: float, callback: Callable[[], None], *, steady: bool = False
    ) -> None:
        if isinstance(period_s, bool) or not isinstance(period_s, (int, float)) or not math.isfinite(period_s):
            raise ParameterError("timer period", f"must be a finite number of seconds, got {period_s!r}")
        if period_s <= 0:
            raise ParameterError("timer period", f"must be > 0 s, got {period_s}")
        fire = guarded_timer_callback(f"{period_s:g} s on {owner.fully_qualified_name}", callback, owner.logger)
        clock = None
        if steady:
            from rclpy.clock import Clock, ClockType

            clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = owner._node.create_timer(float(period_s), fire, clock=clock)

    def cancel(self) -> None:
        self._timer.cancel()


class _SeverityLogger:
    """rclpy's node logger with one call site per severity.

    rclpy keys each log call by its call site and raises "Logger severity cannot be changed
    between calls" when one site logs at two severities, as a shared helper does when it is
    handed the level (``getattr(node.logger, level)(text)``, ``log=lambda level, text: ...``;
    crazyflie_link and the Crazyswarm2 server link both do). Every call here goes through
    the method of its severity, so a site never changes severity, whoever calls.
    """

    def __init__(self, logger: Any) -> None:
        self._logger = logger

    def debug(self, msg: str) -> None:
        self._logger.debug(msg)

    def info(self, msg: str) -> None:
        self._logger.info(msg)

    def warning(self, msg: str) -> None:
        self._logger.warning(msg)

    def error(self, msg: str) -> None:
        self._logger.error(msg)


def _descriptor(description: str, kind: str, rule: ParameterConstraints, *, read_only: bool = False) -> Any:
    """The ParameterDescriptor of a parameter: its description, constraints in words and as a range."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    bounds = rule.numeric_range(kind)
    return ParameterDescriptor(
        description=description,
        additional_constraints=rule.text(array_value=kind.endswith("_array")),
        read_only=read_only,
        floating_point_range=[FloatingPointRange(from_value=bounds[0], to_value=bounds[1], step=0.0)]
        if bounds is not None and kind == "double"
        else [],
        integer_range=[IntegerRange(from_value=bounds[0], to_value=bounds[1], step=0)]
        if bounds is not None and kind == "integer"
        else [],
    )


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
            # stop command. spin() turns SIGINT and SIGTERM into KeyboardInterrupt instead
            # (stopping.py), as the DDS backend does.
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        from rclpy.executors import SingleThreadedExecutor

        self._node = Node(name, namespace=namespace or None)
        _live_nodes += 1
        self.name = self._node.get_name()
        self.namespace = self._node.get_namespace()
        self.fully_qualified_name = self._node.get_fully_qualified_name()
        self.logger = _SeverityLogger(self._node.get_logger())
        self._drops = DropLog(self.logger)
        self._services: list[Any] = []  # rclpy Service objects, kept alive with the node
        self._clients: list[RclpyClient] = []
        self._params_checked = False
        self._shutdown = False
        self._live = LiveParameters(self.fully_qualified_name, self.logger)
        self._descriptions: dict[str, str] = {}
        self._node.add_on_set_parameters_callback(self._on_set_parameters)
        self._executor = SingleThreadedExecutor(context=self._node.context)
        self._executor.add_node(self._node)

    # ------------------------------------------------------------------ parameters

    def declare_parameter(
        self,
        name: str,
        default: Any,
        description: str = "",
        *,
        ignore_override: bool = False,
        constraints: ParameterConstraints | None = None,
    ) -> Any:
        from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

        where = f"parameter '{name}' of {self.fully_qualified_name}"
        kind = param_type(default, where=where)  # same "empty list"/unsupported-type errors as on DDS
        if isinstance(default, tuple):
            default = list(default)
        if name == "use_sim_time" and self._node.has_parameter(name):
            return self._node.get_parameter(name).value  # declared by rclpy's TimeSource
        rule = constraints or ParameterConstraints()
        self._live.declared(name, kind, rule)  # the on-set callback checks the override against it
        self._descriptions[name] = description
        try:
            param = self._node.declare_parameter(
                name, default, _descriptor(description, kind, rule), ignore_override=ignore_override
            )
        except InvalidParameterTypeException as exc:
            self._live.forget(name)
            raise ParameterError(where, f"an override has the wrong type: {exc}") from None
        except InvalidParameterValueException as exc:
            # The override broke the descriptor's range or the callback's check: name it as
            # the DDS backend does (the callback's own words where it has them).
            self._live.forget(name)
            given = self._ros_args.overrides_for(self.fully_qualified_name).get(name)
            problem = rule.problem(given[0]) if given is not None else None
            source = f" ({given[1]})" if given is not None else ""
            raise ParameterRejectedError(name, f"{problem or exc}{source}") from None
        return plain_value(param.value)

    def get_parameter(self, name: str) -> Any:
        if not self._node.has_parameter(name):
            raise ParameterError(f"parameter '{name}' of {self.fully_qualified_name}", "not declared")
        return plain_value(self._node.get_parameter(name).value)

    def set_parameter(self, name: str, value: Any) -> str | None:
        from rclpy.exceptions import ParameterNotDeclaredException
        from rclpy.parameter import Parameter

        try:
            results = self._node.set_parameters([Parameter(name, value=plain_value(value))])
        except ParameterNotDeclaredException:
            return f"{name}: not declared"
        except TypeError as exc:  # a value rclpy cannot type
            return f"{name}: {exc}"
        result = results[0]
        return None if result.successful else str(result.reason)

    def apply_live(self, name: str, apply: Callable[[Any], None]) -> None:
        self._live.register(name, apply)

    def _on_set_parameters(self, params: list[Any]) -> Any:
        """rclpy's on-set-parameters callback: the shared check, then the node's appliers."""
        from rcl_interfaces.msg import SetParametersResult

        changes = [(p.name, p.value) for p in params]
        for pname, value in changes:
            problem = self._live.check(pname, value)
            if problem is not None:
                if self._live.frozen:
                    self.logger.warning(f"refused parameter change: {problem}")
                return SetParametersResult(successful=False, reason=problem)
        problem = self._live.apply(changes)
        if problem is not None:
            return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def _freeze_parameters(self) -> None:
        """First spin: every parameter the node does not apply live becomes read-only."""
        for pname in self._live.freeze():
            if not self._node.has_parameter(pname):
                continue
            current = self._node.describe_parameter(pname)
            kind = param_type(plain_value(self._node.get_parameter(pname).value), where=pname)
            frozen = _descriptor(self._descriptions.get(pname, ""), kind, self._live.constraints(pname), read_only=True)
            frozen.type = current.type  # set_descriptor keeps the type declare_parameter inferred
            self._node.set_descriptor(pname, frozen)

    def _check_unknown_parameters(self) -> None:
        if self._params_checked:
            return
        self._params_checked = True
        self._freeze_parameters()
        for pname, (_, source) in self._ros_args.overrides_for(self.fully_qualified_name).items():
            if not self._node.has_parameter(pname):
                raise ParameterError(
                    f"parameter '{pname}' ({source})", f"node {self.fully_qualified_name} has no such parameter"
                )

    # ------------------------------------------------------------------ endpoints

    def message(self, type_name: str) -> type:
        from rosidl_runtime_py.utilities import get_message

        name = normalize_type_name(type_name)
        try:
            return get_message(name)
        except (ImportError, AttributeError, ValueError) as exc:
            # A package the node needs is not installed: one clear line (run_node reports it,
            # exit 2), not an import traceback from deep inside rosidl.
            pkg = name.split("/", 1)[0]
            raise QuadsafeError(
                f"message type {name!r} is not available under rclpy ({exc}): install its package "
                f"(apt install ros-$ROS_DISTRO-{pkg.replace('_', '-')}, or build it into your workspace)"
            ) from None

    def create_publisher(self, type_name: str, topic: str, qos: QosProfile) -> _RclpyPublisher:
        return _RclpyPublisher(self, type_name, topic, qos)

    def create_subscription(
        self, type_name: str, topic: str, callback: Callable[[Any], None], qos: QosProfile
    ) -> _RclpySubscription:
        return _RclpySubscription(self, type_name, topic, callback, qos)

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> _RclpyTimer:
        return _RclpyTimer(self, period_s, callback)

    def create_steady_timer(self, period_s: float, callback: Callable[[], None]) -> _RclpyTimer:
        return _RclpyTimer(self, period_s, callback, steady=True)

    def service_types(self, srv_type: str) -> tuple[type, type]:
        srv = service_class(srv_type)
        return srv.Request, srv.Response

    def create_service(self, srv_type: str, name: str, callback: Callable[[Any], Any]) -> bool:
        try:
            srv = service_class(srv_type)
            fqn = self._node.resolve_service_name(name)
            serve = guarded_service_callback(fqn, callback, srv.Response, self.logger)
            self._services.append(self._node.create_service(srv, name, lambda request, _response: serve(request)))
        except Exception as exc:  # an unknown type, an invalid name (rclpy's exceptions)
            self.logger.error(f"service {name!r} not offered: {exc}")
            return False
        return True

    def create_client(self, srv_type: str, name: str) -> RclpyClient:
        client = RclpyClient(self, srv_type, name)
        self._clients.append(client)
        return client

    def create_trigger_service(self, name: str, callback: Callable[[], tuple[bool, str]]) -> bool:
        return self.create_service("std_srvs/srv/Trigger", name, trigger_callback(name, callback, self.logger, self))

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
        self._check_unknown_parameters()
        self._executor.spin_once(timeout_sec=max(0.0, timeout_s))

    def spin(self) -> None:
        """Run callbacks until shutdown(), SIGINT or SIGTERM; then return.

        A signal lets the callback that runs finish and starts no other (stopping.py).
        After it the node is still usable (``ok()`` stays true until ``shutdown()``):
        the caller may publish a last command, as on the DDS backend.
        """
        from rclpy.executors import ExternalShutdownException

        self._check_unknown_parameters()
        try:
            with StopSignals() as stop, stop.spinning():
                while self.ok() and not stop.requested:
                    self._executor.spin_once(timeout_sec=_MAX_WAIT_S)
                if stop.requested:
                    self.logger.info("interrupted, shutting down")
        except (KeyboardInterrupt, ExternalShutdownException):
            # Off the main thread Ctrl-C is the main thread's; or the context was shut down.
            self.logger.info("interrupted, shutting down")

    def shutdown(self) -> None:
        global _live_nodes
        import rclpy

        if self._shutdown:
            return
        self._shutdown = True
        for client in self._clients:
            client.close()  # calls in flight: timers cancelled, no on_done after shutdown
        self._executor.remove_node(self._node)
        self._executor.shutdown(timeout_sec=0.0)
        self._node.destroy_node()
        _live_nodes -= 1
        if _live_nodes == 0:
            rclpy.try_shutdown()
