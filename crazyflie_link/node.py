"""crazyflie_link node: a Crazyflie behind the controller, over cflib (``ros2 run quadsafe_ros crazyflie_link``).

Subscribes (relative names, so ``-r __ns:=/cf1`` gives ``/cf1/...``):

- ``pose`` (PoseStamped, the mocap bridge's; sensor-data reader): judged by the plausibility
  model (transport/shared_parameters.py, as the controller does), then freshness for the supervisor and,
  with ``forward_pose``, the Crazyflie's external pose (extpose);
- ``trajectory`` (BezierTrajectory, latched): refused unless certified for this node's
  scenario (as the controller node does); its gains are what ``onboard`` writes to ctrlLee;
- ``controller_status`` (TrackingStatus): the controller node's gate, ARMED / TRACKING;
- ``tracking_status`` (TrackingStatus): the monitor's verdict (VIOLATION -> failsafe);
- ``cmd_pwm`` (MotorPwm): the motor command, in the ``pwm`` and ``motor_power_set`` modes.

Publishes ``link_status`` (TrackingStatus): the link's supervisor mode and reason (which
failsafe fired and why), ``trajectory_time`` while tracking.

A timer at ``rate_hz`` (100 Hz) runs :meth:`CrazyflieLink.step`; Ctrl-C / SIGTERM runs the
failsafe (land or stop) before the radio is closed. See crazyflie_link/link.py for the
modes and failsafes, README.md "Flying a real Crazyflie" for the firmware settings each mode needs.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

from crazyflie_link.link import CflibRadio, CrazyflieLink, LinkParams, Radio
from quadsafe_ros.control.flight_status import LogThrottle
from quadsafe_ros.control.measurement_plausibility import Implausible
from quadsafe_ros.control.supervisor import AIRBORNE
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.geometry.so3 import quaternion_from_rotation
from quadsafe_ros.transport import Node, ParameterReader, messages, qos, run_node
from quadsafe_ros.transport.operator import HeartbeatPublisher
from quadsafe_ros.transport.shared_parameters import MAX_IMPLAUSIBLE_DOC, declare_pose_gate

__all__ = ["CrazyflieLinkNode", "main"]


def read_config(param: ParameterReader) -> LinkParams:
    """Every LinkParams field as a parameter with its default (refusals name the parameter)."""
    d = LinkParams()
    docs = {
        "uri": "cflib URI: radio://0/80/2M/E7E7E7E7E7, usb://0, udp://127.0.0.1:19850",
        "mode": "'onboard' (stock firmware, ctrlLee + full state), 'pwm' (modified firmware), 'motor_power_set' (bench)",
        "rate_hz": "setpoint rate [Hz]",
        "pose_timeout_s": "no mocap pose for this long -> failsafe [s]",
        "status_timeout_s": "no controller status for this long while flying -> failsafe [s]",
        "command_timeout_s": "no cmd_pwm for this long (pwm modes) -> failsafe [s]",
        "link_timeout_s": "nothing received from the vehicle for this long -> failsafe [s]",
        "link_quality_min": "radio link quality below this [%] -> failsafe (0 = off)",
        "failsafe_action": "'land' (high-level commander) or 'stop' (motors off)",
        "land_height": "failsafe landing height [m]",
        "land_duration_s": "failsafe landing duration [s]",
        "failsafe_on_violation": "a monitor VIOLATION triggers the failsafe",
        "forward_pose": "send the mocap pose to the Crazyflie's estimator (extpose)",
        "approach_speed": "peak speed of the approach to the trajectory's start [m/s]",
        "approach_min_s": "shortest approach duration [s]",
        "position_error_limit": "ctrlLee.Kpos_P_limit [m] (must exceed L_p)",
        "velocity_error_limit": "ctrlLee.Kpos_D_limit [m/s] (must exceed L_v)",
        "i_have_modified_firmware": "required for mode 'pwm': the firmware decodes the legacy PWM packet",
        "pwm_packet_type": "generic-commander packet type of the legacy PWM packet (modified firmware)",
        "bench_test": "required for mode 'motor_power_set': vehicle held down, propellers clear",
        "bench_thrust_fraction": "motor_power_set: cap the collective thrust at this fraction of m g",
        "bench_max_lift_m": "motor_power_set: mocap z rising more than this -> motors off [m]",
        "motor_power_rate_hz": "motor_power_set: parameter write rate [Hz]",
        "connect_timeout_s": "connection (and parameter download) timeout [s]",
    }
    values: dict[str, Any] = {}
    for name in LinkParams.__dataclass_fields__:
        default = getattr(d, name)
        values[name] = param(name, default, docs.get(name, ""))
    return LinkParams(**values)


class CrazyflieLinkNode:
    """Wires topics to :class:`CrazyflieLink`; holds no flight logic of its own."""

    def __init__(self, node: Node, radio: Radio | None = None) -> None:
        self.node = node
        param = ParameterReader(node)
        self.config = read_config(param)
        scenario_name = param(
            "scenario", "lab", "scenario: the vehicle model and certificate the trajectory must match"
        )
        self.frame_id: str = param("frame_id", "world", "world frame (ENU) of poses and trajectory")
        self.quat_tol: float = param(
            "quaternion_tolerance", messages.QUATERNION_TOL, "| ||q|| - 1 | above this is refused"
        )
        self.scenario = load_scenario(scenario_name)
        log = node.logger
        max_implausible = param("max_implausible_poses", 10, MAX_IMPLAUSIBLE_DOC, minimum=1)
        self.pose_gate = declare_pose_gate(param, self.scenario, self.quat_tol, max_consecutive=max_implausible)
        self.throttle = LogThrottle()
        self.counts = {
            "poses": 0,
            "invalid_poses": 0,
            "implausible_poses": 0,
            "rejected_trajectories": 0,
            "invalid_commands": 0,
        }
        if radio is None:
            cflib_radio = CflibRadio(self.config.uri)
            log.info(f"connecting to {self.config.uri} (mode {self.config.mode}) ...")
            cflib_radio.connect(self.config.connect_timeout_s)
            radio = cflib_radio
        levels = {"info": log.info, "warning": log.warning, "error": log.error}
        self.link = CrazyflieLink(
            self.config, self.scenario.vehicle, radio, clock=time.monotonic, log=lambda level, text: levels[level](text)
        )
        self._reported = (self.link.supervisor.mode, self.link.supervisor.reason)
        self.pub_status = node.create_publisher(messages.TRACKING_STATUS, "link_status", qos.DEFAULT)
        node.create_subscription(messages.POSE, "pose", self.on_pose, qos.SENSOR_DATA)
        node.create_subscription(messages.TRAJECTORY, "trajectory", self.on_trajectory, qos.LATCHED)
        node.create_subscription(messages.TRACKING_STATUS, "controller_status", self.on_controller_status, qos.DEFAULT)
        node.create_subscription(messages.TRACKING_STATUS, "tracking_status", self.on_monitor_status, qos.DEFAULT)
        if self.config.mode != "onboard":
            node.create_subscription(messages.MOTOR_PWM, "cmd_pwm", self.on_pwm, qos.DEFAULT)
        node.create_timer(1.0 / self.config.rate_hz, self.on_timer)
        self.heartbeat = HeartbeatPublisher(node, "link", lambda: int(self.link.supervisor.mode))  # liveness
        log.info(
            f"crazyflie_link up: {self.config.uri}, mode {self.config.mode}, {self.config.rate_hz:g} Hz, "
            f"failsafe '{self.config.failsafe_action}'; waiting for a trajectory and the controller's gate"
        )

    # ------------------------------------------------------------------ inputs

    def on_pose(self, msg: Any) -> None:
        """A mocap pose: judged by the plausibility model before it counts as fresh or reaches the
        Crazyflie's estimator (a spoofed or glitched pose forwarded as extpose would steer the
        firmware's own position estimate)."""
        now = self.node.now()
        flying = self.link.supervisor.mode in AIRBORNE
        try:
            meas = messages.pose_stamped_from_msg(msg, expected_frame=self.frame_id, tol=self.quat_tol)
        except ParameterError as exc:
            self._implausible(now, self.pose_gate.reject("malformed", str(exc), flying=flying))
            return
        verdict = self.pose_gate.assess(now, meas.t, meas.p, meas.R, flying=flying)
        if isinstance(verdict, Implausible):
            self._implausible(now, verdict)
            return
        self.counts["poses"] += 1
        self.link.on_pose(now, meas.p, quaternion_from_rotation(meas.R))

    def _implausible(self, now: float, verdict: Implausible) -> None:
        """A dropped pose: counted and (throttled) logged; a persistent run while flying is the link's failsafe."""
        self.counts["invalid_poses" if verdict.reason == "malformed" else "implausible_poses"] += 1
        text = f"{verdict.reason}: {verdict.detail}"
        if verdict.failsafe:
            self.link.failsafe(now, f"persistent implausible poses ({verdict.consecutive} in a row), the last {text}")
            self._publish()
        elif self.throttle.due():
            self.node.logger.warning(f"dropped a pose ({text}; {self.pose_gate.implausible} dropped so far)")

    def on_trajectory(self, msg: Any) -> None:
        sc = self.scenario
        try:
            cmd = messages.trajectory_from_msg(
                msg, sc.vehicle, sc.limits.a_max, sc.initial_set, expected_frame=self.frame_id
            )
        except ParameterError as exc:
            self.counts["rejected_trajectories"] += 1
            self.node.logger.error(f"rejected trajectory: {exc}")
            return
        b = cmd.bounds
        if self.link.on_trajectory(self.node.now(), cmd.trajectory, cmd.gains, b.L_p, b.L_v):
            self.node.logger.info(f"trajectory accepted: T = {cmd.duration:.2f} s, L_p = {b.L_p:.4f} m")
        self._publish()

    def on_controller_status(self, msg: Any) -> None:
        self.link.on_controller_status(
            self.node.now(),
            int(msg.state),
            messages.stamp_seconds(msg.header.stamp),
            float(msg.trajectory_time),
            msg.detail,
        )

    def on_monitor_status(self, msg: Any) -> None:
        self.link.on_monitor_status(
            self.node.now(), int(msg.state), msg.detail, messages.stamp_seconds(msg.header.stamp)
        )

    def on_pwm(self, msg: Any) -> None:
        try:
            _, pwm, _ = messages.motor_pwm_from_msg(msg)
        except ParameterError as exc:
            self.counts["invalid_commands"] += 1
            self.node.logger.error(f"rejected motor command: {exc}")
            return
        self.link.on_pwm_command(self.node.now(), pwm)

    def on_timer(self) -> None:
        self.link.step(self.node.now())
        self._publish()

    # ------------------------------------------------------------------ output

    def _publish(self) -> None:
        sup = self.link.supervisor
        now = self.node.now()
        tt = sup.trajectory_time(now)
        self.pub_status.publish(
            messages.tracking_status_msg(
                self.node,
                now,
                frame_id=self.frame_id,
                state=int(sup.mode),
                detail=sup.reason,
                trajectory_time=-1.0 if tt is None else tt,
            )
        )
        if (sup.mode, sup.reason) != self._reported:
            self._reported = (sup.mode, sup.reason)
            self.node.logger.info(f"link mode {sup.mode.name}: {sup.reason}")

    def shutdown(self) -> None:
        """Ctrl-C / SIGTERM: the failsafe (landing blocks for land_duration_s), status out, radio closed."""
        self.link.shutdown(self.node.now())
        if self.node.ok():  # after spin() the transport may already have shut the node down
            self._publish()
            self.pub_status.wait_for_all_acked(0.5)


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run quadsafe_ros crazyflie_link [--ros-args ...]`` / ``quadsafe node crazyflie_link``."""
    return run_node("crazyflie_link", CrazyflieLinkNode, argv, on_exit=CrazyflieLinkNode.shutdown)


if __name__ == "__main__":
    sys.exit(main())
