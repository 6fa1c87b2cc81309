"""The planner's cheaper search (issue 14): the stop-and-go ranking, few solves, the same guarantees.

No timing here (benchmarks/bench_planner.py measures CPU): these check that the tubes left out by
the stop-and-go time are the ones it says, that a plan still passes the independent verifier with
a T no worse than a stated bound and a small solve count, that Parameters shared by two tubes of
one shape never leak values between them, that an answer the fast solver settings leave
inaccurate is solved again with the solver's defaults, and that a tube padded to a larger shape
(one compilation per plan) keeps exactly its own problem.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.parameters import Limits
from quadsafe_ros.planning import BezierLP, derivative_bounds, stop_and_go_times, verify_plan
from quadsafe_ros.planning import bezier_lp as bezier_lp_module
from quadsafe_ros.planning.axis_problems import clear_shape_cache
from quadsafe_ros.planning.pipeline import plan_mission
from quadsafe_ros.planning.tube_search import PROXY_SLACK

TUNED = ControlGains(kp=0.05, kv=0.01983472033257419, kR=0.03330209451269418, kw=0.0010276704202142226)
BOUNDS = derivative_bounds(Limits(), L_v=0.26, L_f=0.0106, mass=0.033, gravity=9.81)


def tuned_bounds(scenario):
    return uniform_bounds(
        scenario.vehicle, TUNED, 0.5298042030756845, 0.6716035252526478, scenario.limits, scenario.initial_set
    )


def tube(seed: int, segments: int) -> tuple[np.ndarray, np.ndarray]:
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


@settings(max_examples=40, deadline=None)
@given(
    dp=st.floats(-20.0, 20.0, allow_nan=False),
    v=st.floats(0.05, 5.0),
    a_up=st.floats(0.01, 10.0),
    a_down=st.floats(0.01, 10.0),
)
def test_stop_and_go_time_is_the_bang_bang_time_of_a_double_integrator(
    dp: float, v: float, a_up: float, a_down: float
) -> None:
    b = replace(BOUNDS, v_bound=(v, v, v), a_lower=(-a_down,) * 3, a_upper=(a_up,) * 3)
    t = float(stop_and_go_times(np.array([[0.0, 0.0, 0.0], [dp, 0.0, 0.0]]), b)[0, 0])
    D = abs(dp)
    k = 1.0 / a_up + 1.0 / a_down
    # Never faster than cruising all the way at v, nor than bang-bang without a speed limit.
    assert t >= D / v * (1 - 1e-12)
    assert t >= np.sqrt(2.0 * D * k) * (1 - 1e-12)
    # And it is one of the two: bang-bang when its peak speed stays under v, else with a cruise.
    expected = np.sqrt(2.0 * D * k) if np.sqrt(2.0 * D / k) <= v else D / v + v * k / 2.0
    assert t == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_stop_and_go_time_grows_with_the_distance_and_is_zero_at_rest() -> None:
    w = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    t = stop_and_go_times(w, BOUNDS)
    assert t.shape == (3, 3)
    assert np.all(t[0] == 0.0) and np.all(t[:, 1:] == 0.0)
    assert 0.0 < t[1, 0] < t[2, 0]


@pytest.fixture(scope="module")
def seed_plan():
    sc = load_scenario("seed_5m")
    clear_shape_cache()  # as a fresh process: the compilation counts below are this plan's
    return sc, plan_mission(sc, tuned_bounds(sc))


def test_a_seed_5m_plan_passes_the_verifier_in_few_solves_and_a_short_time(seed_plan) -> None:
    sc, plan = seed_plan
    report = verify_plan(plan, sc)
    assert report.ok, str(report)
    # planner seed 0: 32.8 s before issue 14's CPU work, 32.9 s after (another rounding path); the
    # thesis's growth rule gives 100 s on the same tube. Four tubes took 22 solves, now 13.
    assert plan.duration <= 34.0
    assert plan.planner["lp_solves"] <= 16


def test_tubes_far_behind_on_the_stop_and_go_time_are_not_solved(seed_plan) -> None:
    _, plan = seed_plan
    cands = [c for c in plan.planner["candidate_tubes"] if c["boxes"] is not None]
    best = min(c["T_proxy"] for c in cands)
    solved = [c for c in cands if "not_solved" not in c]
    for c in cands:
        if c["T_proxy"] > (1.0 + PROXY_SLACK) * best:
            assert "stop-and-go" in c["not_solved"] and c["T_scale"] is None
        elif "not_solved" in c:
            assert "ranking budget" in c["not_solved"] and c["T_scale"] is None
        else:
            assert c["T_scale"] is not None
    # The tube with the best stop-and-go time is always solved, and it is not solved alone here.
    assert any(c["T_proxy"] == best for c in solved) and len(solved) >= 2
    chosen = plan.planner["candidate_tubes"][plan.planner["chosen_tube"]]
    assert chosen["T_ranked"] == min(c["T_ranked"] for c in cands if c["T_ranked"] is not None)


def test_two_tubes_of_one_shape_never_see_each_others_parameters() -> None:
    clear_shape_cache()
    (w1, r1), (w2, r2) = tube(3, 4), tube(4, 4)
    q = np.full(4, 5.0)
    a, b = BezierLP(w1, r1, BOUNDS, 12), BezierLP(w2, r2, BOUNDS, 12)
    first_a = a.minimum_time(q)
    first_b = b.minimum_time(q)
    again_a = a.minimum_time(q)  # after b filled the shared Parameters with its boxes
    assert first_a is not None and first_b is not None and again_a is not None
    assert pytest.approx(first_a.T, rel=1e-6) == again_a.T
    clear_shape_cache()
    fresh_b = BezierLP(w2, r2, BOUNDS, 12).minimum_time(q)
    assert fresh_b is not None and pytest.approx(first_b.T, rel=1e-6) == fresh_b.T
    assert abs(first_a.T - first_b.T) > 1e-3 * first_a.T  # two different tubes, two different answers


@pytest.mark.parametrize("max_iter", [0, 2])
def test_an_answer_left_inaccurate_by_the_fast_settings_is_solved_again(monkeypatch, max_iter: int) -> None:
    w, r = tube(5, 3)
    q = np.full(3, 5.0)
    clear_shape_cache()
    reference = BezierLP(w, r, BOUNDS, 12).minimum_time(q)
    clear_shape_cache()
    # A first attempt cut to 0 or 2 interior-point iterations cannot finish (cvxpy raises, or reports
    # the iteration limit); the retry gets the defaults.
    monkeypatch.setitem(bezier_lp_module.FAST_OPTIONS, "CLARABEL", {"max_iter": max_iter})
    monkeypatch.setitem(bezier_lp_module.CAREFUL_OPTIONS, "CLARABEL", {"max_iter": 200})
    lp = BezierLP(w, r, BOUNDS, 12, solver="CLARABEL")
    again = lp.minimum_time(q)
    assert lp.retries >= 1 and lp.solves > lp.retries
    assert reference is not None and again is not None
    assert pytest.approx(reference.T, rel=1e-6) == again.T
    assert lp.violation(again.control_points, again.durations * (1 + 1e-4)) <= 0.0


@pytest.mark.parametrize("segments", [1, 5])
def test_the_per_segment_parameters_spread_exactly_onto_every_control_point(segments: int) -> None:
    # cvxpy compiles one slice per Parameter entry: a shape's Parameters hold one value per segment
    # (the boxes one more, the last point's), spread by constant maps onto the rows they scale.
    clear_shape_cache()
    w, r = tube(7, segments)
    lp = BezierLP(w, r, BOUNDS, 12)
    P = lp._problems
    for problem in (P.min_time, P.effort, P.feasibility):
        # boxes 2 (S + 1), scales 3 S, junction ratios 4 (S - 1), scalar bounds and p0: ~9 S (not ~3 S Np)
        assert sum(p.size for p in problem.parameters()) <= 9 * segments + 8
    d = np.linspace(1.0, 2.0, segments)
    for axis in range(3):
        lp._set(axis, d)
        np.testing.assert_array_equal(P._box_map @ P.lo.value, lp._LO[:, axis])
        np.testing.assert_array_equal(P._box_map @ P.hi.value, lp._HI[:, axis])
        np.testing.assert_allclose(P._spread[1] @ P.s1.value, np.repeat(11 / d, 11), rtol=1e-15)
        np.testing.assert_allclose(P._spread[2] @ P.s2.value, np.repeat(110 / d**2, 10), rtol=1e-15)
    found = lp.minimum_time(d)
    assert found is not None and lp.violation(found.control_points, found.durations * (1 + 1e-4)) <= 0.0


def test_a_re_plan_on_the_compiled_problems_gives_the_cold_plans_time(seed_plan) -> None:
    # Warm: the shapes' compiled problems and Clarabel's cached solvers are reused; the answer is the
    # cold one's to the solver's accuracy, and both pass the verifier.
    sc, _ = seed_plan
    sc = replace(sc, planner=replace(sc.planner, seed=3))
    clear_shape_cache()
    cold = plan_mission(sc, tuned_bounds(sc))
    warm = plan_mission(sc, tuned_bounds(sc))
    assert warm.planner["lp_compiles"] == 0 < cold.planner["lp_compiles"]
    assert pytest.approx(cold.duration, rel=1e-4) == warm.duration
    assert warm.planner["lp_solves"] == cold.planner["lp_solves"]
    for plan in (cold, warm):
        assert verify_plan(plan, sc).ok


def _effort(cps: np.ndarray, d: np.ndarray) -> float:
    """The effort LP's objective (bezier_lp's docstring): sum_i (n / delta_i) sum_k |Delta^2 c_i^k|."""
    n = cps.shape[1] - 1
    return float(np.sum(np.abs(np.diff(cps, n=2, axis=1)) * (n / d)[:, None, None]))


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), segments=st.integers(1, 5), pad=st.integers(1, 3))
def test_a_tube_padded_to_a_larger_shape_keeps_its_own_problem(seed: int, segments: int, pad: int) -> None:
    # One compiled shape per plan: a tube of fewer segments is solved on the larger shape. Its minimum
    # time, its feasibility at any durations and its effort optimum are those of its own problem.
    w, r = tube(seed, segments)
    q = np.linspace(1.0, 2.0, segments) * 3.0
    own = BezierLP(w, r, BOUNDS, 12)
    padded = BezierLP(w, r, BOUNDS, 12, shape_segments=segments + pad)
    assert padded.shape_segments == segments + pad and segments + pad == padded._problems.S
    a, b = own.minimum_time(q), padded.minimum_time(q)
    assert (a is None) == (b is None)  # no curve through the tube: none when padded either
    if a is None or b is None:
        return
    assert pytest.approx(a.T, rel=1e-6) == b.T
    assert own.violation(b.control_points, b.durations * (1 + 1e-4)) <= 0.0
    scale = a.T / q.sum()
    for factor in (0.98, 1.02):
        assert own.feasible(q * scale * factor) == padded.feasible(q * scale * factor) == (factor > 1.0)
    slow = q * scale * 1.2
    c_own, c_pad = own.solve(slow), padded.solve(slow)
    assert c_own is not None and c_pad is not None and own.violation(c_pad, slow) <= 0.0
    assert pytest.approx(_effort(c_own, slow), rel=1e-5, abs=1e-9) == _effort(c_pad, slow)


def test_a_padded_tube_and_a_full_one_share_a_shape_without_leaking() -> None:
    clear_shape_cache()
    (w1, r1), (w2, r2) = tube(11, 5), tube(12, 3)
    full, short = BezierLP(w1, r1, BOUNDS, 12), BezierLP(w2, r2, BOUNDS, 12, shape_segments=5)
    first_full, first_short = full.minimum_time(np.full(5, 4.0)), short.minimum_time(np.full(3, 4.0))
    again_full = full.minimum_time(np.full(5, 4.0))
    assert first_full is not None and first_short is not None and again_full is not None
    assert full.compiles == 1 and short.compiles == 0  # the short tube reused the full one's compilation
    assert pytest.approx(first_full.T, rel=1e-6) == again_full.T
    alone = BezierLP(w2, r2, BOUNDS, 12).minimum_time(np.full(3, 4.0))
    assert alone is not None and pytest.approx(alone.T, rel=1e-6) == first_short.T


def test_a_cold_plan_compiles_one_shape_for_tubes_of_different_sizes(seed_plan) -> None:
    sc, plan = seed_plan
    ranked = [c["boxes"] for c in plan.planner["candidate_tubes"] if c["T_scale"] is not None]
    assert len(set(ranked)) > 1  # planner seed 0 ranks tubes of 15 and 18 boxes
    assert plan.planner["lp_compiles"] == 1 and verify_plan(plan, sc).ok
