"""The transport interface the nodes use: Protocols only (Logger, Publisher, Subscription, Timer, ServiceClient, Node).

Two backends implement it: real rclpy on a Jazzy machine (``backends/rclpy_backend.py``)
and Cyclone DDS speaking the ROS 2 wire format without ROS (``backends/dds_backend.py``).
A node gets one from :func:`quadsafe_ros.transport.factory.create_node`, which alone
knows which backend runs.

Both backends share the behaviour promised here (implemented once in ``guards.py``):

- a received message with a NaN/Inf float anywhere, or one that fails to deserialise, is
  dropped with a warning naming the topic (rate-limited), and the node keeps running;
- a publisher refuses (and logs) a message with a non-finite float instead of sending
  it: a NaN must never reach the vehicle;
- a QuadsafeError raised by a user callback (bad input detected by the node) is logged
  with the topic or timer and does not stop ``spin()``; any other exception propagates;
- parameters follow one set of rules (``parameter_rules.py``): declared with their
  constraints (a start-up override that breaks them is refused and the parameter holds
  its default), read-only once the node spins unless the node registered an applier
  (``apply_live``), and a new value that breaks them is refused with the reason;
- ``create_steady_timer`` runs on a steady (monotonic wall) clock whatever ``use_sim_time``
  says: it keeps firing when ``/clock`` stops (the liveness watchdogs, heartbeats);
- services (``create_service``, ``create_client``) work alike on both backends, with any
  service type the backend knows (rclpy: the installed packages; DDS: the ``.srv`` files
  under ``msg_defs/third_party``: std_srvs, rcl_interfaces' parameter services,
  crazyflie_interfaces): QoS ``rmw_qos_profile_services_default``; a server's callback runs
  in the spin thread, and an exception in it is logged and answered with a zero response;
  a client's ``call_async`` never raises and its ``on_done`` runs in the spin thread exactly
  once per call (reply, timeout on the steady clock, no server, or a refused request), never
  after ``shutdown()``; requests and replies holding a non-finite float are refused like
  messages; ``create_trigger_service`` is ``create_service`` for std_srvs/srv/Trigger;
- ``spin()`` returns within 0.2 s of SIGINT or SIGTERM (``stopping.py``), once the
  callback that runs has finished (a signal never cuts a callback's outputs in two),
  with the node still usable, so that the caller can publish a last command before
  ``shutdown()``; later signals are ignored until the process ends.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from quadsafe_ros.transport.qos import QosProfile

if TYPE_CHECKING:
    from quadsafe_ros.transport.parameter_rules import ParameterConstraints

__all__ = ["Logger", "Node", "Publisher", "ServiceClient", "Subscription", "Timer"]


class Logger(Protocol):
    def debug(self, msg: str) -> None: ...
    def info(self, msg: str) -> None: ...
    def warning(self, msg: str) -> None: ...
    def error(self, msg: str) -> None: ...


class Publisher(Protocol):
    topic: str  # fully qualified ROS name, e.g. '/cf1/pose'

    def publish(self, msg: Any) -> bool:
        """Send ``msg``; False (and an error log) if it held a non-finite float."""
        ...

    def get_subscription_count(self) -> int: ...

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        """Block until reliable readers acknowledged everything sent (True) or timeout (False)."""
        ...


class Subscription(Protocol):
    topic: str

    def get_publisher_count(self) -> int: ...


class Timer(Protocol):
    def cancel(self) -> None: ...


class ServiceClient(Protocol):
    """A client of one service (``Node.create_client``)."""

    def service_is_ready(self) -> bool:
        """A server is matched (its request reader and reply writer): a request sent now reaches it."""
        ...

    def call_async(self, request: Any, on_done: Callable[[Any | None, str], None], timeout_s: float) -> None:
        """Send request; later, in the node's spin thread, on_done(response, "") on a reply or
        on_done(None, reason) on timeout / no server. Never raises into the caller's thread.

        No server ready when called, a request of the wrong class or with a non-finite float,
        or a ``timeout_s`` that is not a finite number > 0: ``on_done(None, reason)`` at the
        next spin, nothing sent. ``timeout_s`` runs on the steady clock.
        """
        ...


class Node(Protocol):
    """A ROS node handle; the only transport API nodes see."""

    name: str
    namespace: str
    fully_qualified_name: str
    backend: str

    @property
    def logger(self) -> Logger:
        """info / warning / error / debug, in ROS's console format."""
        ...

    def declare_parameter(
        self,
        name: str,
        default: Any,
        description: str = "",
        *,
        ignore_override: bool = False,
        constraints: ParameterConstraints | None = None,
    ) -> Any:
        """Declare a parameter typed by ``default``; returns the value in effect.

        An override of the wrong type raises ParameterError naming both types, one that
        breaks ``constraints`` raises ParameterRejectedError (a ParameterError); either way
        nothing is declared, and the caller may log it and declare again with
        ``ignore_override=True`` (rclpy's own keyword) to keep running on the default.
        ``constraints`` also go into the descriptor (ranges, their text) on rclpy.
        """
        ...

    def get_parameter(self, name: str) -> Any: ...

    def set_parameter(self, name: str, value: Any) -> str | None:
        """Set a declared parameter as ``ros2 param set`` would: None when accepted, else the reason.

        Refused: the wrong type, a value breaking its constraints, or (once the node
        spins) a parameter without an applier. An accepted value is passed to the applier.
        """
        ...

    def apply_live(self, name: str, apply: Callable[[Any], None]) -> None:
        """Register ``apply`` for the declared parameter ``name``: it may then change while the node runs.

        Call it before the node first spins; every parameter without an applier is
        read-only from then on. ``apply`` raising QuadsafeError refuses the new value.
        """
        ...

    def create_publisher(self, type_name: str, topic: str, qos: QosProfile) -> Publisher: ...

    def create_subscription(
        self, type_name: str, topic: str, callback: Callable[[Any], None], qos: QosProfile
    ) -> Subscription: ...

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        """A periodic timer on the node's ROS clock (sim time with use_sim_time: it stops when /clock does)."""
        ...

    def create_steady_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        """A periodic timer on a steady wall clock, whatever use_sim_time says (fires while /clock stands still)."""
        ...

    def service_types(self, srv_type: str) -> tuple[type, type]:
        """'pkg/srv/Name' -> (Request, Response) classes; cls() is a zero message. QuadsafeError if unknown."""
        ...

    def create_service(self, srv_type: str, name: str, callback: Callable[[Any], Any]) -> bool:
        """callback(request) -> response; an exception in it is logged and answered with a zero response
        (never kills the node). False (logged) if it cannot be offered."""
        ...

    def create_client(self, srv_type: str, name: str) -> ServiceClient:
        """A client of service ``name`` (resolved and remapped like a topic); QuadsafeError for an unknown type."""
        ...

    def create_trigger_service(self, name: str, callback: Callable[[], tuple[bool, str]]) -> bool:
        """Offer a std_srvs/srv/Trigger service ``name`` answering ``callback()``'s (success, message).

        ``create_service`` underneath (True when offered). A QuadsafeError from the callback
        is logged and answered as (False, its text).
        """
        ...

    def message(self, type_name: str) -> type:
        """The backend's message class for ``pkg/msg/Name``; ``cls()`` is a zero message."""
        ...

    def now(self) -> float:
        """ROS time in seconds (sim time when use_sim_time is true)."""
        ...

    def now_msg(self) -> Any:
        """ROS time now as a builtin_interfaces/Time message of this backend."""
        ...

    def time_msg(self, t: float) -> Any:
        """``t`` seconds as a builtin_interfaces/Time message of this backend."""
        ...

    def spin(self) -> None: ...

    def spin_once(self, timeout_s: float = 0.1) -> None: ...

    def shutdown(self) -> None: ...

    def ok(self) -> bool: ...
