"""Cyclone DDS backend: ROS 2 nodes without ROS, on the ROS 2 wire format.

What makes a plain-DDS process indistinguishable from an rmw_cyclonedds one (see
../shared/reference/ros2-wire-facts.md, verified against a real Jazzy graph):

- domain id from ROS_DOMAIN_ID; one DDS participant per process and domain, with
  USER_DATA ``enclave=<--enclave or />;`` like rmw_cyclonedds, shared by every node in the
  process; its Cyclone domain configured from ROS_AUTOMATIC_DISCOVERY_RANGE,
  ROS_STATIC_PEERS (and the deprecated ROS_LOCALHOST_ONLY) before CYCLONEDDS_URI, as
  rmw_cyclonedds does (cyclone_domain.py); ROS_SECURITY_ENABLE=true is refused (no
  DDS-Security plugins in the Python binding);
- topic ``rt/<fully qualified ROS name>``; type ``<pkg>::msg::dds_::<Name>_`` as a final
  (XCDR1), keyless struct generated from the .msg definitions (``types.idl_class``);
- explicit QoS on both sides equal to the ROS profiles in ``qos.py``: reliability,
  durability, keep-last depth, and for transient-local writers a DurabilityService with
  the same history depth (otherwise late joiners get one old sample); USER_DATA
  ``typehash=RIHS01_<hex>;`` so ROS does not warn; XCDR1 data representation;
- samples are taken as raw CDR and filtered on ``valid_data`` (a writer leaving produces
  an invalid "no writers" sample), then deserialised one by one: a sample that fails to
  deserialise, or holds a non-finite float, is dropped with a warning naming the topic;
- the process appears in ``ros2 node list`` through ``ros_discovery_info`` (discovery.py);
- services (``create_service`` / ``create_client``) as rmw_cyclonedds sends them: request and
  reply topics, rmw's request header, its client/service ids (dds_services.py).

Callbacks and timers run from ``spin()``/``spin_once()`` in the caller's thread: a
WaitSet with one ReadCondition per reader and a GuardCondition for shutdown blocks until
data arrives or the next timer is due, so delivery latency is one wake-up, not a poll.
On sim time, what a stalled process received is handled in the order it was written, each
``/clock`` sample after the messages sent before it (dds_subscription.dispatch_in_order).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport import discovery
from quadsafe_ros.transport.backends.console import StderrLogger
from quadsafe_ros.transport.backends.dds_endpoints import dds_qos
from quadsafe_ros.transport.backends.dds_services import DdsClient, DdsService
from quadsafe_ros.transport.backends.dds_subscription import DdsSubscription as _DdsSubscription
from quadsafe_ros.transport.backends.dds_subscription import dispatch_in_order
from quadsafe_ros.transport.clock import RosClock, TimerSchedule, seconds_to_stamp
from quadsafe_ros.transport.cyclone_domain import acquire_domain
from quadsafe_ros.transport.domain import domain_id_from_env
from quadsafe_ros.transport.guards import (
    DropLog,
    guarded_timer_callback,
    refuse_non_finite,
    trigger_callback,
)
from quadsafe_ros.transport.messages.types import idl_class, normalize_type_name, service_type_names
from quadsafe_ros.transport.names import dds_topic_name, resolve_topic
from quadsafe_ros.transport.parameter_rules import LiveParameters, ParameterConstraints, plain_value
from quadsafe_ros.transport.params import ParameterStore, node_identity, param_type, parse_ros_args
from quadsafe_ros.transport.qos import CLOCK, QosProfile
from quadsafe_ros.transport.stopping import StopSignals

__all__ = ["DdsNode", "dds_qos"]

# A WaitSet wait is capped so Ctrl-C (delivered between bytecodes) stays responsive.
_MAX_WAIT_S = 0.2
_NEEDS_CYCLONEDDS = (
    "the DDS transport needs the cyclonedds Python package: pip install 'quadsafe-ros[dds]' "
    "(or source ROS 2 Jazzy to run on rclpy)"
)


class _Context:
    """One DDS participant per process and domain, the topics, and the graph announcement."""

    _instances: ClassVar[dict[int, _Context]] = {}
    _lock: ClassVar[threading.Lock] = threading.Lock()

    @classmethod
    def get(cls, enclave: str | None = None, logger: StderrLogger | None = None) -> _Context:
        domain = domain_id_from_env()
        with cls._lock:
            if domain not in cls._instances:
                cls._instances[domain] = cls(domain, enclave or "/", logger)
            return cls._instances[domain]

    def __init__(self, domain_id: int, enclave: str = "/", logger: StderrLogger | None = None) -> None:
        try:
            from cyclonedds.domain import DomainParticipant
            from cyclonedds.pub import DataWriter
            from cyclonedds.qos import Policy, Qos
            from cyclonedds.topic import Topic
        except ImportError as exc:
            raise QuadsafeError(f"{_NEEDS_CYCLONEDDS} ({exc})") from exc

        self.domain_id = domain_id
        self._lease = acquire_domain(domain_id)
        for warning in self._lease.warnings:
            (logger or StderrLogger("rcl")).warning(warning)
        try:
            self.participant = DomainParticipant(
                domain_id, qos=Qos(Policy.Userdata(data=f"enclave={enclave};".encode()))
            )
        except Exception:
            self._lease.release()
            raise
        self.gid = self.participant.guid.bytes
        self._topics: dict[str, Any] = {}
        self._endpoint_ids = 0
        self.nodes: list[DdsNode] = []
        graph_topic: Any = Topic(self.participant, discovery.DISCOVERY_TOPIC, idl_class(discovery.DISCOVERY_TYPE))
        self._graph_writer = DataWriter(self.participant, graph_topic, qos=discovery.discovery_qos(writer=True))

    def next_endpoint_id(self) -> int:
        """A new per-process counter value for a client's or server's id (rmw's ``client_service_id``)."""
        with type(self)._lock:
            self._endpoint_ids += 1
            return self._endpoint_ids

    def topic(self, dds_name: str, type_name: str, cls: type | None = None) -> Any:
        """The DDS topic ``dds_name`` of ``type_name`` (data type ``cls``, default ``idl_class(type_name)``)."""
        from cyclonedds.topic import Topic

        key = dds_name
        existing = self._topics.get(key)
        if existing is not None:
            if existing[1] != type_name:
                raise QuadsafeError(
                    f"topic {dds_name}: already used with type {existing[1]} in this process, not {type_name}"
                )
            return existing[0]
        topic: Any = Topic(self.participant, dds_name, cls or idl_class(type_name))
        self._topics[key] = (topic, type_name)
        return topic

    def publish_graph(self) -> None:
        nodes = [n.entities() for n in self.nodes]
        self._graph_writer.write(discovery.participant_entities_info(self.gid, nodes))

    def add(self, node: DdsNode) -> None:
        self.nodes.append(node)
        self.publish_graph()

    def remove(self, node: DdsNode) -> None:
        if node in self.nodes:
            self.nodes.remove(node)
            self.publish_graph()
        if not self.nodes:
            self._close()

    def _close(self) -> None:
        """Leave the domain once the process's last node has left it.

        Not left to garbage collection: cyclonedds keeps an entity alive while anything refers
        to it, and a participant that lingers keeps announcing a dead node's endpoints to the
        graph (a test run that claims the domain next would see a foreign graph). Deleting the
        participant deletes its topics, readers and writers with it; a later node on this
        domain gets a new context.
        """
        with type(self)._lock:
            if type(self)._instances.get(self.domain_id) is self:
                del type(self)._instances[self.domain_id]
        self._topics.clear()
        with contextlib.suppress(Exception):
            self.participant.__del__()
        self._lease.release()


class _DdsPublisher:
    def __init__(self, node: DdsNode, type_name: str, topic: str, qos: QosProfile) -> None:
        from cyclonedds.pub import DataWriter

        self._node = node
        self.type_name = type_name
        self.topic = topic
        self.qos = qos
        self.cls = idl_class(type_name)
        dds_topic = node._ctx.topic(dds_topic_name(topic), type_name)
        self.writer = DataWriter(node._ctx.participant, dds_topic, qos=dds_qos(qos, type_name, writer=True))

    def publish(self, msg: Any) -> bool:
        if not isinstance(msg, self.cls):
            raise QuadsafeError(
                f"publish on {self.topic}: expected a {self.type_name} message (node.message('{self.type_name}')),"
                f" got {type(msg).__name__}"
            )
        if not refuse_non_finite(self.topic, msg, self._node.logger, self.type_name):
            return False
        try:
            self.writer.write(msg)
        except Exception as exc:  # struct.error / OverflowError / string bound from the serialiser
            raise QuadsafeError(f"publish on {self.topic}: cannot serialise the {self.type_name}: {exc}") from exc
        return True

    def get_subscription_count(self) -> int:
        return len(self.writer.get_matched_subscriptions())

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        from cyclonedds.util import duration

        return bool(self.writer.wait_for_acks(duration(seconds=max(0.0, timeout_s))))


class _DdsTimer:
    def __init__(self, node: DdsNode, period_s: float, callback: Callable[[], None], *, steady: bool = False) -> None:
        clock = node._clock
        if steady:
            start: int | None = time.monotonic_ns()
        else:
            start = clock.timer_now_ns() if clock.timers_can_run() else None
        self.schedule = TimerSchedule(period_s, start)
        self.period_s = float(period_s)
        self._fire = guarded_timer_callback(f"{period_s:g} s on {node.fully_qualified_name}", callback, node.logger)
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True

    def run_if_due(self, now_ns: int) -> bool:
        if self.cancelled or not self.schedule.due(now_ns):
            return False
        self._fire()
        return True


class DdsNode:
    """A ROS 2 node on Cyclone DDS; see the module docstring and interface.Node."""

    backend = "dds"

    def __init__(self, name: str, *, namespace: str = "", argv: Sequence[str] | None = None) -> None:
        ros_args = parse_ros_args(argv)
        self._ros_args = ros_args
        self.name, self.namespace, self.fully_qualified_name = node_identity(name, namespace, ros_args)
        logger_name = ".".join([*self.namespace.strip("/").split("/"), self.name]).strip(".")
        self.logger = StderrLogger(logger_name, ros_args.log_level or "info")
        self._drops = DropLog(self.logger)
        self._params = ParameterStore(self.fully_qualified_name, ros_args.overrides_for(self.fully_qualified_name))
        self._live = LiveParameters(self.fully_qualified_name, self.logger)
        use_sim_time = self.declare_parameter(
            "use_sim_time", False, "Follow /clock (rosgraph_msgs/Clock) instead of the system clock"
        )
        self._clock = RosClock(bool(use_sim_time))
        self._shutdown = False
        self._stop: StopSignals | None = None
        self._spinning = False
        self._left = False
        self._params_checked = False
        self._publishers: list[_DdsPublisher] = []
        self._subscriptions: list[_DdsSubscription] = []
        self._timers: list[_DdsTimer] = []
        self._steady_timers: list[_DdsTimer] = []  # on time.monotonic_ns, whatever use_sim_time says
        self._services: list[DdsService] = []
        self._clients: list[DdsClient] = []
        self._ctx = _Context.get(ros_args.enclave, self.logger)

        from cyclonedds.core import GuardCondition, WaitSet

        self._waitset = WaitSet(self._ctx.participant)
        self._guard = GuardCondition(self._ctx.participant)
        self._waitset.attach(self._guard)
        if self._clock.use_sim_time:
            # rclpy's /clock QoS (best-effort, volatile) but a deeper reader cache: samples are
            # handled one by one, so sim-time timers see every instant they are due at even
            # when this process stalls for a moment (depth is not part of QoS matching).
            self._clock_sub = self._add_subscription(
                _DdsSubscription(
                    self, "rosgraph_msgs/msg/Clock", "/clock", self._on_clock, CLOCK.with_depth(100), check=False
                )
            )
        self._ctx.add(self)

    # ------------------------------------------------------------------ graph

    def entities(self) -> discovery.NodeEntities:
        return discovery.NodeEntities(
            namespace=self.namespace,
            name=self.name,
            reader_gids=[s.reader.guid.bytes for s in self._subscriptions]
            + [e.reader_gid for e in self._service_endpoints()],
            writer_gids=[p.writer.guid.bytes for p in self._publishers]
            + [e.writer_gid for e in self._service_endpoints()],
        )

    def _service_endpoints(self) -> list[DdsService | DdsClient]:
        return [*self._services, *self._clients]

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
        rule = constraints or ParameterConstraints()
        value = self._params.declare(name, default, description, ignore_override=ignore_override, validate=rule.problem)
        self._live.declared(name, param_type(value, where=name), rule)
        return value

    def get_parameter(self, name: str) -> Any:
        return self._params.get(name)

    def set_parameter(self, name: str, value: Any) -> str | None:
        """As ``ros2 param set`` would on rclpy (this backend has no parameter services)."""
        if not self._params.has(name):
            return f"{name}: not declared"
        value = plain_value(value)
        problem = self._live.check(name, value)
        if problem is not None:
            if self._live.frozen:
                self.logger.warning(f"refused parameter change: {problem}")
            return problem
        problem = self._live.apply([(name, value)])  # logs a refusal itself
        if problem is not None:
            return problem
        self._params.set(name, value)
        return None

    def apply_live(self, name: str, apply: Callable[[Any], None]) -> None:
        self._live.register(name, apply)

    def parameter_read_only(self, name: str) -> bool:
        """Whether ``set_parameter(name, ...)`` is refused as read-only (the node spins, no applier)."""
        return self._live.read_only(name)

    # ------------------------------------------------------------------ endpoints

    def _resolve(self, topic: str) -> str:
        fqn = resolve_topic(topic, self.namespace, self.name)
        return self._ros_args.remap_topic(fqn, self.name, self.namespace)

    def create_publisher(self, type_name: str, topic: str, qos: QosProfile) -> _DdsPublisher:
        self._check_alive()
        pub = _DdsPublisher(self, normalize_type_name(type_name), self._resolve(topic), qos)
        self._publishers.append(pub)
        self._ctx.publish_graph()
        return pub

    def _add_subscription(self, sub: _DdsSubscription) -> _DdsSubscription:
        self._subscriptions.append(sub)
        self._waitset.attach(sub.condition)
        return sub

    def create_subscription(
        self, type_name: str, topic: str, callback: Callable[[Any], None], qos: QosProfile
    ) -> _DdsSubscription:
        self._check_alive()
        sub = self._add_subscription(
            _DdsSubscription(self, normalize_type_name(type_name), self._resolve(topic), callback, qos)
        )
        self._ctx.publish_graph()
        return sub

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> _DdsTimer:
        self._check_alive()
        timer = _DdsTimer(self, period_s, callback)
        self._timers.append(timer)
        return timer

    def create_steady_timer(self, period_s: float, callback: Callable[[], None]) -> _DdsTimer:
        self._check_alive()
        timer = _DdsTimer(self, period_s, callback, steady=True)
        self._steady_timers.append(timer)
        return timer

    def service_types(self, srv_type: str) -> tuple[type, type]:
        req_name, resp_name = service_type_names(srv_type)
        return idl_class(req_name), idl_class(resp_name)

    def create_service(self, srv_type: str, name: str, callback: Callable[[Any], Any]) -> bool:
        self._check_alive()
        try:
            service = DdsService(self, srv_type, self._resolve(name), callback)
        except QuadsafeError as exc:  # an unknown type, an invalid name, the topic taken by another type
            self.logger.error(f"service {name!r} not offered: {exc}")
            return False
        self._services.append(service)
        self._waitset.attach(service.condition)
        self._ctx.publish_graph()
        return True

    def create_client(self, srv_type: str, name: str) -> DdsClient:
        self._check_alive()
        client = DdsClient(self, srv_type, self._resolve(name))
        self._clients.append(client)
        self._waitset.attach(client.condition)
        self._ctx.publish_graph()
        return client

    def create_trigger_service(self, name: str, callback: Callable[[], tuple[bool, str]]) -> bool:
        return self.create_service("std_srvs/srv/Trigger", name, trigger_callback(name, callback, self.logger, self))

    def message(self, type_name: str) -> type:
        return idl_class(type_name)

    # ------------------------------------------------------------------ time

    def now(self) -> float:
        return self._clock.now()

    def time_msg(self, t: float) -> Any:
        sec, nanosec = seconds_to_stamp(t)
        return idl_class("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)

    def now_msg(self) -> Any:
        ns = self._clock.now_ns()
        return idl_class("builtin_interfaces/msg/Time")(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def _on_clock(self, msg: Any) -> None:
        self._clock.set_sim_time(msg.clock.sec, msg.clock.nanosec)
        # Sim-time timers fire per /clock step, so they see every sim instant they are due at.
        self._run_timers()

    def _run_timers(self) -> int:
        """Fire every due timer once; returns how many fired."""
        if not self._clock.timers_can_run():
            return 0
        now = self._clock.timer_now_ns()
        fired = 0
        for timer in list(self._timers):
            if self._halted():
                break
            fired += timer.run_if_due(now)
        self._timers = [t for t in self._timers if not t.cancelled]
        return fired

    def _run_steady_timers(self) -> int:
        """Fire every due steady (wall-clock) timer once, on any clock; returns how many fired."""
        now = time.monotonic_ns()
        fired = 0
        for timer in list(self._steady_timers):
            if self._halted():
                break
            fired += timer.run_if_due(now)
        self._steady_timers = [t for t in self._steady_timers if not t.cancelled]
        return fired

    # ------------------------------------------------------------------ executor

    def ok(self) -> bool:
        return not self._shutdown

    def _check_alive(self) -> None:
        if self._shutdown:
            raise QuadsafeError(f"node {self.fully_qualified_name} is shut down")

    def _wait_budget(self, timeout_s: float) -> float:
        budget = max(0.0, timeout_s)
        if not self._clock.use_sim_time and self._timers:
            now = self._clock.timer_now_ns()
            for t in self._timers:
                w = t.schedule.wait_ns(now)
                if w is not None:
                    budget = min(budget, w / 1e9)
        steady_now = time.monotonic_ns()
        for t in self._steady_timers:
            w = t.schedule.wait_ns(steady_now)
            if w is not None:
                budget = min(budget, w / 1e9)
        for c in self._clients:
            due = c.next_deadline()
            if due is not None:
                budget = min(budget, max(0.0, due - steady_now / 1e9))
        return min(budget, _MAX_WAIT_S)

    def _wake(self) -> None:
        """Wake the WaitSet: a client has a result to deliver (thread-safe)."""
        with contextlib.suppress(Exception):
            self._guard.set(True)

    def spin_once(self, timeout_s: float = 0.1) -> None:
        """Wait up to ``timeout_s`` for work, then run every ready callback and due timer."""
        from cyclonedds.util import duration

        if self._shutdown:
            return
        if not self._params_checked:
            # All parameters are declared by the time a node first spins: any override left
            # over names a parameter that does not exist (a typo in a file or on the command line).
            self._params_checked = True
            self._live.freeze()
            self._params.check_unknown()
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            budget = self._wait_budget(deadline - time.monotonic())
            triggered = self._waitset.wait(duration(seconds=budget)) if budget > 0 else 1
            if self._halted():
                return
            ran = 0
            if triggered:
                self._guard.take()
                clock = getattr(self, "_clock_sub", None)
                others = [s for s in self._subscriptions if s is not clock]
                if clock is not None:  # on sim time: in the order written, /clock one sample at a time
                    ran += dispatch_in_order(clock, others, self._halted)
                else:
                    for sub in others:
                        ran += sub.dispatch()
                        if self._halted():
                            break
                if self._halted():
                    return
                for service in list(self._services):
                    ran += service.dispatch()
                    if self._halted():
                        return
                for client in list(self._clients):
                    ran += client.dispatch()
                    if self._halted():
                        return
            for client in list(self._clients):
                ran += client.complete()  # timeouts, and calls refused before they were sent
                if self._halted():
                    return
            if not self._clock.use_sim_time:
                ran += self._run_timers()
            ran += self._run_steady_timers()
            if ran or time.monotonic() >= deadline:
                return

    def spin(self) -> None:
        """Run callbacks and timers until shutdown(), SIGINT or SIGTERM; then return.

        A signal lets the callback that runs finish and starts no other (stopping.py).
        After it the node is still usable (``ok()`` stays true until ``shutdown()``: the
        caller may publish a last command), as on rclpy; after shutdown() it has left
        the graph.
        """
        self._spinning = True
        try:
            with StopSignals() as stop, stop.spinning():
                self._stop = stop
                while not self._shutdown and not stop.requested:
                    self.spin_once(_MAX_WAIT_S)
                if stop.requested and not self._shutdown:
                    self.logger.info("interrupted, shutting down")
        except KeyboardInterrupt:  # off the main thread Ctrl-C is the main thread's, raised here
            self.logger.info("interrupted, shutting down")
        finally:
            self._stop = None
            self._spinning = False
            if self._shutdown:
                self._leave()

    def _halted(self) -> bool:
        """Stop dispatching: shut down, or a signal asked spin() to return."""
        return self._shutdown or (self._stop is not None and self._stop.requested)

    def shutdown(self) -> None:
        """Stop spinning, leave the graph and release the endpoints (idempotent, signal-safe)."""
        if self._shutdown:
            return
        self._shutdown = True
        # The participant may already be gone at interpreter exit.
        with contextlib.suppress(Exception):
            self._guard.set(True)
        if not self._spinning:
            # From a signal handler during spin() only the flag is set; spin() then leaves.
            self._leave()

    def _leave(self) -> None:
        if self._left:
            return
        self._left = True
        with contextlib.suppress(Exception):
            self._ctx.remove(self)
        for sub in self._subscriptions:
            with contextlib.suppress(Exception):
                self._waitset.detach(sub.condition)
        for endpoint in self._service_endpoints():
            with contextlib.suppress(Exception):
                self._waitset.detach(endpoint.condition)
            endpoint.close()
        self._services.clear()
        self._clients.clear()
        self._subscriptions.clear()
        self._publishers.clear()
        self._timers.clear()
        self._steady_timers.clear()
