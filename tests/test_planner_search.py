"""Issue 14: candidate tubes ranked by their exact minimum time, a time search in few solves, compiled once.

What is checked: the guarantees are unchanged (every candidate tube meets (3.7), every plan passes the
independent verifier), the search is deterministic, the growth rule deduced from the exact time scale
is the one Algorithm 2's loop finds, the search needs few solves, every problem is DPP and compiled
once per tube shape, the chosen tube is the best ranked one, and the planner keys are validated.
Timings are the benchmark's business (benchmarks/bench_planner.py), not these tests'.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.scenario import ScenarioError, load_scenario, scenario_from_mapping
from quadsafe_ros.parameters import Limits, PlannerParams, TrajectoryParams
from quadsafe_ros.planning import (
    BezierLP,
    derivative_bounds,
    synthesize_trajectory,
    tube_invariants,
    verify_plan,
)
from quadsafe_ros.planning.axis_problems import axis_problems, clear_shape_cache
from quadsafe_ros.planning.pipeline import plan_mission
from quadsafe_ros.planning.safe_tube import grow_tree, safe_tube, tree_tube
from quadsafe_ros.planning.tube_search import candidate_seed, plan_trajectory

TUNED = ControlGains(kp=0.05, kv=0.01983472033257419, kR=0.03330209451269418, kw=0.0010276704202142226)
MASS, G = 0.033, 9.81
BOUNDS = derivative_bounds(Limits(), L_v=0.26, L_f=0.0106, mass=MASS, gravity=G)
CFG = TrajectoryParams(control_points=12, T0=10.0, alpha_T=1.1)


def tuned_bounds(scenario):
    return uniform_bounds(
        scenario.vehicle, TUNED, 0.5298042030756845, 0.6716035252526478, scenario.limits, scenario.initial_set
    )


def lab_with(**planner):
    sc = load_scenario("lab")
    return replace(sc, planner=replace(sc.planner, **planner))


def random_tube(seed: int, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """Waypoints and radii with p_{i+1} inside box i (the shape of 3.7)."""
    rng = np.random.default_rng(seed)
    w = [np.array([0.5, 0.5, 1.0])]
    r = []
    for _ in range(segments):
        ri = rng.uniform(0.15, 0.6, 3)
        r.append(ri)
        w.append(w[-1] + rng.uniform(-0.95, 0.95, 3) * ri)
    r.append(rng.uniform(0.1, 0.3, 3))
    return np.array(w), np.array(r)


@pytest.fixture(scope="module")
def lab_plan():
    sc = lab_with(tubes=3)
    return sc, plan_mission(sc, tuned_bounds(sc))


def test_every_candidate_tube_meets_3_7_and_the_plan_passes_the_verifier(lab_plan) -> None:
    sc, plan = lab_plan
    b = tuned_bounds(sc)
    cands = plan.planner["candidate_tubes"]
    assert len(cands) == 3
    for c in cands:
        cfg = replace(sc.planner, seed=c["seed"])
        tube = tree_tube(grow_tree(sc, b.L_p, cfg, extend=sc.planner.tree_extend))
        assert tube_invariants(tube, sc) == []
        assert tube.n_boxes == c["boxes"]
    report = verify_plan(plan, sc)
    assert report.ok, str(report)


def test_the_chosen_tube_is_the_best_ranked(lab_plan) -> None:
    _, plan = lab_plan
    cands = plan.planner["candidate_tubes"]
    chosen = plan.planner["chosen_tube"]
    ranked = [c["T_scale"] for c in cands if c["T_scale"] is not None]
    assert cands[chosen]["T_scale"] == min(ranked)
    # The plan's own exact time scale is the chosen tube's, and the search only shortens it.
    assert plan.T_scale == pytest.approx(cands[chosen]["T_scale"], rel=1e-9)
    assert plan.duration <= plan.T_scale * (1 + 1e-3)
    assert plan.planner["rrt_seed"] == cands[chosen]["seed"] == candidate_seed(0, chosen)


def test_the_same_scenario_and_seed_give_the_same_plan(lab_plan) -> None:
    sc, plan = lab_plan
    clear_shape_cache()  # compiled afresh or reused: the same numbers
    again = plan_mission(sc, tuned_bounds(sc))
    np.testing.assert_array_equal(again.tube_centers, plan.tube_centers)
    np.testing.assert_array_equal(again.durations, plan.durations)
    np.testing.assert_allclose(again.control_points, plan.control_points, rtol=0, atol=1e-12)


def test_one_tube_without_extension_is_the_thesis_tube() -> None:
    sc = lab_with(tubes=1, tree_extend=0.0)
    b = tuned_bounds(sc)
    found = plan_trajectory(sc, b.L_p, derivative_bounds(sc.limits, b.L_v, b.L_f, MASS, G))
    thesis = safe_tube(sc, b.L_p)
    np.testing.assert_array_equal(found.tube.waypoints, thesis.waypoints)
    np.testing.assert_array_equal(found.tube.radii, thesis.radii)


def test_candidate_seeds_are_distinct_and_start_at_the_planner_seed() -> None:
    for seed in (0, 1, 7, -3, 2**40):
        seeds = [candidate_seed(seed, j) for j in range(16)]
        assert seeds[0] == seed
        assert len(set(seeds)) == 16
        assert seeds == [candidate_seed(seed, j) for j in range(16)]


@pytest.mark.parametrize("extend", [0.5, 2.0])
def test_a_tree_grown_on_keeps_3_7_and_its_path_is_no_longer(extend: float) -> None:
    sc = load_scenario("seed_5m")
    b = tuned_bounds(sc)
    for seed in range(3):
        cfg = replace(sc.planner, seed=seed)
        first, grown = grow_tree(sc, b.L_p, cfg), grow_tree(sc, b.L_p, cfg, extend=extend)
        assert grown.vertices >= min(first.vertices * (1 + extend) - 1, cfg.max_vertices)
        np.testing.assert_array_equal(grown.V[: first.vertices], first.V)  # Algorithm 1's tree, grown on
        a, t = tree_tube(first), tree_tube(grown)
        assert tube_invariants(t, sc) == []

        def length(tube):
            return float(np.linalg.norm(np.diff(tube.waypoints, axis=0), axis=1).sum())

        assert length(t) <= length(a) + 1e-9 * (1 + length(a)) + 1e-6 * t.n_boxes  # (+ the per-box tie-breaker)


@pytest.mark.parametrize("seed", range(4))
def test_the_growth_rule_deduced_from_the_exact_time_is_algorithm_2s(seed: int) -> None:
    """Monotone feasibility in T: the loop T0 alpha^k stops at the first k above the SOCP's minimum."""
    w, r = random_tube(seed, 4)
    literal = synthesize_trajectory((w, r), BOUNDS, CFG, time_search=False)
    fast = synthesize_trajectory((w, r), BOUNDS, CFG)
    assert fast.growth_steps == literal.growth_steps
    assert fast.T_growth == pytest.approx(literal.T_growth, rel=1e-3)
    assert fast.T_scale is not None and fast.T_scale <= literal.T_growth * (1 + 1e-9)
    assert fast.duration <= fast.T_scale * (1 + 1e-3)


@pytest.mark.parametrize("seed", range(3))
def test_the_search_needs_few_solves(seed: int) -> None:
    """3 SOCPs (one per axis) for the time scale, 3 per re-allocation round; the former search took many more."""
    w, r = random_tube(seed, 5)
    res = synthesize_trajectory((w, r), BOUNDS, CFG, reallocation_rounds=3)
    assert res.lp_solves <= 3 * (1 + 3)
    former = synthesize_trajectory((w, r), BOUNDS, CFG, reallocation_rounds=6, shrink_passes=1)
    assert former.lp_solves > 2 * res.lp_solves
    assert res.duration <= former.T_scale * (1 + 1e-3)


def test_every_problem_is_dpp_and_a_shape_is_compiled_once() -> None:
    clear_shape_cache()
    w1, r1 = random_tube(11, 4)
    w2, r2 = random_tube(12, 4)  # another tube of the same shape
    q = np.full(4, 0.25)
    first = BezierLP(w1, r1, BOUNDS, 12)
    assert first.minimum_time(q * 20.0) is not None
    assert first.compiles == 1
    second = BezierLP(w2, r2, BOUNDS, 12)
    assert second.minimum_time(q * 20.0) is not None
    assert second.compiles == 0 and second.solves >= 1  # re-filled parameters, no compilation
    problems = axis_problems(4, 12, 3)
    for problem in (problems.feasibility, problems.effort, problems.min_time):
        assert problem.is_dpp()
    # The second tube's answer is its own, not the first's: same as with a fresh compilation.
    clear_shape_cache()
    fresh = BezierLP(w2, r2, BOUNDS, 12).minimum_time(q * 20.0)
    again = second.minimum_time(q * 20.0)
    assert fresh is not None and again is not None
    assert pytest.approx(fresh.T, rel=1e-6) == again.T


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), segments=st.integers(1, 6))
def test_every_fast_search_curve_meets_the_constraints_exactly(seed: int, segments: int) -> None:
    w, r = random_tube(seed, segments)
    res = synthesize_trajectory((w, r), BOUNDS, CFG)
    lp = BezierLP(w, r, BOUNDS, CFG.control_points)
    traj = res.trajectory
    assert lp.violation(traj.control_points, traj.durations) <= 0.0
    g = res.growth_trajectory
    assert lp.violation(g.control_points, g.durations) <= 0.0


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("tubes", 0, "must be >= 1"),
        ("tubes", 65, "<= 64"),
        ("tubes", 2.5, "integer"),
        ("tree_extend", -1.0, ">= 0"),
        ("tree_extend", 11.0, "<= 10"),
        ("time_budget_s", 0.0, "> 0"),
        ("time_budget_s", -1.0, "> 0"),
        ("time_budget_s", float("nan"), "finite"),
        ("time_budget_s", 1e9, "<="),
    ],
)
def test_bad_planner_keys_are_refused_naming_them(key: str, value: object, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle) as info:
        PlannerParams(**{key: value})  # type: ignore[arg-type]
    assert info.value.field == f"planner.{key}"
    doc = load_scenario("lab").to_dict()
    doc["planner"][key] = value
    with pytest.raises(ScenarioError, match=rf"planner\.{key}"):
        scenario_from_mapping(doc, "hostile.yaml")


def test_unset_time_budget_is_not_written() -> None:
    doc = load_scenario("lab").to_dict()
    assert "time_budget_s" not in doc["planner"]
    doc["planner"]["time_budget_s"] = 2.5
    assert scenario_from_mapping(doc, "x.yaml").planner.time_budget_s == 2.5
