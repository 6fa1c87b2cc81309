"""planner_node: plans (or loads) the mission, verifies it, and publishes it latched.

Specification: what it publishes is the plan (tube, curve, gains and bounds) exactly, late
joiners get every topic (transient-local), and a plan that fails the independent
verification is never published.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from node_harness import NS, LogCapture, all_finite, in_process_domain, make_node, spin

import quadsafe_ros
from planner_node.node import PlannerNode, main
from quadsafe_ros.files.plan_file import Plan, save_plan
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.planning.pipeline import plan_mission
from quadsafe_ros.transport import messages, qos

LAB = load_scenario("lab")  # the planner node's default (not the harness's test scenario)

pytestmark = [pytest.mark.dds, pytest.mark.timeout(180)]

TOPICS = {
    "safe_tube": messages.SAFE_TUBE,
    "trajectory": messages.TRAJECTORY,
    "path": messages.PATH,
    "markers": messages.MARKER_ARRAY,
}


@pytest.fixture(scope="module")
def lab_plan(tmp_path_factory: pytest.TempPathFactory) -> tuple[Plan, Path, Path]:
    plan = plan_mission(LAB)
    folder = tmp_path_factory.mktemp("plan")
    plan_file = save_plan(folder / "PLAN.json", plan)
    gains_file = folder / "GAINS.json"
    gains_file.write_text(json.dumps(plan.gains))
    return plan, plan_file, gains_file


@pytest.fixture
def log(capsys: pytest.CaptureFixture[str]) -> LogCapture:
    return LogCapture(capsys)


@pytest.fixture
def domain() -> Iterator[dict[str, str]]:
    with in_process_domain() as env:
        yield env


def late_joiner(planner: PlannerNode) -> dict[str, list[Any]]:
    """A node that subscribes only after everything was published (RViz started late)."""
    probe = make_node("rviz")
    got: dict[str, list[Any]] = {k: [] for k in TOPICS}
    try:
        for topic, type_name in TOPICS.items():
            probe.create_subscription(type_name, topic, got[topic].append, qos.LATCHED)
        assert spin([planner.node, probe], lambda: all(got.values()), timeout=15)
    finally:
        probe.shutdown()
    return got


def test_publishes_the_loaded_plan_latched_and_exactly(
    domain: dict[str, str], lab_plan: tuple[Plan, Path, Path]
) -> None:
    plan, plan_file, _ = lab_plan
    node = make_node("planner", "-p", f"plan_file:={plan_file}")
    try:
        planner = PlannerNode(node)
        got = late_joiner(planner)
    finally:
        node.shutdown()
    for msgs in got.values():
        assert len(msgs) == 1 and all_finite(msgs)
    cmd = messages.trajectory_from_msg(
        got["trajectory"][0], LAB.vehicle, LAB.limits.a_max, LAB.initial_set, expected_frame="world"
    )
    np.testing.assert_array_equal(cmd.trajectory.control_points, plan.control_points)
    np.testing.assert_array_equal(cmd.trajectory.durations, plan.durations)
    assert cmd.bounds.L_p == plan.gains["L_p"] and cmd.start_time == 0.0
    centers, halves, margin = messages.safe_tube_from_msg(got["safe_tube"][0])
    np.testing.assert_array_equal(centers, plan.tube_centers)
    np.testing.assert_array_equal(halves, plan.tube_radii)
    assert margin == plan.margin
    path = got["path"][0]
    assert len(path.poses) == plan.n_segments * 20 + 1
    np.testing.assert_allclose(messages.pose_from_msg(path.poses[-1].pose)[0], plan.control_points[-1, -1])
    namespaces = {m.ns for m in got["markers"][0].markers[1:]}
    assert namespaces == {"tube", "obstacles", "inflated_obstacles", "target", "domain", "trajectory"}


def test_plans_with_a_gains_file_and_verifies(
    domain: dict[str, str], lab_plan: tuple[Plan, Path, Path], log: LogCapture
) -> None:
    plan, _, gains_file = lab_plan
    node = make_node("planner", "-p", f"gains_file:={gains_file}", "-p", "start_delay_s:=2.0")
    try:
        planner = PlannerNode(node)
        got = late_joiner(planner)
    finally:
        node.shutdown()
    assert "plan verified" in log.text and f"with the gains of {gains_file}" in log.text
    msg = got["trajectory"][0]
    assert msg.kp == plan.gains["gains"]["kp"] and msg.l_p == plan.gains["L_p"]
    stamp = messages.stamp_seconds(msg.header.stamp)
    assert messages.stamp_seconds(msg.start_time) == pytest.approx(stamp + 2.0)


def test_an_unverified_plan_is_never_published(
    domain: dict[str, str], lab_plan: tuple[Plan, Path, Path], log: LogCapture
) -> None:
    _, plan_file, _ = lab_plan
    probe = make_node("rviz")
    got: list[Any] = []
    probe.create_subscription(messages.TRAJECTORY, "trajectory", got.append, qos.LATCHED)
    try:
        # The lab's plan checked against the seed's 5 m room: its boxes leave that domain.
        code = main(
            ["planner", "--ros-args", "-r", f"__ns:={NS}", "-p", f"plan_file:={plan_file}", "-p", "scenario:=seed_5m"]
        )
        spin([probe], timeout=0.5)
    finally:
        probe.shutdown()
    assert code == 3 and got == []
    errors = log.lines("ERROR")
    assert any("plan claim failed: FAIL" in ln for ln in errors)
    assert any("refusing to publish: plan failed verification" in ln for ln in errors)


def test_bad_inputs_are_named_and_the_planner_exits(domain: dict[str, str], log: LogCapture, tmp_path: Path) -> None:
    assert main(["planner", "--ros-args", "-p", "scenario:=no_such_room"]) == 2
    assert "cannot plan" in log.text and "no_such_room" in log.text
    bad = tmp_path / "PLAN.json"
    bad.write_text('{"format": "quadsafe-plan", "version": 1, "margin": NaN}')
    assert main(["planner", "--ros-args", "-p", f"plan_file:={bad}"]) == 2
    assert "cannot plan" in log.text and "non-finite number NaN" in log.text


def test_broken_files_give_one_line_and_exit_2(domain: dict[str, str], log: LogCapture, tmp_path: Path) -> None:
    # The README promises exit 2 for a bad scenario, gains or plan file: never a traceback (was exit 1).
    not_utf8 = tmp_path / "PLAN.json"
    not_utf8.write_bytes(b'{"format": "quadsafe-plan", "note": "\xff"}')
    deep = tmp_path / "GAINS.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    huge_int = tmp_path / "room.yaml"
    huge_int.write_text(Path(LAB.source).read_text().replace("max_vertices: 400", "max_vertices: " + "9" * 5000))
    for param, path in (("plan_file", not_utf8), ("gains_file", deep), ("scenario", huge_int)):
        assert main(["planner", "--ros-args", "-p", f"{param}:={path}"]) == 2
        errors = log.lines("ERROR")
        assert errors and "cannot plan" in errors[-1] and str(path) in errors[-1]
        assert "Traceback" not in log.text


def test_the_planner_process_refuses_a_broken_file_in_one_line(domain: dict[str, str], tmp_path: Path) -> None:
    bad = tmp_path / "PLAN.json"
    bad.write_bytes(b"\xff\xfe not a plan")
    env = {**os.environ, "PYTHONPATH": str(Path(quadsafe_ros.__file__).resolve().parent.parent)}
    proc = subprocess.run(
        [sys.executable, "-m", "quadsafe_ros", "node", "planner", "--ros-args", "-p", f"plan_file:={bad}"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("[ERROR]")]
    assert len(errors) == 1 and str(bad) in errors[0] and "not UTF-8" in errors[0]
