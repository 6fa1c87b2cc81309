"""crazyflie_link with real cflib against a CRTP peer on loopback UDP (cflib's udp:// driver).

The peer (tests/crtp_peer.py) answers cflib's full connection set-up (platform version,
log and parameter TOCs, parameter values) and decodes what arrives as the firmware does.
The link's logic is driven with explicit (fake) ROS times; the radio is real cflib.

Specification: nothing reaches the motors before the controller's certified gate; the
gains land in ctrlLee converted; setpoints are the flat states of the trajectory at the
controller's trajectory time, at 100 Hz; each failsafe (stale mocap, monitor violation,
controller failsafe or silence, radio lost or silent, Ctrl-C/SIGTERM, an unpackable
setpoint, a stale motor command) ends in the defined action, reported in the status.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

pytest.importorskip("cflib", reason="cflib (extra 'hardware') is not installed")

from crtp_peer import CrtpPeer, firmware_params

from crazyflie_link.link import CflibRadio, CrazyflieLink, LinkError, LinkParams
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.crazyflie.firmware_gains import lee_firmware_gains
from quadsafe_ros.crazyflie.pwm_packet import legacy_pwm_packet
from quadsafe_ros.crazyflie.setpoint_packing import full_state_setpoint
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.geometry.so3 import (
    euler_zyx_from_rotation,
    quaternion_from_rotation,
    rotation_from_euler_zyx,
    rotation_from_quaternion,
)
from quadsafe_ros.model.motor_mixing import LEGACY_MIX
from quadsafe_ros.trajectories.bezier import PiecewiseBezier

pytestmark = pytest.mark.timeout(120)

LAB = load_scenario("lab")
VEHICLE = LAB.vehicle
GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)  # thesis 5.1.2
START = np.array([-0.5, -0.5, 1.0])
GROUND = np.array([-0.5, -0.5, 0.02])
Q_LEVEL = np.array([0.0, 0.0, 0.0, 1.0])
ARMED, TRACKING, VIOLATION, FAILSAFE, WAITING = 1, 2, 3, 4, 0
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def line(p0: Any = START, p1: Any = (0.3, -0.5, 1.0), duration: float = 3.0) -> PiecewiseBezier:
    a, b = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    return PiecewiseBezier(np.array([a] * 5 + [b] * 5)[None], [duration])


@pytest.fixture
def peer() -> Iterator[CrtpPeer]:
    p = CrtpPeer()
    yield p
    p.close()


class Rig:
    """A link on a real cflib connection to the peer, and helpers that drive it at 100 Hz of ROS time."""

    def __init__(self, peer: CrtpPeer, **cfg: Any) -> None:
        self.peer = peer
        self.radio = CflibRadio(peer.uri)
        self.radio.connect(10.0)
        self.logs: list[tuple[str, str]] = []
        self.link = CrazyflieLink(
            LinkParams(uri=peer.uri, **cfg), VEHICLE, self.radio, log=lambda lv, t: self.logs.append((lv, t))
        )
        self.now = 1000.0
        self.sent: list[str] = []

    def run(
        self,
        n: int,
        pose: Any = None,
        status: tuple[int, float] | None = None,
        pace: bool = False,
        pwm: Any = None,
        q: Any = Q_LEVEL,
    ) -> None:
        """n periods of 10 ms: a pose (unless None), the controller status (state, trajectory time),
        a motor command (pwm modes), then a step."""
        for _ in range(n):
            self.now += 0.01
            if pose is not None:
                self.link.on_pose(
                    self.now, np.asarray(pose(self.now) if callable(pose) else pose, dtype=float), np.asarray(q)
                )
            if status is not None:
                state, tau = status
                self.link.on_controller_status(self.now, state, self.now, tau, "")
                if state == TRACKING:
                    status = (TRACKING, tau + 0.01)
            if pwm is not None:
                self.link.on_pwm_command(self.now, pwm)
            self.sent.append(self.link.step(self.now))
            if pace:
                time.sleep(0.01)
            else:  # faster than real time: let the sender thread keep up (its queue is short on purpose)
                deadline = time.monotonic() + 0.5
                while self.radio.pending() and time.monotonic() < deadline:
                    time.sleep(0.0002)

    def close(self) -> None:
        self.radio.close()


@pytest.fixture
def rig(peer: CrtpPeer) -> Iterator[Any]:
    made: list[Rig] = []

    def build(**cfg: Any) -> Rig:
        r = Rig(peer, **cfg)
        made.append(r)
        return r

    yield build
    for r in made:
        r.close()


def _to_tracking(r: Rig, traj: PiecewiseBezier | None = None, pwm: Any = None) -> None:
    """Trajectory, controller ARMED: approach from the ground to p_d(0); then the controller starts tracking."""
    traj = traj or line()
    assert r.link.on_trajectory(r.now, traj, GAINS)
    r.run(5, pose=GROUND, status=(ARMED, -1.0), pwm=pwm)
    assert r.link.supervisor.mode == FlightMode.ARMED
    r.run(5, pose=START, status=(TRACKING, 0.0), pwm=pwm)
    assert r.link.supervisor.mode == FlightMode.TRACKING


# ---------------------------------------------------------------------------- configuration


def test_onboard_writes_the_converted_gains_and_selects_lee(rig: Any, peer: CrtpPeer) -> None:
    r = rig()
    assert r.link.on_trajectory(r.now, line(), GAINS)
    expected = lee_firmware_gains(GAINS, VEHICLE).parameters()
    for name, value in expected.items():
        assert peer.values[name] == pytest.approx(value, rel=1e-6, abs=0.0), name
    assert peer.values["stabilizer.controller"] == 5
    assert peer.values["stabilizer.estimator"] == 2  # Kalman: the estimator that fuses extpose
    assert [v for _, n, v in peer.rx.param_writes if n == "kalman.resetEstimation"] == [1, 0]
    assert all(peer.values[f"ctrlLee.{g}{a}"] == 0.0 for g in ("Kpos_I", "KI_") for a in "xyz")
    assert peer.values["ctrlLee.Kpos_Px"] == pytest.approx(GAINS.kp / VEHICLE.mass, rel=1e-6)
    assert peer.values["ctrlLee.KR_x"] == pytest.approx(GAINS.kR, rel=1e-6)
    # nothing was sent to the motors: configuring is not arming
    assert peer.rx.full_state == [] and peer.rx.generic_other == []


def test_a_firmware_without_the_lee_controller_is_refused() -> None:
    p = CrtpPeer(firmware_params(lee=False))
    try:
        r = Rig(p)
        with pytest.raises(LinkError, match="ctrlLee"):
            r.link.on_trajectory(r.now, line(), GAINS)
        r.close()
    finally:
        p.close()


def test_modes_that_are_not_for_stock_flight_refuse_to_start() -> None:
    with pytest.raises(ParameterError, match="i_have_modified_firmware"):
        LinkParams(mode="pwm")
    with pytest.raises(ParameterError, match="bench_test"):
        LinkParams(mode="motor_power_set")
    with pytest.raises(ParameterError, match="bench_thrust_fraction"):
        LinkParams(mode="motor_power_set", bench_test=True, bench_thrust_fraction=1.2)
    with pytest.raises(ParameterError, match="failsafe_action"):
        LinkParams(failsafe_action="hover")


def test_connecting_to_nothing_fails_clearly() -> None:
    radio = CflibRadio("udp://127.0.0.1:9")  # discard port: nobody answers
    with pytest.raises(LinkError, match="cannot connect"):
        radio.connect(1.0)


# ---------------------------------------------------------------------------- arming and streaming


def test_nothing_is_sent_before_the_controllers_gate(rig: Any, peer: CrtpPeer) -> None:
    r = rig()
    r.run(20, pose=GROUND)  # poses, no trajectory
    r.link.on_trajectory(r.now, line(), GAINS)
    r.run(20, pose=GROUND)  # trajectory, controller silent
    r.run(20, pose=GROUND, status=(WAITING, -1.0))
    assert set(r.sent) == {"none"} and r.link.supervisor.mode == FlightMode.WAITING
    assert peer.wait(lambda: len(peer.rx.extpose) == 60)  # the estimator does get the mocap pose
    time.sleep(0.05)
    assert peer.rx.full_state == [] and peer.rx.stop == []
    np.testing.assert_allclose(peer.rx.extpose[-1][1], [*GROUND, *Q_LEVEL], atol=1e-7)


def test_the_approach_starts_from_the_vehicles_own_heading(rig: Any, peer: CrtpPeer) -> None:
    """A vehicle on the ground facing 1 rad (and slightly rolled) starts its approach at that yaw, not at
    its roll angle: a first setpoint with another heading would command a yaw jump on take-off."""
    yaw, roll = 1.0, 0.05
    q_ground = quaternion_from_rotation(rotation_from_euler_zyx([roll, 0.0, yaw]))
    r = rig(approach_speed=1.0)
    r.link.on_trajectory(r.now, line(), GAINS)
    r.run(10, pose=GROUND, q=q_ground, status=(ARMED, -1.0))
    assert peer.wait(lambda: len(peer.rx.full_state) == 10)
    first = rotation_from_quaternion(np.asarray(peer.rx.full_state[0][1].quaternion), normalise=True)
    assert float(euler_zyx_from_rotation(first)[2]) == pytest.approx(yaw, abs=2e-3)


def test_approach_then_tracking_setpoints_are_the_flat_states(rig: Any, peer: CrtpPeer) -> None:
    r = rig(approach_speed=1.0)
    traj = line()
    r.link.on_trajectory(r.now, traj, GAINS)
    r.run(300, pose=GROUND, status=(ARMED, -1.0))  # 3 s: the approach from the ground to p_d(0)
    assert r.sent.count("full_state") == 300
    assert peer.wait(lambda: len(peer.rx.full_state) == 300)
    first, last = peer.rx.full_state[0][1], peer.rx.full_state[-1][1]
    np.testing.assert_allclose(first.position, GROUND, atol=1e-3)
    np.testing.assert_allclose(last.position, START, atol=1e-3)
    assert max(np.linalg.norm(sp.velocity) for _, sp in peer.rx.full_state) <= r.link.config.approach_speed + 1e-3
    # the controller reports that it started tracking 50 ms ago: setpoints follow its trajectory time
    t_start = r.now - 0.05
    nows = []
    for _ in range(200):
        r.now += 0.01
        r.link.on_pose(r.now, START, Q_LEVEL)
        r.link.on_controller_status(r.now, TRACKING, r.now, r.now - t_start, "")
        assert r.link.step(r.now) == "full_state"
        nows.append(r.now)
        while r.radio.pending():
            time.sleep(0.0002)
    assert peer.wait(lambda: len(peer.rx.full_state) == 500)
    for now, (_, got) in zip(nows, peer.rx.full_state[300:], strict=True):
        want = full_state_setpoint(traj, now - t_start, VEHICLE)
        np.testing.assert_allclose(got.position, want.position, atol=0.5e-3 + 1e-9)
        np.testing.assert_allclose(got.velocity, want.velocity, atol=0.5e-3 + 1e-9)
        np.testing.assert_allclose(got.acceleration, want.acceleration, atol=0.5e-3 + 1e-9)
        np.testing.assert_allclose(got.body_rate, want.body_rate, atol=0.5e-3 + 1e-9)
        np.testing.assert_allclose(got.quaternion, want.quaternion, atol=3e-3)
    assert peer.rx.full_state[-1][1].velocity[0] > 0.1  # mid-trajectory, moving along +x


def test_pwm_mode_sends_the_legacy_input(rig: Any, peer: CrtpPeer) -> None:
    r = rig(mode="pwm", i_have_modified_firmware=True)
    pwm = np.array([30000, 31000, 32000, 29000])
    _to_tracking(r, pwm=pwm)
    assert peer.values["stabilizer.controller"] == 0  # pwm mode leaves the onboard controller alone
    r.run(20, pose=START, status=(TRACKING, 0.1), pwm=pwm)
    assert peer.wait(lambda: len(peer.rx.generic_other) == 25)
    _t, kind, payload = peer.rx.generic_other[-1]
    assert kind == 0xF0
    thrust, roll, pitch, yaw = np.frombuffer(payload[:2], "<u2").tolist() + np.frombuffer(payload[2:], "<i2").tolist()
    np.testing.assert_allclose(
        LEGACY_MIX @ [thrust, roll, pitch, yaw], pwm, atol=1.0
    )  # the firmware's mix gives M1..M4
    assert legacy_pwm_packet([0, 0, 65535, 65535], 0xF0)[1]  # roll beyond int16: clipped and reported
    # the controller stops commanding: failsafe
    r.run(20, pose=START, status=(TRACKING, 0.3))
    assert r.link.supervisor.mode == FlightMode.FAILSAFE and "cmd_pwm" in r.link.supervisor.reason


def test_motor_power_set_caps_thrust_and_stops_on_lift(rig: Any, peer: CrtpPeer) -> None:
    r = rig(mode="motor_power_set", bench_test=True)
    assert r.link.on_trajectory(r.now, line(), GAINS)
    hover_pwm = VEHICLE.kappa_pwm * VEHICLE.mass * VEHICLE.gravity
    for _ in range(30):
        r.link.on_pwm_command(r.now, [60000, 60000, 60000, 60000])
        r.run(1, pose=GROUND, status=(ARMED, -1.0))
    assert peer.wait(lambda: peer.values["motorPowerSet.enable"] == 1)
    assert peer.wait(lambda: peer.values["motorPowerSet.m1"] > 0)
    for i in range(1, 5):
        assert 0 < peer.values[f"motorPowerSet.m{i}"] <= 0.5 * hover_pwm  # below the weight: cannot lift off
    r.link.on_pwm_command(r.now, [60000] * 4)
    r.run(1, pose=GROUND + [0, 0, 0.08], status=(ARMED, -1.0))  # the mocap sees it rise
    assert r.link.supervisor.mode == FlightMode.FAILSAFE and "rose" in r.link.supervisor.reason
    assert peer.wait(lambda: peer.values["motorPowerSet.enable"] == 0 and peer.values["motorPowerSet.m3"] == 0)


# ---------------------------------------------------------------------------- failsafes


def _landing(peer: CrtpPeer, r: Rig) -> None:
    assert peer.wait(lambda: len(peer.rx.hl) == 1 and len(peer.rx.notify_stop) == 1)
    _, cmd, (_group, height, _yaw, use_current, duration) = peer.rx.hl[0]
    assert (
        cmd == 8 and height == 0.0 and use_current is False and duration == pytest.approx(r.link.config.land_duration_s)
    )
    assert peer.rx.notify_stop[0] <= peer.rx.hl[0][0]


def test_stale_mocap_lands(rig: Any, peer: CrtpPeer) -> None:
    r = rig(pose_timeout_s=0.2)
    _to_tracking(r)
    r.run(30, pose=None, status=(TRACKING, 0.1))  # poses stop
    sup = r.link.supervisor
    assert sup.mode == FlightMode.FAILSAFE and sup.reason.startswith("stale pose")
    assert sup.failsafe_start == pytest.approx(r.now - 0.30 + 0.21, abs=0.011)
    _landing(peer, r)
    n_setpoints = len(peer.rx.full_state)
    r.run(320, pose=None)  # the landing: no setpoints compete with the high-level commander ...
    assert peer.wait(lambda: len(peer.rx.stop) > 0)  # ... then motors off
    assert len(peer.rx.full_state) == n_setpoints
    assert ("error", f"FAILSAFE: {sup.reason}") in r.logs


def test_stop_action_cuts_the_motors_at_once(rig: Any, peer: CrtpPeer) -> None:
    r = rig(failsafe_action="stop")
    _to_tracking(r)
    r.run(25, pose=None, status=(TRACKING, 0.1))
    assert r.link.supervisor.mode == FlightMode.FAILSAFE
    assert peer.wait(lambda: len(peer.rx.stop) >= 3) and peer.rx.hl == []


def violations(r: Any, detail: str, n: int = 8) -> None:
    """A monitor that keeps reporting a violation (stamps 0.05 s apart over 0.35 s: persistent after 0.3 s)."""
    for k in range(n):
        r.link.on_monitor_status(r.now, VIOLATION, detail, r.now - 0.05 * (n - 1 - k))


def test_one_monitor_violation_is_ignored_and_counted(rig: Any, peer: CrtpPeer) -> None:
    r = rig()
    _to_tracking(r)
    r.link.on_monitor_status(r.now, VIOLATION, "forged", r.now)
    r.run(3, pose=START, status=(TRACKING, 0.2))
    assert r.link.supervisor.mode == FlightMode.TRACKING and r.link.counts["ignored_violations"] == 1


def test_monitor_violation_lands(rig: Any, peer: CrtpPeer) -> None:
    r = rig()
    _to_tracking(r)
    violations(r, "||e_p|| = 0.31 m > L_p = 0.26 m")
    r.run(1, pose=START, status=(TRACKING, 0.2))
    assert r.link.supervisor.mode == FlightMode.FAILSAFE and "L_p" in r.link.supervisor.reason
    _landing(peer, r)


def test_violation_without_failsafe_is_reported_and_tracking_goes_on(rig: Any, peer: CrtpPeer) -> None:
    r = rig(failsafe_on_violation=False)
    _to_tracking(r)
    violations(r, "||e_p|| > L_p")
    r.run(5, pose=START, status=(TRACKING, 0.2))
    assert r.link.supervisor.mode == FlightMode.VIOLATION and set(r.sent[-5:]) == {"full_state"}


@pytest.mark.parametrize(
    ("state", "why"), [(FAILSAFE, "controller failsafe"), (WAITING, "WAITING"), (None, "no controller status")]
)
def test_controller_failsafe_restart_or_silence_lands(rig: Any, peer: CrtpPeer, state: int | None, why: str) -> None:
    r = rig()
    _to_tracking(r)
    if state is None:
        r.run(60, pose=START)  # the controller node died
    else:
        r.link.on_controller_status(r.now, state, r.now, -1.0, "stale pose")
        r.run(1, pose=START)
    assert r.link.supervisor.mode == FlightMode.FAILSAFE and why in r.link.supervisor.reason
    _landing(peer, r)


def test_radio_lost(rig: Any, peer: CrtpPeer) -> None:
    """The vehicle disappears. cflib reports connection_lost, or (udp:// when the failed send wins the race:
    cflib's send lock deadlocks its own error path) the link just falls silent; either way the node's
    thread is never blocked and the failsafe latches within link_timeout_s."""
    r = rig(link_timeout_s=0.3)
    _to_tracking(r)
    peer.close()  # the next datagram is refused (ICMP port unreachable)
    t0 = time.monotonic()
    while r.link.supervisor.mode != FlightMode.FAILSAFE and time.monotonic() - t0 < 3.0:
        r.run(1, pose=START, status=(TRACKING, 0.1), pace=True)
    assert time.monotonic() - t0 < 1.0  # steps kept running: nothing blocked the node
    reason = r.link.supervisor.reason
    assert reason.startswith(("radio link lost", "radio silent")), reason
    if r.radio.lost_reason is not None:
        assert r.link.step(r.now + 0.01).startswith("none")  # nothing can be sent: the firmware's watchdog acts


def test_radio_silent(rig: Any, peer: CrtpPeer) -> None:
    r = rig(link_timeout_s=0.3)
    _to_tracking(r)
    peer.silent = True  # out of range: the vehicle's answers (pings, echoes) stop
    deadline = time.monotonic() + 5.0
    while r.link.supervisor.mode != FlightMode.FAILSAFE and time.monotonic() < deadline:
        r.run(1, pose=START, status=(TRACKING, 0.1), pace=True)
    assert r.link.supervisor.reason.startswith("radio silent")
    peer.silent = False
    _landing(peer, r)  # the landing command is still tried: the uplink may work


def test_a_setpoint_the_radio_cannot_carry_is_never_sent(rig: Any, peer: CrtpPeer) -> None:
    r = rig()
    far = line(p0=START, p1=(40.0, -0.5, 1.0), duration=3.0)  # beyond the int16-millimetre range
    _to_tracking(r, far)
    r.run(300, pose=START, status=(TRACKING, 0.1))
    assert r.link.supervisor.mode == FlightMode.FAILSAFE and "32.76" in r.link.supervisor.reason
    assert peer.wait(lambda: len(peer.rx.hl) == 1)
    assert all(abs(x) <= 32.767 for _, sp in peer.rx.full_state for x in sp.position)


def test_shutdown_lands_then_stops_and_closes(rig: Any, peer: CrtpPeer) -> None:
    r = rig()
    _to_tracking(r)
    slept: list[float] = []
    r.link.shutdown(r.now, sleep=slept.append)
    assert r.link.supervisor.reason.startswith("shutdown") and slept == [
        pytest.approx(r.link.config.land_duration_s + 0.5)
    ]
    _landing(peer, r)
    assert peer.wait(lambda: len(peer.rx.stop) == 1)
    assert peer.rx.stop[0] > peer.rx.hl[0][0]


# ---------------------------------------------------------------------------- the node


@pytest.fixture
def dds_domain_env() -> Iterator[dict[str, str]]:
    pytest.importorskip("cyclonedds", reason="the node test runs over DDS")
    from node_harness import in_process_domain

    with in_process_domain() as env:
        yield env


def test_node_streams_at_100_hz_and_reports_its_mode(peer: CrtpPeer, dds_domain_env: dict[str, str]) -> None:
    from node_harness import make_node, tap, trajectory_msg

    from crazyflie_link.node import CrazyflieLinkNode
    from quadsafe_ros.transport import messages

    node = make_node("crazyflie_link", "-p", f"uri:={peer.uri}", "-p", "land_duration_s:=0.5")
    radio = CflibRadio(peer.uri)
    radio.connect(10.0)
    ln = CrazyflieLinkNode(node, radio=radio)
    taps = tap(ln, "pub_status")
    try:
        ln.on_trajectory(trajectory_msg(node))
        assert peer.values["stabilizer.controller"] == 5

        def feed(state: int) -> None:
            ln.on_pose(messages.pose_stamped_msg(node, node.now(), START, np.eye(3), "world"))
            ln.on_controller_status(
                messages.tracking_status_msg(node, node.now(), frame_id="world", state=state, detail="")
            )

        deadline = time.monotonic() + 2.0
        next_feed = time.monotonic()
        while time.monotonic() < deadline:
            if time.monotonic() >= next_feed:  # mocap and controller status at 100 Hz
                feed(ARMED)
                next_feed += 0.01
            node.spin_once(0.002)
        stamps = np.array([t for t, _ in peer.rx.full_state])
        window = stamps[stamps > stamps[-1] - 1.0]
        # 100 Hz from the node's timer: the period is 10 ms; never faster, and on a loaded
        # machine a late timer may skip a tick (the firmware's watchdog allows 500 ms)
        # (a loaded CI machine delays ticks: the median may stretch, never shrink below 10 ms)
        assert 0.0095 <= float(np.median(np.diff(window))) <= 0.014
        assert 60 <= len(window) <= 102
        # bad input: a pose in another frame or with a non-unit quaternion is refused, counted, not forwarded
        n_ext = len(peer.rx.extpose)
        ln.on_pose(messages.pose_stamped_msg(node, node.now(), START, np.eye(3), "map"))
        bad = messages.pose_stamped_msg(node, node.now(), START, np.eye(3), "world")
        bad.pose.orientation.w = 1.5
        ln.on_pose(bad)
        assert ln.counts["invalid_poses"] == 2
        time.sleep(0.05)
        assert len(peer.rx.extpose) == n_ext
        modes = [m.state for m in taps["pub_status"].sent]
        assert modes[-1] == ARMED and "hovering" in taps["pub_status"].sent[-1].detail
        # an implausible pose (stamped 1 s ahead, or 10 m away) never reaches the firmware's
        # estimator; a persistent run of them while flying is the link's failsafe
        ln.on_pose(messages.pose_stamped_msg(node, node.now() + 1.0, START, np.eye(3), "world"))
        ln.on_pose(messages.pose_stamped_msg(node, node.now(), START + [10.0, 0.0, 0.0], np.eye(3), "world"))
        assert ln.counts["implausible_poses"] == 2 and ln.link.supervisor.mode == ARMED
        time.sleep(0.05)
        assert len(peer.rx.extpose) == n_ext
        for _ in range(10):
            ln.on_pose(messages.pose_stamped_msg(node, node.now() + 1.0, START, np.eye(3), "world"))
        assert ln.link.supervisor.mode == FlightMode.FAILSAFE
        assert "persistent implausible poses" in taps["pub_status"].sent[-1].detail
        assert len(peer.rx.extpose) == n_ext
    finally:
        ln.shutdown()
        node.shutdown()


def test_sigterm_runs_the_failsafe_and_exits(peer: CrtpPeer, dds_domain_env: dict[str, str]) -> None:
    env = {**os.environ, **dds_domain_env}
    proc = subprocess.Popen(
        [sys.executable, "-m", "crazyflie_link.node", "--ros-args", "-r", "__ns:=/cf1", "-p", f"uri:={peer.uri}"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=REPO,
    )
    try:
        assert peer.wait(lambda: peer.param_reads >= len(peer.names), 30.0)  # fully connected
        time.sleep(1.0)  # node set up and spinning
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert peer.wait(lambda: len(peer.rx.stop) >= 1)  # never armed: the failsafe is a stop setpoint
    assert "shutdown" in out and "FAILSAFE" in out


def test_link_quality_and_config_bounds() -> None:
    with pytest.raises(ParameterError, match="link_quality_min"):
        LinkParams(link_quality_min=120.0)
    with pytest.raises(ParameterError, match="rate_hz"):
        LinkParams(rate_hz=math.nan)


@pytest.mark.parametrize(("state", "why"), [(FlightMode.ABORTING, "operator abort"), (FlightMode.LANDED, "abort")])
def test_the_operators_abort_reported_by_the_controller_lands(rig: Any, peer: CrtpPeer, state: int, why: str) -> None:
    r = rig()
    _to_tracking(r)
    r.link.on_controller_status(r.now, state, r.now, -1.0, "operator: abort")
    r.run(1, pose=START)
    assert r.link.supervisor.mode == FlightMode.FAILSAFE and why in r.link.supervisor.reason
    _landing(peer, r)


def test_the_operators_emergency_stops_at_once_even_with_the_land_action(rig: Any, peer: CrtpPeer) -> None:
    r = rig()  # failsafe_action "land"
    _to_tracking(r)
    r.link.on_controller_status(r.now, FlightMode.EMERGENCY, r.now, -1.0, "operator: emergency")
    r.run(3, pose=START)
    assert r.link.supervisor.mode == FlightMode.FAILSAFE and "emergency" in r.link.supervisor.reason
    assert peer.wait(lambda: len(peer.rx.stop) >= 2) and peer.rx.hl == []
