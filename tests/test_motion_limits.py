"""Optional jerk and snap limits (limits.jerk_max / limits.snap_max): validated, imposed, recorded, verified.

Beyond the thesis: |p_d'''| <= jerk_max and |p_d''''| <= snap_max componentwise, imposed like a_max
(4.34) on the Bezier control points of those derivatives (the convex hull property then bounds the
whole curve); unset (None) they change nothing.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.plan_file import load_plan, save_plan
from quadsafe_ros.files.scenario import ScenarioError, load_scenario, scenario_from_mapping
from quadsafe_ros.parameters import SNAP_MAX_LIMIT, Limits, TrajectoryParams
from quadsafe_ros.planning import derivative_bounds, synthesize_trajectory, verify_plan
from quadsafe_ros.planning.pipeline import plan_mission
from quadsafe_ros.trajectories.bezier import falling_factorial

# Gains that `quadsafe tune` finds for the seed's problem (L_p = 0.212 m): the seed's own (L_p = 0.333 m)
# empty the lab's shrunk target.
TUNED = ControlGains(kp=0.05, kv=0.01983472033257419, kR=0.03330209451269418, kw=0.0010276704202142226)


def seed_bounds(scenario):
    return uniform_bounds(
        scenario.vehicle, TUNED, 0.5298042030756845, 0.6716035252526478, scenario.limits, scenario.initial_set
    )


def peak(control_points: np.ndarray, durations: np.ndarray, order: int) -> np.ndarray:
    """Per axis, the largest |r-th derivative control point| of a piecewise Bezier curve."""
    n = control_points.shape[1] - 1
    der = [
        np.abs(np.diff(control_points[i], n=order, axis=0)) * falling_factorial(n, order) / durations[i] ** order
        for i in range(len(durations))
    ]
    return np.max(np.concatenate(der), axis=0)


@pytest.fixture(scope="module")
def lab():
    return load_scenario("lab")


@pytest.fixture(scope="module")
def free_plan(lab):
    return plan_mission(lab, seed_bounds(lab))


@pytest.mark.parametrize(
    ("value", "needle"),
    [
        ([1.0, -1.0, 1.0], "must be > 0"),
        ([1.0, 0.0, 1.0], "must be > 0"),
        ([1.0, 2.0], "3 numbers"),
        (2.0, "3 numbers"),
        ([1.0, math.inf, 1.0], "finite"),
        ([1.0, 2 * SNAP_MAX_LIMIT, 1.0], "<="),
        ("fast", "3 numbers"),
    ],
)
def test_bad_jerk_limits_are_refused_naming_the_field(value, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle) as info:
        Limits(jerk_max=value)
    assert info.value.field.startswith("limits.jerk_max")
    with pytest.raises(ParameterError) as info:
        Limits(snap_max=value)
    assert info.value.field.startswith("limits.snap_max")


def test_a_scenario_file_names_the_bad_key(lab) -> None:
    doc = lab.to_dict()
    doc["limits"]["snap_max"] = [1.0, 1.0, -3.0]
    with pytest.raises(ScenarioError, match=r"limits\.snap_max"):
        scenario_from_mapping(doc, "hostile.yaml")


def test_unset_limits_change_nothing(lab) -> None:
    """Default None: no new keys in the scenario or PLAN.json, the LP has no jerk/snap rows."""
    assert lab.limits.jerk_max is None and lab.limits.snap_max is None
    assert set(lab.to_dict()["limits"]) == {"v_max", "a_max"}
    b = seed_bounds(lab)
    db = derivative_bounds(lab.limits, b.L_v, b.L_f, lab.vehicle.mass, lab.vehicle.gravity)
    assert db.higher == {}
    assert set(db.to_dict()) == {"v_bound", "a_lower", "a_upper"}
    doc = lab.to_dict()
    doc["limits"]["jerk_max"] = None  # an explicit null is the same as no key
    assert scenario_from_mapping(doc, "null.yaml").limits == lab.limits


def test_limits_are_imposed_recorded_and_verified(lab, free_plan, tmp_path) -> None:
    """Half the free plan's peak jerk and snap: the new plan meets them, records them, passes the verifier."""
    jerk = peak(free_plan.control_points, free_plan.durations, 3)
    snap = peak(free_plan.control_points, free_plan.durations, 4)
    jerk_max = tuple(float(x) for x in np.maximum(jerk / 2, 1e-3))
    snap_max = tuple(float(x) for x in np.maximum(snap / 2, 1e-3))
    limited = replace(lab, limits=replace(lab.limits, jerk_max=jerk_max, snap_max=snap_max))
    plan = plan_mission(limited, seed_bounds(limited))
    assert np.all(peak(plan.control_points, plan.durations, 3) <= np.asarray(jerk_max) * (1 + 1e-9))
    assert np.all(peak(plan.control_points, plan.durations, 4) <= np.asarray(snap_max) * (1 + 1e-9))
    report = verify_plan(plan, limited)
    assert report.ok, str(report)
    names = [c.name for c in report.claims]
    assert any("jerk_max" in n for n in names) and any("snap_max" in n for n in names)
    assert plan.derivative_bounds["jerk_bound"] == list(jerk_max)
    assert plan.derivative_bounds["snap_bound"] == list(snap_max)
    again = load_plan(save_plan(tmp_path / "PLAN.json", plan))
    assert again.derivative_bounds == plan.derivative_bounds
    assert again.load_scenario().limits == limited.limits
    assert verify_plan(again).ok


def test_the_verifier_refuses_a_plan_that_breaks_the_jerk_limit(lab, free_plan) -> None:
    """The unlimited plan, checked against a scenario that limits jerk below its peak, fails that claim."""
    jerk = peak(free_plan.control_points, free_plan.durations, 3)
    strict = replace(lab, limits=replace(lab.limits, jerk_max=tuple(float(x) for x in np.maximum(jerk / 2, 1e-3))))
    report = verify_plan(free_plan, strict)
    assert not report.ok
    assert {c.name for c in report.failed} >= {"trajectory: |p_d^(3)| <= jerk_max (control points)"}


def test_synthesis_meets_the_limits_on_a_random_tube() -> None:
    """Directly on a tube: the control points of the third and fourth derivatives stay within the limits."""
    w = np.array([[0.5, 0.5, 1.0], [0.8, 0.6, 1.1], [1.1, 0.9, 1.0], [1.3, 1.2, 1.2]])
    r = np.array([[0.4, 0.4, 0.4], [0.35, 0.35, 0.35], [0.3, 0.3, 0.3], [0.15, 0.15, 0.15]])
    limits = Limits(jerk_max=(0.02, 0.02, 0.02), snap_max=(0.01, 0.01, 0.01))
    db = derivative_bounds(limits, L_v=0.26, L_f=0.0106, mass=0.033, gravity=9.81)
    free_db = derivative_bounds(Limits(), L_v=0.26, L_f=0.0106, mass=0.033, gravity=9.81)
    cfg = TrajectoryParams(control_points=12, T0=10.0, alpha_T=1.1)
    res = synthesize_trajectory((w, r), db, cfg)
    free = synthesize_trajectory((w, r), free_db, cfg)
    traj = res.trajectory
    assert np.all(peak(traj.control_points, traj.durations, 3) <= 0.02 * (1 + 1e-9))
    assert np.all(peak(traj.control_points, traj.durations, 4) <= 0.01 * (1 + 1e-9))
    # Limits that bind cost time; the free curve breaks them.
    assert res.duration > free.duration
    assert np.max(peak(free.trajectory.control_points, free.trajectory.durations, 4)) > 0.01
