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

__all__ = ["FlightMode", "Supervisor", "SupervisorParams"]


class FlightMode(IntEnum):
    """Values match quadsafe_msgs/TrackingStatus's state constants."""

    WAITING = 0
    ARMED = 1
    TRACKING = 2
    VIOLATION = 3
    FAILSAFE = 4


@dataclass(frozen=True)
class SupervisorParams:
    pose_timeout_s: float = 0.1  # no pose for this long -> failsafe
    arm_hold_s: float = 0.5  # the gate must hold this long before tracking starts
    arm_timeout_s: float = math.inf  # give up arming (failsafe: land) after this long (inf: wait forever)
    failsafe_on_violation: bool = True
    failsafe_thrust_ratio: float = 0.8  # of m g during the descent
    failsafe_descent_s: float = 2.0  # then motors off

    def __post_init__(self) -> None:
        for name in ("pose_timeout_s", "arm_hold_s", "failsafe_descent_s"):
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

    # -- events ---------------------------------------------------------------
    def on_trajectory(self, now: float) -> None:
        """A (new) validated trajectory arrived. Only accepted before tracking starts."""
        if self.mode in (FlightMode.WAITING, FlightMode.ARMED):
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
        if self.mode == FlightMode.FAILSAFE:
            return
        if self.config.failsafe_on_violation:
            self.trigger_failsafe(now, f"bound violation: {detail}")
        elif self.mode == FlightMode.TRACKING:
            self.mode = FlightMode.VIOLATION
            self.reason = f"bound violation (continuing, failsafe_on_violation is off): {detail}"

    def trigger_failsafe(self, now: float, reason: str) -> None:
        if self.mode != FlightMode.FAILSAFE:
            self.mode = FlightMode.FAILSAFE
            self.failsafe_start = now
            self.reason = reason

    def tick(self, now: float) -> FlightMode:
        """Advance time-driven transitions (pose staleness, arming); returns the mode."""
        if self.mode == FlightMode.FAILSAFE:
            return self.mode
        # A negative age (the last pose later than the clock: a clock that went back) is not fresh.
        age = math.inf if self._last_pose is None else now - self._last_pose
        pose_fresh = 0.0 <= age <= self.config.pose_timeout_s
        if self.mode in (FlightMode.ARMED, FlightMode.TRACKING, FlightMode.VIOLATION) and not pose_fresh:
            if age < 0.0:
                why = f"stale pose: the last one is {-age:.3f} s ahead of the clock"
            else:
                why = f"stale pose: none for {age:.3f} s (timeout {self.config.pose_timeout_s} s)"
            self.trigger_failsafe(now, why)
        elif self.mode == FlightMode.WAITING and self._have_trajectory and pose_fresh:
            self.mode = FlightMode.ARMED
            self._armed_since = now
            self._gate_since = None
            self.reason = "hovering at the trajectory start until the certified initial-state gate holds"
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
        """Collective thrust of the failsafe command (torque is zero): descent, then off."""
        if self.failsafe_start is None or now - self.failsafe_start >= self.config.failsafe_descent_s:
            return 0.0
        return self.config.failsafe_thrust_ratio * hover_thrust
