"""sim_node: the software-in-the-loop vehicle (the core RigidBodySim, (2.5)-(2.8)).

Subscribes the commands (``command_source``, default from the scenario's loop: ``full_state``
when ``loop.mode`` is onboard, the hardware default, else ``thrust_torque``):

- ``cmd_full_state`` (crazyflie_interfaces/FullState, Crazyswarm2's topic and type): the
  full-state setpoints the ground streams in the onboard mode. The vehicle then flies the
  Crazyflie's onboard loop (the core's
  :class:`~quadsafe_ros.crazyflie.onboard_firmware.OnboardFirmware`): the setpoint as the
  radio delivers it, held; the firmware's Lee controller (ctrlLee with the certified gains
  of the trajectory, as crazyflie_link writes them) at ``firmware_rate`` with the rates of
  a gyro (:class:`~quadsafe_ros.sim.gyro.GyroModel`, error within ``gyro_noise``) and a
  state estimate from the delayed, noisy poses this node publishes (the extpose the link
  forwards); its thrust and torque each firmware tick go to the motors;
- ``cmd_thrust_torque`` (quadsafe_msgs/ThrustTorque) or ``cmd_pwm`` (quadsafe_msgs/MotorPwm,
  turned into thrust and torque by the inverse of the Crazyflie motor map,
  motor_mixing.pwm_to_wrench): the offboard modes;

and ``trajectory`` (latched) to place the vehicle at its start (and, onboard, for the
firmware's gains). ``server: crazyswarm2``: it also plays Crazyswarm2's crazyflie_server (gains,
controller, arming, land... from a client: quadsafe_ros/transport/server_standin.py). Publishes, at ``pose_rate``:

- ``pose`` (geometry_msgs/PoseStamped): what a mocap system would report, with noise
  (position per axis, attitude angle; by default a truncated normal inside the loop's declared
  bounds, which the loop bounds assume; ``noise_distribution:=gaussian`` goes beyond them), latency
  (the stamp is the measurement time, published ``latency_s`` later, exactly: the state
  at that instant is integrated to, not rounded to a physics step) and dropouts (the
  core's :class:`~quadsafe_ros.sim.measurement.MocapMeasurementModel`);
- ``odom`` (nav_msgs/Odometry): the true state (pose, body-frame velocity, body rates),
  never perturbed: the ground truth for the monitor and the bag;
- ``/tf`` (tf2_msgs/TFMessage, with ``publish_tf``): the true pose as the transform
  ``frame_id -> child_frame_id`` (world -> cf1), for RViz and Foxglove;
- ``/clock`` (rosgraph_msgs/Clock) with ``publish_clock``: the sim time, so that the other
  nodes run on it with ``use_sim_time`` (reliable, depth 1: it serves the best-effort
  readers of rclpy's/rclcpp's time source and reliable readers too).

The loop: ``scenario`` (default lab) gives the defaults of the vehicle parameters and of
the loop as flown (LoopParams: pose rate, latency, mocap noise, gyro error, firmware rate,
mode); any parameter set explicitly overrides its default.

QoS: pose and odom are written reliable, keep-last 10. A reliable writer serves reliable
and best-effort readers alike (a best-effort writer never reaches a reliable reader:
RViz, ``ros2 topic echo`` and the bag recorder may ask for reliable), while the
controller and monitor read best-effort (sensor data) so that they accept any mocap
driver's writer too.

The physics: the latest command is held (zero-order hold) and integrated in steps of
1/``physics_rate`` (>= 500 Hz and >= the firmware rate) with the same Lie-group RK4 as
the offline simulator. ``motor_saturation`` passes a thrust/torque command (and the
firmware's output) through the PWM clamp first (the four motors cannot push more than
65535 or pull). Ground contact (:class:`~quadsafe_ros.sim.ground_contact.GroundContact`):
the vehicle never goes below ``ground_z``; touching it, it rests there (level, at rest)
until the thrust lifts it.

Holding: until the first command arrives the vehicle is held at its initial state (as
if on a stand or in the thesis's hover at the start) while time runs; once commands have
flowed, a command older than ``command_timeout_s`` (the Crazyflie firmware's 0.5 s
setpoint watchdog) means motors off: the vehicle falls to the ground and rests (the hold,
the watchdog and the PWM clamp: :mod:`quadsafe_ros.sim.command_hold`). The node itself
holds parameters, timers and publishing only.

Time: without ``publish_clock`` the sim runs at ``real_time_factor`` x wall time and
stamps with the ROS clock. With ``publish_clock`` it starts sim time at 0 and publishes
/clock before each pose. With ``lockstep`` (needs ``publish_clock``) it publishes the pose
of sim time t and advances to the next pose time only once a command stamped >= the
pose's stamp has arrived, so the controller sees every pose exactly once and the run is
deterministic (``real_time_factor`` 0: as fast as the graph can go; > 0: paced to that
factor). If no such command comes within ``lockstep_timeout_s`` of wall time (a
controller that stopped, or a pose lost on the way) it logs a warning and runs free
(paced at the real-time factor, or 1 when it is 0) until commands come back; before the
first command it also runs free, holding the vehicle, so a controller can join at any time.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.crazyflie.firmware_gains import lee_firmware_gains
from quadsafe_ros.crazyflie.onboard_firmware import OnboardFirmware
from quadsafe_ros.crazyflie.standin_server import StandInServer
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.geometry.so3 import rotation_from_euler_zyx
from quadsafe_ros.model.motor_mixing import pwm_to_wrench
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.sim.command_hold import CommandHold, clamp_to_motors
from quadsafe_ros.sim.ground_contact import GroundContact
from quadsafe_ros.sim.gyro import GyroModel
from quadsafe_ros.sim.measurement import TIME_TOL, MocapMeasurementModel
from quadsafe_ros.sim.rigid_body import RigidBodySim
from quadsafe_ros.transport import Node, ParameterReader, default_child_frame, messages, qos, run_node
from quadsafe_ros.transport.operator import HeartbeatPublisher
from quadsafe_ros.transport.server_standin import StandInWiring, position_and_yaw
from sim_node.fleet import FleetSim
from sim_node.parameters import declare_measurements, declare_vehicle

__all__ = ["SimNode", "main"]

MIXING_FRAME: Literal["x"] = "x"  # commands are in the Crazyflie's body frame (see controller_node)
MAX_CATCH_UP_STEPS = 50  # physics steps per timer tick when behind; beyond that the sim re-anchors (logged)
CLOCK_QOS = qos.QosProfile("reliable", "volatile", 1)
STAMP_TOL = 1e-6  # s: stamps go through builtin_interfaces/Time (integer nanoseconds) and back
COMMAND_SOURCES = ("full_state", "thrust_torque", "pwm")


class SimNode:
    """The simulated vehicle: commands in, mocap-like pose and true odometry out."""

    def __init__(self, node: Node, fleet: FleetSim | None = None) -> None:
        self.node = node
        self.fleet = fleet  # a roster's vehicle: the fleet's clock steps it (sim_node/fleet.py)
        param = ParameterReader(node)
        self.params = param
        scenario_name = param(
            "scenario", "lab", "scenario file or shipped name: the defaults of the vehicle and of the loop as flown"
        )
        self.scenario = load_scenario(scenario_name)
        sv, loop = self.scenario.vehicle, self.scenario.loop
        self.loop = loop
        self.frame_id: str = param("frame_id", "world", "world frame (ENU)")
        child = param("child_frame_id", "", "body frame name ('' = namespace name)")
        self.publish_tf: bool = param("publish_tf", True, "broadcast the true pose on /tf (frame_id -> child frame)")
        self.vehicle = declare_vehicle(param, sv)
        self.start_at_trajectory: bool = param(
            "start_at_trajectory", True, "place the vehicle at the first trajectory's start"
        )
        self.initial_position = np.asarray(
            param("initial_position", [0.0, 0.0, 0.0], "start [m] when start_at_trajectory is false", length=3),
            dtype=float,
        )
        self.initial_yaw: float = param("initial_yaw", 0.0, "initial yaw [rad]")
        firmware_rate = param(
            "firmware_rate",
            loop.firmware_rate,
            "onboard firmware (Lee) rate [Hz] (default: loop.firmware_rate)",
            exclusive_minimum=0.0,
        )
        physics_rate = param(
            "physics_rate",
            max(500.0, firmware_rate),
            "integration rate [Hz], >= 500 (default: also >= firmware_rate)",
            minimum=500.0,
        )
        pose_rate = param(
            "pose_rate", loop.pose_rate, "pose (mocap) rate [Hz] (default: loop.pose_rate)", exclusive_minimum=0.0
        )
        self.command_source: str = param(
            "command_source",
            "full_state" if loop.mode == "onboard" else "thrust_torque",
            "'full_state' (onboard firmware), 'thrust_torque' or 'pwm' (default: from loop.mode)",
            choices=COMMAND_SOURCES,
        )
        self.command_timeout: float = param(
            "command_timeout_s", 0.5, "older command -> motors off [s]", exclusive_minimum=0.0
        )
        m = declare_measurements(param, loop)
        self.position_noise, self.attitude_noise = m.position_noise, m.attitude_noise
        latency, gyro_noise, gyro_walk = m.latency_s, m.gyro_noise, m.gyro_bias_random_walk
        self.dropout: float = param(
            "dropout_probability", 0.0, "probability a pose is not published", minimum=0.0, maximum=0.999
        )
        self.motor_saturation: bool = param(
            "motor_saturation", True, "pass thrust/torque commands through the PWM clamp"
        )
        seed = param("seed", 0, "noise and dropout seed")
        self.publish_clock: bool = param("publish_clock", False, "publish /clock (sim time)")
        self.lockstep: bool = param("lockstep", False, "wait for the command answering each pose (needs publish_clock)")
        self.rtf: float = param(
            "real_time_factor", 1.0, "sim seconds per wall second (0: as fast as possible, lockstep only)", minimum=0.0
        )
        self.lockstep_timeout: float = param(
            "lockstep_timeout_s", 1.0, "wall time to wait for a command [s]", exclusive_minimum=0.0
        )
        self.ground_z: float = param("ground_z", 0.0, "floor height [m]")
        server: str = param(
            "server",
            "",
            "'crazyswarm2': also play crazyflie_server (its services, parameters, status, /poses)",
            choices=("", "crazyswarm2"),
        )
        if server and self.command_source != "full_state":
            server = param._reject(
                "server", "the stand-in server flies cmd_full_state: needs command_source full_state", ""
            )

        if self.lockstep and not self.publish_clock:
            self.lockstep = param._reject(
                "lockstep", "needs publish_clock:=true (the graph must run on sim time)", False
            )
        if self.rtf == 0.0 and not self.lockstep:
            self.rtf = param._reject("real_time_factor", "0 (as fast as possible) needs lockstep:=true", 1.0)
        self.onboard = self.command_source == "full_state"
        ratio = physics_rate / pose_rate
        self.substeps = max(1, math.ceil(ratio - 1e-9))
        if abs(ratio - self.substeps) > 1e-9:
            node.logger.warning(
                f"physics_rate {physics_rate:g} Hz is not a multiple of pose_rate {pose_rate:g} Hz: "
                f"using {self.substeps * pose_rate:g} Hz ({self.substeps} steps per pose)"
            )
        self.pose_period = 1.0 / pose_rate
        self.dt = self.pose_period / self.substeps
        # The firmware ticks on the physics grid: every fw_steps physics steps.
        self.fw_steps = max(1, round(1.0 / (firmware_rate * self.dt)))
        if self.onboard and abs(self.fw_steps * self.dt * firmware_rate - 1.0) > 1e-6:
            node.logger.warning(
                f"firmware_rate {firmware_rate:g} Hz is not a divisor of the physics rate {1.0 / self.dt:g} Hz: "
                f"the firmware ticks at {1.0 / (self.fw_steps * self.dt):g} Hz"
            )
        self.firmware_rate = 1.0 / (self.fw_steps * self.dt)
        self.child_frame_id = child or default_child_frame(node.namespace)
        self.rng = np.random.default_rng(seed)
        self.mocap = MocapMeasurementModel(
            rng=self.rng,
            position_noise=self.position_noise,
            attitude_noise=self.attitude_noise,
            noise_distribution=m.noise_distribution,
            latency_s=latency,
            dropout_probability=self.dropout,
        )
        # The gyro draws from its own stream: the mocap's noise is the same onboard and offboard.
        self.gyro = GyroModel.from_error_bound(gyro_noise, rng=np.random.default_rng([seed, 1]), random_walk=gyro_walk)
        self.firmware: OnboardFirmware | None = None  # onboard: built from the first trajectory's gains
        self._firmware_gains: ControlGains | None = None
        self._fw_command: tuple[float, np.ndarray] = (0.0, np.zeros(3))
        self.hold = CommandHold(self.command_timeout)
        self.ground = GroundContact(self.ground_z)

        self.sim: RigidBodySim | None = None
        self.t = 0.0  # sim time of the current state
        self.step_index = 0  # physics steps since start
        self._epoch = 0.0  # ROS time of sim time 0 when not publishing /clock
        self._engaged = False  # lockstep: commands are flowing, wait for each
        self._awaiting: float | None = None  # stamp the next command must reach
        self._awaiting_since = 0.0
        self._anchor_wall = 0.0
        self._anchor_step = 0
        self._stale_logged = False
        self._no_gains_logged = False
        self.counts = {"poses": 0, "dropped_poses": 0, "commands": 0, "rejected_commands": 0, "lockstep_timeouts": 0}
        self.landed = False

        self.pub_pose = node.create_publisher(messages.POSE, "pose", qos.DEFAULT)
        self.pub_odom = node.create_publisher(messages.ODOM, "odom", qos.DEFAULT)
        # /tf is global (frames are named by vehicle), like a TransformBroadcaster's.
        self.pub_tf = node.create_publisher(messages.TF, "/tf", qos.TF) if self.publish_tf else None
        # /clock: reliable, depth 1. rclpy's and rclcpp's time sources read it best-effort depth 1;
        # a reliable writer serves them and any reliable reader (a recorder) alike.
        own_clock = self.publish_clock and fleet is None
        self.pub_clock = node.create_publisher(messages.CLOCK, "/clock", CLOCK_QOS) if own_clock else None
        if self.command_source == "full_state":
            messages.ensure_message_type(node, messages.FULL_STATE)
            node.create_subscription(messages.FULL_STATE, "cmd_full_state", self.on_full_state, qos.DEFAULT)
        elif self.command_source == "thrust_torque":
            node.create_subscription(messages.THRUST_TORQUE, "cmd_thrust_torque", self.on_thrust_torque, qos.DEFAULT)
        else:
            node.create_subscription(messages.MOTOR_PWM, "cmd_pwm", self.on_pwm, qos.DEFAULT)
        if self.start_at_trajectory or self.onboard:
            node.create_subscription(messages.TRAJECTORY, "trajectory", self.on_trajectory, qos.LATCHED)
        self.standin: StandInWiring | None = None  # server: crazyswarm2 (quadsafe_ros/transport/server_standin.py)
        if server:
            self.standin = StandInWiring(
                node,
                StandInServer(self.child_frame_id, self.vehicle),
                now=lambda: self.t,
                where=lambda: position_and_yaw(self.firmware, self.mocap.truth),
                stamp=lambda t: self._epoch + t,
            )  # the firmware (its estimator) runs from power-on; the client's parameters change its gains
            self.firmware = OnboardFirmware(self.standin.server.ctrl_lee(), self.gyro, rate=self.firmware_rate)
        if self.start_at_trajectory:
            node.logger.info("waiting for a trajectory to place the vehicle at its start")
        else:
            self._place(self.initial_position, self.initial_yaw)
        node.logger.info(
            f"scenario {self.scenario.name}: commands from '{self.command_source}'"
            + (
                f" (onboard firmware: Lee at {self.firmware_rate:g} Hz, gyro error <= {gyro_noise:g} rad/s)"
                if self.onboard
                else ""
            )
            + f"; pose {pose_rate:g} Hz, latency {latency * 1e3:g} ms, noise {self.position_noise * 1e3:g} mm / "
            f"{self.attitude_noise * 1e3:g} mrad ({m.noise_distribution}), dropout {self.dropout:g}"
        )
        # The stepping timer runs on the wall clock of this process (the sim owns sim time).
        tick = self.dt / (self.rtf if self.rtf > 0 else 1.0)
        if fleet is None:
            node.create_timer(max(tick, 1e-3), self.on_tick)
        self.heartbeat = HeartbeatPublisher(node, "sim", lambda: 255)  # liveness (control.liveness): no mode

    # ------------------------------------------------------------------ setup

    def _place(self, p: np.ndarray, yaw: float) -> None:
        R = rotation_from_euler_zyx(np.array([0.0, 0.0, yaw]))
        state = QuadState(np.asarray(p, dtype=float).reshape(1, 3), np.zeros((1, 3)), R[None], np.zeros((1, 3)))
        self.sim = RigidBodySim(state, self.vehicle, max_substep=self.dt)
        self.t, self.step_index = 0.0, 0
        self.mocap.reset(self.sim.state, 0.0)
        if self.firmware is not None:
            self.firmware.reset()
        self._epoch = self.fleet.time() if self.fleet is not None else 0.0 if self.publish_clock else self.node.now()
        self._anchor_wall, self._anchor_step = time.monotonic(), 0
        self.node.logger.info(
            f"vehicle placed at {np.round(p, 3).tolist()} (yaw {yaw:g} rad), held until the first command; "
            f"physics {1.0 / self.dt:g} Hz, pose {1.0 / self.pose_period:g} Hz, "
            f"{'lockstep' if self.lockstep else 'free-running'}, real-time factor {self.rtf:g}"
        )
        self._publish_measurements()

    def on_trajectory(self, msg: Any) -> None:
        if self.onboard and self.standin is None:  # the stand-in server's gains come from its parameters
            self._configure_firmware(msg)
        if self.sim is not None or not self.start_at_trajectory:
            return  # placed already: later trajectories do not teleport the vehicle
        try:
            n, s, d = int(msg.num_segments), int(msg.points_per_segment), int(msg.dimension)
            cp = np.asarray(list(msg.control_points), dtype=float)
            if n < 1 or s < 1 or d not in (3, 4) or cp.size != n * s * d:
                raise ParameterError(
                    "trajectory.control_points", "lengths do not match num_segments x points x dimension"
                )
        except ParameterError as exc:
            self.node.logger.error(f"rejected trajectory (cannot place the vehicle): {exc}")
            return
        first = cp.reshape(n, s, d)[0, 0]
        self._place(first[:3], float(first[3]) if d == 4 else self.initial_yaw)

    def _configure_firmware(self, msg: Any) -> None:
        """Onboard: the firmware's ctrlLee gains from a certified trajectory, as crazyflie_link writes them."""
        sc = self.scenario
        try:
            cmd = messages.trajectory_from_msg(
                msg, sc.vehicle, sc.limits.a_max, sc.initial_set, expected_frame=self.frame_id
            )
            gains = lee_firmware_gains(cmd.gains, sc.vehicle, L_p=cmd.bounds.L_p, L_v=cmd.bounds.L_v)
        except ParameterError as exc:
            self.node.logger.error(f"rejected trajectory (no firmware gains from it): {exc}")
            return
        if self.firmware is not None:
            if cmd.gains != self._firmware_gains:
                self.node.logger.warning("ignoring the gains of a later trajectory: the firmware is configured")
            return
        self.firmware = OnboardFirmware(gains, self.gyro, rate=self.firmware_rate)
        self._firmware_gains = cmd.gains
        g = cmd.gains
        self.node.logger.info(
            f"onboard firmware: ctrlLee from the certified gains kp={g.kp:.4g} kv={g.kv:.4g} kR={g.kR:.4g} "
            f"kw={g.kw:.4g} (Kpos_P = {gains.Kpos_P[0]:.4g} 1/s^2, Kpos_D = {gains.Kpos_D[0]:.4g} 1/s)"
        )

    # ------------------------------------------------------------------ commands

    def on_full_state(self, msg: Any) -> None:
        try:
            stamp, sp = messages.full_state_from_msg(msg, expected_frame=self.frame_id)
        except ParameterError as exc:
            self.counts["rejected_commands"] += 1
            self.node.logger.error(f"rejected setpoint: {exc}")
            return
        if self.standin is not None:
            self.firmware, why = self.standin.on_setpoint(
                self.firmware, lambda gains: OnboardFirmware(gains, self.gyro, rate=self.firmware_rate)
            )
            if why is not None:  # logged by the stand-in (once per reason)
                self.counts["rejected_commands"] += 1
                return
        if self.firmware is None:
            self.counts["rejected_commands"] += 1
            if not self._no_gains_logged:
                self._no_gains_logged = True
                self.node.logger.error(
                    "rejected setpoint: no certified trajectory yet (the firmware's ctrlLee gains come from it)"
                )
            return
        self.firmware.receive_setpoint(sp)
        self._command(stamp, 0.0, np.zeros(3))

    def on_thrust_torque(self, msg: Any) -> None:
        try:
            stamp, f, tau = messages.thrust_torque_from_msg(msg)
        except ParameterError as exc:
            self.counts["rejected_commands"] += 1
            self.node.logger.error(f"rejected command: {exc}")
            return
        if self.motor_saturation:
            f, tau = clamp_to_motors(f, tau, self.vehicle, frame=MIXING_FRAME)  # once per command
        self._command(stamp, f, tau)

    def on_pwm(self, msg: Any) -> None:
        try:
            stamp, pwm, _ = messages.motor_pwm_from_msg(msg)
        except ParameterError as exc:
            self.counts["rejected_commands"] += 1
            self.node.logger.error(f"rejected command: {exc}")
            return
        f, tau = pwm_to_wrench(pwm.astype(float), self.vehicle, frame=MIXING_FRAME)
        self._command(stamp, float(f), tau)

    def _command(self, stamp: float, f: float, tau: np.ndarray) -> None:
        """A command (onboard: a setpoint, given to the firmware already; f, tau unused) arrived."""
        self.counts["commands"] += 1
        self.hold.receive(stamp, f, tau, self.t)
        if self._stale_logged:
            self.node.logger.info("commands are back")
            self._stale_logged = False
        if self.lockstep and not self._engaged:
            self._engaged = True
            self.node.logger.info("lockstep engaged: each pose now waits for the command answering it")
        if self._awaiting is not None and self.hold.stamp >= self._awaiting - STAMP_TOL:
            self._awaiting = None
            if self.fleet is not None:
                self.fleet.answered()  # the fleet steps once every vehicle is answered
            elif self.rtf == 0.0:
                self.advance_pose_period()  # as fast as possible: step right away

    # ------------------------------------------------------------------ stepping

    def on_tick(self) -> None:
        if self.sim is None:
            return
        if self.standin is not None and self.standin.commands_itself(self.t):
            self._awaiting = None  # the stand-in server's high-level commander flies: no client command due
        if self.lockstep_waiting():
            return
        if self.lockstep and self._engaged and self.rtf == 0.0:
            self.advance_pose_period()  # after a dropped pose nothing is awaited: step on
            return
        pace = self.rtf if self.rtf > 0 else 1.0
        due = int((time.monotonic() - self._anchor_wall) * pace / self.dt) - (self.step_index - self._anchor_step)
        if due > MAX_CATCH_UP_STEPS:
            self.node.logger.warning(f"sim is {due} physics steps behind wall time: re-anchoring (time runs slower)")
            self._reanchor()
            due = 1
        target = self.step_index + due
        if self.hold.received_at is None:
            # Holding before the first command: move on whole pose periods only, so the first
            # command always finds the sim on a pose instant and lockstep is deterministic
            # (no wall-timing-dependent partial period flown with it).
            target = (target // self.substeps) * self.substeps
        if target > self.step_index:
            self._step_to(target)

    def lockstep_waiting(self) -> bool:
        """True while the command answering the last pose is awaited (lockstep); after
        ``lockstep_timeout_s`` of wall time it logs, stops waiting and runs free (False)."""
        if self._awaiting is None:
            return False
        if time.monotonic() - self._awaiting_since < self.lockstep_timeout:
            return True
        self.counts["lockstep_timeouts"] += 1
        self.node.logger.warning(
            f"lockstep: no command stamped >= {self._awaiting:.4f} s within {self.lockstep_timeout:g} s wall; "
            "running free until commands come back"
        )
        self._awaiting = None
        self._engaged = False
        self._reanchor()
        return False

    def _reanchor(self) -> None:
        self._anchor_wall, self._anchor_step = time.monotonic(), self.step_index

    def fleet_state(self) -> tuple[bool, bool]:
        """(awaiting the command answering the last pose, lockstep engaged): for the fleet's clock."""
        return self._awaiting is not None, self.lockstep and self._engaged

    def advance_pose_period(self) -> None:
        """Step to the next pose instant (lockstep)."""
        self._step_to((self.step_index // self.substeps + 1) * self.substeps)

    def _next_boundary(self, i: int) -> int:
        """The next physics step index after i where the command may change or a pose is due:
        a pose instant, or (onboard) a firmware tick."""
        nxt = (i // self.substeps + 1) * self.substeps
        if self.onboard:
            nxt = min(nxt, (i // self.fw_steps + 1) * self.fw_steps)
        return nxt

    def _measurement_times(self, t0: float, t1: float) -> list[float]:
        """The instants strictly inside (t0, t1) whose state a pose reports (a pose instant - latency)."""
        P, L = self.pose_period, self.mocap.latency_s
        if L == 0.0:
            return []
        out = []
        k = math.floor((t0 + L) / P + 1e-9) + 1
        while (tm := k * P - L) < t1 - TIME_TOL:
            if tm > t0 + TIME_TOL:
                out.append(tm)
            k += 1
        return out

    def _step_to(self, target: int) -> None:
        """Advance to physics step ``target`` in as few integrator calls as the boundaries allow
        (RigidBodySim sub-steps each call at 1/physics_rate), recording the true state at every
        instant a pose will report, publishing at every pose instant and stopping early when a
        lockstep wait starts."""
        while self.step_index < target and self._awaiting is None:
            end = min(target, self._next_boundary(self.step_index))
            applied = self._applied()
            t1 = end * self.dt
            t = self.t
            assert self.sim is not None
            for tm in self._measurement_times(t, t1):
                self._integrate(applied, tm - t)
                t = tm
                self.mocap.record(tm, self.sim.state)
            self._integrate(applied, t1 - t)
            self.step_index = end
            self.t = t1
            self.mocap.record(t1, self.sim.state)
            if end % self.substeps == 0:
                self._publish_measurements()

    def _applied(self) -> tuple[float, np.ndarray] | None:
        """(f, tau) held from the current step to the next boundary; None: the vehicle is held."""
        assert self.sim is not None
        applied = self.hold.output(self.t)
        if applied is None:
            return None  # before the first command the initial state is held
        if self.standin is not None:
            if self.standin.server.emergency:
                return 0.0, np.zeros(3)  # the server's emergency stop: motors off, latched
            if self.step_index % self.fw_steps == 0 and self.standin.tick(self.t, self.firmware):
                self.hold.receive(self.hold.stamp, 0.0, np.zeros(3), self.t)  # the high-level commander flies
        if self.hold.stale(self.t) and not self._stale_logged:
            self._stale_logged = True
            age = self.hold.age(self.t)
            self.node.logger.warning(f"no command for {age:.3f} s (timeout {self.command_timeout:g} s): motors off")
        if not self.onboard or self.hold.stale(self.t):
            return applied
        if self.step_index % self.fw_steps == 0:
            assert self.firmware is not None
            out = self.firmware.tick(self.t, self.sim.state.w[0])
            if out is None:
                self._fw_command = (0.0, np.zeros(3))
            elif self.motor_saturation:
                self._fw_command = clamp_to_motors(out[0], out[1], self.vehicle, frame=MIXING_FRAME)
            else:
                self._fw_command = (max(out[0], 0.0), out[1])
        return self._fw_command

    def _integrate(self, applied: tuple[float, np.ndarray] | None, h: float) -> None:
        """Hold ``applied`` for ``h`` seconds (nothing moves while it is None), then ground contact."""
        assert self.sim is not None
        if applied is None or h <= TIME_TOL:
            return
        f, tau = applied
        try:
            self.sim.step(f, tau, h)
        except QuadsafeError as exc:
            self.node.logger.error(f"physics step refused ({exc}): motors off")
            self.hold.cut()
            self._fw_command = (0.0, np.zeros(3))
            self.sim.step(0.0, np.zeros(3), h)
        self._ground()

    def _ground(self) -> None:
        """Ground contact (the core's GroundContact): below ground_z the vehicle rests on it."""
        assert self.sim is not None
        rest, below = self.ground.apply(self.sim.state)
        if not below[0]:
            self.landed = False
            return
        self.sim.reset(rest, self.sim.t)
        if not self.landed:
            self.landed = True
            p = rest.p
            self.node.logger.info(f"vehicle on the ground at ({p[0, 0]:.3f}, {p[0, 1]:.3f}, {self.ground_z:g})")

    # ------------------------------------------------------------------ outputs

    def _publish_measurements(self) -> None:
        """/clock, then the (perturbed, delayed) pose and the true odometry at sim time t."""
        assert self.sim is not None
        t = self.t
        stamp_now = self._epoch + t
        if self.pub_clock is not None:
            self.pub_clock.publish(messages.clock_msg(self.node, t))
        truth = self.mocap.truth
        self.pub_odom.publish(messages.odometry_msg(self.node, stamp_now, truth, self.frame_id, self.child_frame_id))
        if self.pub_tf is not None:
            self.pub_tf.publish(
                messages.transform_msg(self.node, stamp_now, truth.p[0], truth.R[0], self.frame_id, self.child_frame_id)
            )
        # The state latency_s ago (recorded at that instant by _step_to), perturbed; None: dropped,
        # or the first latency_s (nothing measured yet).
        sample = self.mocap.measure(t)
        if self.mocap.last_dropped:
            self.counts["dropped_poses"] += 1
        if sample is None:
            return
        if self.firmware is not None:
            self.firmware.receive_pose(t, sample.t, sample.p, sample.R)  # the extpose, on arrival
        stamp = self._epoch + sample.t
        self.pub_pose.publish(messages.pose_stamped_msg(self.node, stamp, sample.p, sample.R, self.frame_id))
        if self.standin is not None:
            self.standin.publish_poses(stamp, sample.p, sample.R, self.frame_id)
        self.counts["poses"] += 1
        if self.lockstep and self._engaged and not (self.standin is not None and self.standin.commands_itself(t)):
            self._awaiting = stamp
            self._awaiting_since = time.monotonic()
            if self.hold.stamp >= self._awaiting - STAMP_TOL:
                self._awaiting = None  # already answered (a command stamped ahead)


def build(node: Node) -> SimNode | FleetSim:
    """One vehicle in the node's namespace, or (``roster`` given) every vehicle of a roster on one /clock."""
    param = ParameterReader(node)
    roster: str = param(
        "roster", "", "roster file or shipped name: simulate all its vehicles here, on one /clock ('' = one vehicle)"
    )
    return FleetSim(node, roster, SimNode) if roster else SimNode(node)


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run quadsafe_ros sim_node [--ros-args ...]`` / ``quadsafe node sim``."""
    return run_node("sim", build, argv)


if __name__ == "__main__":
    sys.exit(main())
