"""sim_node in its default mode, the hardware's: full-state setpoints flown by the onboard firmware model.

The SimNode runs on a DdsNode in this process with its defaults (the lab scenario's loop:
onboard, pose at 100 Hz 20 ms late with 0.5 mm / 2 mrad noise, a gyro within 0.01 rad/s,
the firmware's Lee at 500 Hz); the test plays the ground, answering each pose with a
crazyflie_interfaces/FullState setpoint stamped like it, in lockstep.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from node_harness import (
    LogCapture,
    in_process_domain,
    lab_bounds,
    line_trajectory,
    make_node,
    spin,
    tap,
    trajectory_msg,
)

from quadsafe_ros.crazyflie.firmware_gains import lee_firmware_gains
from quadsafe_ros.crazyflie.setpoint_packing import (
    FullStateSetpoint,
    full_state_setpoint,
    hover_setpoint,
    idle_setpoint,
)
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.transport import messages
from sim_node.node import SimNode

pytestmark = [pytest.mark.dds, pytest.mark.timeout(180)]

LAB = load_scenario("lab")
LOCKSTEP = ("-p", "publish_clock:=true", "-p", "lockstep:=true", "-p", "real_time_factor:=0.0")
P0 = (-0.5, -0.5, 1.0)
CURVE = line_trajectory(p0=P0, p1=(-0.2, -0.6, 1.1), duration=3.0)


@pytest.fixture
def log(capsys: pytest.CaptureFixture[str]) -> LogCapture:
    return LogCapture(capsys)


@pytest.fixture
def make() -> Iterator[Any]:
    made: list[SimNode] = []
    with in_process_domain():

        def build(*ros_args: str, trajectory: bool = True) -> tuple[SimNode, dict[str, Any]]:
            node = make_node("sim", *LOCKSTEP, *ros_args)
            sim = SimNode(node)
            made.append(sim)
            taps = tap(sim, "pub_pose", "pub_odom")
            if trajectory:
                sim.on_trajectory(trajectory_msg(node, CURVE))  # placement and the firmware's gains
                assert spin([node], lambda: len(taps["pub_pose"].sent) > 0, timeout=5)
            return sim, taps

        yield build
        for sim in made:
            sim.node.shutdown()


def stamp(msg: Any) -> float:
    return messages.stamp_seconds(msg.header.stamp)


def fly(sim: SimNode, taps: dict[str, Any], setpoint: Any, n: int) -> None:
    """Answer the last pose n times with setpoint(pose stamp), like controller_node in lockstep."""
    for _ in range(n):
        before = len(taps["pub_pose"].sent)
        t = stamp(taps["pub_pose"].sent[-1])
        sim.on_full_state(messages.full_state_msg(sim.node, t, setpoint(t), "world"))
        if len(taps["pub_pose"].sent) == before:
            sim.on_tick()  # the first command engages lockstep; the timer then steps
        assert len(taps["pub_pose"].sent) == before + 1


def truth(msg: Any) -> tuple[float, np.ndarray, np.ndarray]:
    t, s = messages.odometry_from_msg(msg)
    return t, s.p[0], s.v[0]


def test_defaults_are_the_labs_loop_flown_onboard(make: Any) -> None:
    sim, _ = make()
    assert sim.command_source == "full_state" and sim.onboard
    assert sim.mocap.latency_s == LAB.loop.latency == 0.02
    assert (sim.position_noise, sim.attitude_noise) == (LAB.loop.position_noise, LAB.loop.attitude_noise)
    assert sim.gyro.error_bound == pytest.approx(LAB.loop.gyro_noise)
    assert sim.firmware_rate == LAB.loop.firmware_rate and sim.fw_steps == 1 and sim.substeps == 5
    # The firmware's ctrlLee values are the trajectory's certified gains, as crazyflie_link writes them.
    b = lab_bounds()
    assert sim.firmware is not None
    assert sim.firmware.gains == lee_firmware_gains(b.gains, LAB.vehicle, L_p=b.L_p, L_v=b.L_v)


def test_it_hovers_on_the_hover_setpoint_and_tracks_the_trajectory_within_L_p(make: Any) -> None:
    sim, taps = make()
    n0 = len(taps["pub_odom"].sent)
    fly(sim, taps, lambda t: hover_setpoint(P0, 0.0), n=200)
    hover = [truth(m) for m in taps["pub_odom"].sent[n0:]]
    # Millimetres: the gyro's bias (up to 5 mrad/s here) tilts the Lee hover by kw b / kR = 1 mrad,
    # which the soft position gains (Kpos_P = 1.5 1/s^2) hold 6.5 mm off at worst.
    assert max(float(np.linalg.norm(p - P0)) for _, p, _ in hover) < 0.01
    assert sim.counts["lockstep_timeouts"] == 0 and sim.counts["rejected_commands"] == 0
    # Poses: stamped at measurement, published 20 ms later, exactly.
    odom_t = stamp(taps["pub_odom"].sent[-1])
    assert odom_t - stamp(taps["pub_pose"].sent[-1]) == pytest.approx(0.02, abs=2e-9)
    # Tracking: setpoints of the flat trajectory at (pose stamp + 20 ms - start), as controller_node sends.
    start = stamp(taps["pub_pose"].sent[-1])
    n1 = len(taps["pub_odom"].sent)
    fly(sim, taps, lambda t: full_state_setpoint(CURVE, t - start + 0.02, LAB.vehicle), n=350)
    errors = [
        float(np.linalg.norm(p - CURVE.flat_output(min(t - start, CURVE.duration)).p[0]))
        for t, p, _ in (truth(m) for m in taps["pub_odom"].sent[n1:])
    ]
    assert max(errors) < lab_bounds().L_p
    _, p, _ = truth(taps["pub_odom"].sent[-1])
    # Arriving 0.5 s after T (the soft gains settle over seconds: it still moves at about 6 cm/s).
    assert float(np.linalg.norm(p - CURVE.flat_output(CURVE.duration).p[0])) < 0.03
    assert sim.firmware is not None and sim.firmware.counts["ticks"] >= 5 * 550  # 500 Hz


def test_a_setpoint_before_the_trajectory_is_refused_and_the_vehicle_stays_held(make: Any, log: LogCapture) -> None:
    sim, taps = make("-p", "start_at_trajectory:=false", "-p", "initial_position:=[0.0, 0.0, 1.0]", trajectory=False)
    assert spin([sim.node], lambda: len(taps["pub_pose"].sent) > 0, timeout=5)
    sim.on_full_state(messages.full_state_msg(sim.node, 0.0, hover_setpoint((0.0, 0.0, 1.0), 0.0), "world"))
    assert sim.counts["rejected_commands"] == 1 and sim.hold.received_at is None
    assert "no certified trajectory yet" in log.text
    spin([sim.node], timeout=0.2)
    assert truth(taps["pub_odom"].sent[-1])[1].tolist() == [0.0, 0.0, 1.0]
    # A setpoint the radio cannot carry, or in another frame, is refused by name.
    bad = messages.full_state_msg(sim.node, 0.0, hover_setpoint((0.0, 0.0, 1.0), 0.0), "map")
    sim.on_full_state(bad)
    assert "rejected setpoint: cmd_full_state.header.frame_id" in log.text
    bad = messages.full_state_msg(sim.node, 0.0, hover_setpoint((0.0, 0.0, 1.0), 0.0), "world")
    bad.twist.linear.x = 40.0
    sim.on_full_state(bad)
    assert "cmd_full_state.velocity.x" in log.text and sim.counts["rejected_commands"] == 3


def test_stale_setpoints_cut_the_motors_and_idle_rests_on_the_floor(make: Any, log: LogCapture) -> None:
    sim, taps = make("-p", "lockstep_timeout_s:=0.05", "-p", "command_timeout_s:=0.2")
    fly(sim, taps, lambda t: hover_setpoint(P0, 0.0), n=20)
    # The ground stops streaming: the watchdog cuts the motors and the vehicle falls to the floor.
    assert spin([sim.node], lambda: sim.landed, timeout=10)
    spin([sim.node], timeout=0.2)
    assert any("motors off" in ln for ln in log.lines("WARN"))
    _, p, _ = truth(taps["pub_odom"].sent[-1])
    assert p[2] == 0.0 and p[:2] == pytest.approx(P0[:2], abs=0.01)
    # Streams again, the idle setpoint on the floor (the onboard failsafe's end): it stays there.
    floor = (float(p[0]), float(p[1]), 0.0)
    idle: FullStateSetpoint = idle_setpoint(floor, 0.0, 9.81)
    fly(sim, taps, lambda t: idle, n=100)
    assert max(truth(m)[1][2] for m in taps["pub_odom"].sent[-100:]) < 1e-3
