"""Specification of the Monte Carlo certificate (thesis 5.1.4-5.1.5): closed-loop runs against the bounds."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace

import numpy as np
import pytest

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.crazyflie.onboard_firmware import firmware_lee_law
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams, to_dict
from quadsafe_ros.planning.pipeline import plan_mission
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.trajectories.reference import Circle, Hover, Polynomial
from quadsafe_ros.validation.loop_checks import LOOP_CHECKS
from quadsafe_ros.validation.monte_carlo import CHECKS, certify, check_assumptions

CERT = InitialSetParams()
A_MAX = Limits().a_max
# Near the tuned optimum of the seed box (L_p = 0.2121 m).
TUNED = uniform_bounds(CRAZYFLIE_21, ControlGains(0.05, 0.0197, 0.0333, 0.001027), 0.5294, 0.6715, A_MAX, CERT)
HOVER = Hover([0.5, 0.5, 1.0], duration=4.0)
# A circle of radius 0.5 m and period 30 s with 6 s C^4 ramps: |p_dd| stays under a_max's 0.1 m/s^2.
CIRCLE = Circle((0.0, 0.0, 1.0), radius=0.5, period=30.0, ramp=6.0, turns=0.4)


@pytest.fixture(scope="module")
def hover_cert():
    return certify(HOVER, TUNED, runs=6, seed=3, chunk=4, keep_series=3)


def test_runs_from_certified_states_stay_within_every_bound(hover_cert):
    c = hover_cert
    assert c.certified, c.reasons
    assert c.runs == 6 and c.worst_ratio.shape == (6, len(CHECKS))
    assert np.all(np.isfinite(c.worst_ratio)) and np.all(c.worst_ratio <= 1.0)
    assert int(c.violations.sum()) == 0 and np.all(c.run_ok)
    assert np.all(c.initial.ok) and np.all(TUNED.V2_bar >= c.V2_0)
    assert c.assumptions.ok
    # the position bound is not vacuous: the runs use a sizeable part of it
    assert 0.05 < c.worst()["e_p"] < 1.0
    # floors are numerical-error sized, far below the constant bounds
    assert np.all(c.floors[:, 0] < 1e-6 * TUNED.L_p)
    assert c.series is not None and c.series.e_p.shape == (c.records, 3)
    assert c.summary().startswith("CERTIFIED: 6/6")


def test_certificate_json_has_no_nan_and_a_row_per_run(hover_cert):
    doc = json.loads(json.dumps(hover_cert.to_dict(), allow_nan=False))
    assert doc["certified"] is True and doc["runs"] == 6 and len(doc["per_run"]) == 6
    assert doc["bounds"]["L_p"] == pytest.approx(TUNED.L_p)
    assert set(doc["worst_ratio"]) == set(CHECKS)
    assert doc["initial_set"]["all_meet_4_62"] is True


def test_circle_with_rk45_is_certified_and_ratios_match_a_direct_recomputation():
    assert check_assumptions(CIRCLE, TUNED).ok
    c = certify(CIRCLE, TUNED, runs=3, seed=1, method="rk45", t_final=8.0)
    assert c.certified, c.reasons
    assert c.method == "rk45" and c.dt is None
    # the e_p ratio is max ||e_p|| / (L_p (1 + rtol) + floor): recompute it from the kept series
    assert c.series is not None
    direct = c.series.e_p[1:].max(axis=0) / (TUNED.L_p * (1 + c.rtol) + c.floors[:, 0])
    np.testing.assert_allclose(c.worst_ratio[:, 0], direct, rtol=1e-12)


def test_chunking_does_not_change_the_result(hover_cert):
    one = certify(HOVER, TUNED, runs=6, seed=3, chunk=6, keep_series=3)
    np.testing.assert_allclose(one.worst_ratio, hover_cert.worst_ratio, rtol=1e-9)
    np.testing.assert_array_equal(one.violations, hover_cert.violations)
    np.testing.assert_allclose(one.series.e_p, hover_cert.series.e_p, rtol=1e-9)


def test_a_bound_smaller_than_the_truth_is_caught():
    shrunk = replace(TUNED, L_p=0.2 * TUNED.L_p)
    c = certify(HOVER, shrunk, runs=4, seed=3)
    assert not c.certified
    assert c.violations[:, CHECKS.index("e_p")].sum() > 0
    assert any("(4.58)" in r for r in c.reasons)
    assert c.summary().startswith("NOT CERTIFIED")
    # a decay rate claimed faster than the truth breaks (4.47)
    fast = replace(TUNED, beta=20.0 * TUNED.beta)
    c = certify(HOVER, fast, runs=2, seed=3)
    assert not c.certified and c.violations[:, CHECKS.index("V2")].sum() > 0


def test_assumption_4_34_violated_is_reported():
    fast = Circle((0.0, 0.0, 1.0), radius=0.5, period=4.0, ramp=1.0, turns=0.5)  # |p_dd| ~ 1.2 m/s^2
    rep = check_assumptions(fast, TUNED)
    assert not rep.a_max_ok and rep.a_ratio > 1.0
    c = certify(fast, TUNED, runs=2, seed=0, t_final=1.5)
    assert not c.certified and any("(4.34)" in r for r in c.reasons)


def test_corollary_3_condition_is_checked():
    # Accelerating down at 9.6 m/s^2: |g e3 + p_dd| = 0.21 <= 9.9 holds, but m p_dd3 < L_f - m g.
    drop = Polynomial([[0.5], [0.5], [1.0, 0.0, -4.8]], duration=0.5)
    rep = check_assumptions(drop, TUNED)
    assert rep.a_max_ok and not rep.well_defined_ok
    assert rep.thrust_margin == pytest.approx(0.033 * -9.6 - (TUNED.L_f - 0.033 * 9.81), rel=1e-9)
    assert check_assumptions(HOVER, TUNED).ok


class _NaNAfter:
    """A broken trajectory: the desired position is NaN after 1 s."""

    duration = 3.0

    def flat_output(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = FlatOutput.constant([0.5, 0.5, 1.0], 0.0, t.size)
        out.p[t > 1.0] = np.nan
        return out


def test_nan_anywhere_is_never_certified():
    c = certify(_NaNAfter(), TUNED, runs=2, seed=0)
    assert not c.certified
    assert np.all(c.failed)
    assert not np.all(np.isfinite(c.worst_ratio))
    doc = json.loads(json.dumps(c.to_dict(), allow_nan=False))  # NaN written as null
    assert doc["certified"] is False and doc["per_run"][0]["worst_ratio"]["e_p"] is None


def test_same_seed_same_certificate_other_seed_other_states():
    a = certify(HOVER, TUNED, runs=2, seed=11, t_final=1.0)
    b = certify(HOVER, TUNED, runs=2, seed=11, t_final=1.0)
    c = certify(HOVER, TUNED, runs=2, seed=12, t_final=1.0)
    np.testing.assert_array_equal(a.worst_ratio, b.worst_ratio)
    np.testing.assert_array_equal(a.initial.V1, b.initial.V1)
    assert not np.array_equal(a.initial.V1, c.initial.V1)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"runs": 0}, "runs"), ({"method": "euler"}, "method"), ({"chunk": 0}, "chunk"), ({"rtol": math.nan}, "rtol")],
)
def test_bad_arguments_are_refused(kwargs, field):
    args = {"runs": 2, **kwargs}
    with pytest.raises(ParameterError) as info:
        certify(HOVER, TUNED, **args)
    assert info.value.field == field


def test_progress_callback_sees_every_chunk():
    seen = []
    certify(HOVER, TUNED, runs=5, seed=0, chunk=2, t_final=0.5, on_chunk=lambda done, total: seen.append((done, total)))
    assert seen == [(2, 5), (4, 5), (5, 5)]


# --------------------------------------------------------------------------- the loop as flown (issue 11)

LOOP_EXACT = LoopParams(
    control_rate=500.0, pose_rate=500.0, latency=0.0, position_noise=0.0, attitude_noise=0.0, gyro_noise=0.0,
    rate_source="gyro", mode="offboard",
)  # fmt: skip


def test_a_fast_exact_loop_certifies_what_the_ideal_loop_does():
    ideal = certify(HOVER, TUNED, runs=3, seed=4, t_final=2.0, record_dt=0.01)
    flown = certify(
        HOVER, TUNED, runs=3, seed=4, t_final=2.0, record_dt=0.01, loop=LOOP_EXACT,
        estimator=VelocityEstimatorParams(position_noise=1e-9),
    )  # fmt: skip
    assert flown.certified, flown.reasons
    assert flown.checks == LOOP_CHECKS and flown.worst_ratio.shape == (3, len(LOOP_CHECKS))
    for check in ("e_p", "e_v", "f"):
        i, k = CHECKS.index(check), LOOP_CHECKS.index(check)
        np.testing.assert_allclose(flown.worst_ratio[:, k], ideal.worst_ratio[:, i], rtol=0.02)
    # conservatism is bound / worst observed: the inverse of the worst ratio, per check
    for check, ratio in flown.worst().items():
        assert flown.conservatism()[check] == pytest.approx(1.0 / ratio)
    assert flown.worst_observed()["e_p"] == pytest.approx(flown.worst()["e_p"] * TUNED.L_p, rel=1e-5)


def test_cert_json_records_the_loop_the_checks_and_the_conservatism():
    loop = replace(LOOP_EXACT, latency=0.004, position_noise=5e-4, attitude_noise=2e-3, gyro_noise=0.01)
    c = certify(HOVER, TUNED, runs=2, seed=1, t_final=1.0, loop=loop)
    doc = json.loads(json.dumps(c.to_dict(), allow_nan=False))
    assert doc["loop"] == to_dict(loop)
    assert list(doc["checks"]) == list(LOOP_CHECKS) and list(doc["worst_ratio"]) == list(LOOP_CHECKS)
    assert doc["checked_bounds"] == {"kind": "ideal", "L_p": TUNED.L_p, "L_v": TUNED.L_v, "L_f": TUNED.L_f}
    for check in LOOP_CHECKS:
        assert doc["conservatism"][check] == pytest.approx(1.0 / doc["worst_ratio"][check])
    assert "conservatism" in doc["summary"] and "offboard 500 Hz, 4 ms" in doc["summary"]
    # the ideal certificate records no loop
    assert certify(HOVER, TUNED, runs=1, seed=1, t_final=0.5).to_dict()["loop"] is None


def test_a_loop_certificate_does_not_depend_on_chunks():
    loop = replace(LOOP_EXACT, control_rate=100.0, pose_rate=100.0, latency=0.01, position_noise=5e-4)
    a = certify(HOVER, TUNED, runs=4, seed=2, t_final=1.0, loop=loop, chunk=4)
    b = certify(HOVER, TUNED, runs=4, seed=2, t_final=1.0, loop=loop, chunk=3)
    np.testing.assert_array_equal(a.worst_ratio, b.worst_ratio)
    np.testing.assert_array_equal(a.violations, b.violations)


@dataclass(frozen=True)
class _Bounds:
    """Any object with L_p, L_v, L_f and position_bound plugs in (LoopBoundsLike)."""

    L_p: float
    L_v: float
    L_f: float

    def position_bound(self, x, y, t):
        return np.full(np.broadcast_shapes(np.shape(x), np.shape(y), np.shape(t)), self.L_p)


def test_the_bounds_of_the_loop_plug_in_and_a_bound_too_small_is_caught():
    loop = replace(LOOP_EXACT, control_rate=100.0, pose_rate=100.0, latency=0.01)
    ok = certify(HOVER, TUNED, runs=2, seed=0, t_final=1.0, loop=loop, loop_bounds=_Bounds(0.5, 0.5, 0.05))
    assert ok.certified, ok.reasons
    assert ok.checked_bounds.kind == "loop" and ok.checked_bounds.L_p == 0.5
    small = certify(HOVER, TUNED, runs=2, seed=0, t_final=1.0, loop=loop, loop_bounds=_Bounds(0.01, 0.5, 0.05))
    assert not small.certified
    assert small.violations[:, LOOP_CHECKS.index("e_p")].sum() > 0
    assert small.violations[:, LOOP_CHECKS.index("p(t)")].sum() > 0
    assert any("||e_p|| <= L_p violated" in r for r in small.reasons)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"loop": LOOP_EXACT, "method": "rk45"}, "method"),
        ({"loop_bounds": _Bounds(0.5, 0.5, 0.05)}, "loop_bounds"),
        ({"loop": LOOP_EXACT, "loop_bounds": object()}, "loop_bounds"),
        ({"loop": LoopParams()}, "onboard_law"),
        ({"loop": "offboard"}, "loop"),
    ],
)
def test_bad_loop_arguments_are_refused(kwargs, field):
    with pytest.raises(ParameterError) as info:
        certify(HOVER, TUNED, runs=1, t_final=0.2, **kwargs)
    assert info.value.field == field


# The guarantee on the lab's trajectory, flown as a lab flies it (issue 11): the lab's loop (100 Hz,
# 20 ms, 0.5 mm + 2 mrad, gyro rates, the firmware's Lee onboard at 500 Hz) with the gains tuned
# for the lab (4.63).


@pytest.fixture(scope="module")
def lab_plan():
    scenario = load_scenario("lab")
    plan = plan_mission(scenario)
    return scenario, plan, plan.gains_file(scenario.vehicle).bounds


def test_the_tuned_gains_flown_onboard_stay_within_the_ideal_bounds_on_every_sample(lab_plan):
    scenario, plan, b = lab_plan
    loop = scenario.loop
    assert (loop.mode, loop.control_rate, loop.latency, loop.rate_source) == ("onboard", 100.0, 0.02, "gyro")
    assert (loop.position_noise, loop.attitude_noise) == (0.0005, 0.002)
    c = certify(plan.trajectory, b, runs=6, seed=0, loop=loop, onboard_law=firmware_lee_law(b), chunk=3)
    assert c.duration == pytest.approx(plan.duration) and not c.failed.any()
    # The guarantee the flown loop keeps: L_p, L_v, L_f of Theorem 4.3.1 hold at every sample of every run.
    for check in ("e_p", "e_v", "f"):
        k = LOOP_CHECKS.index(check)
        assert c.violations[:, k].sum() == 0 and np.all(c.worst_ratio[:, k] <= 1.0), check
    # ... with room: the runs use under half of L_p (measured: about 0.28, conservatism about 3.6)
    assert c.worst()["e_p"] < 0.5 and c.conservatism()["e_p"] > 2.0
    # The thesis's time-varying L(V1(0), V2(0), t) decays to zero and cannot cover the noise floor of
    # the flown loop: "p(t)" is what the loop's own bounds (bounds/loop_bounds.py) must certify, below.


def test_no_proven_loop_bound_covers_the_lab_loop_yet(lab_plan):
    """The state of issue 11, written down so that it cannot silently change: the loop's Lyapunov
    bounds (docs/loop_bounds.md) do not admit the lab's loop (100 Hz, 20 ms, onboard) for the tuned
    gains, and the refusal names what limits it. When a sharper bound lands, this test must be
    replaced by one that certifies every check of the flown loop against it."""
    from quadsafe_ros.bounds.loop_bounds import LoopNotAdmissible, loop_bounds
    from quadsafe_ros.bounds.loop_measurements import MotionLimits

    scenario, plan, b = lab_plan
    with pytest.raises(LoopNotAdmissible) as info:
        loop_bounds(b, scenario.loop, motion=MotionLimits.of_trajectory(plan.trajectory))
    assert "no single loop quantity makes the loop admissible" in str(info.value) or "loop." in str(info.value)


def test_mocap_estimated_rates_offboard_break_the_bounds_and_the_certificate_says_so(lab_plan):
    # What issue 11 measured: with rates from differenced mocap the tuned gains' delay margin is
    # about 2 ms, so at 20 ms the loop leaves L_v within seconds; the certificate must catch it.
    scenario, plan, b = lab_plan
    loop = replace(scenario.loop, mode="offboard", rate_source="mocap")
    c = certify(plan.trajectory, b, runs=2, seed=0, t_final=3.0, loop=loop)
    assert not c.certified
    assert np.all(c.violations[:, LOOP_CHECKS.index("e_v")] > 0)
    assert any("||e_v|| <= L_v violated in 2 runs" in r for r in c.reasons)
