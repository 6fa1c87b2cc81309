"""Hostile scenarios for the planner (issue 14, bad input), in the style of test_hostile_inputs.py.

* A scenario whose tube search fails is refused with one clear "no safe tube" message (exit 2, no
  traceback, short) that says what to relax: the margin, the domain, the obstacles near the start
  or the target; the diagnosis is bounded, so a hostile scenario never hangs the planner.
* ``planner: {time_budget_s: ...}`` returns the best plan found so far when the budget runs out,
  and says so (in PLAN.json and on the console); the plan still passes the verifier.
"""

from __future__ import annotations

import json
import sys
import time
import traceback
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

import quadsafe_ros
from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.cli import main
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.files.gains_file import GainsFile, save_gains
from quadsafe_ros.files.plan_file import load_plan
from quadsafe_ros.files.scenario import load_scenario, scenario_from_mapping
from quadsafe_ros.planning import NoPathFound, NoSafeTube, verify_plan
from quadsafe_ros.planning.pipeline import plan_mission

ROOT = Path(quadsafe_ros.__file__).resolve().parent.parent
LAB_YAML = (ROOT / "quadsafe_ros" / "scenarios" / "lab.yaml").read_text()
MAX_MESSAGE_CHARS = 2000
TUNED = ControlGains(kp=0.05, kv=0.01983472033257419, kR=0.03330209451269418, kw=0.0010276704202142226)


def tuned_bounds(scenario):
    return uniform_bounds(
        scenario.vehicle, TUNED, 0.5298042030756845, 0.6716035252526478, scenario.limits, scenario.initial_set
    )


@pytest.fixture(scope="module")
def gains(tmp_path_factory: pytest.TempPathFactory) -> Path:
    sc = load_scenario("lab")
    return save_gains(tmp_path_factory.mktemp("g") / "GAINS.json", GainsFile(tuned_bounds(sc), "given", None, None))


def lab_doc(**edits: object) -> dict:
    doc = yaml.safe_load(LAB_YAML)
    for key, value in edits.items():
        doc[key] = value
    return doc


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int | None, str, str]:
    capsys.readouterr()
    try:
        code: int | None = main(argv)
    except BaseException:
        code = None
        print(traceback.format_exc(), file=sys.stderr)
    got = capsys.readouterr()
    return code, got.out, got.err


WALL = {"lower": [0.05, -1.0, 0.0], "upper": [0.12, 1.0, 1.5]}  # floor to ceiling, wall to wall
BLOCK = {"lower": [0.1, 0.1, 0.8], "upper": [0.9, 0.9, 1.5]}  # swallows the target


@pytest.mark.parametrize(
    ("obstacles", "says"),
    [
        ([WALL], ["obstacles[0]", "wall between the start and the target", "margin"]),
        ([{"lower": [-0.2, -0.2, 0.0], "upper": [0.0, 0.0, 1.5]}, BLOCK], ["obstacles[1]", "of the target"]),
    ],
    ids=["wall", "target-covered"],
)
def test_no_safe_tube_is_refused_saying_what_to_relax(
    obstacles: list, says: list[str], gains: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "blocked.yaml"
    bad.write_text(yaml.safe_dump(lab_doc(obstacles=obstacles)))
    out = tmp_path / "PLAN.json"
    t0 = time.perf_counter()
    code, _, err = run_cli(["plan", str(bad), "--gains", str(gains), "--out", str(out)], capsys)
    assert "Traceback" not in err, err[-3000:]
    assert code == 2, err
    assert len(err) < MAX_MESSAGE_CHARS + 200
    assert "no safe tube" in err and "What to relax" in err and str(bad) in err
    for needle in says:
        assert needle in err, err
    assert not out.exists()
    assert time.perf_counter() - t0 < 120  # bounded diagnosis (generous for a loaded CI machine)


def test_no_safe_tube_names_a_start_with_no_room() -> None:
    """A start on the face of an inflated obstacle: its safe box is flat, and the message says so."""
    sc = load_scenario("lab")
    b = tuned_bounds(sc)
    face = -0.2 - b.L_p  # the pillar's lower x face, inflated by the margin
    doc = sc.to_dict()
    doc["start"] = [face, -0.1, 1.0]
    doc["obstacles"] = [*doc["obstacles"], WALL]
    blocked = scenario_from_mapping(doc, "start-on-face.yaml")
    with pytest.raises(NoSafeTube) as info:
        plan_mission(blocked, b)
    msg = str(info.value)
    assert "has no room along x" in msg and "obstacles[0]" in msg
    assert isinstance(info.value, NoPathFound)  # callers that catch NoPathFound still do
    assert info.value.hints and info.value.tried == blocked.planner.tubes


def test_a_time_budget_returns_the_best_plan_so_far_and_says_so(gains: Path, tmp_path: Path, capsys) -> None:
    doc = lab_doc(
        planner={"alpha": 0.9, "max_vertices": 400, "c_sample": 0.9, "seed": 0, "tubes": 8, "time_budget_s": 1e-6}
    )
    path = tmp_path / "budget.yaml"
    path.write_text(yaml.safe_dump(doc))
    out = tmp_path / "PLAN.json"
    code, stdout, err = run_cli(["plan", str(path), "--gains", str(gains), "--out", str(out)], capsys)
    assert code == 0, err
    assert "time budget" in stdout and "best plan found so far" in stdout
    plan = load_plan(out)
    assert "time budget" in plan.planner["time_budget"]
    assert len(plan.planner["candidate_tubes"]) < 8  # the comparison stopped early
    assert verify_plan(plan).ok
    raw = json.loads(out.read_text())
    assert raw["scenario"]["content"]["planner"]["time_budget_s"] == 1e-6


def test_a_generous_budget_changes_nothing() -> None:
    sc = load_scenario("lab")
    sc = replace(sc, planner=replace(sc.planner, tubes=2))
    b = tuned_bounds(sc)
    free = plan_mission(sc, b)
    budget = plan_mission(replace(sc, planner=replace(sc.planner, time_budget_s=3600.0)), b)
    assert "time_budget" not in budget.planner
    assert budget.duration == free.duration
