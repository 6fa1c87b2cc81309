"""Flight supervisor: the arming gate of thesis 5.2 and the failsafes, as a pure state machine.

The guarantee of Corollary 3 holds only from a certified initial state (4.62)
and only while its assumptions hold. The supervisor therefore

- holds the vehicle at the trajectory's start (``ARMED``, hovering) until the
  certified-initial-state gate has held continuously for ``arm_hold_s``
  (the thesis's Webots runs armed once V1(0), Psi(0) and the e_w energy were
  under their thresholds while hovering at the start);
- then tracks (``TRACKING``), with trajectory time measured from that instant;
- goes to ``FAILSAFE`` (latched) on stale or invalid pose, a lost command
  link, a controller singularity or an operator stop, and optionally on a bound
  violation reported by the monitor (``VIOLATION`` is reported either way).

The hover before tracking is covered too (no guarantee holds there, Theorem 4.3.1 starts
at the arming instant): a gate that has not held within ``arm_timeout_s`` of arming, and
a hover that diverges (:meth:`Supervisor.on_hover`: once the hover has been within its
bounds, ||e_p|| beyond the position bound, L_p, or Psi beyond the attitude bound, Psi_bar)
both go to ``FAILSAFE``, i.e. a landing rather than a hover that goes on or drifts away.

Operator control (issue 12): nothing arms without the operator's ``go``. With a
trajectory and a fresh pose the supervisor is ``READY`` (nothing flies); :meth:`Supervisor.on_go`
arms it (``require_go=False`` arms at once: the SIL's automatic go, and the Crazyflie link,
which follows the controller's report). :meth:`Supervisor.on_abort` (``ABORTING``: hover
where the vehicle is for ``abort_hover_s``, then land straight down; the controller flies
that descent, :class:`~quadsafe_ros.control.abort.AbortPlan`) ends in ``LANDED``;
:meth:`Supervisor.on_emergency` (``EMERGENCY``: motors off) latches from any state. A
monitor that falls silent (:meth:`Supervisor.on_monitor_alive`, from the heartbeats of
:mod:`~quadsafe_ros.control.liveness`) aborts a flight and refuses ``go`` otherwise.

    WAITING --plan + fresh pose--> READY --go--> ARMED --gate held--> TRACKING
    READY --pose stale--> WAITING; ARMED/TRACKING/VIOLATION --abort, monitor silent--> ABORTING --> LANDED
    any --emergency--> EMERGENCY (latched); any flying --stale pose, ...--> FAILSAFE (latched)

It holds no ROS and no math of the controller: nodes feed it events and it
returns what to command. The failsafe command is defined in
:meth:`Supervisor.failsafe_thrust`: a controlled descent at a fraction of the
hover thrust with zero torque for ``failsafe_descent_s``, then motors off
(what the Crazyflie firmware's own supervisor does on a lost setpoint stream:
level out, then stop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from quadsafe_ros.errors import ParameterError

__all__ = ["FLYING", "FlightMode", "OperatorReply", "Supervisor", "SupervisorParams"]


class FlightMode(IntEnum):
    """Values match quadsafe_msgs/TrackingStatus's state constants."""

    WAITING = 0
    ARMED = 1
    TRACKING = 2
    VIOLATION = 3
    FAILSAFE = 4
    READY = 5
    ABORTING = 6
    LANDED = 7
    EMERGENCY = 8


FLYING = (FlightMode.ARMED, FlightMode.TRACKING, FlightMode.VIOLATION)
"""Modes in which the vehicle flies under the controller's law (an abort lands from these)."""
AIRBORNE = (*FLYING, FlightMode.ABORTING)
"""Modes in which the vehicle is in the air: flying, or landing after an abort (a lost pose or a
persistent fault is a failsafe in each)."""
_LATCHED = (FlightMode.FAILSAFE, FlightMode.LANDED, FlightMode.EMERGENCY)


@dataclass(frozen=True)
class OperatorReply:
    """What the supervisor did with an operator command (std_srvs/Trigger's response)."""

    success: bool
    message: str


@dataclass(frozen=True)
class SupervisorParams:
    pose_timeout_s: float = 0.1  # no pose for this long -> failsafe
    arm_hold_s: float = 0.5  # the gate must hold this long before tracking starts
    arm_timeout_s: float = math.inf  # give up arming (failsafe: land) after this long (inf: wait forever)
    failsafe_on_violation: bool = True
    failsafe_thrust_ratio: float = 0.8  # of m g during the descent
    failsafe_descent_s: float = 2.0  # then motors off
    require_go: bool = True  # READY waits for the operator's go (False: arm at once)
    abort_hover_s: float = 1.0  # an abort hovers this long where it was, then lands

    def __post_init__(self) -> None:
        for name in ("pose_timeout_s", "arm_hold_s", "failsafe_descent_s", "abort_hover_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ParameterError(f"supervisor.{name}", f"must be a finite number >= 0, got {v!r}")
        if not (isinstance(self.arm_timeout_s, (int, float)) and self.arm_timeout_s > 0):
            raise ParameterError("supervisor.arm_timeout_s", f"must be > 0, got {self.arm_timeout_s!r}")
        r = self.failsafe_thrust_ratio
        if not (isinstance(r, (int, float)) and 0.0 <= r < 1.0):
            raise ParameterError("supervisor.failsafe_thrust_ratio", f"must be in [0, 1), got {r!r}")


class Supervisor:
    """Event-driven state machine; every method takes the current time ``now`` (s)."""

    def __init__(self, config: SupervisorParams | None = None) -> None:
        self.config = config or SupervisorParams()
        self.mode = FlightMode.WAITING
        self.reason = "waiting for a trajectory and a pose"
        self.tracking_start: float | None = None
        self.failsafe_start: float | None = None
        self.violation_seen = False
        self._last_pose: float | None = None
        self._gate_since: float | None = None
        self._armed_since: float | None = None
        self._have_trajectory = False
        self._hover_reached = False
        self.abort_start: float | None = None
        self.monitor_alive = True  # until a heartbeat watch says otherwise (on_monitor_alive)

    # -- events ---------------------------------------------------------------
    def on_trajectory(self, now: float) -> None:
        """A (new) validated trajectory arrived. Only accepted before tracking starts."""
        if self.mode in (FlightMode.WAITING, FlightMode.READY, FlightMode.ARMED):
            self._have_trajectory = True
            self._gate_since = None
            self._hover_reached = False

    def on_pose(self, now: float) -> None:
        """A plausible pose, known at ``now`` on the node's clock (MeasurementGate.known_at: never later)."""
        self._last_pose = now

    def on_gate(self, now: float, certified: bool) -> None:
        """Result of the certified-initial-state test (4.62) at the current state, while ARMED."""
        if self.mode != FlightMode.ARMED:
            return
        if not certified:
            self._gate_since = None
            return
        if self._gate_since is None:
            self._gate_since = now
        if now - self._gate_since >= self.config.arm_hold_s:
            self.mode = FlightMode.TRACKING
            self.tracking_start = now
            self.reason = "certified initial state held: tracking"

    def on_hover(
        self, now: float, position_error: float, psi: float, *, position_bound: float, psi_bound: float
    ) -> None:
        """The hover's errors while ARMED: ||e_p|| [m] and Psi (2.39) against their bounds.

        Once both have been within their bounds (the hover is established: on a real vehicle
        the approach from the floor comes first), either beyond its bound means the hover
        diverges: FAILSAFE. A non-finite error counts as beyond.
        """
        if self.mode != FlightMode.ARMED:
            return
        within_p = position_error <= position_bound
        within_psi = psi <= psi_bound
        if within_p and within_psi:
            self._hover_reached = True
            return
        if not self._hover_reached:
            return
        what = []
        if not within_p:
            what.append(f"||e_p|| = {position_error:.4f} m > {position_bound:.4f} m")
        if not within_psi:
            what.append(f"Psi = {psi:.3g} > {psi_bound:.3g}")
        self.trigger_failsafe(now, "hover diverged before tracking: " + ", ".join(what))

    @property
    def hover_reached(self) -> bool:
        """Whether the hover has been within its bounds since arming (see :meth:`on_hover`)."""
        return self._hover_reached

    def on_violation(self, now: float, detail: str) -> None:
        """The monitor reported ||e|| beyond a certified bound."""
        self.violation_seen = True
        if self.mode in (*_LATCHED, FlightMode.ABORTING):
            return  # already landing or off: a violation report changes nothing
        if self.config.failsafe_on_violation:
            self.trigger_failsafe(now, f"bound violation: {detail}")
        elif self.mode == FlightMode.TRACKING:
            self.mode = FlightMode.VIOLATION
            self.reason = f"bound violation (continuing, failsafe_on_violation is off): {detail}"

    def trigger_failsafe(self, now: float, reason: str) -> None:
        """Latch FAILSAFE (not over EMERGENCY, which is already motors off, nor once LANDED)."""
        if self.mode not in _LATCHED:
            self.mode = FlightMode.FAILSAFE
            self.failsafe_start = now
            self.reason = reason

    # -- the operator ---------------------------------------------------------
    def on_go(self, now: float, source: str = "operator") -> OperatorReply:
        """The operator's go: READY -> ARMED. Refused (nothing changes) in any other state."""
        if self.mode == FlightMode.READY:
            if not self.monitor_alive:
                return OperatorReply(False, "go refused: the monitor is silent (no heartbeat); nothing arms without it")
            self._arm(now, f"{source}: go")
            return OperatorReply(True, f"go accepted: ARMED ({self.reason})")
        if self.mode in (FlightMode.ARMED, FlightMode.TRACKING, FlightMode.VIOLATION):
            return OperatorReply(True, f"already {self.mode.name}: go changes nothing")
        why = {
            FlightMode.WAITING: f"not ready: {self.reason}",
            FlightMode.FAILSAFE: f"FAILSAFE is latched ({self.reason}); restart the controller",
            FlightMode.ABORTING: "aborting: a go cannot resume a flight that is landing",
            FlightMode.LANDED: "landed after an abort (latched); restart the controller to fly again",
            FlightMode.EMERGENCY: "EMERGENCY is latched (motors off); restart the controller to fly again",
        }
        return OperatorReply(False, f"go refused: {why.get(self.mode, self.mode.name)}")

    def on_abort(self, now: float, reason: str = "operator: abort") -> OperatorReply:
        """Abort: a flying vehicle hovers where it is, then lands (ABORTING); a READY one disarms."""
        if self.mode in FLYING:
            self.mode = FlightMode.ABORTING
            self.abort_start = now
            self.reason = f"{reason}: hovering {self.config.abort_hover_s:g} s, then landing straight down"
            return OperatorReply(True, f"abort accepted: {self.reason}")
        if self.mode in (FlightMode.WAITING, FlightMode.READY):
            self._have_trajectory = False
            self.mode = FlightMode.WAITING
            self.reason = f"{reason} before take-off: disarmed, waiting for a new trajectory"
            return OperatorReply(True, f"abort accepted: nothing flies ({self.reason})")
        if self.mode in (FlightMode.ABORTING, FlightMode.LANDED):
            return OperatorReply(True, f"already {self.mode.name}")
        return OperatorReply(False, f"abort refused: {self.mode.name} is latched ({self.reason})")

    def on_emergency(self, now: float, reason: str = "operator: emergency") -> OperatorReply:
        """Emergency: motors off (idle), latched, from any state."""
        if self.mode != FlightMode.EMERGENCY:
            self.mode = FlightMode.EMERGENCY
            self.failsafe_start = now
            self.reason = f"{reason}: motors off (latched)"
        return OperatorReply(True, f"emergency: {self.reason}")

    def on_landed(self, now: float) -> None:
        """The abort's landing is complete (the controller's AbortPlan ran out): LANDED, motors idle."""
        if self.mode == FlightMode.ABORTING:
            self.mode = FlightMode.LANDED
            self.reason = "landed after the abort: motors idle (latched)"

    def on_monitor_alive(self, now: float, alive: bool, detail: str = "") -> None:
        """The monitor's heartbeat watch: a silent monitor aborts a flight and blocks go."""
        was, self.monitor_alive = self.monitor_alive, bool(alive)
        if not alive and was and self.mode in FLYING:
            self.on_abort(now, f"monitor silent ({detail or 'no heartbeat'})")

    def on_pose_silence(self, now: float, silent_s: float, timeout_s: float) -> None:
        """The wall-clock pose watchdog: no pose for ``silent_s`` > ``timeout_s`` of wall time.

        Flying or aborting: FAILSAFE (ROS time may have stopped with ``/clock``, so the
        ROS-time staleness of :meth:`tick` would never fire); READY: back to WAITING.
        """
        if silent_s <= timeout_s:
            return
        if self.mode in AIRBORNE:
            self.trigger_failsafe(
                now, f"no pose for {silent_s:.3f} s of wall time (wall-clock timeout {timeout_s:g} s; /clock stopped?)"
            )
        elif self.mode == FlightMode.READY:
            self.mode = FlightMode.WAITING
            self.reason = f"no pose for {silent_s:.3f} s of wall time before go: waiting for a fresh pose"

    def _arm(self, now: float, why: str) -> None:
        self.mode = FlightMode.ARMED
        self._armed_since = now
        self._gate_since = None
        self.reason = f"{why}: hovering at the trajectory start until the certified initial-state gate holds"

    def tick(self, now: float) -> FlightMode:
        """Advance time-driven transitions (pose staleness, arming); returns the mode."""
        if self.mode in _LATCHED:
            return self.mode
        # A negative age (the last pose later than the clock: a clock that went back) is not fresh.
        age = math.inf if self._last_pose is None else now - self._last_pose
        pose_fresh = 0.0 <= age <= self.config.pose_timeout_s
        if self.mode in AIRBORNE and not pose_fresh:
            if age < 0.0:
                why = f"stale pose: the last one is {-age:.3f} s ahead of the clock"
            else:
                why = f"stale pose: none for {age:.3f} s (timeout {self.config.pose_timeout_s} s)"
            self.trigger_failsafe(now, why)
        elif self.mode == FlightMode.READY and not pose_fresh:
            self.mode = FlightMode.WAITING
            self.reason = "the pose went stale before go: waiting for a fresh pose"
        elif self.mode == FlightMode.WAITING and self._have_trajectory and pose_fresh:
            if self.config.require_go:
                self.mode = FlightMode.READY
                self.reason = "trajectory and fresh pose: READY, waiting for the operator's go"
            elif self.monitor_alive:
                self._arm(now, "automatic go")
            else:
                self.reason = "automatic go held back: the monitor is silent (no heartbeat)"
        elif (
            self.mode == FlightMode.ARMED
            and self._armed_since is not None
            and now - self._armed_since > self.config.arm_timeout_s
        ):
            self.trigger_failsafe(
                now, f"the arming gate did not hold within arm_timeout_s = {self.config.arm_timeout_s:g} s: landing"
            )
        return self.mode

    # -- outputs --------------------------------------------------------------
    def trajectory_time(self, now: float) -> float | None:
        """Time along the trajectory while tracking, else None."""
        if self.mode in (FlightMode.TRACKING, FlightMode.VIOLATION) and self.tracking_start is not None:
            return now - self.tracking_start
        return None

    def failsafe_thrust(self, now: float, hover_thrust: float) -> float:
        """Collective thrust of the failsafe command (torque is zero): descent, then off; EMERGENCY: off."""
        if self.mode == FlightMode.EMERGENCY:
            return 0.0
        if self.failsafe_start is None or now - self.failsafe_start >= self.config.failsafe_descent_s:
            return 0.0
        return self.config.failsafe_thrust_ratio * hover_thrust
