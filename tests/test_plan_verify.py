"""PLAN.json and the independent certificate check: planner output passes, tampered plans fail."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.files.plan_file import Plan, PlanError, load_plan, save_plan
from quadsafe_ros.files.scenario import ScenarioError, load_scenario, scenario_from_mapping
from quadsafe_ros.planning.bezier_lp import TrajectoryInfeasibleError
from quadsafe_ros.planning.pipeline import plan_mission
from quadsafe_ros.planning.safe_tube import NoPathFound
from quadsafe_ros.planning.verifier import VerificationReport, verify_plan

SEED_GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)  # thesis 5.1.2 (rounded)


def seed_bounds(scenario):
    return uniform_bounds(scenario.vehicle, SEED_GAINS, 0.5468, 0.6124, scenario.limits, scenario.initial_set)


@pytest.fixture(scope="module")
def seed_scenario():
    return load_scenario("seed_5m")


@pytest.fixture(scope="module")
def seed_plan(seed_scenario) -> Plan:
    return plan_mission(seed_scenario, seed_bounds(seed_scenario))


def failed(report: VerificationReport, prefix: str) -> list[str]:
    return [c.detail for c in report.failed if c.name.startswith(prefix)]


def tampered(plan: Plan, **changes) -> Plan:
    doc = copy.deepcopy(plan.to_json())
    p = Plan.from_json(doc)
    for k, v in changes.items():
        setattr(p, k, v)
    return p


# -- the planner's plans pass -------------------------------------------------------------
def test_seed_plan_passes_every_claim(seed_plan: Plan, seed_scenario) -> None:
    report = verify_plan(seed_plan, seed_scenario)
    assert report.ok, str(report)
    names = {c.name for c in report.claims}
    for must in (
        "margin >= L_p",
        "tube: p_{i+1} in box i",
        "trajectory: C^4 at every junction",
        "trajectory: control points of segment i in box i-1",
    ):
        assert must in names
    assert seed_plan.margin == pytest.approx(seed_bounds(seed_scenario).L_p)
    assert seed_plan.T_search is not None and seed_plan.T_search < seed_plan.T_growth


def random_field(seed: int, n_obstacles: int) -> dict:
    """A 4 m cube with random pillars and slabs that keep clear of the start and the target corner."""
    rng = np.random.default_rng(seed)
    obstacles = []
    while len(obstacles) < n_obstacles:
        lo = rng.uniform(0.0, 3.5, 3)
        size = rng.uniform(0.2, 1.5, 3)
        if rng.random() < 0.5:
            lo[2], size[2] = 0.0, 4.0  # a pillar from floor to ceiling
        hi = np.minimum(lo + size, 4.0)
        near_start = np.all(lo < 1.3) and np.all(hi > 0.2)
        near_target = np.all(hi > 2.8)
        if not near_start and not near_target:
            obstacles.append({"lower": lo.round(3).tolist(), "upper": hi.round(3).tolist()})
    return {
        "domain": {"lower": [0, 0, 0], "upper": [4, 4, 4]},
        "start": [0.6, 0.6, 0.8],
        "target": {"lower": [3.0, 3.0, 3.0], "upper": [4.0, 4.0, 4.0]},
        "obstacles": obstacles,
        "planner": {"seed": seed % 1000},
    }


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), n=st.integers(0, 6), search=st.booleans())
def test_every_plan_the_planner_returns_passes(seed: int, n: int, search: bool) -> None:
    sc = scenario_from_mapping(random_field(seed, n), f"random-{seed}")
    try:
        plan = plan_mission(sc, seed_bounds(sc), time_search=search)
    except (NoPathFound, TrajectoryInfeasibleError, ScenarioError):
        return  # a refusal is allowed; a returned plan must be right
    report = verify_plan(plan, sc)
    assert report.ok, str(report)
    # ... and it survives the trip through PLAN.json unchanged.
    again = Plan.from_json(json.loads(json.dumps(plan.to_json())))
    assert verify_plan(again).ok


# -- tampered plans fail with a specific message --------------------------------------------
def test_control_point_moved_out_of_its_box_fails(seed_plan: Plan, seed_scenario) -> None:
    _lo, hi = seed_plan.tube_bounds()
    cps = seed_plan.control_points.copy()
    cps[3, 7, 0] = hi[3, 0] + 0.05  # an interior point of segment 4: no junction is touched
    report = verify_plan(tampered(seed_plan, control_points=cps), seed_scenario)
    details = failed(report, "trajectory: control points")
    assert details and "segment 4 outside box 3" in details[0]
    assert not failed(report, "trajectory: C^4")


def test_broken_junction_fails(seed_plan: Plan, seed_scenario) -> None:
    cps = seed_plan.control_points.copy()
    k = 5
    lo, hi = seed_plan.tube_bounds()
    # Pull the second control point of segment k + 1 halfway towards its box centre: still
    # inside the box, but the velocity at the start of the segment jumps.
    cps[k, 1] = 0.5 * (cps[k, 1] + seed_plan.tube_centers[k])
    assert np.all(cps[k, 1] >= lo[k]) and np.all(cps[k, 1] <= hi[k])
    report = verify_plan(tampered(seed_plan, control_points=cps), seed_scenario)
    details = failed(report, "trajectory: C^4")
    assert details and f"order 1 at junction {k}" in details[0]
    assert not failed(report, "trajectory: control points")


def test_margin_below_L_p_fails(seed_plan: Plan, seed_scenario) -> None:
    L_p = seed_bounds(seed_scenario).L_p
    report = verify_plan(tampered(seed_plan, margin=0.9 * L_p), seed_scenario)
    details = failed(report, "margin >= L_p")
    assert details and "does not cover" in details[0]


def test_edited_gains_fail(seed_plan: Plan, seed_scenario) -> None:
    gains = copy.deepcopy(seed_plan.gains)
    gains["gains"]["kp"] *= 1.1
    report = verify_plan(tampered(seed_plan, gains=gains), seed_scenario)
    assert failed(report, "gains: bounds recomputed")


def test_a_faster_curve_breaks_the_derivative_bounds(seed_plan: Plan, seed_scenario) -> None:
    report = verify_plan(tampered(seed_plan, durations=seed_plan.durations * 0.5), seed_scenario)
    assert failed(report, "trajectory: |g e3 + p_dd| <= a_max (4.34) (control points)")
    assert failed(report, "trajectory: |g e3 + p_dd| <= a_max (4.34) (samples)")
    assert not failed(report, "trajectory: control points")  # the geometry is unchanged


def test_a_new_obstacle_on_the_path_fails_against_the_changed_scenario(seed_plan: Plan, seed_scenario) -> None:
    doc = seed_scenario.to_dict()
    p = seed_plan.tube_centers[4]
    doc["obstacles"].append({"lower": (p - 0.05).tolist(), "upper": (p + 0.05).tolist()})
    changed = scenario_from_mapping(doc, "changed.yaml") if not _start_blocked(doc) else None
    assert changed is not None
    report = verify_plan(seed_plan, changed)
    details = failed(report, "tube: boxes avoid the inflated obstacles")
    assert details and f"obstacles[{len(doc['obstacles']) - 1}]" in details[0]
    assert verify_plan(seed_plan).ok  # the embedded scenario still agrees with the plan


def _start_blocked(doc: dict) -> bool:
    s = np.asarray(doc["start"])
    return any(np.all(s >= o["lower"]) and np.all(s <= o["upper"]) for o in doc["obstacles"])


def test_another_start_fails(seed_plan: Plan, seed_scenario) -> None:
    doc = seed_scenario.to_dict()
    doc["start"] = [0.6, 0.5, 1.0]
    report = verify_plan(seed_plan, scenario_from_mapping(doc, "moved.yaml"))
    assert failed(report, "tube: p_0 = start")
    assert failed(report, "trajectory: p(0) = start")


# -- PLAN.json -------------------------------------------------------------------------------
def test_plan_file_round_trip(seed_plan: Plan, tmp_path: Path) -> None:
    path = save_plan(tmp_path / "sub" / "PLAN.json", seed_plan)
    doc = json.loads(path.read_text())
    for key in ("format", "version", "scenario", "margin", "tube", "trajectory", "duration", "gains", "timing"):
        assert key in doc
    assert set(doc["tube"][0]) == {"center", "radius"}
    assert len(doc["trajectory"]["control_points"]) == len(doc["trajectory"]["durations"]) == seed_plan.n_segments
    assert {"tune_s", "tube_s", "trajectory_s"} <= set(doc["timing"])
    assert doc["gains"]["L_p"] == pytest.approx(seed_plan.margin)
    loaded = load_plan(path)
    assert loaded.to_json() == seed_plan.to_json()
    t = np.linspace(0, seed_plan.duration, 50)
    np.testing.assert_array_equal(loaded.trajectory.positions(t), seed_plan.trajectory.positions(t))


def _doc_with(seed_plan: Plan, edit) -> dict:
    doc = copy.deepcopy(seed_plan.to_json())
    edit(doc)
    return doc


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda d: d.pop("tube"), "tube"),
        (lambda d: d.update(format="other"), "format"),
        (lambda d: d.update(version=99), "version"),
        (lambda d: d["trajectory"].update(durations=d["trajectory"]["durations"][:-1]), "trajectory.durations"),
        (lambda d: d["trajectory"]["durations"].__setitem__(0, -1.0), "trajectory.durations"),
        (lambda d: d["trajectory"].update(control_points=[[1.0, 2.0]]), "trajectory.control_points"),
        (lambda d: d["tube"][2].update(radius=[0.1, 0.2]), "tube[2].radius"),
        (lambda d: d["tube"].pop(), "tube"),
        (lambda d: d.update(margin="wide"), "margin"),
        (lambda d: d.update(duration=1.0), "duration"),
        (lambda d: d["timing"].update(tube_s=-1.0), "timing.tube_s"),
    ],
)
def test_malformed_plans_are_refused_naming_the_key(seed_plan: Plan, edit, key: str) -> None:
    with pytest.raises(PlanError) as info:
        Plan.from_json(_doc_with(seed_plan, edit))
    assert info.value.field == key


def test_non_finite_numbers_and_bad_json_are_refused(seed_plan: Plan, tmp_path: Path) -> None:
    path = tmp_path / "PLAN.json"
    text = json.dumps(seed_plan.to_json()).replace(json.dumps(seed_plan.margin), "NaN", 1)
    path.write_text(text)
    with pytest.raises(PlanError, match="NaN"):
        load_plan(path)
    path.write_text("{not json")
    with pytest.raises(Exception, match="not valid JSON"):
        load_plan(path)
