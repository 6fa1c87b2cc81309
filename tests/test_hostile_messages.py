"""Hostile or faulty messages (issue 12, findings 1-5): each probe of the issue, on the real DDS backend.

- only verified plans fly: a trajectory through the lab pillar, a 20 000-segment one, one sent
  while a flight is under way are refused (by the controller and the monitor, reason in the
  status); the lab planner's own plan is accepted;
- ``quadsafe verify`` / ``certify`` check the scenario file a plan names: an embedded copy
  with the pillar deleted is refused naming the key;
- one future-stamped pose does not poison the real ones, and the stale-pose watchdog still fires;
- one bad message never grounds the vehicle (zero and norm-2 quaternions, a wrong frame_id, a
  pose 10 m off, a future-stamped odometry to the monitor, a forged VIOLATION): dropped and
  counted, while a persistent fault and a genuine violation still end in FAILSAFE;
- the monitor checks the hover (ARMED) too.

The controller and the monitor run on DdsNodes in this process with the shipped lab scenario
(``-p scenario:=lab``) and callbacks fed directly (stamps chosen), as in test_nodes_controller.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from node_harness import LogCapture, all_finite, in_process_domain, make_node, tap

from controller_node.node import ControllerNode
from monitor_node.node import MonitorNode
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.cli import main as cli_main
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.files.plan_file import Plan, save_plan
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.transport import messages

pytestmark = [pytest.mark.dds, pytest.mark.timeout(180)]

LAB = load_scenario("lab")
START = np.asarray(LAB.start)


@pytest.fixture(scope="module")
def lab_plan() -> Plan:
    from quadsafe_ros.planning.pipeline import plan_mission

    return plan_mission(LAB)


@pytest.fixture
def log(capsys: pytest.CaptureFixture[str]) -> LogCapture:
    return LogCapture(capsys)


@pytest.fixture
def domain() -> Iterator[dict[str, str]]:
    with in_process_domain() as env:
        yield env


def bounds_of(plan: Plan) -> UniformBounds:
    return plan.gains_file(LAB.vehicle).bounds


def traj_msg(node: Any, curve: PiecewiseBezier, bounds: UniformBounds) -> Any:
    return messages.trajectory_msg(node, curve, bounds, stamp=node.now(), start_time=0.0, frame_id="world")


def controller(*args: str) -> tuple[ControllerNode, dict[str, Any]]:
    # The operator's go is automatic and no monitor heartbeat is awaited: these tests probe the
    # controller's inputs (tests/test_nodes_operator.py covers go and the monitor's liveness).
    c = ControllerNode(
        make_node(
            "controller",
            "-p",
            "scenario:=lab",
            "-p",
            "failsafe_descent_s:=0.3",
            "-p",
            "auto_go:=true",
            "-p",
            "monitor_timeout_s:=0.0",
            *args,
        )
    )
    return c, tap(c, "pub_tt", "pub_pwm", "pub_status")


def monitor() -> tuple[MonitorNode, Any]:
    m = MonitorNode(make_node("monitor", "-p", "scenario:=lab"))
    return m, tap(m, "pub")["pub"]


def pose(c: Any, t: float, p: Any = START, q: Any = (0.0, 0.0, 0.0, 1.0), frame: str = "world") -> Any:
    msg = messages.pose_stamped_msg(c.node, t, p, np.eye(3), frame)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in q)
    return msg


def odom(m: Any, t: float, p: Any, v: Any = (0.0, 0.0, 0.0)) -> Any:
    state = QuadState(np.asarray(p, float)[None], np.asarray(v, float)[None], np.eye(3)[None], np.zeros((1, 3)))
    return messages.odometry_msg(m.node, t, state, "world", "cf1")


def feed(c: ControllerNode, t: float, n: int, p: Any = START) -> float:
    for k in range(n):
        c.on_pose(pose(c, t + 0.01 * k, p))
    return t + 0.01 * n


def arm(c: ControllerNode, plan: Plan) -> float:
    """The lab plan, then hover poses at its start until tracking; returns the next stamp (well in the past)."""
    c.on_trajectory(traj_msg(c.node, plan.trajectory, bounds_of(plan)))
    assert c.trajectory is not None, c.supervisor.reason
    t = c.node.now() - 8.0
    for _ in range(200):
        t = feed(c, t, 1)
        if c.supervisor.mode == FlightMode.TRACKING:
            return t
    raise AssertionError(f"did not arm: {c.supervisor.reason}")


def pillar_line(plan: Plan) -> PiecewiseBezier:
    """Straight from the start to the plan's end point, through the pillar, at rest at both ends, slowly."""
    a, b = START, plan.control_points[-1, -1]
    return PiecewiseBezier(np.array([a] * 8 + [b] * 7)[None], [60.0])


def assert_safe(taps: dict[str, Any]) -> None:
    for t in taps.values():
        assert all_finite(t.sent)
    for m in taps["pub_pwm"].sent:
        assert all(0 <= int(x) <= 65535 for x in m.pwm)


# ---------------------------------------------------------------- finding 1: only verified plans fly


def test_the_planners_lab_plan_is_accepted_a_line_through_the_pillar_is_refused(
    lab_plan: Plan, domain: dict[str, str], log: LogCapture
) -> None:
    c, taps = controller()
    m, out = monitor()
    try:
        bad = traj_msg(c.node, pillar_line(lab_plan), bounds_of(lab_plan))
        c.on_trajectory(bad)
        m.on_trajectory(bad)
        assert c.trajectory is None and m.trajectory is None and c.counts["rejected_trajectories"] == 1
        errors = "\n".join(log.lines("ERROR"))
        assert "rejected trajectory: fails verification against scenario lab" in errors
        assert "inflated obstacles (3.2)" in errors and "obstacles[0]" in errors
        feed(c, c.node.now() - 1.0, 5)
        assert taps["pub_pwm"].sent == [] and "refused a trajectory" in taps["pub_status"].sent[-1].detail
        m.on_odom(odom(m, c.node.now() - 0.5, START))
        assert "refused a trajectory" in out.sent[-1].detail
        good = traj_msg(c.node, lab_plan.trajectory, bounds_of(lab_plan))
        c.on_trajectory(good)
        m.on_trajectory(good)
        assert c.trajectory is not None and m.trajectory is not None
        assert "trajectory accepted: verified against scenario lab" in log.text
    finally:
        c.node.shutdown()
        m.node.shutdown()


def test_a_20000_segment_trajectory_is_refused_by_its_size_before_verification(
    lab_plan: Plan, domain: dict[str, str], log: LogCapture
) -> None:
    c, _ = controller()
    m, _ = monitor()
    try:
        cp = np.repeat(lab_plan.control_points[:1], 20_000, axis=0)
        msg = traj_msg(c.node, PiecewiseBezier(cp, np.full(20_000, 0.1)), bounds_of(lab_plan))
        c.on_trajectory(msg)
        m.on_trajectory(msg)
        assert c.trajectory is None and m.trajectory is None
        refused = [ln for ln in log.lines("ERROR") if "rejected trajectory" in ln]
        assert len(refused) == 2
        assert all("20000 segments, more than the 399 this scenario's planner can produce" in ln for ln in refused)
        assert all("fails verification" not in ln for ln in refused)  # the verifier never ran
    finally:
        c.node.shutdown()
        m.node.shutdown()


def test_a_trajectory_arriving_during_the_flight_is_refused_and_the_verified_one_kept(
    lab_plan: Plan, domain: dict[str, str], log: LogCapture
) -> None:
    c, taps = controller()
    try:
        c.on_trajectory(traj_msg(c.node, lab_plan.trajectory, bounds_of(lab_plan)))
        t = feed(c, c.node.now() - 5.0, 10)
        assert c.supervisor.mode == FlightMode.ARMED
        first = c.trajectory
        moved = PiecewiseBezier(lab_plan.control_points + [0.0, 0.0, 0.0], lab_plan.durations * 2.0)
        c.on_trajectory(traj_msg(c.node, moved, bounds_of(lab_plan)))  # verified, but the flight is under way
        assert c.trajectory is first and c.supervisor.mode == FlightMode.ARMED
        assert any("rejected trajectory: arrived while ARMED" in ln for ln in log.lines("ERROR"))
        feed(c, t, 2)
        assert "refused a trajectory: arrived while ARMED" in taps["pub_status"].sent[-1].detail
    finally:
        c.node.shutdown()


# ---------------------------------------------------------------- finding 2: verify checks the scenario file


def test_verify_and_certify_refuse_a_plan_whose_embedded_scenario_was_edited(
    lab_plan: Plan, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = save_plan(tmp_path / "plan.json", lab_plan)
    assert cli_main(["verify", str(path), "-q"]) == 0
    assert "the file the plan names" in capsys.readouterr().out
    doc = json.loads(path.read_text())
    assert doc["scenario"]["name"] == "lab" and len(doc["scenario"]["sha256"]) == 64

    no_pillar = copy.deepcopy(doc)
    no_pillar["scenario"]["content"]["obstacles"] = []
    (tmp_path / "edited.json").write_text(json.dumps(no_pillar))
    assert cli_main(["verify", str(tmp_path / "edited.json")]) == 2
    assert "scenario.sha256: does not match scenario.content" in capsys.readouterr().err
    out = tmp_path / "cert.json"
    assert cli_main(["certify", str(tmp_path / "edited.json"), "--runs", "1", "--out", str(out)]) == 2
    assert "scenario.sha256" in capsys.readouterr().err and not out.exists()

    del no_pillar["scenario"]["sha256"]  # an old plan (no digest) with the same edit: caught by content
    (tmp_path / "old.json").write_text(json.dumps(no_pillar))
    assert cli_main(["verify", str(tmp_path / "old.json")]) == 2
    err = capsys.readouterr().err
    assert "scenario.content: differs from the scenario file" in err and "obstacles" in err

    unedited_old = copy.deepcopy(doc)
    del unedited_old["scenario"]["sha256"]
    (tmp_path / "old_ok.json").write_text(json.dumps(unedited_old))
    assert cli_main(["verify", str(tmp_path / "old_ok.json"), "-q"]) == 0
    assert "records no scenario.sha256 (written by an older quadsafe)" in capsys.readouterr().out

    nameless = copy.deepcopy(doc)
    nameless["scenario"]["source"] = ""
    (tmp_path / "nameless.json").write_text(json.dumps(nameless))
    assert cli_main(["verify", str(tmp_path / "nameless.json")]) == 2
    assert "scenario.source: names no scenario file: give --scenario" in capsys.readouterr().err
    assert cli_main(["verify", str(tmp_path / "nameless.json"), "--scenario", "lab", "-q"]) == 0
    capsys.readouterr()
    # --scenario wins: the edited plan checked against the real lab file (its tube is the real one).
    assert cli_main(["verify", str(tmp_path / "old.json"), "--scenario", "lab", "-q"]) == 0
    assert "differs from the plan's embedded copy at obstacles" in capsys.readouterr().out


# ---------------------------------------------------------------- finding 3: a future-stamped pose


def test_a_future_stamped_pose_neither_stops_the_flight_nor_silences_the_watchdog(
    lab_plan: Plan, domain: dict[str, str], log: LogCapture
) -> None:
    c, taps = controller()
    try:
        t = arm(c, lab_plan)
        c.on_pose(pose(c, c.node.now() + 1000.0))  # one pose stamped 1000 s ahead
        n_cmd = c.counts["commands"]
        t = feed(c, t, 100)  # the real poses go on
        assert c.supervisor.mode == FlightMode.TRACKING and c.counts["commands"] == n_cmd + 100
        assert c.intake.pose_gate.counts["future"] == 1 and c.counts["implausible_poses"] == 1
        assert "trajectory complete" not in taps["pub_status"].sent[-1].detail
        assert any("dropped an implausible pose (future" in ln for ln in log.lines("WARN"))
        c.on_watchdog()  # the real poses stopped (stamped seconds ago): stale, whatever the future one said
        assert c.supervisor.mode == FlightMode.FAILSAFE and "stale pose" in c.supervisor.reason
        assert_safe(taps)
    finally:
        c.node.shutdown()


# ---------------------------------------------------------------- finding 4: one bad message never grounds it


@pytest.mark.parametrize(
    "bad",
    [
        {"q": (0.0, 0.0, 0.0, 0.0)},
        {"q": (0.0, 0.0, 0.0, 2.0)},
        {"q": (float("nan"), 0.0, 0.0, 1.0)},
        {"frame": "map"},
        {"offset": (10.0, 0.0, 0.0)},
        {"offset": (0.0, 0.0, -1.0)},
    ],
    ids=["zero-quaternion", "norm-2", "nan-quaternion", "wrong-frame", "10m-off", "1m-down"],
)
def test_one_bad_pose_is_dropped_and_counted_a_persistent_one_is_a_failsafe(
    bad: dict[str, Any], lab_plan: Plan, domain: dict[str, str]
) -> None:
    c, taps = controller()
    try:
        t = arm(c, lab_plan)
        kwargs = {k: v for k, v in bad.items() if k != "offset"}
        p = START + np.asarray(bad.get("offset", (0.0, 0.0, 0.0)))
        n_pwm = len(taps["pub_pwm"].sent)
        c.on_pose(pose(c, t, p, **kwargs))
        assert len(taps["pub_pwm"].sent) == n_pwm  # no command answers it
        t = feed(c, t + 0.01, 20)
        assert c.supervisor.mode == FlightMode.TRACKING
        assert (
            c.intake.pose_gate.implausible == 1 and "dropped 1 implausible poses" in taps["pub_status"].sent[-1].detail
        )
        assert not any(m.saturated for m in taps["pub_pwm"].sent)
        for k in range(10):  # persistent: max_implausible_poses in a row
            c.on_pose(pose(c, t + 0.01 * k, p, **kwargs))
        assert c.supervisor.mode == FlightMode.FAILSAFE and "persistent implausible poses" in c.supervisor.reason
        assert_safe(taps)
    finally:
        c.node.shutdown()


def test_a_forged_violation_is_ignored_and_counted_a_genuine_one_is_a_failsafe_at_once(
    lab_plan: Plan, domain: dict[str, str], log: LogCapture
) -> None:
    c, taps = controller()
    forger = make_node("forger")
    try:
        t = arm(c, lab_plan)
        forged = messages.tracking_status_msg(
            forger, t - 0.01, frame_id="world", state=FlightMode.VIOLATION, detail="x"
        )
        c.intake.on_tracking_status(forged)
        assert c.supervisor.mode == FlightMode.TRACKING and c.counts["ignored_violations"] == 1
        assert c.intake.claims.counts["unconfirmed"] == 1
        assert any("ignored a VIOLATION on tracking_status (not corroborated" in ln for ln in log.lines("WARN"))
        t = feed(c, t, 3)
        assert "ignored 1 unconfirmed VIOLATIONs" in taps["pub_status"].sent[-1].detail
        # A genuine one: the vehicle really is L_p off p_d (drifting there at 1 cm per pose).
        assert c.trajectory is not None
        L_p = c.trajectory.bounds.L_p
        for k in range(1, 60):
            tt = c.supervisor.trajectory_time(t)
            assert tt is not None
            c.on_pose(pose(c, t, c.trajectory.trajectory.flat_output(tt).p[0] + [0.0, 0.0, min(0.01 * k, 1.05 * L_p)]))
            t += 0.01
        assert c.supervisor.mode == FlightMode.TRACKING
        real = messages.tracking_status_msg(c.node, t - 0.01, frame_id="world", state=FlightMode.VIOLATION, detail="y")
        c.intake.on_tracking_status(real)  # one message suffices: the controller's own errors corroborate it
        assert c.supervisor.mode == FlightMode.FAILSAFE and c.supervisor.reason == "bound violation: monitor: y"
        assert c.intake.claims.counts["corroborated"] == 1
        assert_safe(taps)
    finally:
        c.node.shutdown()
        forger.shutdown()


def test_an_uncorroborated_violation_stream_acts_within_persist_s(lab_plan: Plan, domain: dict[str, str]) -> None:
    """The monitor sees what the controller does not (its own state source): its persistent stream still acts."""
    c, _ = controller()
    try:
        arm(c, lab_plan)
        now = c.node.now()
        stamps = [now - 0.5 + 0.05 * k for k in range(10)]
        accepted_at = None
        for s in stamps:
            c.intake.on_tracking_status(
                messages.tracking_status_msg(c.node, s, frame_id="world", state=FlightMode.VIOLATION, detail="z")
            )
            if c.supervisor.mode == FlightMode.FAILSAFE:
                accepted_at = s
                break
        assert accepted_at is not None and accepted_at - stamps[0] == pytest.approx(0.3, abs=0.051)
        assert c.intake.claims.counts["persistent"] == 1
    finally:
        c.node.shutdown()


def test_a_monitor_status_in_between_restarts_the_run_of_claims(lab_plan: Plan, domain: dict[str, str]) -> None:
    c, _ = controller()
    try:
        arm(c, lab_plan)
        now = c.node.now()
        for k in range(20):
            state = FlightMode.VIOLATION if k % 2 == 0 else FlightMode.TRACKING
            c.intake.on_tracking_status(
                messages.tracking_status_msg(c.node, now - 0.9 + 0.04 * k, frame_id="world", state=state, detail="z")
            )
        assert c.supervisor.mode == FlightMode.TRACKING and c.counts["ignored_violations"] == 10
    finally:
        c.node.shutdown()


def test_one_future_stamped_odometry_to_the_monitor_is_dropped_not_a_violation(
    lab_plan: Plan, domain: dict[str, str]
) -> None:
    m, out = monitor()
    try:
        m.on_trajectory(traj_msg(m.node, lab_plan.trajectory, bounds_of(lab_plan)))
        t0 = m.node.now() - 5.0
        p0 = lab_plan.trajectory.flat_output(0.0).p[0]
        for k in range(5):
            m.on_odom(odom(m, t0 + 0.01 * k, p0))
        m.on_controller_status(
            messages.tracking_status_msg(
                m.node, t0 + 0.04, frame_id="world", state=FlightMode.TRACKING, detail="", trajectory_time=0.0
            )
        )
        m.on_odom(odom(m, m.node.now() + 100.0, p0))  # 100 s ahead: p_d(100 s) is the goal, 1.4 m away
        for k in range(5, 30):
            tt = 0.01 * k - 0.04
            m.on_odom(odom(m, t0 + 0.01 * k, lab_plan.trajectory.flat_output(tt).p[0]))
        assert all(int(s.state) != FlightMode.VIOLATION for s in out.sent)
        assert m.gate.counts["future"] == 1 and "dropped 1 implausible poses" in out.sent[-1].detail
    finally:
        m.node.shutdown()


# ---------------------------------------------------------------- item 5: the monitor checks while ARMED


def test_the_monitor_checks_the_hover_while_armed(lab_plan: Plan, domain: dict[str, str]) -> None:
    m, out = monitor()
    try:
        m.on_trajectory(traj_msg(m.node, lab_plan.trajectory, bounds_of(lab_plan)))
        m.on_controller_status(
            messages.tracking_status_msg(m.node, 1.0, frame_id="world", state=FlightMode.ARMED, detail="")
        )
        L_p = bounds_of(lab_plan).L_p
        t0 = m.node.now() - 5.0
        p0 = lab_plan.trajectory.flat_output(0.0).p[0]
        m.on_odom(odom(m, t0 - 0.5, p0 + [0.0, 0.0, -0.8]))  # the approach from below: not yet a violation
        assert int(out.sent[-1].state) == FlightMode.ARMED
        m.on_odom(odom(m, t0, p0))  # the hover is established
        for k in range(1, 80):  # then it drifts 1 cm per sample (0.2 m/s: within L_v)
            m.on_odom(odom(m, t0 + 0.05 * k, p0 + [0.01 * k, 0.0, 0.0], v=(0.2, 0.0, 0.0)))
        states = [int(s.state) for s in out.sent]
        first = states.index(FlightMode.VIOLATION)
        assert all(s == FlightMode.ARMED for s in states[1:first])
        assert 0.01 * (first - 1) == pytest.approx(L_p, abs=0.011)
        assert "while ARMED: hover: ||e_p||" in out.sent[first].detail
    finally:
        m.node.shutdown()
