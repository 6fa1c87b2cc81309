"""The core of issue 12's trust boundary: received plans, VIOLATION claims, pose ages, the hover check, plan scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from node_harness import LAB as LINE_LAB
from node_harness import lab_bounds, line_trajectory

from quadsafe_ros.bounds.initial_set import ArmingGate
from quadsafe_ros.control.flight_status import status_detail, trajectory_complete
from quadsafe_ros.control.supervisor import FlightMode, Supervisor, SupervisorParams
from quadsafe_ros.control.violation_claims import ClaimParams, ViolationClaims
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.plan_scenario import scenario_differences
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.planning.verifier import verify_curve
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.validation.bound_check import BoundCheck
from quadsafe_ros.validation.received_plan import Accepted, PlanLimits, Refused, accept_trajectory, size_refusal

LAB = load_scenario("lab")
BOUNDS = lab_bounds()  # the harness's test scenario (tests/data/lab_line.yaml)

# ---------------------------------------------------------------- received plans


def test_a_verified_line_is_accepted_only_before_the_flight() -> None:
    curve = line_trajectory()
    assert isinstance(accept_trajectory(LINE_LAB, curve, BOUNDS, FlightMode.WAITING), Accepted)
    for mode in (FlightMode.ARMED, FlightMode.TRACKING, FlightMode.VIOLATION, FlightMode.FAILSAFE):
        v = accept_trajectory(LINE_LAB, curve, BOUNDS, mode)
        assert isinstance(v, Refused) and f"arrived while {mode.name}" in v.reason


def test_the_same_line_fails_against_another_scenario_naming_the_claims() -> None:
    v = accept_trajectory(LAB, line_trajectory(), BOUNDS, FlightMode.WAITING)
    assert isinstance(v, Refused) and "fails verification against scenario lab" in v.reason
    assert "shrunk target" in v.reason


def test_a_flat_box_inside_an_inflated_obstacle_counts_as_a_hit() -> None:
    """A straight segment's control points span a flat box; the verifier must not let it through an obstacle."""
    cp = np.array([[-0.5, 0.1, 1.0]] * 5 + [[0.5, 0.1, 1.0]] * 5)[None]  # across the pillar at y = 0.1, z = 1
    rep = verify_curve(cp, np.array([60.0]), LAB, BOUNDS)
    assert any(c.name == "tube: boxes avoid the inflated obstacles (3.2)" for c in rep.failed)


def test_size_refusals_and_limits() -> None:
    lim = PlanLimits.for_scenario(LAB, cap=1000)
    assert lim.max_segments == LAB.planner.max_vertices - 1
    assert PlanLimits.for_scenario(LAB, cap=7).max_segments == 7
    assert size_refusal(lim.max_segments, 15, lim) is None
    r = size_refusal(lim.max_segments + 1, 15, lim)
    assert r is not None and f"more than the {lim.max_segments}" in r.reason
    r = size_refusal(1, 201, lim)
    assert r is not None and "201 control points per segment" in r.reason
    long = PiecewiseBezier(line_trajectory().control_points, [4000.0])
    v = accept_trajectory(LINE_LAB, long, BOUNDS, FlightMode.WAITING)
    assert isinstance(v, Refused) and "lasts 4000 s" in v.reason
    with pytest.raises(ParameterError, match="plan_limits.max_segments"):
        PlanLimits(max_segments=0)


# ---------------------------------------------------------------- VIOLATION claims


def test_a_claim_is_corroborated_by_own_errors_near_its_stamp() -> None:
    c = ViolationClaims()
    for k in range(20):
        c.record(10.0 + 0.01 * k, 0.01, 0.0, 0.3, 0.4)
    assert not c.on_claim(10.2, 10.19).accepted  # own errors 3 % of L_p
    c.record(10.2, 0.29, 0.0, 0.3, 0.4)
    assert c.on_claim(10.3, 10.25).accepted  # 0.97 of L_p within window_s = 0.1 s
    assert not ViolationClaims().on_claim(10.3, 10.25).accepted  # nothing recorded: nothing corroborates
    c.record(10.3, 0.0, 0.39, 0.3, 0.4)
    assert c.on_claim(20.0, 10.3).accepted  # e_v near L_v; corroboration needs no clock
    c.record(10.4, float("nan"), 0.0, 0.3, 0.4)
    assert c.on_claim(10.4, 10.4).accepted  # a NaN error is as bad as it gets


@settings(max_examples=50, deadline=None)
@given(
    gaps=st.lists(st.floats(0.001, 0.2), min_size=1, max_size=30),
    persist_s=st.floats(0.05, 1.0),
    count=st.integers(1, 10),
)
def test_uncorroborated_claims_act_exactly_when_persistent(gaps: list[float], persist_s: float, count: int) -> None:
    c = ViolationClaims(ClaimParams(persist_s=persist_s, persist_count=count, max_claim_age_s=100.0))
    t = 0.0
    first = None
    for i, g in enumerate(gaps):
        t += g
        first = t if first is None else first
        v = c.on_claim(t, t)
        assert v.accepted == (i + 1 >= count and t - first >= persist_s)
        if v.accepted:
            break


def test_claims_far_from_the_clock_or_repeated_stamps_do_not_persist() -> None:
    c = ViolationClaims(ClaimParams(persist_s=0.0, persist_count=3))
    assert not c.on_claim(0.0, 1e9).accepted and not c.on_claim(0.0, float("nan")).accepted
    for _ in range(10):  # a replayed message: the same stamp again and again
        assert not c.on_claim(0.5, 0.4).accepted
    c.on_status(0.45)
    assert not c.on_claim(0.5, 0.46).accepted
    with pytest.raises(ParameterError, match="violation_claims.corroboration_ratio"):
        ClaimParams(corroboration_ratio=0.0)


# ---------------------------------------------------------------- supervisor, gate, status, hover


def test_a_negative_pose_age_is_not_fresh() -> None:
    s = Supervisor(SupervisorParams(pose_timeout_s=0.1, require_go=False))  # arms on its own: no operator here
    s.on_trajectory(0.0)
    s.on_pose(10.0)
    assert s.tick(10.05) == FlightMode.ARMED
    s.on_pose(20.0)  # the clock then reads 10.1: the last pose is "from the future"
    assert s.tick(10.1) == FlightMode.FAILSAFE and "ahead of the clock" in s.reason


def test_the_arming_gate_composition() -> None:
    from quadsafe_ros.control.geometric_controller import geometric_controller
    from quadsafe_ros.model.state import QuadState
    from quadsafe_ros.trajectories.flat_output import FlatOutput

    state = QuadState(np.array([LAB.start]), np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3)))
    out = geometric_controller(state, FlatOutput.constant(LAB.start), BOUNDS.gains, BOUNDS.vehicle, "minimal")
    gate = ArmingGate()
    assert gate.holds(out.errors, BOUNDS, valid=True, t=1.0, start_time=0.0)
    assert not gate.holds(out.errors, BOUNDS, valid=False, t=1.0, start_time=0.0)
    assert not gate.holds(out.errors, BOUNDS, valid=True, t=1.0, start_time=2.0)


def test_status_detail_puts_the_mode_first_and_completion_at_T() -> None:
    assert not trajectory_complete(None, 3.0) and not trajectory_complete(2.9, 3.0) and trajectory_complete(3.0, 3.0)
    assert status_detail("hovering", None, 3.0, ["", "dropped 2"]) == "hovering | dropped 2"
    assert status_detail("tracking", 3.5, 3.0).startswith("trajectory complete (T = 3.000 s)")
    assert status_detail("x", None, None) == "x"


def test_the_hover_check_counts_only_once_the_hover_is_established() -> None:
    check = BoundCheck(BOUNDS)
    L_p, L_v = BOUNDS.L_p, BOUNDS.L_v
    assert check.check_hover([0.0, 0.0, -2 * L_p], [0.0, 0.0, 0.0]).ok  # the approach from the floor
    assert check.check_hover([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]).ok and check.hover_reached
    v = check.check_hover([1.01 * L_p, 0.0, 0.0], [0.0, 0.0, 1.01 * L_v])
    assert not v.ok and len(v.broken) == 2 and check.violations == 1


# ---------------------------------------------------------------- plan scenarios


def test_scenario_differences_name_the_keys() -> None:
    a = LAB.to_dict()
    b = LAB.to_dict()
    assert scenario_differences(a, b) == []
    b["obstacles"] = []
    b["limits"]["v_max"] = [1.0, 1.0, 2.0]
    b["extra"] = 1
    d = scenario_differences(a, b)
    assert d[0] == "extra (only in the plan's copy)"
    assert "limits.v_max[2] (file 1.0, plan's copy 2.0)" in d
    assert "obstacles (the file has 1 entries, the plan's copy 0)" in d
    assert scenario_differences({"x": math.nan}, {"x": math.nan}) == []
