"""Specification of the certified initial set (4.62), its sampler (5.1.4), the arming gate (5.2) and Figure 5.7."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsafe_ros.bounds.initial_set import (
    WEBOTS_GATE,
    ArmingGate,
    certified_initial,
    classify_position_errors,
    initial_errors,
    initial_set_margins,
    nominal_initial_state,
    sample_certified_initial_states,
)
from quadsafe_ros.bounds.lyapunov import V2
from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.tracking_errors import TrackingErrors
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.geometry.so3 import log_so3
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits
from quadsafe_ros.trajectories.reference import Circle, Hover

CERT = InitialSetParams()
A_MAX = Limits().a_max
# Gains near the tuned optimum of the seed box (see test_autotune) and the seed's published ones.
TUNED = uniform_bounds(CRAZYFLIE_21, ControlGains(0.05, 0.0197, 0.0333, 0.001027), 0.5294, 0.6715, A_MAX, CERT)
SEED = uniform_bounds(CRAZYFLIE_21, ControlGains(0.05, 0.03, 0.005, 0.001), 0.5468, 0.6124, A_MAX, CERT)


# The seed's start (thesis 5.1.1), and a circle flown at constant speed from t = 0 (moving at the start).
HOVER = Hover([0.5, 0.5, 1.0], duration=10.0)
CIRCLE = Circle((0.0, 0.0, 1.0), radius=0.5, period=15.7, ramp=0.0)


def _errors(e_p, e_v=None, e_R=None, e_w=None, Psi=None) -> TrackingErrors:
    e_p = np.atleast_2d(np.asarray(e_p, dtype=float))
    z = np.zeros_like(e_p)
    return TrackingErrors(
        e_p,
        z if e_v is None else np.atleast_2d(e_v),
        z if e_R is None else np.atleast_2d(e_R),
        z if e_w is None else np.atleast_2d(e_w),
        np.zeros(e_p.shape[0]) if Psi is None else np.atleast_1d(np.asarray(Psi, dtype=float)),
    )


def test_the_three_conditions_of_4_62_each_decide():
    kp, m, kR, c1 = TUNED.gains.kp, 0.033, TUNED.gains.kR, TUNED.c1
    r_ball = math.sqrt(2 * CERT.V1_bar / kp)  # V1 with e_v = 0
    psi_max = CERT.alpha_psi * CERT.psi_bar
    energy_max = kR * (1 - CERT.alpha_psi) * CERT.psi_bar
    w_edge = math.sqrt(2 * energy_max / 2.31e-5)  # e_w along body x
    errs = _errors(
        [[0.99 * r_ball, 0, 0], [1.01 * r_ball, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]],
        e_w=[[0, 0, 0], [0, 0, 0], [0.99 * w_edge, 0, 0], [1.01 * w_edge, 0, 0], [0, 0, 0], [0, 0, 0]],
        Psi=[0, 0, 0, 0, 0.99 * psi_max, 1.01 * psi_max],
    )
    ok = certified_initial(errs, TUNED)
    assert ok.tolist() == [True, False, True, False, True, False]
    mg = initial_set_margins(errs, TUNED)
    assert mg.V1[0] == pytest.approx(0.5 * kp * (0.99 * r_ball) ** 2)
    assert mg.V1_margin[1] < 0 and mg.ew_energy_margin[3] < 0 and mg.psi_margin[5] < 0
    # the cross term c1 e_p . e_v of V1 (4.43) counts
    e = _errors([[0.05, 0, 0]], e_v=[[0.05, 0, 0]])
    assert initial_set_margins(e, TUNED).V1[0] == pytest.approx(0.5 * kp * 0.0025 + 0.5 * m * 0.0025 + c1 * 0.0025)


def test_nan_is_never_certified():
    errs = _errors([[np.nan, 0, 0], [0, 0, 0]], Psi=[0.0, np.nan])
    assert certified_initial(errs, TUNED).tolist() == [False, False]


def test_mismatched_gains_or_vehicle_are_refused():
    errs = _errors([[0, 0, 0]])
    with pytest.raises(ParameterError, match="gains"):
        certified_initial(errs, TUNED, gains=SEED.gains)
    with pytest.raises(ParameterError, match="vehicle"):
        certified_initial(errs, TUNED, vehicle=VehicleParams(mass=0.04))
    assert certified_initial(errs, TUNED, gains=TUNED.gains, vehicle=CRAZYFLIE_21).tolist() == [True]


@pytest.mark.parametrize("trajectory", [HOVER, CIRCLE], ids=["hover", "circle"])
def test_sampled_states_meet_4_62_and_lie_in_the_sampling_box(trajectory):
    sample = sample_certified_initial_states(trajectory, TUNED, 60, np.random.default_rng(1))
    s = sample.states
    assert s.n == 60 and sample.accepted >= 60 and 0 < sample.acceptance_rate < 1
    # the errors returned are the controller's errors of the returned states
    again = initial_errors(s, trajectory, TUNED)
    for k in ("e_p", "e_v", "e_R", "e_w", "Psi"):
        np.testing.assert_allclose(getattr(again, k), getattr(sample.errors, k), rtol=0, atol=1e-15)
    assert np.all(certified_initial(again, TUNED))
    # Corollary 3's step from (4.62) to V2(0) <= V2_bar (4.61)
    assert np.all(V2(again, TUNED) <= TUNED.V2_bar)
    # the sampling box of thesis 5.1.4, around the state on the trajectory
    nominal, R_d0, w_d0 = nominal_initial_state(trajectory.flat_output(np.array([0.0])), TUNED)
    assert np.all(np.abs(s.p - nominal.p) <= 0.2)
    assert np.all(np.abs(s.v - nominal.v) <= 0.05)
    assert np.all(np.abs(s.w - w_d0) <= 0.05)
    rot = log_so3(np.swapaxes(np.broadcast_to(R_d0, s.R.shape), 1, 2) @ s.R)
    assert np.all(np.abs(rot) <= 0.05 + 1e-12)


@pytest.mark.parametrize("trajectory", [HOVER, CIRCLE], ids=["hover", "circle"])
def test_nominal_state_has_zero_errors(trajectory):
    nominal, _, _ = nominal_initial_state(trajectory.flat_output(np.array([0.0])), TUNED)
    e = initial_errors(nominal, trajectory, TUNED)
    for k in ("e_p", "e_v", "e_R", "e_w"):
        assert np.max(np.abs(getattr(e, k))) < 1e-12, k
    assert abs(float(e.Psi[0])) < 1e-12


def test_sampler_is_reproducible_and_seeded():
    a = sample_certified_initial_states(HOVER, TUNED, 20, np.random.default_rng(7))
    b = sample_certified_initial_states(HOVER, TUNED, 20, np.random.default_rng(7))
    c = sample_certified_initial_states(HOVER, TUNED, 20, np.random.default_rng(8))
    np.testing.assert_array_equal(a.states.p, b.states.p)
    np.testing.assert_array_equal(a.states.R, b.states.R)
    assert not np.array_equal(a.states.p, c.states.p)


def test_sampler_gives_up_with_a_clear_error():
    with pytest.raises(QuadsafeError, match=r"meet \(4.62\)"):
        sample_certified_initial_states(HOVER, TUNED, 50, np.random.default_rng(0), max_draws=1000, batch=500)
    with pytest.raises(ParameterError, match="runs"):
        sample_certified_initial_states(HOVER, TUNED, 0, np.random.default_rng(0))


def test_figure_5_7_classification_is_the_exact_ball():
    rng = np.random.default_rng(0)
    e_p, safe = classify_position_errors(TUNED, rng, n=200_000)
    assert e_p.shape == (200_000, 3) and np.all(np.abs(e_p) <= 0.08)
    radius = math.sqrt(2 * CERT.V1_bar / TUNED.gains.kp)
    r = np.linalg.norm(e_p, axis=1)
    clear = np.abs(r - radius) > 1e-12
    np.testing.assert_array_equal(safe[clear], (r <= radius)[clear])
    expected = (4 / 3 * math.pi * radius**3) / 0.16**3  # the ball lies inside the box (radius < 0.08)
    assert safe.mean() == pytest.approx(expected, abs=4 * math.sqrt(expected / 200_000))


def test_webots_gate_defaults_and_the_certified_gate():
    assert (WEBOTS_GATE.V1_max, WEBOTS_GATE.psi_max, WEBOTS_GATE.ew_energy_max) == (1e-4, 2e-3, 3e-5)
    cert_gate = ArmingGate.from_bounds(SEED)
    assert cert_gate.psi_max == pytest.approx(0.4 * 0.005)
    assert cert_gate.ew_energy_max == pytest.approx(0.005 * 0.6 * 0.005)
    # The Webots energy threshold (3e-5) is looser than (4.62) at the seed's kR = 0.005 ...
    assert not WEBOTS_GATE.implies_certified(SEED)
    # ... but tighter at the tuned kR = 0.0333.
    assert WEBOTS_GATE.implies_certified(TUNED)
    assert cert_gate.implies_certified(SEED)
    rng = np.random.default_rng(2)
    errs = _errors(rng.uniform(-0.1, 0.1, (500, 3)), e_w=rng.uniform(-2, 2, (500, 3)), Psi=rng.uniform(0, 4e-3, 500))
    np.testing.assert_array_equal(ArmingGate.from_bounds(TUNED).check(errs, TUNED), certified_initial(errs, TUNED))
    # a gate that implies certification never passes a state (4.62) rejects
    passed = WEBOTS_GATE.check(errs, TUNED)
    assert np.all(certified_initial(errs, TUNED)[passed])


@pytest.mark.parametrize("bad", [0.0, -1e-4, float("nan"), float("inf")])
def test_gate_thresholds_must_be_positive_and_finite(bad):
    with pytest.raises(ParameterError, match="gate.psi_max"):
        ArmingGate(psi_max=bad)
