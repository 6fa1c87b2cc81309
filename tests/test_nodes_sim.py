"""sim_node: lockstep, holding, perturbations, motor saturation, ground contact, rejections.

The SimNode runs on a DdsNode in this process; its publishers are tapped. In lockstep
with real_time_factor 0 each command stamped with the last pose's stamp advances the
vehicle by exactly one pose period, so the tests drive it pose by pose. These tests fly
the offboard commands (thrust/torque, PWM) with an exact mocap unless they say otherwise
(``OFFBOARD_EXACT``: the node's defaults are the lab scenario's loop, onboard and noisy;
tests/test_nodes_sim_onboard.py flies those).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from node_harness import (
    LogCapture,
    all_finite,
    in_process_domain,
    line_trajectory,
    make_node,
    spin,
    tap,
    trajectory_msg,
)

from quadsafe_ros.geometry.so3 import log_so3
from quadsafe_ros.model.motor_mixing import pwm_command
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.transport import messages
from sim_node.node import SimNode

pytestmark = [pytest.mark.dds, pytest.mark.timeout(120)]

CF = VehicleParams()
M_G = CF.mass * CF.gravity
LOCKSTEP = ("-p", "publish_clock:=true", "-p", "lockstep:=true", "-p", "real_time_factor:=0.0")
OFFBOARD_EXACT = (
    "-p",
    "command_source:=thrust_torque",
    "-p",
    "latency_s:=0.0",
    "-p",
    "position_noise:=0.0",
    "-p",
    "attitude_noise:=0.0",
)


@pytest.fixture
def domain() -> Iterator[dict[str, str]]:
    with in_process_domain() as env:
        yield env


@pytest.fixture
def log(capsys: pytest.CaptureFixture[str]) -> LogCapture:
    return LogCapture(capsys)


@pytest.fixture
def make(domain: dict[str, str]) -> Iterator[Any]:
    made: list[SimNode] = []

    def build(*ros_args: str, start: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> tuple[SimNode, dict[str, Any]]:
        node = make_node(
            "sim",
            *OFFBOARD_EXACT,
            "-p",
            "start_at_trajectory:=false",
            "-p",
            f"initial_position:=[{start[0]}, {start[1]}, {start[2]}]",
            *ros_args,
        )
        sim = SimNode(node)
        made.append(sim)
        taps = tap(sim, "pub_pose", "pub_odom", *(["pub_clock"] if sim.pub_clock is not None else []))
        # The vehicle was placed (and its first pose published) before the taps: wait for the next.
        assert spin([node], lambda: len(taps["pub_pose"].sent) > 0, timeout=5)
        return sim, taps

    yield build
    for sim in made:
        sim.node.shutdown()


def odom_state(msg: Any) -> tuple[float, np.ndarray, np.ndarray]:
    t, s = messages.odometry_from_msg(msg)
    return t, s.p[0], s.v[0]


def answer(
    sim: SimNode, taps: dict[str, Any], f: float, tau: Any = (0.0, 0.0, 0.0), n: int = 1, pwm: bool = False
) -> None:
    """Answer the last published pose n times, like a controller in lockstep."""
    for _ in range(n):
        before = len(taps["pub_odom"].sent)
        stamp = messages.stamp_seconds(taps["pub_odom"].sent[-1].header.stamp)
        if pwm:
            cmd = pwm_command(f, np.asarray(tau, dtype=float), sim.vehicle, frame="x")
            sim.on_pwm(messages.motor_pwm_msg(sim.node, stamp, cmd.pwm, bool(cmd.saturated), "cf1"))
        else:
            sim.on_thrust_torque(messages.thrust_torque_msg(sim.node, stamp, f, tau, "cf1"))
        if len(taps["pub_odom"].sent) == before:
            sim.on_tick()  # the first command engages lockstep; the timer then steps
        assert len(taps["pub_odom"].sent) == before + 1


def test_holds_the_vehicle_until_the_first_command(make: Any) -> None:
    sim, taps = make(*LOCKSTEP)
    spin([sim.node], lambda: len(taps["pub_pose"].sent) >= 20, timeout=5)
    # Time runs (paced at real time before lockstep engages), the vehicle does not move.
    stamps = [messages.stamp_seconds(m.header.stamp) for m in taps["pub_odom"].sent]
    assert stamps[-1] >= 0.19 and np.allclose(np.diff(stamps), 0.01)
    for m in taps["pub_odom"].sent:
        _, p, v = odom_state(m)
        assert p.tolist() == [0.0, 0.0, 1.0] and v.tolist() == [0.0, 0.0, 0.0]


def test_lockstep_answers_every_pose_once_and_hovers(make: Any) -> None:
    sim, taps = make(*LOCKSTEP, "-p", "motor_saturation:=false")
    answer(sim, taps, M_G, n=200)
    poses, clocks, odom = taps["pub_pose"].sent, taps["pub_clock"].sent, taps["pub_odom"].sent
    stamps = np.array([messages.stamp_seconds(m.header.stamp) for m in poses])
    np.testing.assert_allclose(np.diff(stamps), 0.01, atol=1e-9)  # one pose per period, none skipped
    assert [messages.stamp_seconds(c.clock) for c in clocks] == pytest.approx(stamps.tolist())  # /clock then pose
    assert sim.counts["lockstep_timeouts"] == 0
    _, p, v = odom_state(odom[-1])
    assert np.abs(p - [0.0, 0.0, 1.0]).max() < 1e-9 and np.abs(v).max() < 1e-9  # m g exactly balances
    # Without an answer the sim waits (it does not advance on its own).
    n = len(odom)
    spin([sim.node], timeout=0.3)
    assert len(taps["pub_odom"].sent) == n


def test_lockstep_timeout_is_logged_and_time_runs_on(make: Any, log: LogCapture) -> None:
    sim, taps = make(*LOCKSTEP, "-p", "lockstep_timeout_s:=0.1")
    answer(sim, taps, M_G, n=3)
    n = len(taps["pub_odom"].sent)
    assert spin([sim.node], lambda: len(taps["pub_odom"].sent) > n + 5, timeout=5)
    assert sim.counts["lockstep_timeouts"] == 1
    assert any("lockstep: no command stamped >=" in ln and "within 0.1 s wall" in ln for ln in log.lines("WARN"))
    answer(sim, taps, M_G)  # commands re-engage lockstep
    assert "lockstep engaged" in log.text


def test_stale_commands_mean_motors_off_and_the_vehicle_rests_on_the_ground(make: Any, log: LogCapture) -> None:
    sim, taps = make(
        *LOCKSTEP, "-p", "lockstep_timeout_s:=0.05", "-p", "command_timeout_s:=0.2", start=(0.3, -0.2, 0.5)
    )
    answer(sim, taps, M_G, n=5)
    # No more commands: after the lockstep timeout the sim runs free, cuts the motors after 0.2 s
    # and the vehicle falls 0.5 m (about 0.32 s) onto the floor.
    assert spin([sim.node], lambda: sim.landed, timeout=10)
    spin([sim.node], timeout=0.2)
    _, p, v = odom_state(taps["pub_odom"].sent[-1])
    assert p == pytest.approx([0.3, -0.2, 0.0]) and np.abs(v).max() == 0.0
    assert min(odom_state(m)[1][2] for m in taps["pub_odom"].sent) >= 0.0  # never below the floor
    assert any("motors off" in ln for ln in log.lines("WARN")) and "vehicle on the ground" in log.text


@pytest.mark.parametrize("f_ratio", [1.02, 20.0])
def test_pwm_source_flies_exactly_as_saturated_thrust_torque(make: Any, f_ratio: float) -> None:
    tt, tt_taps = make(*LOCKSTEP)
    pw, pw_taps = make(*LOCKSTEP, "-p", "command_source:=pwm")
    tau = (2e-6, -1e-6, 5e-7)
    # (How many held poses each published before its first command depends on wall timing.)
    n_tt, n_pw = len(tt_taps["pub_odom"].sent), len(pw_taps["pub_odom"].sent)
    answer(tt, tt_taps, f_ratio * M_G, tau, n=50)
    answer(pw, pw_taps, f_ratio * M_G, tau, n=50, pwm=True)
    for a, b in zip(tt_taps["pub_odom"].sent[n_tt:], pw_taps["pub_odom"].sent[n_pw:], strict=True):
        assert messages.odometry_from_msg(a)[1].p.tolist() == messages.odometry_from_msg(b)[1].p.tolist()
    if f_ratio > 10:
        # 20 m g asked, four motors at 65535 deliver 65535 / kappa N in all: the clamp, not the command.
        t0, _, v0 = odom_state(tt_taps["pub_odom"].sent[n_tt + 10])
        t1, _, v1 = odom_state(tt_taps["pub_odom"].sent[n_tt + 40])
        f_max = CF.pwm_max / CF.kappa_pwm
        assert (v1[2] - v0[2]) / (t1 - t0) == pytest.approx((f_max - M_G) / CF.mass, rel=0.01)


@pytest.mark.parametrize("distribution", ["truncated_normal", "uniform", "gaussian"])
def test_noise_perturbs_the_pose_only_and_odom_is_the_truth(make: Any, distribution: str) -> None:
    sim, taps = make(
        *LOCKSTEP,
        *("-p", "position_noise:=0.01", "-p", "attitude_noise:=0.02", "-p", "seed:=7"),
        *("-p", f"noise_distribution:={distribution}"),
    )
    answer(sim, taps, M_G, n=400)
    poses = taps["pub_pose"].sent
    odom = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m for m in taps["pub_odom"].sent}
    dp, angles = [], []
    for m in poses:
        truth = odom[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec]
        meas = messages.pose_stamped_from_msg(m)
        _, s = messages.odometry_from_msg(truth)
        dp.append(meas.p - s.p[0])
        angles.append(log_so3(s.R[0].T @ meas.R))
    dp_a, ang = np.abs(np.array(dp)), np.linalg.norm(angles, axis=1)
    if distribution == "gaussian":  # beyond the bounds: the numbers are standard deviations
        assert np.std(dp, axis=0) == pytest.approx([0.01] * 3, rel=0.15)
        assert np.std(angles, axis=0) == pytest.approx([0.02] * 3, rel=0.15)
        assert dp_a.max() > 0.01 and ang.max() > 0.02
    else:  # inside the declared bounds (per axis, the angle), which the loop bounds assume, and spread over them
        assert dp_a.max() <= 0.01 + 1e-9 and ang.max() <= 0.02 + 1e-9
        assert np.std(dp, axis=0).min() > 0.3 * 0.01 and ang.max() > 0.7 * 0.02
    _, p, _ = odom_state(taps["pub_odom"].sent[-1])
    assert np.abs(p - [0.0, 0.0, 1.0]).max() < 5e-3  # the truth hovers (PWM rounding only)


@pytest.mark.parametrize("latency", [0.03, 0.005, 0.0123])
def test_latency_delays_the_pose_exactly(make: Any, latency: float) -> None:
    sim, taps = make(*LOCKSTEP, "-p", f"latency_s:={latency}")
    answer(sim, taps, 1.2 * M_G, n=60)  # climbing: every instant has another height
    odom = [odom_state(m) for m in taps["pub_odom"].sent]
    heights = {round(t, 6): p[2] for t, p, _ in odom}
    pose = taps["pub_pose"].sent[-1]
    m = messages.pose_stamped_from_msg(pose)
    t_pub = odom[-1][0]
    # Stamped at measurement, published exactly `latency` later (5 ms is 5 ms at 500 Hz physics,
    # not 4 or 6: the sim integrates to the measurement instant).
    assert t_pub - m.t == pytest.approx(latency, abs=2e-9)
    assert m.p[2] < odom[-1][1][2]
    if round(m.t, 6) in heights:  # a pose instant: the same state the odometry reported then
        assert m.p[2] == heights[round(m.t, 6)]
    else:  # between two: between their heights (the vehicle climbs)
        below = max(t for t in heights if t < m.t)
        above = min(t for t in heights if t > m.t)
        assert heights[below] < m.p[2] < heights[above]
    # The truth does not depend on the latency (the extra integration stops are exact splits).
    assert sim.counts["lockstep_timeouts"] == 0


def test_the_measured_state_is_the_truth_at_the_measurement_instant(make: Any) -> None:
    """With latency 5 ms the pose at t reports the state at t - 5 ms: the same as a run with no
    latency and a pose rate of 200 Hz reports at that instant (both integrate to it)."""
    a, a_taps = make(*LOCKSTEP, "-p", "latency_s:=0.005", "-p", "motor_saturation:=false")
    b, b_taps = make(*LOCKSTEP, "-p", "pose_rate:=200.0", "-p", "motor_saturation:=false")
    answer(a, a_taps, 1.2 * M_G, n=30)
    answer(b, b_taps, 1.2 * M_G, n=60)
    # Both held until their first command at a pose instant; align on the first command.
    ta0 = messages.stamp_seconds(a_taps["pub_odom"].sent[-31].header.stamp)
    tb0 = messages.stamp_seconds(b_taps["pub_odom"].sent[-61].header.stamp)
    poses_b = {round(messages.stamp_seconds(m.header.stamp) - tb0, 6): m for m in b_taps["pub_pose"].sent}
    checked = 0
    for m in a_taps["pub_pose"].sent[-20:]:
        key = round(messages.stamp_seconds(m.header.stamp) - ta0, 6)
        if key in poses_b:
            pa = messages.pose_stamped_from_msg(m).p
            pb = messages.pose_stamped_from_msg(poses_b[key]).p
            np.testing.assert_allclose(pa, pb, atol=1e-12)
            checked += 1
    assert checked >= 15


def test_dropouts_lose_poses_not_time(make: Any) -> None:
    sim, taps = make(*LOCKSTEP, "-p", "dropout_probability:=0.3", "-p", "seed:=3")
    odom0, pose0, dropped0 = len(taps["pub_odom"].sent), len(taps["pub_pose"].sent), sim.counts["dropped_poses"]
    for _ in range(400):
        # A controller answers the poses it gets; after a dropped one the sim does not wait.
        before = len(taps["pub_odom"].sent)
        last_pose = messages.stamp_seconds(taps["pub_pose"].sent[-1].header.stamp)
        sim.on_thrust_torque(messages.thrust_torque_msg(sim.node, last_pose, M_G, (0.0, 0.0, 0.0), "cf1"))
        while len(taps["pub_odom"].sent) == before or sim._awaiting is None:
            sim.on_tick()
            if len(taps["pub_odom"].sent) > before + 50:
                break
    n_odom, n_pose = len(taps["pub_odom"].sent) - odom0, len(taps["pub_pose"].sent) - pose0
    assert sim.counts["dropped_poses"] - dropped0 == n_odom - n_pose
    assert (n_odom - n_pose) / n_odom == pytest.approx(0.3, abs=0.06)
    assert sim.counts["lockstep_timeouts"] == 0


def test_bad_commands_are_rejected_and_the_sim_keeps_running(make: Any, log: LogCapture) -> None:
    sim, taps = make(*LOCKSTEP)
    answer(sim, taps, M_G, n=2)
    stamp = messages.stamp_seconds(taps["pub_pose"].sent[-1].header.stamp)
    sim.on_thrust_torque(messages.thrust_torque_msg(sim.node, stamp, -1.0, (0.0, 0.0, 0.0), "cf1"))
    assert any(
        "rejected command: cmd_thrust_torque.thrust: must be >= 0 N, got -1.0" in ln for ln in log.lines("ERROR")
    )
    assert sim.counts["rejected_commands"] == 1
    answer(sim, taps, M_G, n=2)  # still waits for, and takes, valid commands
    assert all_finite(taps["pub_pose"].sent + taps["pub_odom"].sent)


def test_parameters_out_of_range_are_named_and_defaulted(make: Any, log: LogCapture) -> None:
    sim, _ = make("-p", "physics_rate:=200.0", "-p", "lockstep:=true", "-p", "pose_rate:=120.0")
    errors = log.lines("ERROR")
    assert any("rejected parameter 'physics_rate': must be >= 500.0" in ln for ln in errors)
    assert any("rejected parameter 'lockstep': needs publish_clock:=true" in ln for ln in errors)
    assert not sim.lockstep
    # 500 Hz is not a multiple of 120 Hz: the physics rate is raised to 5 x 120 Hz, and said so.
    assert sim.substeps == 5 and sim.dt == pytest.approx(1 / 600)
    assert any("using 600 Hz" in ln for ln in log.lines("WARN"))


def test_vehicle_starts_at_the_first_trajectory(domain: dict[str, str]) -> None:
    node = make_node("sim", *OFFBOARD_EXACT, *LOCKSTEP)
    try:
        sim = SimNode(node)
        taps = tap(sim, "pub_pose", "pub_odom")
        assert sim.sim is None and taps["pub_pose"].sent == []  # nothing to fly yet: nothing published
        curve = line_trajectory(p0=(0.2, 0.1, 0.8))
        sim.on_trajectory(trajectory_msg(node, curve))
        assert messages.pose_stamped_from_msg(taps["pub_pose"].sent[0]).p.tolist() == [0.2, 0.1, 0.8]
        sim.on_trajectory(trajectory_msg(node, line_trajectory(p0=(0.0, 0.0, 1.0))))  # no teleport later
        assert sim.sim.state.p[0].tolist() == [0.2, 0.1, 0.8]
    finally:
        node.shutdown()
