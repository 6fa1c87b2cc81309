"""The behaviour both backends share (see ``interface.py``): NaN guards and callback guards.

- :func:`finite_check` finds the first NaN/Inf float in any backend's message;
- :class:`DropLog` rate-limits "dropped message on <topic>" warnings;
- :func:`guarded_subscription_callback` / :func:`guarded_timer_callback` wrap user
  callbacks so a non-finite message is dropped and a QuadsafeError is logged, not fatal
  (except the types of :data:`NAN_CARRIES_MEANING`, whose NaNs are data the consumer judges
  element by element);
- :func:`refuse_non_finite` is the publishers' check: a NaN never reaches the vehicle;
- :func:`guarded_service_callback` wraps a service server's callback: a request with a
  non-finite float, an exception, or a response that is not one (or not finite) is logged
  and answered with a zero response, never fatal;
- :func:`trigger_callback` turns ``callback() -> (success, message)`` into a
  std_srvs/srv/Trigger server callback (``create_trigger_service`` on both backends).
"""

from __future__ import annotations

import array
import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.interface import Logger, Node

__all__ = [
    "NAN_CARRIES_MEANING",
    "DropLog",
    "finite_check",
    "guarded_service_callback",
    "guarded_subscription_callback",
    "guarded_timer_callback",
    "refuse_non_finite",
    "trigger_callback",
]


NAN_CARRIES_MEANING: frozenset[str] = frozenset(
    {
        "motion_capture_tracking_interfaces/msg/NamedPoseArray",
        "motion_capture_tracking_interfaces/msg/NamedPoseArrayV2",
    }
)
"""Types in which a NaN is a documented value, not a fault: motion_capture_tracking reports a
body tracked by a single marker with a NaN orientation (position only). Dropping the whole
frame for it would blind every other body of that frame, so these reach the subscriber,
which must judge each element (mocap_bridge's sources do)."""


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
    topic: str, callback: Callable[[Any], None], logger: Logger, drops: DropLog, type_name: str = ""
) -> Callable[[Any], None]:
    """Wrap a user callback: drop non-finite messages (unless ``type_name`` is one of
    :data:`NAN_CARRIES_MEANING`), log QuadsafeErrors, keep spinning."""
    check_finite = type_name not in NAN_CARRIES_MEANING

    def deliver(msg: Any) -> None:
        bad = finite_check(msg) if check_finite else None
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


def refuse_non_finite(topic: str, msg: Any, logger: Logger, type_name: str = "") -> bool:
    """True if ``msg`` may be sent; logs an error naming the field otherwise.

    A type of :data:`NAN_CARRIES_MEANING` may carry NaNs (a mocap stand-in publishing a
    position-only body); none of them is a command to the vehicle.
    """
    if type_name in NAN_CARRIES_MEANING:
        return True
    bad = finite_check(msg)
    if bad is None:
        return True
    logger.error(f"refused to publish on {topic}: non-finite value in field {bad}")
    return False


def guarded_service_callback(
    service: str, callback: Callable[[Any], Any], response_cls: type, logger: Logger
) -> Callable[[Any], Any]:
    """``callback(request) -> response`` made safe for a server (both backends; see the module docstring)."""

    def serve(request: Any) -> Any:
        bad = finite_check(request)
        if bad is not None:
            logger.warning(f"service {service}: non-finite value in request field {bad}; answering a zero response")
            return response_cls()
        try:
            response = callback(request)
        except Exception as exc:  # never kills the node: logged, a zero response goes back
            logger.error(f"service {service}: callback raised {type(exc).__name__}: {exc}; answering a zero response")
            return response_cls()
        if not isinstance(response, response_cls):
            logger.error(
                f"service {service}: callback returned {type(response).__name__}, not a {response_cls.__name__};"
                " answering a zero response"
            )
            return response_cls()
        bad = finite_check(response)
        if bad is not None:
            logger.error(f"service {service}: non-finite value in response field {bad}; answering a zero response")
            return response_cls()
        return response

    return serve


def trigger_callback(
    name: str, callback: Callable[[], tuple[bool, str]], logger: Logger, node: Node
) -> Callable[[Any], Any]:
    """A std_srvs/srv/Trigger server callback answering ``callback()``'s (success, message).

    A QuadsafeError from ``callback`` is logged and answered as (False, its text); any other
    exception is the server's to handle (``create_service``: logged, a zero response).
    """
    response_cls = node.service_types("std_srvs/srv/Trigger")[1]

    def serve(request: Any) -> Any:
        try:
            ok, text = callback()
        except QuadsafeError as exc:
            logger.error(f"service {name}: {exc}")
            ok, text = False, str(exc)
        response = response_cls()
        response.success, response.message = bool(ok), str(text)
        return response

    return serve
