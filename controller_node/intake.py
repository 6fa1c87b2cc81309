"""What the controller lets in (issue 12): the plausibility of its poses and the weight of the
monitor's VIOLATION claims.

Everything judged here is judged by the core: :class:`~quadsafe_ros.control.measurement_plausibility.MeasurementGate`
(a single implausible pose is dropped and counted, a persistent one while flying is a
failsafe) and :class:`~quadsafe_ros.control.violation_claims.ViolationClaims` (a VIOLATION
acts when the controller's own errors corroborate it, or when it persists). This module
declares their parameters and connects their verdicts to the supervisor and the log.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from quadsafe_ros.control.flight_status import LogThrottle
from quadsafe_ros.control.measurement_plausibility import Implausible, MeasurementGate, Plausible
from quadsafe_ros.control.supervisor import AIRBORNE, FlightMode, Supervisor
from quadsafe_ros.control.violation_claims import ClaimParams, ViolationClaims
from quadsafe_ros.files.scenario import Scenario
from quadsafe_ros.transport import Node, ParameterReader, messages
from quadsafe_ros.transport.shared_parameters import MAX_IMPLAUSIBLE_DOC, declare_pose_gate
from quadsafe_ros.validation.received_plan import MAX_RECEIVED_SEGMENTS, PlanLimits

__all__ = ["ControllerIntake"]


class _Controller(Protocol):
    """What this wiring uses of controller_node.node.ControllerNode."""

    node: Node
    supervisor: Supervisor
    counts: dict[str, int]

    def _report_mode(self) -> None: ...
    def _publish_failsafe(self, t: float) -> None: ...


@dataclass
class ControllerIntake:
    """The pose gate, the claims and the received-plan limits of one ControllerNode."""

    owner: _Controller
    pose_gate: MeasurementGate
    claims: ViolationClaims
    plan_limits: PlanLimits
    trajectory_note: str = ""  # the last refused trajectory's reason, said in every status
    throttle: LogThrottle = field(default_factory=LogThrottle)

    @classmethod
    def declare(
        cls, owner: _Controller, param: ParameterReader, scenario: Scenario, quat_tol: float
    ) -> ControllerIntake:
        max_implausible = param("max_implausible_poses", 10, MAX_IMPLAUSIBLE_DOC, minimum=1)
        gate = declare_pose_gate(param, scenario, quat_tol, max_consecutive=max_implausible)
        max_segments = param("max_trajectory_segments", MAX_RECEIVED_SEGMENTS, "more: refused unverified", minimum=1)
        claim_window = param("violation_window_s", 0.1, "own errors this close corroborate [s]", minimum=0.0)
        claim_persist = param("violation_persist_s", 0.3, "else a VIOLATION stream this long acts [s]", minimum=0.0)
        claims = ViolationClaims(ClaimParams(window_s=claim_window, persist_s=claim_persist))
        return cls(owner, gate, claims, PlanLimits.for_scenario(scenario, max_segments))

    def flying(self) -> bool:
        return self.owner.supervisor.mode in AIRBORNE

    def admit(self, now: float, t: float, p: Any, R: Any, v: Any = None) -> Plausible | None:
        """The plausibility model's verdict on a decoded sample; None (handled) when it is dropped."""
        verdict = self.pose_gate.assess(now, t, p, R, v, flying=self.flying())
        if isinstance(verdict, Implausible):
            self.implausible(now, verdict)
            return None
        self.owner.counts["poses"] += 1
        return verdict

    def malformed(self, now: float, detail: str) -> None:
        """A pose that could not be decoded (frame, quaternion): judged like any implausible one."""
        self.implausible(now, self.pose_gate.reject("malformed", detail, flying=self.flying()))

    def implausible(self, now: float, verdict: Implausible) -> None:
        """A pose the plausibility model dropped: counted; a persistent fault while flying is a failsafe."""
        c = self.owner
        key = {"malformed": "invalid_poses", "out_of_order": "out_of_order"}.get(verdict.reason, "implausible_poses")
        c.counts[key] += 1
        text = f"{verdict.reason}: {verdict.detail}"
        if verdict.failsafe:
            c.supervisor.trigger_failsafe(
                now, f"persistent implausible poses ({verdict.consecutive} in a row), the last {text}"
            )
            c._report_mode()
            c._publish_failsafe(now)
        elif self.throttle.due():
            total = self.pose_gate.implausible
            if verdict.reason == "malformed":
                c.node.logger.error(f"rejected pose: {verdict.detail} ({total} dropped so far)")
            else:
                c.node.logger.warning(f"dropped an implausible pose ({text}; {total} dropped so far)")

    def on_tracking_status(self, msg: Any) -> None:
        """The monitor's verdict: a VIOLATION acts only when control.violation_claims accepts it."""
        c = self.owner
        now = c.node.now()
        stamp = messages.stamp_seconds(msg.header.stamp)
        if int(msg.state) != FlightMode.VIOLATION:
            self.claims.on_status(stamp)
            return
        verdict = self.claims.on_claim(now, stamp)
        if not verdict.accepted:
            c.counts["ignored_violations"] += 1
            if self.throttle.due():
                c.node.logger.warning(
                    f"ignored a VIOLATION on tracking_status ({verdict.why}; "
                    f"{c.counts['ignored_violations']} ignored so far): {msg.detail}"
                )
            return
        c.supervisor.on_violation(now, f"monitor: {msg.detail}")
        if c.supervisor.mode == FlightMode.FAILSAFE:
            c.node.logger.error(f"monitor VIOLATION accepted: {verdict.why}")
            c._report_mode()
            c._publish_failsafe(now)
