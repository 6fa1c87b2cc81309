"""sim_node with a roster (sim_node/fleet.py): every vehicle on one /clock, lockstep across vehicles.

The FleetSim runs on a DdsNode in this process (as tests/test_nodes_sim.py runs one SimNode),
with the shipped two-vehicle roster, offboard commands and an exact mocap; the test plays both
controllers, answering each vehicle's last pose. What is checked: one /clock, one pose period
per step for the whole fleet; a vehicle without commands follows the one in lockstep; once
both are engaged the clock waits for both answers; a vehicle whose answers stop runs free after
``lockstep_timeout_s`` (logged) while the other stays in lockstep; per-vehicle parameters.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from node_harness import LogCapture, in_process_domain, make_node, spin, tap

from quadsafe_ros.transport import messages
from sim_node.fleet import FleetSim
from sim_node.node import SimNode, build

pytestmark = [pytest.mark.dds, pytest.mark.timeout(120)]

STARTS = {"cf1": (-0.6, -0.6, 1.0), "cf2": (0.6, 0.6, 1.0)}


@pytest.fixture
def log(capsys: pytest.CaptureFixture[str]) -> LogCapture:
    return LogCapture(capsys)


@pytest.fixture
def fleet() -> Iterator[tuple[FleetSim, dict[str, dict[str, Any]]]]:
    with in_process_domain():
        args = ["-p", "roster:=lab_pair", "-p", "command_source:=thrust_torque", "-p", "latency_s:=0.0"]
        args += ["-p", "position_noise:=0.0", "-p", "attitude_noise:=0.0", "-p", "start_at_trajectory:=false"]
        args += ["-p", "lockstep:=true", "-p", "real_time_factor:=0.0", "-p", "lockstep_timeout_s:=0.2"]
        for name, p in STARTS.items():
            args += ["-p", f"{name}.initial_position:=[{p[0]}, {p[1]}, {p[2]}]"]
        args += ["-p", "cf2.motor_saturation:=false"]
        node = make_node("sim", *args, namespace="/")
        sim = build(node)
        assert isinstance(sim, FleetSim)
        taps = {"clock": tap(sim, "pub_clock")}
        for name, v in zip(sim.roster.names, sim.vehicles, strict=True):
            taps[name] = tap(v, "pub_pose", "pub_odom")
        try:
            yield sim, taps
        finally:
            node.shutdown()


def _vehicle(sim: FleetSim, name: str) -> SimNode:
    v = sim.vehicles[sim.roster.names.index(name)]
    assert isinstance(v, SimNode)
    return v


def _answer(sim: FleetSim, taps: dict[str, dict[str, Any]], name: str) -> None:
    """Play ``name``'s controller: a hover command stamped with its last pose."""
    v = _vehicle(sim, name)
    stamp = messages.stamp_seconds(taps[name]["pub_odom"].sent[-1].header.stamp)
    f = v.vehicle.mass * v.vehicle.gravity
    v.on_thrust_torque(messages.thrust_torque_msg(v.node, stamp, f, (0.0, 0.0, 0.0), name))


def _counts(taps: dict[str, dict[str, Any]]) -> tuple[int, int, int]:
    return (len(taps["clock"]["pub_clock"].sent), len(taps["cf1"]["pub_odom"].sent), len(taps["cf2"]["pub_odom"].sent))


def test_one_clock_and_lockstep_across_the_vehicles(
    fleet: tuple[FleetSim, dict[str, dict[str, Any]]], log: LogCapture
) -> None:
    sim, taps = fleet
    assert [_vehicle(sim, n).pub_clock for n in STARTS] == [None, None]  # the vehicles publish no /clock
    # Before any command: time runs, paced (both vehicles held at their starts).
    assert spin([sim.node], lambda: _counts(taps)[1] >= 5, timeout=5)
    for name, p in STARTS.items():
        _, state = messages.odometry_from_msg(taps[name]["pub_odom"].sent[-1])
        assert np.allclose(state.p[0], p)

    # cf1 engages: each of its answers is one pose period for the whole fleet (cf2 follows).
    _answer(sim, taps, "cf1")
    sim.on_tick()  # the first command engages lockstep; the clock then steps on each answer
    for _ in range(20):
        before = _counts(taps)
        _answer(sim, taps, "cf1")
        assert _counts(taps) == tuple(n + 1 for n in before)

    # cf2 engages too (its first command answers its current pose; cf1's answer completes the period),
    # from then on a period needs both answers.
    _answer(sim, taps, "cf2")
    before = _counts(taps)
    sim.on_tick()
    assert _counts(taps) == before, "the clock advanced while cf1's answer was awaited"
    _answer(sim, taps, "cf1")
    assert _counts(taps) == tuple(n + 1 for n in before)
    for _ in range(20):
        before = _counts(taps)
        _answer(sim, taps, "cf1")
        assert _counts(taps) == before, "the clock advanced without cf2's answer"
        _answer(sim, taps, "cf2")
        assert _counts(taps) == tuple(n + 1 for n in before)
    assert _vehicle(sim, "cf1").counts["lockstep_timeouts"] == 0

    # cf2's controller falls silent: after lockstep_timeout_s cf2 runs free, cf1 stays in lockstep.
    _answer(sim, taps, "cf1")
    n = _counts(taps)
    assert spin([sim.node], lambda: _counts(taps)[0] > n[0], timeout=5)
    assert _vehicle(sim, "cf2").counts["lockstep_timeouts"] == 1
    assert any("[cf2] lockstep: no command stamped" in ln for ln in log.lines("WARN"))
    for _ in range(10):
        before = _counts(taps)
        _answer(sim, taps, "cf1")
        assert _counts(taps) == tuple(k + 1 for k in before)

    # One clock: every pose instant once, and both vehicles' odometry on it.
    clock = np.array([messages.stamp_seconds(m.clock) for m in taps["clock"]["pub_clock"].sent])
    np.testing.assert_allclose(np.diff(clock), 0.01, atol=1e-9)
    for name in STARTS:
        odom = np.array([messages.stamp_seconds(m.header.stamp) for m in taps[name]["pub_odom"].sent])
        assert set(np.round(odom / 0.01).astype(int)) <= set(np.round(clock / 0.01).astype(int)) | {0}
        assert odom[-1] == pytest.approx(clock[-1])


def test_parameters_per_vehicle(fleet: tuple[FleetSim, dict[str, dict[str, Any]]]) -> None:
    sim, _ = fleet
    node = sim.node
    assert node.get_parameter("cf1.scenario").endswith("lab_pair.yaml#cf1")
    assert node.get_parameter("cf2.scenario").endswith("lab_pair.yaml#cf2")
    assert [node.get_parameter(f"{n}.seed") for n in STARTS] == [0, 1]  # seed + index: distinct noise draws
    assert _vehicle(sim, "cf2").motor_saturation is False and _vehicle(sim, "cf1").motor_saturation is True
    assert node.get_parameter("lockstep") is True  # the fleet's, no cf1.lockstep
    assert _vehicle(sim, "cf1").child_frame_id == "cf1" and _vehicle(sim, "cf2").child_frame_id == "cf2"
