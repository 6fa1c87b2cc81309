"""controller_node: the geometric tracking controller (2.23) behind the flight supervisor.

Subscribes (topic names relative, so ``--ros-args -r __ns:=/cf1`` gives ``/cf1/pose``):

- ``pose`` (geometry_msgs/PoseStamped, best-effort reader: matches any mocap or sim
  writer) with the velocity and body rates estimated here (VelocityEstimator), or ``odom``
  (nav_msgs/Odometry) with ``pose_source:=odom``;
- ``trajectory`` (quadsafe_msgs/BezierTrajectory, latched): the curve and the gains and
  bounds it is certified for; refused (logged, and in ``controller_status``) unless its bounds
  match this node's scenario (vehicle, a_max, initial set) exactly, it passes the independent
  verifier against this node's scenario and it arrives before the flight (WAITING):
  validation.received_plan (size check first: ``max_trajectory_segments``);
- ``tracking_status`` (quadsafe_msgs/TrackingStatus, reliable): the monitor's verdict; a
  VIOLATION goes to :meth:`Supervisor.on_violation` only when control.violation_claims
  accepts it (corroborated by this node's own errors, or persistent); else ignored, counted.

Publishes (reliable, keep-last 10: a lost command would stall a lockstep simulation and a
reliable writer also serves best-effort readers):

- ``cmd_thrust_torque`` (quadsafe_msgs/ThrustTorque) and ``cmd_pwm`` (quadsafe_msgs/MotorPwm),
  both stamped with the stamp of the pose they answer (a lockstep simulator waits for that);
  the thrust/torque published is the one the four motors deliver after the PWM clamp
  (motor_mixing.pwm_to_wrench of the clamped PWM), so both commands always agree;
- ``cmd_full_state`` (crazyflie_interfaces/FullState, Crazyswarm2's topic and type) in the
  onboard mode (``mode``, default the scenario's ``loop.mode``; onboard is the hardware
  default: the firmware's Lee controller flies): the full-state setpoint, stamped like the
  pose it answers, its content refreshed at ``control_rate`` (held in between): the hover
  at p_d(0) while ARMED, the flat state of the certified trajectory and its feed-forward
  (crazyflie.setpoint_packing.full_state_setpoint) at trajectory time + ``setpoint_lead_s``
  (default loop.latency: the setpoint acts that much after the pose's measurement) while
  tracking, and in FAILSAFE a landing (straight down to the scenario's domain floor over
  ``failsafe_descent_s``, longer if needed to stay under 0.5 m/s) then the idle setpoint on
  the floor (motors idle). Crazyswarm2's crazyflie_server subscribes the same topic and type;
  cmd_thrust_torque and cmd_pwm are still published (the ground's law (2.23), what the
  offboard modes fly). Client mode (``server: crazyswarm2``, controller_node/server_client.py):
  the stream goes to a running crazyflie_server, configured first (Lee, the certified gains,
  arm); the failsafes call its notify_setpoints_stop + land, an emergency its emergency;
- ``controller_status`` (quadsafe_msgs/TrackingStatus): the supervisor's mode and reason,
  the controller's errors, V1, V2, L_p, L_v and ``trajectory_time`` (-1 unless tracking).

Operator control and liveness (issue 12; wiring in controller_node/operator.py): with a
trajectory and fresh poses it is READY and sends nothing until the operator's ``go``
(``operator`` / ``/all/operator`` topics, quadsafe_msgs/OperatorCommand; on rclpy also the
``go``, ``abort``, ``emergency`` std_srvs/Trigger services); ``auto_go`` (read-only, default
false; the SIL and ``backend:=sim`` set it) arms without one. ``abort`` hovers where the
vehicle is for ``abort_hover_s``, then lands straight down to the domain floor at <= 0.5 m/s
(control.abort.AbortPlan; onboard as setpoints) and idles (LANDED); ``emergency`` is motors
off / the idle setpoint, latched. A steady (wall-clock) timer runs the pose watchdog on wall
time (liveness.wall_timeout: ``pose_timeout_s / min(1, real_time_factor)``, at least
``wall_pose_timeout_min_s``): it fails safe when ``/clock`` stops. It publishes ``heartbeat``
and watches the monitor's: silent for ``monitor_timeout_s`` (0: no monitor needed) aborts a
flight and refuses go before one.

Behaviour (thesis 5.2 and the supervisor): after go it hovers at
p_d(0) (ARMED) and starts tracking only after the certified initial-state conditions
(4.62) and the parameterised gate (defaults: the thesis's Webots thresholds) have held for
``arm_hold_s``; trajectory time then runs from that pose's stamp. A gate that has not held
within ``arm_timeout_s`` of arming (default 60 s: on hardware the approach to p_d(0) comes
first) and, with ``hover_failsafe``, a hover that diverges once established
(||e_p|| > L_p or Psi > Psi_bar: Supervisor.on_hover) are failsafes too. Stale pose (none for
``pose_timeout_s``), persistent implausible poses (control.measurement_plausibility: a future
stamp, out of order, wrong frame, non-unit quaternion, a jump the dynamics cannot make; a single
one is dropped and counted, ``max_implausible_poses`` in a row while flying fail safe), a controller
singularity (2.28) or a monitor violation switch to the supervisor's failsafe command
(a descent at ``failsafe_thrust_ratio`` m g with zero torque for ``failsafe_descent_s``,
then motors off; onboard: the landing), latched and reported in ``controller_status``. On
Ctrl-C or SIGTERM it publishes a stop command (all motors 0; onboard also the idle setpoint
on the floor below) before leaving. Without a trajectory it publishes
no command at all (a simulator then holds the vehicle; a real one stays on the ground).
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from controller_node.intake import ControllerIntake
from controller_node.operator import ControllerOperator
from controller_node.server_client import ControllerServerClient
from quadsafe_ros.bounds.initial_set import ArmingGate
from quadsafe_ros.bounds.lyapunov import V1, V2
from quadsafe_ros.bounds.robust_gate import LoopArmingGate
from quadsafe_ros.control.flight_status import input_notes, status_detail, trajectory_complete
from quadsafe_ros.control.geometric_controller import ATTITUDE_MODES, ControlOutput, geometric_controller
from quadsafe_ros.control.liveness import HEARTBEAT_TIMEOUT_S
from quadsafe_ros.control.supervisor import FlightMode, Supervisor, SupervisorParams
from quadsafe_ros.control.velocity_estimator import VelocityEstimator
from quadsafe_ros.crazyflie.setpoint_packing import (
    FullStateSetpoint,
    full_state_setpoint,
    hover_setpoint,
    idle_setpoint,
    landing_duration,
    landing_setpoint,
)
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.geometry.so3 import euler_zyx_from_rotation
from quadsafe_ros.model.motor_mixing import pwm_command, pwm_to_wrench
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.transport import Node, ParameterReader, default_child_frame, messages, qos, run_node
from quadsafe_ros.transport.shared_parameters import declare_velocity_estimator
from quadsafe_ros.validation.received_plan import Refused, receive_trajectory

__all__ = ["ControllerNode", "main"]

# Motor frame of the commands: the Crazyflie's own body frame (x forward, arms at 45 deg),
# the frame mocap reports the vehicle's attitude in (motor_mixing, "x").
MIXING_FRAME: Literal["x"] = "x"
SETPOINT_TIME_TOL = 1e-6
"""s: stamps of ROS time (about 1.8e9 s) carry float64 steps of 2.4e-7 s."""
ARM_TIMEOUT_S = 60.0
"""Default arm_timeout_s: a real vehicle first flies the approach to p_d(0) (crazyflie_link)."""
# Parameters the controller applies while it runs (SupervisorParams fields of the same name).
LIVE_SUPERVISOR_PARAMETERS = (
    "pose_timeout_s",
    "arm_hold_s",
    "arm_timeout_s",
    "failsafe_on_violation",
    "failsafe_thrust_ratio",
    "failsafe_descent_s",
)


class ControllerNode:
    """Wires poses, the trajectory and the monitor to the core controller and supervisor."""

    def __init__(self, node: Node) -> None:
        self.node = node
        log = node.logger
        param = ParameterReader(node)
        self.params = param
        scenario_name = param(
            "scenario",
            "lab",
            "scenario file or shipped name: the vehicle model, a_max and initial set the bounds are for",
        )
        self.frame_id: str = param("frame_id", "world", "world frame (ENU) of poses and trajectory")
        self.child_frame_id: str = param("child_frame_id", "", "body frame of the commands ('' = namespace name)")
        self.pose_source: str = param(
            "pose_source",
            "pose",
            "'pose' (PoseStamped + own estimate), 'odom' or 'named_pose_array' (/poses, motion_capture_tracking)",
            choices=("pose", "odom", "named_pose_array"),
        )
        self.attitude: str = param(
            "attitude", "minimal", "desired attitude R_d: 'minimal' (2.28) or 'yaw' (2.45)", choices=ATTITUDE_MODES
        )
        pose_timeout = param("pose_timeout_s", 0.1, "no pose for this long -> failsafe [s]", exclusive_minimum=0.0)
        arm_hold = param("arm_hold_s", 0.5, "the arming gate must hold this long [s]", minimum=0.0)
        arm_timeout = param(
            "arm_timeout_s",
            ARM_TIMEOUT_S,
            "failsafe (land) if the gate has not held this long after arming [s] (.inf: hover until it does)",
            exclusive_minimum=0.0,
        )
        self.hover_failsafe: bool = param(
            "hover_failsafe", True, "failsafe when the hover diverges: ||e_p|| > L_p or Psi > Psi_bar before tracking"
        )
        on_violation = param("failsafe_on_violation", True, "a monitor violation triggers the failsafe")
        fs_ratio = param("failsafe_thrust_ratio", 0.8, "failsafe descent thrust / (m g)", minimum=0.0, maximum=0.999)
        fs_descent = param("failsafe_descent_s", 2.0, "failsafe descent duration before motors off [s]", minimum=0.0)
        gate_v1 = param("gate_v1_max", 1e-4, "arming gate: V1 <= this (thesis 5.2)", exclusive_minimum=0.0)
        gate_psi = param("gate_psi_max", 2e-3, "arming gate: Psi <= this (thesis 5.2)", exclusive_minimum=0.0)
        gate_ew = param(
            "gate_ew_energy_max", 3e-5, "arming gate: e_w^T J e_w / 2 <= this (thesis 5.2)", exclusive_minimum=0.0
        )
        watchdog_hz = param("watchdog_rate_hz", 50.0, "staleness watchdog rate [Hz]", exclusive_minimum=0.0)
        self.auto_go: bool = param(
            "auto_go", False, "arm without the operator's go (simulation only: the SIL and backend:=sim set it)"
        )
        abort_hover = param("abort_hover_s", 1.0, "an abort hovers this long, then lands [s]", minimum=0.0)
        monitor_timeout = param(
            "monitor_timeout_s",
            HEARTBEAT_TIMEOUT_S,
            "no monitor heartbeat for this long [s, wall]: abort a flight, refuse go (0: fly without a monitor)",
            minimum=0.0,
        )
        rtf = param(
            "real_time_factor", 1.0, "the sim's declared pace (0: unpaced); scales the wall pose timeout", minimum=0.0
        )
        wall_min = param("wall_pose_timeout_min_s", 0.5, "the wall-clock pose timeout's floor [s]", minimum=0.0)
        self.pwm_cap: str = param(
            "pwm_cap", "clip", "motor PWM cap: 'clip' or 'firmware' (keep torque)", choices=("clip", "firmware")
        )
        self.quat_tol: float = param(
            "quaternion_tolerance",
            messages.QUATERNION_TOL,
            "| ||q|| - 1 | above this is an invalid pose",
            exclusive_minimum=0.0,
        )
        est = declare_velocity_estimator(param)

        self.scenario = load_scenario(scenario_name)
        self.vehicle = self.scenario.vehicle
        self.intake = ControllerIntake.declare(self, param, self.scenario, self.quat_tol)
        loop = self.scenario.loop
        self.mode: str = param(
            "mode",
            loop.mode,
            "'onboard' (full-state setpoints on cmd_full_state: the firmware's Lee flies) or 'offboard' "
            "(default: the scenario's loop.mode)",
            choices=("onboard", "offboard"),
        )
        control_rate = param(
            "control_rate",
            loop.control_rate,
            "onboard: setpoint refresh rate [Hz] (default: loop.control_rate)",
            exclusive_minimum=0.0,
        )
        self.setpoint_lead: float = param(
            "setpoint_lead_s",
            loop.latency,
            "onboard: setpoints are for the pose's stamp + this (when they act) [s] (default: loop.latency)",
            minimum=0.0,
        )
        self.floor_z = float(self.scenario.domain.lower[2])
        self.onboard = self.mode == "onboard"
        self._setpoint_period = 1.0 / control_rate
        self._setpoint: tuple[float, int, FullStateSetpoint] | None = None  # (computed at, mode, setpoint)
        self._landing_from: tuple[np.ndarray, float] | None = None  # onboard failsafe: where the landing began
        self._last_state: QuadState | None = None
        self.body_frame = self.child_frame_id or default_child_frame(node.namespace)
        self.supervisor = Supervisor(
            SupervisorParams(
                pose_timeout_s=pose_timeout,
                arm_hold_s=arm_hold,
                arm_timeout_s=arm_timeout,
                failsafe_on_violation=on_violation,
                failsafe_thrust_ratio=fs_ratio,
                failsafe_descent_s=fs_descent,
                require_go=not self.auto_go,
                abort_hover_s=abort_hover,
            )
        )
        self.gate = ArmingGate(V1_max=gate_v1, psi_max=gate_psi, ew_energy_max=gate_ew)
        # under the loop's declared noise: (4.62) and these thresholds for every true state the estimate can hide
        self.arming = LoopArmingGate(loop, self.attitude, self.gate)
        for name in LIVE_SUPERVISOR_PARAMETERS:  # `ros2 param set` applies these; the rest are read-only
            param.live(name, functools.partial(self._retune_supervisor, name))
        self.estimator = VelocityEstimator(est)
        self.trajectory: messages.TrajectoryCommand | None = None
        self._hover: FlatOutput | None = None
        self._last_pose_t: float | None = None
        self._last_cmd_t: float | None = None
        self._reported_mode = self.supervisor.mode
        self._complete_logged = False
        self.counts = {
            "poses": 0,
            "invalid_poses": 0,
            "out_of_order": 0,
            "implausible_poses": 0,
            "rejected_trajectories": 0,
            "ignored_violations": 0,
            "commands": 0,
            "setpoints": 0,
        }
        self._watchdog_period = 1.0 / watchdog_hz

        self.pub_tt = node.create_publisher(messages.THRUST_TORQUE, "cmd_thrust_torque", qos.DEFAULT)
        self.pub_pwm = node.create_publisher(messages.MOTOR_PWM, "cmd_pwm", qos.DEFAULT)
        self.pub_status = node.create_publisher(messages.TRACKING_STATUS, "controller_status", qos.DEFAULT)
        self.pub_fs = None
        if self.onboard:
            messages.ensure_message_type(node, messages.FULL_STATE)
            self.pub_fs = node.create_publisher(messages.FULL_STATE, "cmd_full_state", qos.DEFAULT)
        # Crazyswarm2 client mode, and poses from /poses with pose_source named_pose_array
        self.server = ControllerServerClient.declare(self, param, self.onboard)
        if self.pose_source == "pose":
            node.create_subscription(messages.POSE, "pose", self.on_pose, qos.SENSOR_DATA)
        elif self.pose_source == "odom":
            node.create_subscription(messages.ODOM, "odom", self.on_odom, qos.SENSOR_DATA)
        node.create_subscription(messages.TRAJECTORY, "trajectory", self.on_trajectory, qos.LATCHED)
        node.create_subscription(
            messages.TRACKING_STATUS, "tracking_status", self.intake.on_tracking_status, qos.DEFAULT
        )
        node.create_timer(self._watchdog_period, self.on_watchdog)
        self.operator = ControllerOperator(
            self,
            monitor_timeout_s=monitor_timeout,
            real_time_factor=rtf,
            wall_timeout_min_s=wall_min,
            period_s=self._watchdog_period,
        )
        log.info(
            f"controller up: scenario {self.scenario.name}, mode {self.mode}"
            + (f" (setpoints at {control_rate:g} Hz, lead {self.setpoint_lead * 1e3:g} ms)" if self.onboard else "")
            + f", pose from '{self.pose_source}', attitude {self.attitude}, "
            f"gate V1 <= {gate_v1:g}, Psi <= {gate_psi:g}, e_w energy <= {gate_ew:g} (and (4.62)), "
            f"pose timeout {pose_timeout:g} s; waiting for a trajectory"
        )

    # ------------------------------------------------------------------ inputs

    def on_trajectory(self, msg: Any) -> None:
        """Fly a received trajectory only if validation.received_plan accepts it (verified, before the flight)."""
        mode = self.supervisor.mode
        cmd, verdict = receive_trajectory(
            int(msg.num_segments),
            int(msg.points_per_segment),
            functools.partial(self._decode_trajectory, msg),
            self.scenario,
            mode,
            self.intake.plan_limits,
        )
        if isinstance(verdict, Refused) or cmd is None:
            self.counts["rejected_trajectories"] += 1
            self.intake.trajectory_note = getattr(verdict, "reason", "")
            self.node.logger.error(f"rejected trajectory: {self.intake.trajectory_note}")
            if mode != FlightMode.WAITING:
                self._publish_status(self.node.now(), None)
            return
        self.intake.trajectory_note = ""
        self.trajectory = cmd
        p0 = cmd.trajectory.flat_output(0.0).p[0]
        self._hover = FlatOutput.constant(p0, cmd.trajectory.psi)
        self.supervisor.on_trajectory(self.node.now())
        b = cmd.bounds
        gate_note = self.arming.select(b)  # the robust gate where these gains leave it room (G8')
        self.node.logger.info(
            f"trajectory accepted: verified against scenario {self.scenario.name} "
            f"({len(verdict.report.claims)} claims, {verdict.seconds * 1e3:.1f} ms), "
            f"{cmd.trajectory.segment_count} segments, T = {cmd.duration:.2f} s, start "
            f"{np.round(p0, 3).tolist()}; gains kp={b.gains.kp:.4g} kv={b.gains.kv:.4g} kR={b.gains.kR:.4g} "
            f"kw={b.gains.kw:.4g}, L_p = {b.L_p:.4f} m; gate implies (4.62): {self.gate.implies_certified(b)}; "
            f"{gate_note}"
        )

    def _decode_trajectory(self, msg: Any) -> messages.TrajectoryCommand:
        a_max, cert = self.scenario.limits.a_max, self.scenario.initial_set
        return messages.trajectory_from_msg(msg, self.vehicle, a_max, cert, expected_frame=self.frame_id)

    def on_pose(self, msg: Any) -> None:
        now = self.node.now()
        try:
            meas = messages.pose_stamped_from_msg(msg, expected_frame=self.frame_id, tol=self.quat_tol)
        except ParameterError as exc:
            self.intake.malformed(now, str(exc))
            return
        self.on_measurement(now, meas)

    def on_measurement(self, now: float, meas: messages.PoseMeasurement) -> None:
        """A decoded pose (PoseStamped, or a /poses body): admitted by the intake, then estimated and flown."""
        verdict = self.intake.admit(now, meas.t, meas.p, meas.R)
        if verdict is None:
            return
        if verdict.reanchored:
            self.estimator = VelocityEstimator(self.estimator.config)
            self.arming.reset()
        e = self.estimator.update(meas.t, meas.p, meas.R)
        if self.supervisor.mode != FlightMode.TRACKING:  # the gate is not asked while tracking (a gap restarts it)
            self.arming.observe(meas.t, meas.p, meas.R)
        self._control(meas.t, QuadState(e.p[None], e.v[None], e.R[None], e.w[None]), valid=e.valid)

    def on_odom(self, msg: Any) -> None:
        now = self.node.now()
        try:
            t, state = messages.odometry_from_msg(msg, expected_frame=self.frame_id, tol=self.quat_tol)
        except ParameterError as exc:
            self.intake.malformed(now, str(exc))
            return
        if self.intake.admit(now, t, state.p[0], state.R[0], state.v[0]) is not None:
            if self.supervisor.mode != FlightMode.TRACKING:
                self.arming.observe(t, state.p[0], state.R[0])
            self._control(t, state, valid=True)

    def on_watchdog(self) -> None:
        now = self.node.now()
        if now <= 0.0:
            return  # sim time has not started
        mode = self.supervisor.tick(now)
        self._report_mode()
        if mode in (FlightMode.FAILSAFE, FlightMode.EMERGENCY, FlightMode.LANDED) and (
            self._last_cmd_t is None or now - self._last_cmd_t >= self._watchdog_period
        ):
            # Poses stopped: keep the latched command flowing on the node's clock.
            self._publish_latched(now)

    # ------------------------------------------------------------------ control

    def _control(self, t: float, state: QuadState, *, valid: bool) -> None:
        sup = self.supervisor
        self._last_state = state
        known = self.intake.pose_gate.known_at()
        sup.on_pose(t if known is None else known)
        self.operator.pose_heard()
        mode = sup.tick(t)
        traj = self.trajectory
        if mode == FlightMode.ABORTING and (plan := self.operator.abort_plan()).done(t - (sup.abort_start or t)):
            sup.on_landed(t)
            mode = sup.mode
        if mode in (FlightMode.FAILSAFE, FlightMode.EMERGENCY, FlightMode.LANDED):
            self._report_mode()
            self._publish_latched(t)
            return
        if traj is None or self._hover is None or mode in (FlightMode.WAITING, FlightMode.READY):
            self._report_mode()
            self._publish_status(t, None)
            return
        tt = sup.trajectory_time(t)
        if mode == FlightMode.ABORTING:
            desired = plan.flat_output(t - (sup.abort_start or t))
        else:
            desired = self._hover if tt is None else traj.trajectory.flat_output(tt)
        try:
            out = geometric_controller(state, desired, traj.gains, traj.bounds.vehicle, self.attitude)
            if valid:  # the controller's own errors: what a monitor VIOLATION is weighed against
                self.intake.claims.record_errors(t, out.errors, traj.bounds)
            if mode == FlightMode.ARMED and self.hover_failsafe and valid:
                sup.on_hover(
                    t,
                    float(np.linalg.norm(out.errors.e_p[0])),
                    float(out.errors.Psi[0]),
                    position_bound=traj.bounds.L_p,
                    psi_bound=self.scenario.initial_set.psi_bar,
                )
                if sup.mode == FlightMode.FAILSAFE:
                    self._report_mode()
                    self._publish_failsafe(t)
                    return
            if mode == FlightMode.ARMED:
                # Client mode: the gate counts only once the server flies our setpoints (not a held vehicle).
                flown = self.server is None or self.server.allows_setpoint()
                holds = self.arming.holds(
                    out.errors, desired, traj.bounds, valid=valid, t=t, start_time=traj.start_time
                )
                sup.on_gate(t, holds and flown)
                if sup.mode == FlightMode.TRACKING:
                    out = geometric_controller(
                        state, traj.trajectory.flat_output(0.0), traj.gains, traj.bounds.vehicle, self.attitude
                    )
                    self._log_arming(out)
        except QuadsafeError as exc:  # ControllerSingularity, or a refused non-finite computation
            sup.trigger_failsafe(t, f"controller singularity: {exc}")
            self._report_mode()
            self._publish_failsafe(t)
            return
        if self.server is not None and (why := self.server.on_flight(sup.mode, traj.bounds)):
            sup.trigger_failsafe(t, why)
            self._report_mode()
            self._publish_failsafe(t)
            return
        try:
            setpoint = self._setpoint_for(t) if self.onboard else None
        except QuadsafeError as exc:  # FlatnessSingularity, SetpointRangeError: never send it
            sup.trigger_failsafe(t, f"refused to send a setpoint: {exc}")
            self._report_mode()
            self._publish_failsafe(t)
            return
        self._report_mode()
        self._publish_command(t, out.f[0], out.tau[0])
        if setpoint is not None:
            self._publish_setpoint(t, setpoint)
        self._publish_status(t, out)

    def _log_arming(self, out: ControlOutput) -> None:
        assert self.trajectory is not None
        b = self.trajectory.bounds
        self.node.logger.info(
            f"certified initial state held for {self.supervisor.config.arm_hold_s} s: tracking. "
            f"V1(0) = {float(V1(out.errors, b)[0]):.3g}, V2(0) = {float(V2(out.errors, b)[0]):.3g}, "
            f"Psi(0) = {float(out.errors.Psi[0]):.3g}, ||e_p(0)|| = {float(np.linalg.norm(out.errors.e_p[0])):.4f} m"
        )

    # ------------------------------------------------------------------ outputs

    def _publish_command(self, t: float, f: float, tau: Any) -> None:
        cmd = pwm_command(f, tau, self.vehicle, frame=MIXING_FRAME, cap=self.pwm_cap)  # type: ignore[arg-type]
        f_out, tau_out = pwm_to_wrench(cmd.pwm, self.vehicle, frame=MIXING_FRAME)
        self.pub_tt.publish(messages.thrust_torque_msg(self.node, t, float(f_out), tau_out, self.body_frame))
        self.pub_pwm.publish(messages.motor_pwm_msg(self.node, t, cmd.pwm, bool(cmd.saturated), self.body_frame))
        self._last_cmd_t = t
        self.operator.command_sent()
        self.counts["commands"] += 1

    def _setpoint_for(self, t: float) -> FullStateSetpoint:
        """Onboard: the setpoint answering the pose stamped t, refreshed at control_rate (module docstring)."""
        sup = self.supervisor
        mode = int(sup.mode)
        held = self._setpoint
        if held is not None and held[1] == mode and t - held[0] < self._setpoint_period - SETPOINT_TIME_TOL:
            return held[2]
        traj = self.trajectory
        assert traj is not None
        if sup.mode == FlightMode.FAILSAFE:
            sp = self._failsafe_setpoint(t)
        elif sup.mode == FlightMode.ABORTING:
            sp = full_state_setpoint(
                self.operator.abort_plan(), t - (sup.abort_start or t) + self.setpoint_lead, self.vehicle
            )
        else:
            tt = sup.trajectory_time(t)
            if tt is None:
                p0 = traj.trajectory.flat_output(0.0).p[0]
                sp = hover_setpoint(p0, traj.trajectory.psi)
            else:
                sp = full_state_setpoint(traj.trajectory, tt + self.setpoint_lead, self.vehicle)
        self._setpoint = (t, mode, sp)
        return sp

    def _failsafe_setpoint(self, t: float) -> FullStateSetpoint:
        """Onboard failsafe: land straight down from where it began, then idle on the floor."""
        sup = self.supervisor
        if self._landing_from is None:
            s = self._last_state
            if s is not None and np.all(np.isfinite(s.p)):
                start, yaw = s.p[0].copy(), float(euler_zyx_from_rotation(s.R[0])[2])
            elif self.trajectory is not None:
                start, yaw = self.trajectory.trajectory.flat_output(0.0).p[0], self.trajectory.trajectory.psi
            else:
                start, yaw = np.array([0.0, 0.0, self.floor_z]), 0.0
            self._landing_from = (start, yaw)
        start, yaw = self._landing_from
        t0 = sup.failsafe_start if sup.failsafe_start is not None else t
        descent = landing_duration(float(start[2]), self.floor_z, sup.config.failsafe_descent_s)
        floor = (float(start[0]), float(start[1]), self.floor_z)
        if t - t0 < descent:
            try:
                return landing_setpoint(start, yaw, self.floor_z, descent, t - t0, self.vehicle)
            except QuadsafeError as exc:  # cannot happen for a finite start in range; never fly on it
                self.node.logger.error(f"failsafe: no landing setpoint ({exc}): idle on the floor below")
        return idle_setpoint(floor, yaw, self.vehicle.gravity)

    def _publish_latched(self, t: float) -> None:
        """The command of a latched mode: the failsafe descent, or (EMERGENCY, LANDED) motors off."""
        if self.supervisor.mode == FlightMode.FAILSAFE:
            self._publish_failsafe(t)
        else:
            if self.server is not None and self.supervisor.mode == FlightMode.EMERGENCY:
                self.server.on_emergency()
            self._publish_off(t)
            self._publish_status(t, None)

    def _publish_off(self, t: float) -> None:
        """All four motors 0; onboard also the idle setpoint on the floor below (the Lee thrust is 0 there)."""
        self._publish_command(t, 0.0, np.zeros(3))
        s = self._last_state
        if self.pub_fs is not None and s is not None and np.all(np.isfinite(s.p)):
            yaw = float(euler_zyx_from_rotation(s.R[0])[2])
            self._publish_setpoint(t, idle_setpoint((s.p[0, 0], s.p[0, 1], self.floor_z), yaw, self.vehicle.gravity))

    def _publish_setpoint(self, t: float, sp: FullStateSetpoint) -> None:
        assert self.pub_fs is not None
        if self.server is not None and not self.server.allows_setpoint():
            return  # client mode: not configured and armed yet, or the server's landing took over
        self.pub_fs.publish(messages.full_state_msg(self.node, t, sp, self.frame_id))
        self.counts["setpoints"] += 1

    def _publish_failsafe(self, t: float) -> None:
        hover = self.vehicle.mass * self.vehicle.gravity
        self._publish_command(t, self.supervisor.failsafe_thrust(t, hover), np.zeros(3))
        if self.server is not None:
            self.server.on_failsafe()
        if self.onboard:
            self._publish_setpoint(t, self._failsafe_setpoint(t))
        self._publish_status(t, None)

    def _retune_supervisor(self, name: str, value: Any) -> None:
        """A supervisor parameter set while running: SupervisorParams checks it, the next event uses it."""
        self.supervisor.config = dataclasses.replace(self.supervisor.config, **{name: value})

    def publish_stop(self) -> None:
        """Motors off (all four PWM 0), reported as FAILSAFE: the last command before the node exits.

        Called once spin() has returned: both backends keep their writers usable until
        the node is shut down (the rclpy backend installs no rclpy signal handlers, so
        Ctrl-C/SIGTERM do not invalidate the context first). Should publishing still fail,
        it is logged (the vehicle's own watchdog then stops it: Crazyflie firmware cuts the
        motors 2 s after the last setpoint).
        """
        t = self.node.now()
        self.supervisor.trigger_failsafe(t, "shutdown: motors stopped")
        try:
            self._publish_off(t)
            self._publish_status(t, None)
            for pub in (self.pub_tt, self.pub_pwm, self.pub_status, self.pub_fs):
                if pub is not None:
                    pub.wait_for_all_acked(0.5)
        except Exception as exc:  # the transport is already gone: nothing else can be done here
            self.node.logger.error(f"shutdown: could not publish the stop command: {exc}")
            return
        self.node.logger.info("shutdown: published the stop command (all motors 0)")

    def _publish_status(self, t: float, out: ControlOutput | None, *, ack: str | None = None) -> None:
        sup = self.supervisor
        tt = sup.trajectory_time(t)
        traj = self.trajectory
        duration = None if traj is None else traj.duration
        notes = input_notes(
            self.intake.trajectory_note, self.intake.pose_gate.implausible, self.counts["ignored_violations"]
        )
        # ack: the answer to an operator command, what `quadsafe go|abort|emergency` waits for
        detail = status_detail(sup.reason, tt, duration, notes) if ack is None else ack
        if duration is not None and trajectory_complete(tt, duration) and not self._complete_logged:
            self._complete_logged = True
            self.node.logger.info(status_detail(sup.reason, tt, duration))
        values: dict[str, float] = {}
        if out is not None and traj is not None:
            e, b = out.errors, traj.bounds
            values = {
                "e_p": float(np.linalg.norm(e.e_p[0])),
                "e_v": float(np.linalg.norm(e.e_v[0])),
                "e_r": float(np.linalg.norm(e.e_R[0])),
                "e_w": float(np.linalg.norm(e.e_w[0])),
                "v1": float(V1(e, b)[0]),
                "v2": float(V2(e, b)[0]),
            }
        if traj is not None:
            # The controller reports the uniform bound; the monitor the time-varying one (4.57).
            values.update(l_p=traj.bounds.L_p, l_v=traj.bounds.L_v, bound=traj.bounds.L_p)
        msg = messages.tracking_status_msg(
            self.node,
            t,
            frame_id=self.frame_id,
            state=int(sup.mode),
            detail=detail,
            trajectory_time=-1.0 if tt is None else tt,
            **values,
        )
        self.pub_status.publish(msg)

    def _report_mode(self) -> None:
        mode = self.supervisor.mode
        if mode == self._reported_mode:
            return
        self._reported_mode = mode
        text = f"mode {mode.name}: {self.supervisor.reason}"
        if mode in (FlightMode.FAILSAFE, FlightMode.EMERGENCY):
            self.node.logger.error(f"{mode.name}: {self.supervisor.reason}")
        elif mode == FlightMode.VIOLATION:
            self.node.logger.error(text)
        else:
            self.node.logger.info(text)


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run quadsafe_ros controller_node [--ros-args ...]`` / ``quadsafe node controller``."""
    return run_node("controller", ControllerNode, argv, on_exit=ControllerNode.publish_stop)


if __name__ == "__main__":
    sys.exit(main())
