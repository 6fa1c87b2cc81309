"""Liveness between the sim (or the Crazyflie link), the controller and the monitor (issue 12, finding 5).

Two mechanisms, both timed on a wall (steady) clock so that they still work when sim
time stops (a dead simulator stops ``/clock``, and every ROS-time timer freezes with it):

- **Heartbeats.** Each node publishes ``heartbeat`` (quadsafe_msgs/Heartbeat: its role
  and mode) at :data:`HEARTBEAT_RATE_HZ` on a steady timer; a peer that has not been heard
  for its timeout is *silent*. A :class:`SilenceWatch` tracks one peer.
- **The wall-clock pose watchdog** of the controller: no pose for
  :func:`wall_timeout` of wall time is a failsafe, whatever ROS time says.

What each node does when a peer falls silent is :data:`LIVENESS_RULES` (one row per
pair; ``ros/quadsafe_ros/README.md`` "Liveness" has the same table) and
:func:`reaction`; the supervisor applies the controller's rows
(:meth:`Supervisor.on_monitor_alive`, :meth:`Supervisor.on_pose_silence`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from quadsafe_ros.control.supervisor import AIRBORNE, FlightMode
from quadsafe_ros.errors import ParameterError

__all__ = [
    "HEARTBEAT_RATE_HZ",
    "HEARTBEAT_TIMEOUT_S",
    "LIVENESS_RULES",
    "LivenessRule",
    "Reaction",
    "Role",
    "SilenceWatch",
    "reaction",
    "wall_timeout",
]

HEARTBEAT_RATE_HZ = 10.0
"""Hz: every node's heartbeat rate (steady timer). Ten per timeout: one lost is nothing."""
HEARTBEAT_TIMEOUT_S = 1.0
"""s of wall time without a heartbeat: the peer is silent. The monitor is a checker outside the
control loop (the verified tube holds without it), so a second is a deliberate compromise
between noticing its death and a false abort when a loaded machine delays a process."""


class Role(StrEnum):
    SIM = "sim"
    LINK = "link"
    CONTROLLER = "controller"
    MONITOR = "monitor"


class Reaction(StrEnum):
    NONE = "none"
    ABORT = "abort"  # hover, then land (ABORTING)
    REFUSE_GO = "refuse_go"  # nothing arms
    FAILSAFE = "failsafe"  # the latched failsafe descent
    MOTORS_OFF = "motors_off"
    REPORT = "report"  # log it at error level and say it in the node's status


@dataclass(frozen=True)
class LivenessRule:
    observer: Role
    silent: Role
    how: str  # how the observer notices
    flying: Reaction  # what it does while the vehicle flies (ARMED, TRACKING, VIOLATION, ABORTING)
    grounded: Reaction  # ... otherwise
    text: str


LIVENESS_RULES: tuple[LivenessRule, ...] = (
    LivenessRule(
        Role.SIM,
        Role.CONTROLLER,
        "no command for command_timeout_s (0.5 s of sim time; in lockstep after lockstep_timeout_s = 1 s of "
        "wall time it runs free first)",
        Reaction.MOTORS_OFF,
        Reaction.NONE,
        "motors off (the firmware levels out at 0.5 s without a setpoint and stops the motors at 2 s; "
        "the sim takes the earlier figure)",
    ),
    LivenessRule(
        Role.LINK,
        Role.CONTROLLER,
        "no controller_status for status_timeout_s (0.5 s)",
        Reaction.FAILSAFE,
        Reaction.NONE,
        "the link's failsafe: land (or stop); should the link die too, the firmware's watchdog "
        "levels out after 0.5 s and stops the motors after 2 s",
    ),
    LivenessRule(
        Role.MONITOR,
        Role.CONTROLLER,
        f"no controller heartbeat for {HEARTBEAT_TIMEOUT_S:g} s of wall time",
        Reaction.REPORT,
        Reaction.REPORT,
        "logged at error level and said in every tracking_status detail until it is heard again",
    ),
    LivenessRule(
        Role.CONTROLLER,
        Role.MONITOR,
        f"no monitor heartbeat for monitor_timeout_s ({HEARTBEAT_TIMEOUT_S:g} s) of wall time",
        Reaction.ABORT,
        Reaction.REFUSE_GO,
        "a flight is aborted (hover, then land); before take-off go is refused until it is heard",
    ),
    LivenessRule(
        Role.CONTROLLER,
        Role.SIM,
        "no pose for the wall-clock pose timeout (wall_timeout: pose_timeout_s / min(1, real_time_factor), "
        "at least wall_pose_timeout_min_s) on a steady timer: it fires when /clock stops",
        Reaction.FAILSAFE,
        Reaction.NONE,
        "the latched failsafe (descent, then motors off); READY goes back to WAITING",
    ),
    LivenessRule(
        Role.CONTROLLER,
        Role.LINK,
        "no pose (the link forwards none; mocap stops), the same wall-clock pose watchdog",
        Reaction.FAILSAFE,
        Reaction.NONE,
        "the latched failsafe; the firmware's own watchdog stops a vehicle the link no longer feeds",
    ),
)


def reaction(observer: Role, silent: Role, mode: FlightMode) -> Reaction:
    """What ``observer`` does when ``silent`` falls silent while the vehicle is in ``mode`` (the table)."""
    for rule in LIVENESS_RULES:
        if rule.observer == observer and rule.silent == silent:
            return rule.flying if mode in AIRBORNE else rule.grounded
    return Reaction.NONE


def wall_timeout(timeout_s: float, real_time_factor: float, minimum_s: float = 0.0) -> float:
    """Wall-clock seconds that stand for ``timeout_s`` of ROS time: ``timeout_s / min(1, rtf)``, at least ``minimum_s``.

    A sim slower than real time (rtf < 1) takes longer in wall time for the same sim time;
    one faster than real time (rtf > 1) is not scaled down, so the watchdog never fires
    before the ROS-time one would. ``real_time_factor`` 0 (lockstep, as fast as the graph
    can go: its pace is not known) counts as 1; ``minimum_s`` covers that case.
    """
    for name, v in (("timeout_s", timeout_s), ("real_time_factor", real_time_factor), ("minimum_s", minimum_s)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ParameterError(f"liveness.{name}", f"must be a finite number >= 0, got {v!r}")
    rtf = 1.0 if real_time_factor == 0 else min(1.0, float(real_time_factor))
    return max(float(timeout_s) / rtf, float(minimum_s))


class SilenceWatch:
    """One peer's liveness on a steady clock: heard within ``timeout_s``, or silent.

    Until the first :meth:`heard` the peer is silent (a node that was never heard is not
    alive). :meth:`changed` reports each transition once.
    """

    def __init__(self, timeout_s: float) -> None:
        if isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float)) or not timeout_s > 0:
            raise ParameterError("liveness.timeout_s", f"must be > 0 s, got {timeout_s!r}")
        if not math.isfinite(timeout_s):
            raise ParameterError("liveness.timeout_s", f"must be finite, got {timeout_s!r}")
        self.timeout_s = float(timeout_s)
        self.last: float | None = None
        self._alive = False

    def heard(self, now: float) -> None:
        self.last = now

    def silent_for(self, now: float) -> float:
        """Seconds since last heard (inf if never)."""
        return math.inf if self.last is None else max(0.0, now - self.last)

    def alive(self, now: float) -> bool:
        return self.silent_for(now) <= self.timeout_s

    def changed(self, now: float) -> bool | None:
        """The new liveness if it changed since the last call, else None."""
        alive = self.alive(now)
        if alive == self._alive:
            return None
        self._alive = alive
        return alive
