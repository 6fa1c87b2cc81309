"""monitor_node: live tracking errors and Lyapunov values against the certified bounds.

Subscribes ``odom`` (nav_msgs/Odometry, default: the simulator's ground truth, or the
mocap bridge's estimate) or ``pose`` (PoseStamped with its own velocity estimate), the
``trajectory`` (latched) and the controller's ``controller_status`` (which says when
tracking started: trajectory time = stamp - (status stamp - status.trajectory_time)).

Inputs are not trusted: a trajectory is checked against only if validation.received_plan
accepts it (the independent verifier against this node's scenario, before the flight; refusals
are logged and noted in the status detail), and a state sample only if the plausibility model
(control.measurement_plausibility: stamp not in the future, in order, frame, unit quaternion,
a motion the dynamics can make) admits it; a dropped sample yields no verdict and is counted
("dropped N implausible poses" in the detail), so one bad odometry never becomes a VIOLATION.

For every state sample it computes, with the core and nothing of its own:

- the errors (2.17)-(2.20) against the same desired point as the controller, with the
  controller's own R_d and omega_d at that state (geometric_controller, same attitude mode);
- V1, V2 (4.43)-(4.44) with the c1, c2 of the trajectory's bounds;
- the uniform bounds L_p, L_v (4.58)-(4.59) and the time-varying position bound
  norm_p L(V1(0), V2(0), t) of (4.48)-(4.51), with V1(0), V2(0) taken at the arming
  instant (the sample stamped at the tracking start, else the controller's values).

It publishes ``tracking_status`` (quadsafe_msgs/TrackingStatus, reliable) at the pose rate:
the controller's mode, or VIOLATION when, while ARMED (the hover at p_d(0), once it has been
within the bounds: BoundCheck.check_hover), ||e_p|| > L_p or ||e_v|| > L_v about p_d(0), or
while tracking, ||e_p|| > L_p, ||e_v|| > L_v or
||e_p|| > norm_p L(t) (the last only with ``enforce_time_varying_bound``; by default it is
logged as a warning) (beyond ``violation_tolerance``, relative; the time-varying bound also
beyond ``time_varying_slack``, absolute: L(t) holds for the continuous-time closed loop,
and from a state armed at V(0) ~ 0 it is smaller than the error a 100 Hz zero-order-hold
loop or a millimetre-accurate mocap can hold, so a sampled loop needs that much room; the
uniform L_p, L_v that the safe tube relies on get no absolute slack). A violation is logged at
error level naming the bound and the values (the first sample of each episode, then once
per second while it lasts) and counted; the controller's supervisor acts on it.

It also publishes ``status_marker`` (visualization_msgs/Marker, at most 10 Hz): the mode and
the errors against their bounds as text by the vehicle, for RViz and Foxglove.

Liveness (issue 12): it publishes ``heartbeat`` (role monitor; the controller aborts a flight
and refuses go when it falls silent) and watches the controller's: silent for
``controller_timeout_s`` of wall time after it was heard, the monitor logs it at error level
and says so in every tracking_status detail until it is heard again.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from quadsafe_ros.bounds.lyapunov import V1, V2
from quadsafe_ros.control.flight_status import input_notes, status_detail
from quadsafe_ros.control.geometric_controller import ATTITUDE_MODES, geometric_controller
from quadsafe_ros.control.liveness import HEARTBEAT_TIMEOUT_S, Role
from quadsafe_ros.control.measurement_plausibility import Implausible
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.control.velocity_estimator import VelocityEstimator
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.transport import Node, ParameterReader, messages, qos, run_node
from quadsafe_ros.transport.operator import HeartbeatPublisher, PeerWatch
from quadsafe_ros.transport.shared_parameters import declare_pose_gate, declare_velocity_estimator
from quadsafe_ros.validation.bound_check import BoundCheck, InitialValues
from quadsafe_ros.validation.received_plan import MAX_RECEIVED_SEGMENTS, PlanLimits, Refused, receive_trajectory
from quadsafe_ros.values import finite_number

__all__ = ["MonitorNode", "main"]

_TRACKING = (FlightMode.TRACKING, FlightMode.VIOLATION)
_HISTORY_S = 5.0  # seconds of (t, V1, V2) kept to find V1(0), V2(0) when the arming news arrives late


class MonitorNode:
    """Checks the live errors against Theorem 4.3.1 / Corollary 3 and reports TrackingStatus."""

    def __init__(self, node: Node) -> None:
        self.node = node
        param = ParameterReader(node)
        self.params = param
        scenario_name = param("scenario", "lab", "scenario: the vehicle model, a_max and initial set of the bounds")
        self.frame_id: str = param("frame_id", "world", "world frame (ENU)")
        self.pose_source: str = param(
            "pose_source", "odom", "'odom' (Odometry) or 'pose' (PoseStamped + estimate)", choices=("odom", "pose")
        )
        self.attitude: str = param("attitude", "minimal", "the controller's R_d mode", choices=ATTITUDE_MODES)
        self.tolerance: float = param(
            "violation_tolerance", 0.0, "relative slack before a bound counts as violated", minimum=0.0
        )
        self.tv_slack: float = param(
            "time_varying_slack", 0.01, "absolute slack on the time-varying bound norm_p L(t) [m]", minimum=0.0
        )
        self.enforce_tv: bool = param(
            "enforce_time_varying_bound",
            False,
            "count ||e_p|| > norm_p L(t) as a VIOLATION (false: log it as a warning; L_p, L_v always count)",
        )
        self.quat_tol: float = param(
            "quaternion_tolerance",
            messages.QUATERNION_TOL,
            "| ||q|| - 1 | above this is invalid",
            exclusive_minimum=0.0,
        )
        max_segments = param(
            "max_trajectory_segments",
            MAX_RECEIVED_SEGMENTS,
            "a received trajectory with more segments is refused before verification",
            minimum=1,
        )
        self.scenario = load_scenario(scenario_name)
        self.plan_limits = PlanLimits.for_scenario(self.scenario, max_segments)
        self.gate = declare_pose_gate(param, self.scenario, self.quat_tol)
        self._note = ""
        self._last_drop_log = -float("inf")
        self.estimator = VelocityEstimator(declare_velocity_estimator(param))
        self.trajectory: messages.TrajectoryCommand | None = None
        self._hover: FlatOutput | None = None
        self.controller_mode = FlightMode.WAITING
        self.controller_detail = "no controller status yet"
        self.tracking_start: float | None = None
        self.initial = InitialValues(history_s=_HISTORY_S)
        self.check: BoundCheck | None = None  # made with the trajectory's bounds
        self._last_t: float | None = None
        self._in_violation = False
        self._last_violation_log = -float("inf")
        self._last_tv_log = -float("inf")

        self.pub = node.create_publisher(messages.TRACKING_STATUS, "tracking_status", qos.DEFAULT)
        # The verdict as text by the vehicle for RViz/Foxglove, at most 10 Hz (a view, not data).
        self.pub_text = node.create_publisher(messages.MARKER, "status_marker", qos.DEFAULT)
        self._last_text = -float("inf")
        self._position: np.ndarray | None = None
        if self.pose_source == "odom":
            # Best-effort (matches any writer) with a deeper queue than sensor-data's 5: the
            # graph may run faster than real time and a loaded monitor must not drop states.
            node.create_subscription(messages.ODOM, "odom", self.on_odom, qos.SENSOR_DATA.with_depth(100))
        else:
            node.create_subscription(messages.POSE, "pose", self.on_pose, qos.SENSOR_DATA.with_depth(100))
        node.create_subscription(messages.TRAJECTORY, "trajectory", self.on_trajectory, qos.LATCHED)
        node.create_subscription(messages.TRACKING_STATUS, "controller_status", self.on_controller_status, qos.DEFAULT)
        self.controller_silence = ""  # said in every status while the controller's heartbeat is missing
        self.heartbeat = HeartbeatPublisher(node, Role.MONITOR.value, lambda: int(self.controller_mode))
        timeout = param(
            "controller_timeout_s", HEARTBEAT_TIMEOUT_S, "controller heartbeat timeout [s, wall]", exclusive_minimum=0.0
        )
        self.controller_watch = PeerWatch(node, Role.CONTROLLER.value, timeout, self._on_controller_liveness)
        param.live("violation_tolerance", self._retune_tolerance)  # the other parameters are read-only
        node.logger.info(f"monitor up: scenario {self.scenario.name}, state from '{self.pose_source}'")

    # ------------------------------------------------------------------ inputs

    def on_trajectory(self, msg: Any) -> None:
        """Check against a received trajectory only if validation.received_plan accepts it."""
        mode = self.controller_mode if self.tracking_start is None else FlightMode.TRACKING  # the flight's state
        sc = self.scenario
        cmd, verdict = receive_trajectory(
            int(msg.num_segments),
            int(msg.points_per_segment),
            lambda: messages.trajectory_from_msg(
                msg, sc.vehicle, sc.limits.a_max, sc.initial_set, expected_frame=self.frame_id
            ),
            sc,
            mode,
            self.plan_limits,
        )
        if isinstance(verdict, Refused) or cmd is None:
            self._note = getattr(verdict, "reason", "")
            self.node.logger.error(f"rejected trajectory: {self._note}")
            return
        self._note = ""
        self.trajectory = cmd
        self.check = BoundCheck(
            cmd.bounds,
            tolerance=self.tolerance,
            time_varying_slack=self.tv_slack,
            enforce_time_varying=self.enforce_tv,
        )
        self._hover = FlatOutput.constant(cmd.trajectory.flat_output(0.0).p[0], cmd.trajectory.psi)
        self.node.logger.info(
            f"trajectory (verified against scenario {self.scenario.name}): T = {cmd.duration:.2f} s, "
            f"L_p = {cmd.bounds.L_p:.4f} m, L_v = {cmd.bounds.L_v:.4f} m/s"
        )

    def on_controller_status(self, msg: Any) -> None:
        try:
            self.controller_mode = FlightMode(int(msg.state))
        except ValueError:
            self.node.logger.error(f"rejected controller_status: unknown state {msg.state}")
            return
        self.controller_detail = str(msg.detail)
        tt = float(msg.trajectory_time)
        if self.tracking_start is None and self.controller_mode in _TRACKING and tt >= 0.0:
            self.tracking_start = messages.stamp_seconds(msg.header.stamp) - tt
            self._find_x0y0(controller_values=(float(msg.v1), float(msg.v2)) if tt < 1e-9 else None)

    def on_odom(self, msg: Any) -> None:
        now = self.node.now()
        try:
            t, state = messages.odometry_from_msg(msg, expected_frame=self.frame_id, tol=self.quat_tol)
        except ParameterError as exc:
            self._dropped(self.gate.reject("malformed", str(exc), flying=False), "odom")
            return
        verdict = self.gate.assess(now, t, state.p[0], state.R[0], state.v[0], flying=False)
        if isinstance(verdict, Implausible):
            self._dropped(verdict, "odom")
            return
        self._sample(t, state)

    def on_pose(self, msg: Any) -> None:
        now = self.node.now()
        try:
            m = messages.pose_stamped_from_msg(msg, expected_frame=self.frame_id, tol=self.quat_tol)
        except ParameterError as exc:
            self._dropped(self.gate.reject("malformed", str(exc), flying=False), "pose")
            return
        verdict = self.gate.assess(now, m.t, m.p, m.R, flying=False)
        if isinstance(verdict, Implausible):
            self._dropped(verdict, "pose")
            return
        if verdict.reanchored:
            self.estimator = VelocityEstimator(self.estimator.config)
        e = self.estimator.update(m.t, m.p, m.R)
        self._sample(m.t, QuadState(e.p[None], e.v[None], e.R[None], e.w[None]))

    def _dropped(self, verdict: Implausible, topic: str) -> None:
        """An implausible sample: dropped (no verdict on it) and counted, logged at most once a second.

        The monitor never fails safe on its input: the controller judges its own (a persistent
        fault there is its failsafe); a stream the monitor cannot judge simply yields no verdicts.
        """
        now = time.monotonic()
        if verdict.reason == "malformed" or now - self._last_drop_log >= 1.0:
            self._last_drop_log = now
            what = (
                verdict.detail if verdict.reason == "malformed" else f"implausible ({verdict.reason}): {verdict.detail}"
            )
            self.node.logger.error(f"rejected {topic}: {what} ({self.gate.implausible} dropped so far)")

    # ------------------------------------------------------------------ checking

    def _find_x0y0(self, controller_values: tuple[float, float] | None) -> None:
        t0 = self.tracking_start
        assert t0 is not None
        source = self.initial.start(t0, controller_values)
        if self.initial.value is not None:
            v1, v2 = self.initial.value
            self.node.logger.info(f"tracking started at {t0:.4f} s: V1(0) = {v1:.4g}, V2(0) = {v2:.4g} ({source})")

    def _sample(self, t: float, state: QuadState) -> None:
        self._last_t = t
        self._position = state.p[0]
        traj = self.trajectory
        if traj is None or self._hover is None:
            self._publish(t, FlightMode.WAITING, "no trajectory yet")
            return
        t0 = self.tracking_start
        tt = None if t0 is None or t < t0 else t - t0
        desired = self._hover if tt is None else traj.trajectory.flat_output(tt)
        try:
            out = geometric_controller(state, desired, traj.gains, traj.bounds.vehicle, self.attitude)
        except QuadsafeError as exc:
            self._publish(t, FlightMode.FAILSAFE, f"errors undefined at this state: {exc}")
            return
        b = traj.bounds
        e = out.errors
        v1, v2 = float(V1(e, b)[0]), float(V2(e, b)[0])
        fixed = self.initial.record(t, v1, v2)
        if fixed is not None and tt is not None:
            self.node.logger.info(f"V1(0), V2(0) taken {tt:.4f} s after the tracking start: {v1:.4g}, {v2:.4g}")
        values = {
            "e_p": float(np.linalg.norm(e.e_p[0])),
            "e_v": float(np.linalg.norm(e.e_v[0])),
            "e_r": float(np.linalg.norm(e.e_R[0])),
            "e_w": float(np.linalg.norm(e.e_w[0])),
            "v1": v1,
            "v2": v2,
            "l_p": b.L_p,
            "l_v": b.L_v,
        }
        check = self.check
        assert check is not None
        values["bound"] = check.position_bound(tt, self.initial.value) if tt is not None else b.L_p
        mode = self.controller_mode
        detail = self.controller_detail
        if tt is None and mode == FlightMode.ARMED:
            # The hover at p_d(0) before tracking: e_p against L_p about p_d(0), e_v against L_v.
            hover = check.check_hover(e.e_p[0], e.e_v[0])
            if hover.broken:
                mode = FlightMode.VIOLATION
                detail = f"violation #{check.violations} while ARMED: " + "; ".join(hover.broken)
                self._log_violation(detail)
            elif self._in_violation:
                self._in_violation = False
        if tt is not None and mode in _TRACKING:
            verdict = check.check(tt, e.e_p[0], e.e_v[0], self.initial.value)
            if verdict.time_varying_exceeded is not None:
                self._note_time_varying(tt, verdict.time_varying_exceeded)
            if verdict.broken:
                mode = FlightMode.VIOLATION
                detail = f"violation #{check.violations} at t = {tt:.3f} s: " + "; ".join(verdict.broken)
                self._log_violation(detail)
            else:
                if self._in_violation:
                    self.node.logger.warning(
                        f"errors back within the bounds at t = {tt:.3f} s ({check.violations} violating samples so far)"
                    )
                self._in_violation = False
                mode = FlightMode.TRACKING
                if tt >= traj.duration:
                    detail = (
                        f"trajectory complete (T = {traj.duration:.3f} s); max ||e_p|| / L_p = {check.max_ratio:.3f}"
                    )
        self._publish(t, mode, detail, tt, values)

    def _log_violation(self, detail: str) -> None:
        now = time.monotonic()
        if not self._in_violation or now - self._last_violation_log >= 1.0:
            self.node.logger.error(f"BOUND VIOLATION {detail}")
            self._last_violation_log = now
        self._in_violation = True

    def _note_time_varying(self, tt: float, text: str) -> None:
        """An exceedance of the continuous-time L(t) alone: reported, not a VIOLATION.

        Safety rests on the uniform bound L_p (the obstacles are inflated by it); L(t) is a
        sharper continuous-time statement that a sampled loop with mocap latency can exceed by
        millimetres (see the module docstring), so by default it warns instead of triggering
        the controller's failsafe (``enforce_time_varying_bound`` makes it count).
        """
        now = time.monotonic()
        if now - self._last_tv_log >= 1.0:
            n = self.check.time_varying_exceedances if self.check is not None else 0
            self.node.logger.warning(
                f"time-varying bound exceeded at t = {tt:.3f} s ({n} samples so far; "
                f"not enforced, L_p still holds): {text}"
            )
            self._last_tv_log = now

    def _on_controller_liveness(self, alive: bool, silent_s: float) -> None:
        """liveness rule monitor <- controller: report (log, and in every status detail)."""
        if alive:
            self.controller_silence = ""
            self.node.logger.info("controller heartbeat heard")
        else:
            self.controller_silence = f"controller silent: no heartbeat for {silent_s:.2f} s (wall)"
            self.node.logger.error(f"{self.controller_silence} while it was {self.controller_mode.name}")

    def _retune_tolerance(self, value: float) -> None:
        """``violation_tolerance`` set while running: checked as BoundCheck checks it, used from the next sample on."""
        self.tolerance = finite_number("violation_tolerance", value, nonneg=True)
        if self.check is not None:
            self.check.tolerance = self.tolerance

    def log_totals(self) -> None:
        """At exit: what was checked, for the record (and the SIL test's count check)."""
        c = self.check
        samples, violations, ratio = (c.samples, c.violations, c.max_ratio) if c is not None else (0, 0, 0.0)
        self.node.logger.info(
            f"monitor: {samples} tracked samples, {violations} violating, max ||e_p|| / L_p = {ratio:.3f}"
        )

    def _publish(
        self, t: float, mode: FlightMode, detail: str, tt: float | None = None, values: dict[str, float] | None = None
    ) -> None:
        notes = input_notes(self._note, self.gate.implausible, 0)
        msg = messages.tracking_status_msg(
            self.node,
            t,
            frame_id=self.frame_id,
            state=int(mode),
            detail=status_detail(detail, None, None, (*notes, self.controller_silence)),
            trajectory_time=-1.0 if tt is None else tt,
            **(values or {}),
        )
        self.pub.publish(msg)
        now = time.monotonic()
        if self._position is not None and now - self._last_text >= 0.1:
            self._last_text = now
            v = values or {}
            text = f"{mode.name}"
            if v:
                text += f"\n|e_p| {v['e_p']:.3f} / {v['bound']:.3f} m  |e_v| {v['e_v']:.3f} / {v['l_v']:.3f} m/s"
            alarm = mode in (FlightMode.VIOLATION, FlightMode.FAILSAFE, FlightMode.EMERGENCY)
            self.pub_text.publish(
                messages.status_text_marker_msg(self.node, t, self.frame_id, self._position, text, alarm=alarm)
            )


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run quadsafe_ros monitor_node [--ros-args ...]`` / ``quadsafe node monitor``."""
    return run_node("monitor", MonitorNode, argv, on_exit=MonitorNode.log_totals)


if __name__ == "__main__":
    sys.exit(main())
