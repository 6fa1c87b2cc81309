"""One node serving several vehicles: each vehicle sees a :class:`~quadsafe_ros.transport.interface.Node` of its own.

A :class:`VehicleView` wraps the node that really exists (one process, one participant, one
/clock) and gives a fleet member what a node of its own in namespace ``/<vehicle>`` would:

- topics and services: a relative name ``pose`` becomes ``<vehicle>/pose`` (so ``/cf2/pose``
  from a node in ``/``), a private ``~/x`` becomes ``~/<vehicle>/x``; absolute names
  (``/tf``, ``/clock``) are left alone;
- parameters: ``seed`` is the node's ``<vehicle>.seed`` (``ros2 param get /sim cf2.seed``),
  whose default is the node's own ``seed`` (declared once, for every vehicle, with the same
  description and constraints), whose default is the code's: a params file's plain ``seed: 3``
  sets every vehicle, ``cf2.seed: 4`` one of them. A node-level value equal to the default it
  was declared with (the first vehicle's) counts as not given: each vehicle keeps its own
  default (a default read from its scenario, e.g. its mass). Names in ``shared`` are the
  node's only (one value for the fleet: the clock's), ``shared_defaults`` their defaults;
  ``fixed`` defaults (per vehicle) win over the node's value (each vehicle's scenario), and a
  ``derived`` default is computed from the node's value and the vehicle's index (its seed);
- ``namespace`` ``/<vehicle>`` (the vehicle's frame name follows from it), a logger that
  prefixes ``[<vehicle>]``; time, timers, messages and spinning are the node's.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any

from quadsafe_ros.transport.interface import Logger, Node, Publisher, ServiceClient, Subscription, Timer
from quadsafe_ros.transport.names import normalize_namespace
from quadsafe_ros.transport.parameter_rules import ParameterConstraints
from quadsafe_ros.transport.qos import QosProfile

__all__ = ["VehicleView", "vehicle_views"]


class _PrefixLogger:
    def __init__(self, logger: Logger, prefix: str) -> None:
        self._logger, self._prefix = logger, prefix

    def debug(self, msg: str) -> None:
        self._logger.debug(self._prefix + msg)

    def info(self, msg: str) -> None:
        self._logger.info(self._prefix + msg)

    def warning(self, msg: str) -> None:
        self._logger.warning(self._prefix + msg)

    def error(self, msg: str) -> None:
        self._logger.error(self._prefix + msg)


class _NodeParameters:
    """The node-level parameters the views of one node declared (each once, for every vehicle)."""

    def __init__(self, node: Node, shared: Collection[str], defaults: Mapping[str, Any]) -> None:
        self.node = node
        self.shared = frozenset(shared)
        self.defaults = dict(defaults)
        self.declared: dict[str, Any] = {}  # name -> the default it was declared with

    def value(
        self, name: str, default: Any, description: str, ignore_override: bool, constraints: ParameterConstraints | None
    ) -> tuple[Any, bool]:
        """(the node's value of ``name``, whether it differs from the default it was declared with)."""
        if name not in self.declared:
            first = self.defaults.get(name, default)
            self.node.declare_parameter(
                name, first, description, ignore_override=ignore_override, constraints=constraints
            )
            self.declared[name] = first
        value = self.node.get_parameter(name)
        return value, value != self.declared[name]


class VehicleView:
    """A fleet member's node (module docstring); satisfies the :class:`~quadsafe_ros.transport.interface.Node` protocol."""

    def __init__(
        self,
        node: Node,
        vehicle: str,
        params: _NodeParameters,
        fixed: Mapping[str, Any] | None = None,
        index: int = 0,
        derived: Mapping[str, Callable[[Any, int], Any]] | None = None,
    ) -> None:
        base = normalize_namespace(node.namespace)
        self.vehicle = vehicle
        self.namespace = normalize_namespace(f"/{vehicle}" if base == "/" else f"{base}/{vehicle}")
        self.name = node.name
        self.fully_qualified_name = f"{self.namespace}/{node.name}"
        self.backend = node.backend
        self._node = node
        self._params = params
        self._fixed = dict(fixed or {})
        self._index = index
        self._derived = dict(derived or {})
        self._logger = _PrefixLogger(node.logger, f"[{vehicle}] ")

    @property
    def node(self) -> Node:
        """The node that really exists (shared by every vehicle)."""
        return self._node

    @property
    def logger(self) -> Logger:
        return self._logger

    # ---------------------------------------------------------------- names

    def parameter_name(self, name: str) -> str:
        """The node's parameter behind this vehicle's ``name``."""
        return name if name in self._params.shared else f"{self.vehicle}.{name}"

    def topic(self, topic: str) -> str:
        """The node-relative name behind this vehicle's ``topic``."""
        if topic.startswith("/"):
            return topic
        if topic.startswith("~/"):
            return f"~/{self.vehicle}/{topic[2:]}"
        return f"{self.vehicle}/{topic}"

    # ---------------------------------------------------------------- parameters

    def declare_parameter(
        self,
        name: str,
        default: Any,
        description: str = "",
        *,
        ignore_override: bool = False,
        constraints: ParameterConstraints | None = None,
    ) -> Any:
        fleet_value, given = self._params.value(name, default, description, ignore_override, constraints)
        if name in self._params.shared:
            return fleet_value
        if name in self._fixed:
            own_default = self._fixed[name]
        elif name in self._derived:
            own_default = self._derived[name](fleet_value, self._index)
        else:
            own_default = fleet_value if given else default
        return self._node.declare_parameter(
            self.parameter_name(name),
            own_default,
            f"{self.vehicle}: {description}",
            ignore_override=ignore_override,
            constraints=constraints,
        )

    def get_parameter(self, name: str) -> Any:
        return self._node.get_parameter(self.parameter_name(name))

    def set_parameter(self, name: str, value: Any) -> str | None:
        return self._node.set_parameter(self.parameter_name(name), value)

    def apply_live(self, name: str, apply: Callable[[Any], None]) -> None:
        self._node.apply_live(self.parameter_name(name), apply)

    # ---------------------------------------------------------------- endpoints

    def create_publisher(self, type_name: str, topic: str, qos: QosProfile) -> Publisher:
        return self._node.create_publisher(type_name, self.topic(topic), qos)

    def create_subscription(
        self, type_name: str, topic: str, callback: Callable[[Any], None], qos: QosProfile
    ) -> Subscription:
        return self._node.create_subscription(type_name, self.topic(topic), callback, qos)

    def create_trigger_service(self, name: str, callback: Callable[[], tuple[bool, str]]) -> bool:
        return self._node.create_trigger_service(self.topic(name), callback)

    def create_service(self, srv_type: str, name: str, callback: Callable[[Any], Any]) -> bool:
        return self._node.create_service(srv_type, self.topic(name), callback)

    def create_client(self, srv_type: str, name: str) -> ServiceClient:
        return self._node.create_client(srv_type, self.topic(name))

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        return self._node.create_timer(period_s, callback)

    def create_steady_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        return self._node.create_steady_timer(period_s, callback)

    # ---------------------------------------------------------------- the rest is the node's

    def message(self, type_name: str) -> type:
        return self._node.message(type_name)

    def service_types(self, srv_type: str) -> tuple[type, type]:
        return self._node.service_types(srv_type)

    def now(self) -> float:
        return self._node.now()

    def now_msg(self) -> Any:
        return self._node.now_msg()

    def time_msg(self, t: float) -> Any:
        return self._node.time_msg(t)

    def spin(self) -> None:
        self._node.spin()

    def spin_once(self, timeout_s: float = 0.1) -> None:
        self._node.spin_once(timeout_s)

    def shutdown(self) -> None:
        self._node.shutdown()

    def ok(self) -> bool:
        return self._node.ok()


def vehicle_views(
    node: Node,
    vehicles: Sequence[str],
    *,
    shared: Collection[str] = (),
    shared_defaults: Mapping[str, Any] | None = None,
    fixed: Mapping[str, Mapping[str, Any]] | None = None,
    derived: Mapping[str, Callable[[Any, int], Any]] | None = None,
) -> list[VehicleView]:
    """One :class:`VehicleView` per vehicle of ``node`` (module docstring); ``fixed[vehicle]`` its own
    defaults, ``derived[name](node value, vehicle index)`` the default of ``name`` for each vehicle."""
    params = _NodeParameters(node, shared, shared_defaults or {})
    fixed = fixed or {}
    return [VehicleView(node, v, params, fixed.get(v), i, derived) for i, v in enumerate(vehicles)]
