"""Trajectory synthesis (Algorithm 2, thesis 3.2): constraints met, growth rule, shorter search, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.parameters import Limits, TrajectoryParams
from quadsafe_ros.planning import (
    BezierLP,
    DerivativeBounds,
    TrajectoryInfeasibleError,
    allocation_weights,
    derivative_bounds,
    synthesize_trajectory,
)

MASS, G = 0.033, 9.81
BOUNDS = derivative_bounds(Limits(), L_v=0.26, L_f=0.0106, mass=MASS, gravity=G)
CFG = TrajectoryParams(control_points=12, T0=10.0, alpha_T=1.1)


def random_tube(seed: int, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """Waypoints and radii with p_0 at the origin and p_{i+1} inside box i (the shape of 3.7)."""
    rng = np.random.default_rng(seed)
    w = [np.array([0.5, 0.5, 1.0])]
    r = []
    for _ in range(segments):
        ri = rng.uniform(0.15, 0.6, 3)
        r.append(ri)
        w.append(w[-1] + rng.uniform(-0.95, 0.95, 3) * ri)
    r.append(rng.uniform(0.1, 0.3, 3))
    return np.array(w), np.array(r)


def assert_meets_constraints(w: np.ndarray, r: np.ndarray, traj, b: DerivativeBounds, rest: int = 3) -> None:
    """Every constraint of thesis 3.2 (seed-facts) on the returned curve."""
    c = traj.control_points
    S = c.shape[0]
    lo, hi = w - r, w + r
    assert w.shape[0] - 1 == S
    # containment: segment i in box i - 1, final point also in the last box
    for i in range(S):
        assert np.all(c[i] >= lo[i] - 1e-12) and np.all(c[i] <= hi[i] + 1e-12), f"segment {i + 1}"
    assert np.all(c[-1, -1] >= lo[-1] - 1e-12) and np.all(c[-1, -1] <= hi[-1] + 1e-12)
    # derivative bounds on the derivative control points
    vel = traj.derivative_control_points(1)
    acc = traj.derivative_control_points(2)
    assert np.all(np.abs(vel) <= b.v * (1 + 1e-9))
    assert np.all(acc >= b.lo * (1 + 1e-9)) and np.all(acc <= b.hi * (1 + 1e-9))
    # initial (p, v, a, j) = (p0, 0, 0, 0) and final rest
    start = traj.flat_output(0.0)
    np.testing.assert_allclose(start.p[0], w[0], atol=1e-9)
    for name in ("v", "a", "j"):
        np.testing.assert_allclose(getattr(start, name)[0], 0.0, atol=1e-7)
    for order in range(1, rest + 1):
        np.testing.assert_allclose(traj.derivative_control_points(order)[-1, -1], 0.0, atol=1e-7)
    # C^4 junctions, with different durations on each side
    extent = float(np.ptp(c.reshape(-1, 3), axis=0).max()) + 1e-3
    for order in range(5):
        dcp = traj.derivative_control_points(order)
        # The natural unit of the order-k derivative is extent / T^k: a curve whose snap is
        # tiny (1e-11 m/s^4) is compared on that scale, not on its own near-zero magnitude.
        # 1e-5 of it is far below anything physical and above the LP solver's residual.
        scale = max(float(np.max(np.abs(dcp))), extent / traj.duration**order)
        np.testing.assert_allclose(dcp[:-1, -1], dcp[1:, 0], atol=1e-5 * scale, err_msg=f"order {order}")


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), segments=st.integers(1, 5))
def test_every_returned_trajectory_meets_the_constraints_and_the_search_is_shorter(seed: int, segments: int) -> None:
    w, r = random_tube(seed, segments)
    res = synthesize_trajectory((w, r), BOUNDS, CFG)
    assert_meets_constraints(w, r, res.trajectory, BOUNDS)
    assert_meets_constraints(w, r, res.growth_trajectory, BOUNDS)
    # Algorithm 2: T_growth = T0 alpha_T^k, the first feasible value of the sequence.
    k = res.growth_steps
    assert res.T_growth == pytest.approx(CFG.T0 * CFG.alpha_T**k, rel=1e-4)
    assert res.T_search is not None and res.T_search <= res.T_growth * (1 + 1e-3)
    assert res.trajectory.duration == pytest.approx(res.T_search)
    if k > 0:
        lp = BezierLP(w, r, BOUNDS, CFG.control_points)
        q = allocation_weights(w)
        assert not lp.feasible(q * CFG.T0 * CFG.alpha_T ** (k - 1))


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), segments=st.integers(1, 4))
def test_exact_time_scale_is_the_feasibility_threshold(seed: int, segments: int) -> None:
    """The SOCP's T* is where the LP switches from infeasible to feasible (for the same shape)."""
    w, r = random_tube(seed, segments)
    lp = BezierLP(w, r, BOUNDS, CFG.control_points)
    q = allocation_weights(w)
    mt = lp.minimum_time(q * 20.0)
    assume(mt is not None)  # None only when the start lies in every box: no motion is needed
    assert mt is not None
    np.testing.assert_allclose(mt.durations / mt.T, q, rtol=1e-9)
    assert lp.feasible(q * mt.T * 1.002)
    assert not lp.feasible(q * mt.T * 0.99)
    # Feasibility only grows with T (every bound contains 0): a much longer time works too.
    assert lp.feasible(q * mt.T * 7.0)


def test_thesis_final_condition_is_weaker_than_rest_to_third_order() -> None:
    w, r = random_tube(3, 3)
    q = allocation_weights(w)
    t_thesis = BezierLP(w, r, BOUNDS, 12, final_rest_order=1).minimum_time(q)
    t_rest = BezierLP(w, r, BOUNDS, 12, final_rest_order=3).minimum_time(q)
    assert t_thesis is not None and t_rest is not None
    assert t_thesis.T <= t_rest.T * (1 + 1e-6)
    res = synthesize_trajectory((w, r), BOUNDS, CFG, final_rest_order=1)
    assert_meets_constraints(w, r, res.trajectory, BOUNDS, rest=1)


def test_without_search_the_growth_rule_result_is_returned() -> None:
    w, r = random_tube(7, 3)
    res = synthesize_trajectory((w, r), BOUNDS, CFG, time_search=False)
    assert res.T_search is None and res.T_scale is None
    assert res.trajectory is res.growth_trajectory
    assert res.trajectory.duration == pytest.approx(CFG.T0 * CFG.alpha_T**res.growth_steps, rel=1e-9)


def test_start_already_in_the_target_gives_a_stationary_curve() -> None:
    res = synthesize_trajectory((np.array([[1.0, 2.0, 3.0]]), np.array([[0.1, 0.1, 0.1]])), BOUNDS, CFG)
    out = res.trajectory.flat_output(np.linspace(0, res.trajectory.duration, 5))
    np.testing.assert_array_equal(out.p, np.tile([1.0, 2.0, 3.0], (5, 1)))
    assert np.all(out.v == 0)


# -- refusals ----------------------------------------------------------------------------
def test_no_velocity_left_is_refused_naming_v_max() -> None:
    with pytest.raises(TrajectoryInfeasibleError, match=r"limits\.v_max.*L_v"):
        derivative_bounds(Limits(v_max=(1.0, 0.2, 1.0)), L_v=0.26, L_f=0.01, mass=MASS)


def test_a_max_below_gravity_is_refused() -> None:
    with pytest.raises(TrajectoryInfeasibleError, match=r"limits\.a_max.*4\.34"):
        derivative_bounds(Limits(a_max=(0.1, 0.1, 9.0)), L_v=0.1, L_f=0.01, mass=MASS)


def test_a_force_bound_above_the_weight_violates_well_definedness() -> None:
    with pytest.raises(TrajectoryInfeasibleError, match="Corollary 3"):
        derivative_bounds(Limits(), L_v=0.1, L_f=MASS * G, mass=MASS)


def test_derivative_bounds_combine_4_34_with_corollary_3() -> None:
    b = derivative_bounds(Limits(v_max=(1, 2, 3), a_max=(0.1, 0.2, 9.9)), L_v=0.25, L_f=0.0106, mass=MASS, gravity=G)
    np.testing.assert_allclose(b.v, [0.75, 1.75, 2.75])
    np.testing.assert_allclose(b.hi, [0.1, 0.2, 9.9 - G])
    assert b.lo[:2] == pytest.approx([-0.1, -0.2])
    assert b.lo[2] == pytest.approx(max(-9.9 - G, (0.0106 + 1e-4) / MASS - G))


@pytest.mark.parametrize("name", ["L_v", "L_f", "mass"])
def test_bad_bound_inputs_name_the_field(name: str) -> None:
    kwargs = {"L_v": 0.1, "L_f": 0.01, "mass": MASS}
    kwargs[name] = -1.0 if name != "mass" else 0.0
    with pytest.raises(ParameterError, match=f"bounds.{name}"):
        derivative_bounds(Limits(), **kwargs)


def test_disjoint_consecutive_boxes_are_infeasible_for_any_T() -> None:
    w = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.1, 0.0, 0.0]])
    r = np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 0.5], [0.2, 0.2, 0.2]])  # box 0 and box 1 do not meet
    with pytest.raises(TrajectoryInfeasibleError, match="for any T"):
        synthesize_trajectory((w, r), BOUNDS, CFG)


def test_last_boxes_that_do_not_meet_are_refused() -> None:
    w = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [5.0, 0.0, 0.0]])
    r = np.full((3, 3), 0.4)
    with pytest.raises(TrajectoryInfeasibleError, match="do not intersect"):
        BezierLP(w, r, BOUNDS, 12)


def test_start_outside_the_first_box_is_refused() -> None:
    w = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]])
    r = np.array([[0.0, 0.4, 0.4], [0.4, 0.4, 0.4]])
    r[0, 0] = 0.0
    lp = BezierLP(w, r, BOUNDS, 12)  # a zero radius is allowed: the start is on the box
    assert lp.S == 1
    with pytest.raises(ParameterError, match="tube"):
        BezierLP(w, -r, BOUNDS, 12)


def test_too_few_control_points_for_c4_junctions_are_refused() -> None:
    w, r = random_tube(1, 2)
    with pytest.raises(ParameterError, match="trajectory.control_points"):
        BezierLP(w, r, BOUNDS, 9)


def test_allocation_follows_segment_lengths() -> None:
    w = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 3.0, 0], [1.0, 3.0, 0]])  # last segment has zero length
    q = allocation_weights(w)
    assert q.sum() == pytest.approx(1.0)
    assert q[1] == pytest.approx(3 * q[0])
    assert q[2] > 0  # a repeated waypoint still gets a little time
    assert math.isclose(allocation_weights(w, 0.0)[0], 1 / 3)


def test_boxes_that_meet_only_in_a_face_are_handled() -> None:
    """ClosestPoint (3.8) puts p_{i+1} on the boundary of box i, and a box can be flat (zero radius
    on an axis): consecutive boxes may then meet in a face only. The curve must pass through it."""
    w = np.array([[0.0, 0.0, 0.0], [0.5, 0.2, 0.0], [0.5, 0.5, 0.3], [0.5, 0.55, 0.35]])
    r = np.array([[0.5, 0.5, 0.5], [0.0, 0.4, 0.4], [0.1, 0.1, 0.1], [0.05, 0.05, 0.05]])
    res = synthesize_trajectory((w, r), BOUNDS, CFG)
    assert_meets_constraints(w, r, res.trajectory, BOUNDS)
    # Segment 2 lies in the flat box: x is exactly 0.5 throughout, so x(t_1) = 0.5 with zero x-velocity.
    c = res.trajectory.control_points
    assert np.all(c[1, :, 0] == 0.5)


def test_a_long_synthesis_shows_a_progress_bar(capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    from quadsafe_ros.planning import time_search

    monkeypatch.setattr(time_search, "PROGRESS_DELAY_S", 0.0)  # show it at once (a large plan waits 1 s)
    w, r = random_tube(3, 4)
    res = synthesize_trajectory((w, r), BOUNDS, CFG, progress=True)
    err = capsys.readouterr().err
    assert "trajectory (4 segments x 12 points)" in err and "LP" in err and f"{res.lp_solves}" in err
    synthesize_trajectory((w, r), BOUNDS, CFG)
    assert capsys.readouterr().err == ""  # off by default


def test_no_trajectory_longer_than_the_duration_cap(monkeypatch) -> None:
    from quadsafe_ros.planning import time_search

    w, r = random_tube(3, 4)
    shortest = synthesize_trajectory((w, r), BOUNDS, CFG).duration
    monkeypatch.setattr(time_search, "MAX_DURATION_S", shortest / 3)
    with pytest.raises(TrajectoryInfeasibleError, match="limit of"):
        synthesize_trajectory((w, r), BOUNDS, CFG)
