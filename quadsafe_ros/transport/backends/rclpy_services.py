"""Services on rclpy (Jazzy): the interface's ServiceClient and server callback over rclpy's own.

rclpy calls used (Jazzy 7.1 sources):

- ``rosidl_runtime_py.utilities.get_service('pkg/srv/Name')`` -> the srv class (``.Request``,
  ``.Response``);
- ``Node.create_service(srv_type, srv_name, callback)`` (``callback(request, response) ->
  response``, QoS ``qos_profile_services_default``), ``Node.create_client(srv_type, srv_name)``;
- ``Client.service_is_ready()``, ``Client.call_async(request) -> Future``,
  ``Client.remove_pending_request(future)`` (a late reply then finds no future),
  ``Future.add_done_callback(cb)``: the executor sets the reply's result in ``spin_once``
  and runs the done callbacks as its tasks, in the spin thread;
- ``Node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))`` for a
  call's timeout, ``Timer.cancel()``, ``Node.destroy_timer(timer)``;
- ``Node.create_guard_condition(callback)`` / ``GuardCondition.trigger()``: a refused call's
  ``on_done`` runs at the next spin, in the spin thread, as on the DDS backend.

This module imports without ROS: rclpy is imported inside the functions that need it.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable
from typing import Any

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.guards import finite_check
from quadsafe_ros.transport.messages.types import normalize_service_type

# The owning RclpyNode (rclpy_backend.py, which imports this module: typed loosely to keep imports one-way).
_Owner = Any

__all__ = ["RclpyClient", "service_class"]

OnDone = Callable[[Any, str], None]


def service_class(srv_type: str) -> Any:
    """The rclpy srv class of ``pkg/srv/Name``; QuadsafeError naming the package to install if absent."""
    from rosidl_runtime_py.utilities import get_service

    name = normalize_service_type(srv_type)
    try:
        return get_service(name)
    except (ImportError, AttributeError, ValueError) as exc:
        pkg = name.split("/", 1)[0]
        raise QuadsafeError(
            f"service type {name!r} is not available under rclpy ({exc}): install its package "
            f"(apt install ros-$ROS_DISTRO-{pkg.replace('_', '-')}, or build it into your workspace)"
        ) from None


class _Call:
    """One call in flight: its done callback, future and timeout timer; ``finished`` once reported."""

    def __init__(self, on_done: OnDone) -> None:
        self.on_done = on_done
        self.future: Any = None
        self.timer: Any = None
        self.finished = False


class RclpyClient:
    """interface.ServiceClient on an rclpy Client."""

    def __init__(self, owner: _Owner, srv_type: str, name: str) -> None:
        self._owner = owner
        self.srv_type = normalize_service_type(srv_type)
        self._srv = service_class(srv_type)
        self._client = owner._node.create_client(self._srv, name)
        self.service = str(self._client.service_name)
        self._calls: set[_Call] = set()
        self._refused: collections.deque[tuple[OnDone, str]] = collections.deque()
        self._wake = owner._node.create_guard_condition(self._flush_refused)

    def service_is_ready(self) -> bool:
        try:
            return bool(self._client.service_is_ready())
        except Exception:  # destroyed with the node
            return False

    def call_async(self, request: Any, on_done: OnDone, timeout_s: float) -> None:
        try:
            reason = self._send(request, on_done, timeout_s)
        except Exception as exc:  # rclpy's own refusal (a string or int out of range...)
            reason = f"cannot send the request: {exc}"
        if reason:
            self._refused.append((on_done, f"service {self.service}: {reason}"))
            try:
                self._wake.trigger()
            except Exception:  # destroyed with the node: no on_done after shutdown
                self._refused.clear()

    def _send(self, request: Any, on_done: OnDone, timeout_s: float) -> str:
        if isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float)) or not math.isfinite(timeout_s):
            return f"timeout_s must be a finite number of seconds, got {timeout_s!r}"
        if timeout_s <= 0:
            return f"timeout_s must be > 0, got {timeout_s!r}"
        if not isinstance(request, self._srv.Request):
            return f"expected a {self.srv_type} request (node.service_types), got {type(request).__name__}"
        bad = finite_check(request)
        if bad is not None:
            return f"refused to send a non-finite value in request field {bad}"
        if not self._owner.ok():
            return "the node is shut down"
        if not self.service_is_ready():
            return "no server is available"
        from rclpy.clock import Clock, ClockType

        call = _Call(on_done)
        call.timer = self._owner._node.create_timer(
            float(timeout_s), lambda: self._timed_out(call), clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        try:
            call.future = self._client.call_async(request)
        except Exception:
            self._end(call)
            raise
        self._calls.add(call)
        call.future.add_done_callback(lambda future: self._replied(call, future))
        return ""

    def _end(self, call: _Call) -> None:
        call.finished = True
        self._calls.discard(call)
        if call.timer is not None:
            call.timer.cancel()
            self._owner._node.destroy_timer(call.timer)
            call.timer = None

    def _replied(self, call: _Call, future: Any) -> None:
        if call.finished or future.cancelled():
            return
        self._end(call)
        response = future.result()
        bad = finite_check(response)
        if bad is not None:
            self._run(call.on_done, None, f"service {self.service}: non-finite value in reply field {bad}")
        else:
            self._run(call.on_done, response, "")

    def _timed_out(self, call: _Call) -> None:
        if call.finished:
            return
        self._end(call)
        if call.future is not None:
            self._client.remove_pending_request(call.future)
        self._run(call.on_done, None, f"service {self.service}: no reply (timed out)")

    def _flush_refused(self) -> None:
        while self._refused:
            on_done, reason = self._refused.popleft()
            self._run(on_done, None, reason)

    def _run(self, on_done: OnDone, response: Any, reason: str) -> None:
        try:
            on_done(response, reason)
        except QuadsafeError as exc:
            self._owner.logger.error(f"service {self.service}: done callback: {exc}")

    def close(self) -> None:
        """Forget every call in flight (their timers cancelled): after shutdown no ``on_done`` runs."""
        for call in list(self._calls):
            self._end(call)
            if call.future is not None:
                self._client.remove_pending_request(call.future)
        self._refused.clear()
