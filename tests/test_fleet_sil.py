"""Two vehicles in one SIL (issue 13 item 5, "Done when"): ``quadsafe sil --roster lab_pair``.

One run of the product's graph (one sim_node simulating both vehicles on one /clock, a
controller and a monitor per vehicle, the planner planning the roster as a fleet) is shared
by the checks below:

- both missions hold (reached, tracked within L_p at every pose from the ground truth, recomputed
  here against each vehicle's p_d; 0 monitor violations), and the run exits 0;
- one clock: /clock is one contiguous grid of pose instants, both vehicles' odometry lies on
  it, and every pose of each vehicle is answered in lockstep (no lockstep timeout);
- the recorded tubes are apart by the summed margins plus the clearance (checked here from
  the bag's safe_tube messages, independently of the planner and the report), and the
  vehicles' ground truth never came closer than the clearance;
- ``quadsafe report`` judges each vehicle: a verdict per vehicle, figures named by vehicle.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest
from dds_helpers import dds_domain
from test_sil import PERIOD, Sil, read_all, stamp, ticks

from quadsafe_ros.cli import main as cli_main
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.files.roster import load_roster
from quadsafe_ros.planning.fleet_verifier import pair_gaps
from quadsafe_ros.transport import messages

ROSTER = load_roster("lab_pair")

pytestmark = [pytest.mark.dds, pytest.mark.slow]


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("fleet")
    bag = out / "bag"
    with dds_domain() as env:
        t0 = time.monotonic()
        sil = Sil(env, "--roster", "lab_pair", "--bag", str(bag), "--timeout", "300", "--hold", "0.3")
        code = sil.finish(timeout=360)
    print(f"two-vehicle SIL: {time.monotonic() - t0:.1f} s wall\n{sil.output}")
    return {"code": code, "output": sil.output, "bag": bag, "msgs": read_all(bag), "out": out}


@pytest.mark.timeout(400)
def test_both_missions_hold_and_the_run_exits_0(flown: dict[str, Any]) -> None:
    out = flown["output"]
    assert flown["code"] == 0, out
    for v in ROSTER.vehicles:
        assert f"mission {v.scenario.name}: OK" in out, out
    assert out.count("monitor violations  0") == 2
    assert "disjoint" in out and ": apart" in out


@pytest.mark.timeout(400)
def test_each_vehicle_tracks_within_L_p_from_the_ground_truth_and_ends_in_its_target(flown: dict[str, Any]) -> None:
    msgs = flown["msgs"]
    for v in ROSTER.vehicles:
        ns, sc = v.namespace, v.scenario
        traj = messages.trajectory_from_msg(msgs[f"{ns}/trajectory"][0], sc.vehicle, sc.limits.a_max, sc.initial_set)
        status = msgs[f"{ns}/controller_status"]
        modes = [FlightMode(s.state) for s in status]
        assert FlightMode.TRACKING in modes and FlightMode.VIOLATION not in modes
        assert FlightMode.FAILSAFE not in modes[:-1]
        first = status[modes.index(FlightMode.TRACKING)]
        start = stamp(first) - first.trajectory_time
        errors, final = [], None
        for m in msgs[f"{ns}/odom"]:
            t, state = messages.odometry_from_msg(m, expected_frame="world")
            if t >= start:
                tt = min(t - start, traj.duration)
                errors.append(float(np.linalg.norm(state.p[0] - traj.trajectory.flat_output(tt).p[0])))
            final = state
        assert len(errors) >= traj.duration / PERIOD
        assert max(errors) < traj.bounds.L_p, (v.name, max(errors))
        assert final is not None and bool(sc.target.contains(final.p[0])), (v.name, final.p[0])
        # started where the roster says
        assert np.allclose(traj.trajectory.flat_output(0.0).p[0], sc.start, atol=1e-9)


@pytest.mark.timeout(400)
def test_one_clock_and_every_pose_of_each_vehicle_answered(flown: dict[str, Any]) -> None:
    msgs = flown["msgs"]
    clock = ticks([messages.stamp_seconds(m.clock) for m in msgs["/clock"]])
    assert np.array_equal(clock, np.arange(clock[0], clock[0] + len(clock))), "the clock skipped or went back"
    for v in ROSTER.vehicles:
        odom = ticks([stamp(m) for m in msgs[f"{v.namespace}/odom"]])
        assert np.array_equal(odom, np.arange(odom[0], odom[0] + len(odom)))
        assert set(odom.tolist()) <= set(clock.tolist()), f"{v.name}'s odometry is off the fleet's clock"
        poses = ticks([stamp(m) for m in msgs[f"{v.namespace}/pose"]])
        commands = ticks([stamp(m) for m in msgs[f"{v.namespace}/cmd_full_state"]])
        # Lockstep engages at the first command (sim_node): poses before it (a controller still starting
        # on a loaded machine) are not waited for; from there on every pose is answered.
        engaged = poses[poses >= commands.min()]
        assert len(engaged) >= 0.9 * len(poses), f"{v.name}'s lockstep engaged late"
        assert set(engaged.tolist()) <= set(commands.tolist()), f"a pose of {v.name} got no command"
    sim_log = (flown["bag"].parent / "sim.log").read_text()
    assert "lockstep: no command" not in sim_log
    assert sim_log.count("lockstep engaged") == 2


@pytest.mark.timeout(400)
def test_recorded_tubes_are_apart_by_the_summed_margins_and_the_vehicles_by_the_clearance(
    flown: dict[str, Any],
) -> None:
    msgs = flown["msgs"]
    tubes = {}
    for v in ROSTER.vehicles:
        (tube,) = msgs[f"{v.namespace}/safe_tube"]
        c = np.array([[p.x, p.y, p.z] for p in tube.centers])
        h = np.array([[q.x, q.y, q.z] for q in tube.half_sizes])
        tubes[v.name] = (c - h, c + h, float(tube.margin))
    (lo_a, hi_a, m_a), (lo_b, hi_b, m_b) = tubes["cf1"], tubes["cf2"]
    assert pair_gaps(lo_a, hi_a, lo_b, hi_b).min() >= m_a + m_b + ROSTER.clearance - 1e-9
    tracks = {}
    for v in ROSTER.vehicles:
        rows = [messages.odometry_from_msg(m, expected_frame="world") for m in msgs[f"{v.namespace}/odom"]]
        tracks[v.name] = {round(t / PERIOD): s.p[0] for t, s in rows}
    common = sorted(set(tracks["cf1"]) & set(tracks["cf2"]))
    assert len(common) > 500
    d = [float(np.max(np.abs(tracks["cf1"][k] - tracks["cf2"][k]))) for k in common]
    assert min(d) >= ROSTER.clearance


@pytest.mark.timeout(400)
def test_report_judges_each_vehicle_with_figures_named_by_vehicle(
    flown: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    out = flown["out"] / "report"
    code = cli_main(["report", str(flown["bag"]), "--out", str(out), "--roster", "lab_pair"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "vehicle cf1:" in text and "vehicle cf2:" in text
    assert "mission lab/cf1: OK" in text and "mission lab/cf2: OK" in text
    assert "clearance = 0.212 + 0.212 + 0.05" in text
    names = sorted(p.name for p in out.iterdir())
    assert "fleet.png" in names
    for v in ("cf1", "cf2"):
        assert {f"{v}_flight_3d.png", f"{v}_errors.png", f"{v}_pwm.png"} <= set(names)
    # one vehicle alone, as before
    single = flown["out"] / "report_cf2"
    assert cli_main(["report", str(flown["bag"]), "--out", str(single), "--namespace", "/cf2"]) == 0
    assert (single / "flight_3d.png").is_file()
    assert "mission cf2: OK" in capsys.readouterr().out
