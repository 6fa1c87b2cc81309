"""ROS time for the DDS backend: system time, or ``/clock`` when ``use_sim_time`` is true.

Semantics follow rclpy's TimeSource and rcl timers:

- with ``use_sim_time`` the clock reads the last ``rosgraph_msgs/Clock`` received on
  ``/clock`` (subscribed with rclpy's QoS: best-effort, volatile, keep-last 1) and is
  zero until the first one arrives; timers then run on sim time and never fire at zero;
- a timer first fires one period after it was created and then every period; when it
  falls behind it skips the missed periods (rcl_timer_call); when time jumps backwards
  (a simulator reset) it re-arms one period after the new time.
"""

from __future__ import annotations

import math
import time

from quadsafe_ros.errors import ParameterError

__all__ = ["RosClock", "TimerSchedule", "seconds_to_stamp", "stamp_to_seconds"]

NS_PER_S = 1_000_000_000


def seconds_to_stamp(t: float) -> tuple[int, int]:
    """Seconds -> (sec, nanosec) of builtin_interfaces/Time; t must be finite and >= 0."""
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0:
        raise ParameterError("time", f"must be a finite number >= 0 s, got {t!r}")
    ns = round(t * NS_PER_S)
    sec, nanosec = divmod(ns, NS_PER_S)
    if sec > 2**31 - 1:
        raise ParameterError("time", f"{t} s does not fit builtin_interfaces/Time (int32 seconds)")
    return int(sec), int(nanosec)


def stamp_to_seconds(sec: int, nanosec: int) -> float:
    """(sec, nanosec) -> seconds as float."""
    return sec + nanosec * 1e-9


class RosClock:
    """The node clock: ``time.time_ns()``, or the last ``/clock`` sample with sim time."""

    def __init__(self, use_sim_time: bool = False) -> None:
        self.use_sim_time = bool(use_sim_time)
        self._sim_ns = 0
        self.received = False

    def now_ns(self) -> int:
        if self.use_sim_time:
            return self._sim_ns
        return time.time_ns()

    def now(self) -> float:
        return self.now_ns() / NS_PER_S

    def set_sim_time(self, sec: int, nanosec: int) -> None:
        """Update from a /clock message (ignored without use_sim_time, as in rclpy)."""
        self._sim_ns = int(sec) * NS_PER_S + int(nanosec)
        self.received = True

    def timer_now_ns(self) -> int:
        """Time timers run on: sim time, or a monotonic clock (immune to wall-clock steps)."""
        return self._sim_ns if self.use_sim_time else time.monotonic_ns()

    def timers_can_run(self) -> bool:
        """Sim-time timers wait for the first /clock message (time is zero until then)."""
        return not self.use_sim_time or (self.received and self._sim_ns > 0)


class TimerSchedule:
    """When a periodic timer is due, in nanoseconds of its clock."""

    def __init__(self, period_s: float, start_ns: int | None) -> None:
        if isinstance(period_s, bool) or not isinstance(period_s, (int, float)) or not math.isfinite(period_s):
            raise ParameterError("timer period", f"must be a finite number of seconds, got {period_s!r}")
        if period_s <= 0:
            raise ParameterError("timer period", f"must be > 0 s, got {period_s}")
        self.period_ns = max(1, round(period_s * NS_PER_S))
        # None: not armed yet (sim time has not started); armed on the first valid time.
        self.next_ns: int | None = None if start_ns is None else start_ns + self.period_ns
        self.last_ns: int | None = start_ns

    def arm(self, now_ns: int) -> None:
        self.last_ns = now_ns
        self.next_ns = now_ns + self.period_ns

    def due(self, now_ns: int) -> bool:
        """True when the timer should fire now (and re-arms it); handles backward jumps."""
        if self.next_ns is None:
            self.arm(now_ns)
            return False
        if self.last_ns is not None and now_ns < self.last_ns:
            self.arm(now_ns)  # time went backwards: start over from the new time
            return False
        if now_ns < self.next_ns:
            return False
        missed = (now_ns - self.next_ns) // self.period_ns
        self.last_ns = now_ns
        self.next_ns += (missed + 1) * self.period_ns
        return True

    def wait_ns(self, now_ns: int) -> int | None:
        """Nanoseconds until due (0 if due), or None if not armed."""
        if self.next_ns is None:
            return None
        return max(0, self.next_ns - now_ns)
