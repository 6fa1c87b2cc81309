"""controller_node: the arming gate, every failsafe and every rejection, on the real DDS backend.

The ControllerNode runs on a DdsNode in this process (loopback, private domain); its
publishers are tapped (messages still go out over DDS). Poses are handed to its
callbacks with chosen stamps, so supervisor timing is exact; the transport paths
(NaN drop, latched trajectory, SIGTERM) are exercised over the wire.
"""

from __future__ import annotations

import itertools
import signal
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from dds_helpers import REPO_ROOT, Peer
from node_harness import (
    LAB,
    NS,
    LogCapture,
    all_finite,
    in_process_domain,
    lab_bounds,
    line_trajectory,
    make_node,
    spin,
    tap,
    trajectory_msg,
)

from controller_node.node import ControllerNode
from quadsafe_ros.bounds.robust_gate import RobustArmingGate
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.model.motor_mixing import pwm_to_wrench
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.transport import messages, qos

pytestmark = [pytest.mark.dds, pytest.mark.timeout(120)]

M_G = LAB.vehicle.mass * LAB.vehicle.gravity
START = np.asarray(LAB.start)
TUNED_GAINS = ControlGains(0.05, 0.0197, 0.0333, 0.001027)  # near the tuned optimum (test_autotune)


@pytest.fixture
def domain() -> Iterator[dict[str, str]]:
    with in_process_domain() as env:
        yield env


@pytest.fixture
def log(capsys: pytest.CaptureFixture[str]) -> LogCapture:
    return LogCapture(capsys)


# The bench of these tests: no monitor, and the operator's go implied (operator control and
# liveness have their own tests, test_nodes_operator.py).
BENCH = ("-p", "auto_go:=true", "-p", "monitor_timeout_s:=0.0")


def controller(*ros_args: str) -> tuple[ControllerNode, dict[str, Any]]:
    node = make_node("controller", "-p", "failsafe_descent_s:=0.3", *BENCH, *ros_args)
    c = ControllerNode(node)
    return c, tap(c, "pub_tt", "pub_pwm", "pub_status")


@pytest.fixture
def ctl(domain: dict[str, str], log: LogCapture) -> Iterator[tuple[ControllerNode, dict[str, Any]]]:
    c, taps = controller()
    yield c, taps
    assert_commands_safe(taps)
    c.node.shutdown()


def assert_commands_safe(taps: dict[str, Any]) -> None:
    """Whatever happened: nothing non-finite left the node and every PWM is a valid uint16."""
    for t in taps.values():
        assert all_finite(t.sent)
    for m in taps["pub_pwm"].sent:
        assert all(0 <= int(x) <= 65535 for x in m.pwm)


def pose(c: ControllerNode, t: float, p: Any = START, q: Any = (0.0, 0.0, 0.0, 1.0), frame: str = "world") -> Any:
    msg = messages.pose_stamped_msg(c.node, t, p, np.eye(3), frame)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in q)
    return msg


def feed(c: ControllerNode, t0: float, n: int, p: Any = START, dt: float = 0.01) -> float:
    """n poses at p, stamped t0, t0 + dt, ...; returns the next stamp."""
    for k in range(n):
        c.on_pose(pose(c, t0 + k * dt, p))
    return t0 + n * dt


def states(taps: dict[str, Any]) -> list[int]:
    return [int(m.state) for m in taps["pub_status"].sent]


def thrust(m: Any) -> float:
    return float(pwm_to_wrench(np.asarray(m.pwm, dtype=float), LAB.vehicle, frame="x")[0])


def arm(c: ControllerNode, taps: dict[str, Any]) -> float:
    """Trajectory, then hover poses at its start until tracking; returns the next stamp."""
    c.on_trajectory(trajectory_msg(c.node))
    t = c.node.now() - 5.0  # stamps in the past (later feeds stay behind the clock): the watchdog sees them age
    for _ in range(100):
        t = feed(c, t, 1)
        if c.supervisor.mode == FlightMode.TRACKING:
            return t
    raise AssertionError(f"did not arm: {c.supervisor.reason}")


def test_no_command_without_a_trajectory(ctl: tuple[ControllerNode, dict[str, Any]]) -> None:
    c, taps = ctl
    feed(c, c.node.now() - 1.0, 20)
    assert taps["pub_tt"].sent == [] and taps["pub_pwm"].sent == []
    assert set(states(taps)) == {FlightMode.WAITING}


def test_arming_gate_holds_tracking_until_certified_for_arm_hold(domain: dict[str, str], log: LogCapture) -> None:
    # The poses jump 10 cm back to the start below, a velocity spike the hover check would take
    # for a diverging hover (Psi of R_d): here the gate alone is under test.
    # (and pose_position_noise_m: a 10 cm jump in 10 ms is more than the plausibility model allows)
    c, taps = controller("-p", "hover_failsafe:=false", "-p", "pose_position_noise_m:=0.05")
    c.on_trajectory(trajectory_msg(c.node))
    # the seed's gains (kR = 0.005) leave the robust gate no room under the lab's noise (G8'): the
    # estimate gate, and the log says it is not certified under that noise
    assert not c.arming.active and any("NOT certified under the loop's noise" in ln for ln in log.lines("INFO"))
    t0 = c.node.now() - 5.0
    # 10 cm off the start: V1 = kp |e_p|^2 / 2 = 2.5e-4 > V1_bar = 1e-4, so (4.62) fails: hover, never track.
    t = feed(c, t0, 150, START + [0.1, 0.0, 0.0])
    assert FlightMode.TRACKING not in states(taps) and c.supervisor.mode == FlightMode.ARMED
    hover = taps["pub_pwm"].sent
    assert len(hover) == 150
    # The hover command pulls toward p_d(0) (it is the hover at the start, not the trajectory).
    assert all(thrust(m) == pytest.approx(M_G, rel=0.02) for m in hover[5:])
    # At the start: the gate holds once the velocity estimate has settled after the 10 cm step
    # (V1 includes m |e_v|^2 / 2), and tracking starts arm_hold_s = 0.5 s (50 poses) after that.
    n_before = len(taps["pub_status"].sent)
    t_start = t
    t = feed(c, t, 120)
    s = states(taps)[n_before:]
    first = s.index(FlightMode.TRACKING)
    assert all(m == FlightMode.ARMED for m in s[:first])
    v1 = [m.v1 for m in taps["pub_status"].sent[n_before : n_before + first]]
    gate_from = max(k for k in range(first) if v1[k] > LAB.initial_set.V1_bar) + 1
    assert gate_from > 1  # the estimator's transient really held the gate shut
    assert first - gate_from in (50, 51)  # held for arm_hold_s (float stamps: 50 or 51 poses)
    armed_at = t_start + first * 0.01
    msg = taps["pub_status"].sent[n_before + first]
    assert msg.trajectory_time == 0.0 and messages.stamp_seconds(msg.header.stamp) == pytest.approx(armed_at)
    # Commands answer poses: stamped with the pose's stamp (a lockstep sim waits for it).
    assert messages.stamp_seconds(taps["pub_tt"].sent[-1].header.stamp) == pytest.approx(t - 0.01)
    assert states(taps)[-1] == FlightMode.TRACKING and taps["pub_status"].sent[-1].trajectory_time > 0.0
    assert_commands_safe(taps)
    c.node.shutdown()


def test_under_the_loops_noise_the_gate_is_the_robust_one_where_the_gains_leave_it_room(
    domain: dict[str, str], log: LogCapture
) -> None:
    # The lab loop declares 0.5 mm + 2 mrad: with gains whose e_w budget has room (kR = 0.0333) the
    # controller arms on the robust gate (docs/loop_bounds.md section 12), on its own estimate of the poses.
    c, taps = controller()
    c.on_trajectory(trajectory_msg(c.node, bounds=lab_bounds(TUNED_GAINS)))
    assert c.arming.active and any("within the gate estimate's error bounds" in ln for ln in log.lines("INFO"))
    rng = np.random.default_rng(0)
    t0 = c.node.now() - 5.0
    poses = [START + rng.uniform(-5e-4, 5e-4, 3) for _ in range(200)]
    for k, p in enumerate(poses):
        feed(c, t0 + k * 0.01, 1, p)
        if c.supervisor.mode == FlightMode.TRACKING:
            break
    first = k
    assert c.supervisor.mode == FlightMode.TRACKING
    # Replayed: tracking starts arm_hold_s after the robust gate holds for good, not before.
    replay = RobustArmingGate(LAB.loop, thresholds=c.gate)
    hover, bounds = FlatOutput.constant(START, 0.0), c.trajectory.bounds
    held = []
    for k in range(first + 1):
        replay.observe(t0 + k * 0.01, poses[k], np.eye(3))
        held.append(replay.check(hover, bounds))
    gate_from = max(k for k in range(first + 1) if not held[k]) + 1
    assert gate_from > 5  # the gate estimator's start held it shut
    assert first - gate_from in (50, 51)
    assert_commands_safe(taps)
    c.node.shutdown()


def test_stale_pose_goes_to_the_failsafe_descent_then_motors_off(
    ctl: tuple[ControllerNode, dict[str, Any]], log: LogCapture
) -> None:
    c, taps = ctl
    t_last = arm(c, taps) - 0.01  # poses stamped up to about 4.4 s ago: stale now
    c.on_watchdog()
    assert c.supervisor.mode == FlightMode.FAILSAFE and "stale pose" in c.supervisor.reason
    assert any("FAILSAFE: stale pose" in ln for ln in log.lines("ERROR"))
    fs = taps["pub_pwm"].sent[-1]
    assert thrust(fs) == pytest.approx(0.8 * M_G, rel=0.01)  # descent at failsafe_thrust_ratio m g
    _, tau = pwm_to_wrench(np.asarray(fs.pwm, dtype=float), LAB.vehicle, frame="x")
    assert np.abs(tau).max() < 1e-5  # zero torque (PWM rounding only)
    assert taps["pub_status"].sent[-1].state == FlightMode.FAILSAFE
    assert "stale pose" in taps["pub_status"].sent[-1].detail
    # failsafe_descent_s = 0.3 s later (watchdog on the node clock): motors off, still latched.
    spin([c.node], lambda: list(taps["pub_pwm"].sent[-1].pwm) == [0, 0, 0, 0], timeout=2.0)
    assert list(taps["pub_pwm"].sent[-1].pwm) == [0, 0, 0, 0]
    feed(c, c.node.now() - 0.05, 5)  # fresh poses do not un-latch the failsafe
    assert c.supervisor.mode == FlightMode.FAILSAFE and t_last < c.node.now()


def test_one_invalid_pose_while_armed_is_dropped_a_persistent_one_is_a_failsafe(
    ctl: tuple[ControllerNode, dict[str, Any]], log: LogCapture
) -> None:
    c, taps = ctl
    c.on_trajectory(trajectory_msg(c.node))
    t = feed(c, c.node.now() - 1.0, 10)
    assert c.supervisor.mode == FlightMode.ARMED
    c.on_pose(pose(c, t, q=(0.0, 0.0, 0.0, 1.2)))  # one bad sample: dropped and counted
    assert c.supervisor.mode == FlightMode.ARMED and c.counts["invalid_poses"] == 1
    assert any("rejected pose: pose.pose.orientation" in ln and "norm 1.2" in ln for ln in log.lines("ERROR"))
    t = feed(c, t + 0.01, 3)
    assert c.supervisor.mode == FlightMode.ARMED and "dropped 1 implausible poses" in taps["pub_status"].sent[-1].detail
    for k in range(10):  # max_implausible_poses in a row: persistent, a failsafe
        c.on_pose(pose(c, t + k * 0.01, q=(0.0, 0.0, 0.0, 1.2)))
    assert c.supervisor.mode == FlightMode.FAILSAFE
    assert "persistent implausible poses (10 in a row)" in c.supervisor.reason and "norm 1.2" in c.supervisor.reason
    assert thrust(taps["pub_pwm"].sent[-1]) == pytest.approx(0.8 * M_G, rel=0.01)
    assert any("FAILSAFE: persistent implausible poses" in ln for ln in log.lines("ERROR"))


def test_wrong_frame_or_non_unit_pose_while_waiting_is_rejected_and_logged(
    ctl: tuple[ControllerNode, dict[str, Any]], log: LogCapture
) -> None:
    c, taps = ctl
    t = c.node.now()
    c.on_pose(pose(c, t, frame="map"))
    c.on_pose(pose(c, t + 0.01, q=(0.0, 0.0, 0.0, 0.5)))
    errors = log.lines("ERROR")
    assert any("rejected pose: pose.header.frame_id" in ln and "'map'" in ln for ln in errors)
    assert any("rejected pose: pose.pose.orientation" in ln for ln in errors)
    assert c.counts["invalid_poses"] == 2 and c.supervisor.mode == FlightMode.WAITING
    assert taps["pub_pwm"].sent == []


def test_controller_singularity_is_a_failsafe(ctl: tuple[ControllerNode, dict[str, Any]]) -> None:
    c, taps = controller("-p", "hover_failsafe:=false")
    c.on_trajectory(trajectory_msg(c.node))
    t = feed(c, c.node.now() - 5.0, 10)
    # Far above p_d(0) (climbing at 3 m/s, as fast as the plausibility model allows and more):
    # F_d = m g e3 - kp e_p - kv e_v points straight down, where (2.28) is singular.
    for k in range(1, 400):
        c.on_pose(pose(c, t + k * 0.01, START + [0.0, 0.0, 0.03 * k]))
        if c.supervisor.mode == FlightMode.FAILSAFE:
            break
    assert c.supervisor.mode == FlightMode.FAILSAFE
    assert "controller singularity" in c.supervisor.reason and "straight down" in c.supervisor.reason
    assert taps["pub_status"].sent[-1].state == FlightMode.FAILSAFE
    assert thrust(taps["pub_pwm"].sent[-1]) == pytest.approx(0.8 * M_G, rel=0.01)
    assert_commands_safe(taps)
    c.node.shutdown()


def drift(c: ControllerNode, t: float, offset: Any, n: int) -> float:
    """n poses on the trajectory (trajectory time from the supervisor) moving linearly to p_d + offset."""
    for k in range(1, n + 1):
        tt = c.supervisor.trajectory_time(t)
        assert tt is not None and c.trajectory is not None
        p_d = c.trajectory.trajectory.flat_output(tt).p[0]
        c.on_pose(pose(c, t, p_d + np.asarray(offset) * k / n))
        t += 0.01
    return t


def test_monitor_violation_is_a_failsafe(ctl: tuple[ControllerNode, dict[str, Any]], log: LogCapture) -> None:
    c, taps = ctl
    t = arm(c, taps)
    ok = messages.tracking_status_msg(c.node, t, frame_id="world", state=FlightMode.TRACKING, detail="")
    c.intake.on_tracking_status(ok)
    assert c.supervisor.mode == FlightMode.TRACKING
    # The vehicle really leaves the tube: the controller's own ||e_p|| reaches L_p, so the claim is corroborated.
    L_p = c.trajectory.bounds.L_p if c.trajectory is not None else 0.0
    t = drift(c, t, (0.0, 1.05 * L_p, 0.0), 60)
    assert c.supervisor.mode == FlightMode.TRACKING  # the controller itself does not judge the bound
    bad = messages.tracking_status_msg(
        c.node, t - 0.01, frame_id="world", state=FlightMode.VIOLATION, detail="||e_p|| = 0.4 m > L_p = 0.33 m"
    )
    c.intake.on_tracking_status(bad)
    assert c.supervisor.mode == FlightMode.FAILSAFE
    assert c.supervisor.reason == "bound violation: monitor: ||e_p|| = 0.4 m > L_p = 0.33 m"
    assert taps["pub_status"].sent[-1].state == FlightMode.FAILSAFE
    assert thrust(taps["pub_pwm"].sent[-1]) == pytest.approx(0.8 * M_G, rel=0.01)
    assert any("FAILSAFE: bound violation" in ln for ln in log.lines("ERROR"))


def test_violation_without_failsafe_keeps_tracking_reported(domain: dict[str, str], log: LogCapture) -> None:
    c, taps = controller("-p", "failsafe_on_violation:=false")
    try:
        t = arm(c, taps)
        # A monitor that keeps reporting the violation (persistent: violation_persist_s = 0.3 s of claims).
        now = c.node.now()
        for k in range(6):
            c.intake.on_tracking_status(
                messages.tracking_status_msg(
                    c.node, now - 0.5 + 0.1 * k, frame_id="world", state=FlightMode.VIOLATION, detail="x"
                )
            )
        t = feed(c, t, 3)
        assert c.supervisor.mode == FlightMode.VIOLATION and states(taps)[-1] == FlightMode.VIOLATION
        assert taps["pub_status"].sent[-1].trajectory_time > 0.0  # still flying the trajectory
        assert thrust(taps["pub_pwm"].sent[-1]) == pytest.approx(M_G, rel=0.05)
    finally:
        c.node.shutdown()


def test_nan_poses_over_dds_are_dropped_and_the_node_keeps_running(
    ctl: tuple[ControllerNode, dict[str, Any]], domain: dict[str, str], log: LogCapture
) -> None:
    c, taps = ctl
    peer = Peer(domain, "badpub", "--topic", f"{NS}/pose", "--qos", "sensor", "--timeout", "20", name="badpub")
    try:
        assert spin([c.node], lambda: "non-finite value in field pose.position.x" in log.text, timeout=20)
        assert spin([c.node], lambda: c.counts["invalid_poses"] > 0, timeout=10)
    finally:
        peer.kill()
    assert f"dropped message on {NS}/pose: non-finite value in field pose.position.x" in log.text
    # The good samples of the foreign writer have no frame_id: rejected by name, not used.
    assert "rejected pose: pose.header.frame_id: is '', expected 'world'" in log.text
    feed(c, c.node.now(), 3)  # still responsive
    assert taps["pub_status"].sent[-1].state == FlightMode.WAITING and taps["pub_pwm"].sent == []


def test_invalid_trajectory_over_dds_is_rejected(
    ctl: tuple[ControllerNode, dict[str, Any]], domain: dict[str, str], log: LogCapture
) -> None:
    c, taps = ctl
    planner = make_node("planner")
    try:
        pub = planner.create_publisher(messages.TRAJECTORY, "trajectory", qos.LATCHED)
        bad = trajectory_msg(planner)
        bad.l_p = 0.05  # claims a tighter bound than its gains certify
        pub.publish(bad)
        assert spin([c.node, planner], lambda: c.counts["rejected_trajectories"] == 1, timeout=10)
        assert "rejected trajectory: trajectory.l_p: is 0.05 but the gains give" in log.text
        feed(c, c.node.now(), 5)
        assert c.trajectory is None and taps["pub_pwm"].sent == []
        # A valid one on the same topic is accepted (the latched sample is replaced).
        pub.publish(trajectory_msg(planner, line_trajectory(duration=2.0)))
        assert spin([c.node, planner], lambda: c.trajectory is not None, timeout=10)
        assert c.trajectory.duration == 2.0
    finally:
        planner.shutdown()


def test_wrong_type_parameter_is_named_and_the_controller_keeps_its_default(
    domain: dict[str, str], log: LogCapture
) -> None:
    """Issue 6: a parameter of the wrong type is rejected with a log line naming it; the node
    keeps running (on the declared default) and still flies."""
    c, taps = controller("-p", "pose_timeout_s:=1")
    try:
        assert c.supervisor.config.pose_timeout_s == 0.1
        errors = log.lines("ERROR")
        assert any("pose_timeout_s" in ln and "expects type double" in ln for ln in errors), errors
        arm(c, taps)
    finally:
        c.node.shutdown()


def test_out_of_range_parameters_are_named_and_defaulted(domain: dict[str, str], log: LogCapture) -> None:
    c, taps = controller("-p", "pose_source:=gps", "-p", "arm_hold_s:=-1.0")
    try:
        assert c.pose_source == "pose" and c.supervisor.config.arm_hold_s == 0.5
        errors = log.lines("ERROR")
        choices = "['pose', 'odom', 'named_pose_array']"
        assert any(f"rejected parameter 'pose_source': must be one of {choices}" in ln for ln in errors)
        assert any("rejected parameter 'arm_hold_s': must be >= 0.0" in ln for ln in errors)
        arm(c, taps)  # and it flies with the defaults
    finally:
        c.node.shutdown()


def test_sigterm_publishes_the_stop_command_before_exiting(domain: dict[str, str]) -> None:
    probe = make_node("probe")
    got: dict[str, list[Any]] = {"pwm": [], "status": []}
    probe.create_subscription(messages.MOTOR_PWM, "cmd_pwm", got["pwm"].append, qos.DEFAULT)
    probe.create_subscription(messages.TRACKING_STATUS, "controller_status", got["status"].append, qos.DEFAULT)
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadsafe_ros", "node", "controller", "--ros-args", "-r", f"__ns:={NS}"],
        env=domain,
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    pose_pub = probe.create_publisher(messages.POSE, "pose", qos.DEFAULT)

    def answered() -> bool:  # the controller spins (it answers poses) before we signal it
        pose_pub.publish(messages.pose_stamped_msg(probe, probe.now(), START, np.eye(3), "world"))
        return bool(got["status"])

    try:
        assert spin([probe], answered, timeout=30)
        assert got["status"][-1].state == FlightMode.WAITING and got["pwm"] == []
        proc.send_signal(signal.SIGTERM)
        assert spin([probe], lambda: bool(got["pwm"]) and got["status"][-1].state == FlightMode.FAILSAFE, timeout=15)
        assert proc.wait(timeout=15) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        probe.shutdown()
    assert list(got["pwm"][-1].pwm) == [0, 0, 0, 0]
    assert got["status"][-1].state == FlightMode.FAILSAFE and got["status"][-1].detail == "shutdown: motors stopped"
    assert "published the stop command" in proc.stderr.read()


# ---------------------------------------------------------------------------------- onboard mode
# The lab scenario's loop is onboard (the hardware default): besides its own command the
# controller streams crazyflie_interfaces/FullState setpoints that the firmware's Lee flies.


def setpoints(taps: dict[str, Any]) -> list[tuple[float, Any]]:
    return [messages.full_state_from_msg(m) for m in taps["pub_fs"].sent]


def onboard(*ros_args: str) -> tuple[ControllerNode, dict[str, Any]]:
    c, taps = controller(*ros_args)
    taps.update(tap(c, "pub_fs"))
    return c, taps


def test_onboard_streams_the_hover_then_the_trajectory_one_setpoint_per_pose(
    domain: dict[str, str], log: LogCapture
) -> None:
    from quadsafe_ros.crazyflie.setpoint_packing import full_state_setpoint

    c, taps = onboard()
    try:
        assert c.onboard and c.setpoint_lead == LAB.loop.latency
        feed(c, c.node.now() - 10.0, 5)  # (stamps before arm()'s: later poses must not be out of order)
        assert taps["pub_fs"].sent == []  # no trajectory: no setpoint (the vehicle stays on the ground)
        t = arm(c, taps)
        t = feed(c, t, 30)
        cmds = taps["pub_tt"].sent
        sps = setpoints(taps)
        # One setpoint per pose answered, stamped like it (a lockstep sim waits for it), beside the command.
        assert [s for s, _ in sps] == [messages.stamp_seconds(m.header.stamp) for m in cmds]
        modes = states(taps)[-len(sps) :]
        traj = c.trajectory
        assert traj is not None and c.supervisor.tracking_start is not None
        p0 = traj.trajectory.flat_output(0.0).p[0]
        for (ts, sp), mode in zip(sps, modes, strict=True):
            if mode == FlightMode.ARMED:  # the hover at p_d(0), at rest
                assert sp.position == pytest.approx(tuple(p0)) and sp.velocity == (0.0, 0.0, 0.0)
            else:  # the flat state and its feed-forward at trajectory time + the loop's latency
                tt = ts - c.supervisor.tracking_start
                ref = full_state_setpoint(traj.trajectory, tt + 0.02, LAB.vehicle)
                for name in ("position", "velocity", "acceleration", "quaternion", "body_rate"):
                    np.testing.assert_allclose(getattr(sp, name), getattr(ref, name), atol=1e-9, err_msg=name)
        assert modes.count(FlightMode.TRACKING) >= 30
    finally:
        c.node.shutdown()


def test_onboard_setpoint_content_refreshes_at_the_control_rate(domain: dict[str, str]) -> None:
    c, taps = onboard("-p", "control_rate:=50.0", "-p", "arm_hold_s:=0.0")
    try:
        t = arm(c, taps)
        feed(c, t, 20)  # poses at 100 Hz, setpoints change at 50 Hz: each content twice
        tracked = [
            sp
            for (_, sp), m in zip(setpoints(taps), states(taps)[-len(taps["pub_fs"].sent) :], strict=True)
            if m == FlightMode.TRACKING
        ]
        assert len(tracked) >= 20
        changes = sum(1 for a, b in itertools.pairwise(tracked) if a != b)
        assert changes == pytest.approx(len(tracked) / 2, abs=1.5)
    finally:
        c.node.shutdown()


def test_onboard_failsafe_lands_then_idles_on_the_floor(domain: dict[str, str], log: LogCapture) -> None:
    from quadsafe_ros.crazyflie.setpoint_packing import landing_duration

    c, taps = onboard()
    try:
        t = arm(c, taps)
        c.supervisor.trigger_failsafe(t, "operator stop")
        t0 = t
        landing = landing_duration(START[2], 0.0, 0.3)  # failsafe_descent_s 0.3 s: speed-limited to 0.5 m/s
        t = feed(c, t, round(landing / 0.01) + 20)
        sps = [(ts, sp) for ts, sp in setpoints(taps) if ts >= t0]
        assert all(sp.position[:2] == pytest.approx(tuple(START[:2]), abs=0.01) for _, sp in sps)
        z = [sp.position[2] for _, sp in sps]
        assert np.all(np.diff(z) <= 1e-12) and z[0] > 0.9 and z[-1] == 0.0  # down to the floor, never up
        assert max(abs(sp.velocity[2]) for _, sp in sps) <= 0.5 + 1e-9
        idle = [sp for ts, sp in sps if ts >= t0 + landing + 1e-9]
        assert idle and all(sp.acceleration == (0.0, 0.0, -LAB.vehicle.gravity) for sp in idle)  # motors idle
        # Shutdown: besides the stop command (all motors 0), the idle setpoint on the floor below.
        c.publish_stop()
        assert list(taps["pub_pwm"].sent[-1].pwm) == [0, 0, 0, 0]
        last = setpoints(taps)[-1][1]
        assert last.position[2] == 0.0 and last.acceleration[2] == -LAB.vehicle.gravity
    finally:
        c.node.shutdown()


def test_a_gate_that_never_holds_lands_after_arm_timeout(domain: dict[str, str], log: LogCapture) -> None:
    c, taps = onboard("-p", "arm_timeout_s:=1.0")
    try:
        assert c.supervisor.config.arm_timeout_s == 1.0
        c.on_trajectory(trajectory_msg(c.node))
        t = c.node.now() - 5.0
        t = feed(c, t, 150, START + [0.1, 0.0, 0.0])  # 10 cm off: (4.62) never holds
        assert c.supervisor.mode == FlightMode.FAILSAFE and "arm_timeout_s = 1 s: landing" in c.supervisor.reason
        assert FlightMode.TRACKING not in states(taps)
        assert setpoints(taps)[-1][1].position[2] < START[2]  # landing
    finally:
        c.node.shutdown()
    c2, _ = controller()
    try:
        assert c2.supervisor.config.arm_timeout_s == 60.0  # the default: finite
    finally:
        c2.node.shutdown()


def test_a_hover_that_drifts_off_is_a_failsafe(domain: dict[str, str], log: LogCapture) -> None:
    c, _ = onboard()
    try:
        c.on_trajectory(trajectory_msg(c.node))
        t = c.node.now() - 5.0
        t = feed(c, t, 20)  # established at p_d(0)
        L_p = c.trajectory.bounds.L_p if c.trajectory else 0.0
        drift = 0.0
        while c.supervisor.mode == FlightMode.ARMED and drift < 1.0:  # 2 cm per pose: a slow drift (2 m/s)
            drift += 0.002
            t = feed(c, t, 1, START + [drift, 0.0, 0.0])
        assert c.supervisor.mode == FlightMode.FAILSAFE
        assert "hover diverged before tracking" in c.supervisor.reason
        assert drift < L_p + 0.05  # caught about when ||e_p|| passed L_p (the estimate lags the pose a little)
        assert any("FAILSAFE: hover diverged" in ln for ln in log.lines("ERROR"))
    finally:
        c.node.shutdown()


def test_offboard_mode_sends_no_setpoints(domain: dict[str, str]) -> None:
    c, _ = controller("-p", "mode:=offboard")
    try:
        assert not c.onboard and c.pub_fs is None
        t = arm(c, {"pub_status": tap(c, "pub_status")["pub_status"]})
        feed(c, t, 5)
        assert c.counts["setpoints"] == 0
    finally:
        c.node.shutdown()
