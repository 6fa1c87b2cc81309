"""The transport interface the nodes use, and nothing else: ``create_node`` and what it returns.

Two backends implement it: real rclpy on a Jazzy machine (``rclpy_backend``) and Cyclone
DDS speaking the ROS 2 wire format without ROS (``dds_backend``). ``backend="auto"``
picks rclpy when it can be imported, else DDS; ``QUADSAFE_TRANSPORT=rclpy|dds`` in the
environment overrides "auto".

Both backends share the behaviour defined here:

- a received message with a NaN/Inf float anywhere, or one that fails to deserialise, is
  dropped with a warning naming the topic (rate-limited), and the node keeps running;
- a publisher refuses (and logs) a message with a non-finite float instead of sending
  it: a NaN must never reach the vehicle;
- a QuadsafeError raised by a user callback (bad input detected by the node) is logged
  with the topic or timer and does not stop ``spin()``; any other exception propagates.
"""

from __future__ import annotations

import array
import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, Literal, Protocol, TypeVar

import numpy as np

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.transport.qos import QosProfile

__all__ = [
    "Logger",
    "Node",
    "Publisher",
    "Subscription",
    "Timer",
    "create_node",
    "run_node",
    "finite_check",
    "rclpy_available",
]

BackendName = Literal["auto", "rclpy", "dds"]
T = TypeVar("T")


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
        self, name: str, default: Any, description: str = "", *, ignore_override: bool = False
    ) -> Any:
        """Declare a parameter typed by ``default``; returns the value in effect.

        An override of the wrong type raises ParameterError naming both types; the caller
        may then log it and declare again with ``ignore_override=True`` (rclpy's own
        keyword) to keep running on the default.
        """
        ...

    def get_parameter(self, name: str) -> Any: ...

    def create_publisher(self, type_name: str, topic: str, qos: QosProfile) -> Publisher: ...

    def create_subscription(
        self, type_name: str, topic: str, callback: Callable[[Any], None], qos: QosProfile
    ) -> Subscription: ...

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer: ...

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


def rclpy_available() -> bool:
    """True when rclpy can be imported (a sourced ROS 2 environment)."""
    import importlib.util

    try:
        return importlib.util.find_spec("rclpy") is not None
    except (ImportError, ValueError):
        return False


def create_node(
    name: str,
    *,
    namespace: str = "",
    argv: Sequence[str] | None = None,
    backend: BackendName = "auto",
) -> Node:
    """Create a node on the chosen backend.

    ``argv`` is the process's argument list (``sys.argv`` when None): its ``--ros-args``
    section sets parameters, remaps, the namespace and the node name as ``ros2 run`` does.
    """
    if argv is None:
        argv = list(sys.argv)
    chosen = backend
    if chosen == "auto":
        env = os.environ.get("QUADSAFE_TRANSPORT", "").strip().lower()
        if env in ("rclpy", "dds"):
            chosen = env  # type: ignore[assignment]
        elif env:
            raise ParameterError("QUADSAFE_TRANSPORT", f"must be 'rclpy' or 'dds', got {env!r}")
        else:
            chosen = "rclpy" if rclpy_available() else "dds"
    if chosen == "rclpy":
        from quadsafe_ros.transport.backends.rclpy_backend import RclpyNode

        return RclpyNode(name, namespace=namespace, argv=argv)
    if chosen == "dds":
        from quadsafe_ros.transport.backends.dds_backend import DdsNode

        return DdsNode(name, namespace=namespace, argv=argv)
    raise ParameterError("backend", f"must be 'auto', 'rclpy' or 'dds', got {backend!r}")


def run_node(
    name: str,
    build: Callable[[Node], T],
    argv: Sequence[str] | None = None,
    *,
    on_exit: Callable[[T], None] | None = None,
    refusals: Sequence[tuple[type[QuadsafeError], int, str]] = (),
) -> int:
    """The life of a node process, shared by every node's ``main()``.

    Creates the node, builds the node object with ``build(node)``, spins until Ctrl-C /
    SIGTERM / shutdown, then calls ``on_exit(obj)`` (e.g. the controller's final stop
    command) while the node can still publish, and shuts down. A QuadsafeError while
    building is logged and gives exit status 2 ("cannot start"), or the status and words
    of the first matching ``refusals`` entry (exception type, status, what).
    """
    node = create_node(name, argv=argv)
    try:
        obj = build(node)
    except QuadsafeError as exc:
        code, what = next(((c, w) for kind, c, w in refusals if isinstance(exc, kind)), (2, "cannot start"))
        node.logger.error(f"{what}: {exc}")
        node.shutdown()
        return code
    try:
        node.spin()
    except KeyboardInterrupt:
        pass  # a backend that lets Ctrl-C through: the same orderly exit
    finally:
        if on_exit is not None:
            on_exit(obj)
        node.shutdown()
    return 0


# ------------------------------------------------------------------ shared behaviour


def _fields(msg: Any) -> list[str] | None:
    """Field names of a message object (rclpy class or dataclass), or None for a non-message."""
    getter = getattr(type(msg), "get_fields_and_field_types", None)
    if getter is not None:
        return list(getter().keys())
    if dataclasses.is_dataclass(msg) and not isinstance(msg, type):
        return [f.name for f in dataclasses.fields(msg) if not f.name.startswith("__")]
    return None


def finite_check(msg: Any, path: str = "") -> str | None:
    """Path of the first NaN/Inf float in a message ('pose.position.x', 'points[3].z'), or None.

    Works on rclpy messages, Cyclone IdlStruct messages and rosbags messages alike.
    """
    if isinstance(msg, float):
        return None if math.isfinite(msg) else (path or "value")
    if isinstance(msg, (bool, int, str, bytes)) or msg is None:
        return None
    if isinstance(msg, np.ndarray):
        if msg.dtype.kind in "fc":
            bad = np.flatnonzero(~np.isfinite(msg))
            return f"{path}[{int(bad[0])}]" if bad.size else None
        if msg.dtype.kind == "O":
            msg = list(msg)
        else:
            return None
    if isinstance(msg, array.array):
        if msg.typecode in "fd":
            for i, x in enumerate(msg):
                if not math.isfinite(x):
                    return f"{path}[{i}]"
        return None
    if isinstance(msg, (list, tuple)):
        for i, item in enumerate(msg):
            bad_path = finite_check(item, f"{path}[{i}]")
            if bad_path is not None:
                return bad_path
        return None
    names = _fields(msg)
    if names is None:
        if isinstance(msg, np.floating):
            return None if math.isfinite(float(msg)) else (path or "value")
        return None
    for name in names:
        bad_path = finite_check(getattr(msg, name), f"{path}.{name}" if path else name)
        if bad_path is not None:
            return bad_path
    return None


class DropLog:
    """Rate-limited "dropped message on <topic>" warnings: at most one per interval per topic and kind."""

    def __init__(self, logger: Logger, interval_s: float = 1.0) -> None:
        self._logger = logger
        self._interval = interval_s
        self._last: dict[tuple[str, str], float] = {}
        self._suppressed: dict[tuple[str, str], int] = {}
        self.total: dict[str, int] = {}

    def drop(self, topic: str, reason: str, kind: str = "non-finite") -> None:
        """Count a dropped message; log it unless one of this kind was logged within the interval."""
        self.total[topic] = self.total.get(topic, 0) + 1
        key = (topic, kind)
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self._interval:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        extra = self._suppressed.pop(key, 0)
        more = f" ({extra} more dropped since the last report)" if extra else ""
        self._logger.warning(f"dropped message on {topic}: {reason}{more}")
        self._last[key] = now


def guarded_subscription_callback(
    topic: str, callback: Callable[[Any], None], logger: Logger, drops: DropLog
) -> Callable[[Any], None]:
    """Wrap a user callback: drop non-finite messages, log QuadsafeErrors, keep spinning."""

    def deliver(msg: Any) -> None:
        bad = finite_check(msg)
        if bad is not None:
            drops.drop(topic, f"non-finite value in field {bad}")
            return
        try:
            callback(msg)
        except QuadsafeError as exc:
            logger.error(f"callback for {topic} rejected a message: {exc}")

    return deliver


def guarded_timer_callback(label: str, callback: Callable[[], None], logger: Logger) -> Callable[[], None]:
    def fire() -> None:
        try:
            callback()
        except QuadsafeError as exc:
            logger.error(f"timer {label}: {exc}")

    return fire


def refuse_non_finite(topic: str, msg: Any, logger: Logger) -> bool:
    """True if ``msg`` may be sent; logs an error naming the field otherwise."""
    bad = finite_check(msg)
    if bad is None:
        return True
    logger.error(f"refused to publish on {topic}: non-finite value in field {bad}")
    return False
