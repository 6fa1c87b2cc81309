"""Specification of the gain autotuning (4.63) and its closed-form objective."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds import BoundProblem, closed_form_bounds, uniform_bounds
from quadsafe_ros.bounds.autotune import (
    METHODS,
    TuningObjective,
    autotune,
    simulated_annealing,
    straightforward_objective,
)
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.files.gains_file import load_gains, save_gains
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits, TuningParams

CERT = InitialSetParams()
A_MAX = Limits().a_max
SEED_TUNING = TuningParams()  # gains in [0.001, 0.05], weights (1, 0, 0), seed 0
SEED_L_P = 0.2589  # thesis 5.1.2: the seed's tuned bound
ATTAINABLE_L_P = 0.2122  # seed-facts: "a global optimizer over the same box reaches about 0.212 m"


@settings(max_examples=60, deadline=None)
@given(
    lk=st.tuples(*[st.floats(math.log(1e-3), math.log(0.5))] * 4),
    g=st.tuples(st.floats(0.01, 0.99), st.floats(0.01, 0.99)),
    j=st.tuples(*[st.floats(1e-5, 1e-3)] * 3),
    r=st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    mass=st.floats(0.01, 2.0),
    w=st.tuples(st.floats(0, 1), st.floats(0, 1), st.floats(0, 1)),
)
def test_closed_form_objective_equals_the_straightforward_one(lk, g, j, r, mass, w):
    assume(sum(w) > 0.05)
    Q = exp_so3(np.array(r))
    J = Q @ np.diag(j) @ Q.T
    vehicle = VehicleParams(mass=mass, inertia=tuple(tuple(row) for row in 0.5 * (J + J.T)))
    gains = ControlGains(*(math.exp(v) for v in lk))
    try:
        ref = uniform_bounds(vehicle, gains, g[0], g[1], A_MAX, CERT)
    except ParameterError as exc:
        assert "not finite" in exc.problem
        assume(False)
        raise
    cf = closed_form_bounds(BoundProblem.from_inputs(vehicle, A_MAX, CERT), *(math.exp(v) for v in lk), g[0], g[1])
    assert bool(cf.valid[()])
    # Either computation of beta carries the rounding of an eigenvalue problem with
    # condition number kappa (lambda_max / lambda_min of the pencil (W'_2, M'_22)): that
    # sets how closely they can agree. It is 1e-12 or so in practice and 1e-8 in the
    # corners of this domain.
    lam = np.linalg.eigvals(np.linalg.solve(ref.M22p, ref.W2p)).real
    rel = max(1e-10, 1e3 * float(lam.max() / lam.min()) * np.finfo(float).eps)
    for name in ("c1", "c2", "beta", "alpha_0", "alpha_1", "alpha_2", "V2_bar"):
        assert float(getattr(cf, name)) == pytest.approx(getattr(ref, name), rel=max(rel, 1e-9)), name
    # L spans hundreds of decades over this domain: compare its logarithm (rounding of
    # alpha_1 / beta is amplified by the exponential of (4.50)).
    for name in ("L_p", "L_v", "L_f"):
        assert math.log(float(getattr(cf, name))) == pytest.approx(math.log(getattr(ref, name)), rel=rel, abs=1e-9)
    assert float(cf.t_m) == pytest.approx(ref.t_m, rel=1e-7, abs=1e-12)
    objective = straightforward_objective(vehicle, A_MAX, CERT, w)
    expected = objective([*(math.exp(v) for v in lk), g[0], g[1]])
    assert float(cf.log_objective(w)) == pytest.approx(math.log(expected), rel=rel, abs=1e-9)


def test_closed_form_is_vectorised_and_flags_invalid_candidates():
    problem = BoundProblem.from_inputs(CRAZYFLIE_21, A_MAX, CERT)
    rng = np.random.default_rng(0)
    x = rng.uniform(0.001, 0.05, (1000, 4))
    g = rng.uniform(0.05, 0.95, (1000, 2))
    x[0, 0] = -1.0  # a negative gain
    g[1, 0] = 1.0  # gamma on the open interval's end
    cf = closed_form_bounds(problem, *x.T, *g.T)
    assert cf.L_p.shape == (1000,)
    assert not cf.valid[0] and not cf.valid[1]
    assert np.all(np.isinf(cf.log_objective((1, 0, 0))[:2]))
    for i in (2, 500, 999):
        ref = uniform_bounds(CRAZYFLIE_21, ControlGains(*x[i]), g[i, 0], g[i, 1], A_MAX, CERT)
        assert cf.L_p[i] == pytest.approx(ref.L_p, rel=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_each_method_beats_the_seed_on_the_seed_scenario(method):
    res = autotune(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, method=method)
    assert res.bounds.L_p <= SEED_L_P
    assert res.method == method and res.seed == SEED_TUNING.seed
    assert res.evaluations > 0 and res.wall_time_s > 0
    for k in ("kp", "kv", "kR", "kw"):
        assert SEED_TUNING.gain_lower <= getattr(res.gains, k) <= SEED_TUNING.gain_upper
    assert 0 < res.gamma1 < 1 and 0 < res.gamma2 < 1
    # The result's bounds are the reference computation of its own gains.
    again = uniform_bounds(CRAZYFLIE_21, res.gains, res.gamma1, res.gamma2, A_MAX, CERT)
    assert again.L_p == res.bounds.L_p
    assert res.objective == pytest.approx(again.L_p)


@pytest.mark.parametrize("method", ["multistart", "dual_annealing"])
def test_global_methods_reach_the_attainable_bound(method):
    res = autotune(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, method=method)
    assert res.bounds.L_p <= ATTAINABLE_L_P


def test_tuned_gains_beat_every_point_of_a_dense_random_sample():
    res = autotune(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING)
    obj = TuningObjective(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING)
    u = np.random.default_rng(123).random((200_000, 6))
    sample_best = math.exp(float(obj.batch(u).min()))
    assert res.bounds.L_p <= sample_best


@pytest.mark.parametrize("method", METHODS)
def test_tuning_is_reproducible_for_a_seed(method):
    a = autotune(CRAZYFLIE_21, A_MAX, CERT, TuningParams(seed=5), method=method)
    b = autotune(CRAZYFLIE_21, A_MAX, CERT, TuningParams(seed=5), method=method)
    assert a.gains == b.gains and a.gamma1 == b.gamma1 and a.gamma2 == b.gamma2


def test_weights_choose_what_is_minimised():
    lp = autotune(CRAZYFLIE_21, A_MAX, CERT, TuningParams(weights=(1.0, 0.0, 0.0)))
    lf = autotune(CRAZYFLIE_21, A_MAX, CERT, TuningParams(weights=(0.0, 0.0, 1.0)))
    assert lf.bounds.L_f < lp.bounds.L_f
    assert lp.bounds.L_p < lf.bounds.L_p
    assert lf.objective == pytest.approx(lf.bounds.L_f)
    mixed = autotune(CRAZYFLIE_21, A_MAX, CERT, TuningParams(weights=(1.0, 1.0, 1.0)))
    b = mixed.bounds
    assert mixed.objective == pytest.approx(b.L_p + b.L_v + b.L_f)
    for other in (lp.bounds, lf.bounds):  # to the optimiser's precision (multistart agree_tol)
        assert mixed.objective <= (other.L_p + other.L_v + other.L_f) * (1 + 1e-5)


def test_another_vehicle_and_box_are_tuned_within_the_box():
    heavy = VehicleParams(mass=1.5, inertia=(0.03, 0.03, 0.05), name="heavy")
    tuning = TuningParams(gain_lower=0.1, gain_upper=20.0)
    res = autotune(heavy, (2.0, 2.0, 12.0), CERT, tuning)
    for k in ("kp", "kv", "kR", "kw"):
        assert 0.1 <= getattr(res.gains, k) <= 20.0
    assert math.isfinite(res.bounds.L_p)
    # the tuned bound is no worse than a mid-box choice
    mid = uniform_bounds(heavy, ControlGains(2.0, 2.0, 2.0, 2.0), 0.5, 0.5, (2.0, 2.0, 12.0), CERT)
    assert res.bounds.L_p <= mid.L_p


def test_simulated_annealing_from_the_thesis_start_never_returns_worse_than_it():
    obj = TuningObjective(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING)
    start = obj.scalar(obj.encode(np.array([0.05, 0.05, 0.05, 0.05, 0.5, 0.5])))
    u, f = simulated_annealing(obj, np.random.default_rng(0), max_iter=50)
    assert f <= start
    assert f == pytest.approx(obj.scalar(u))
    assert np.all((u >= 0) & (u <= 1))


def test_unknown_method_is_refused():
    with pytest.raises(ParameterError) as info:
        autotune(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, method="gradient_descent")
    assert info.value.field == "tuning.method"


def test_encode_decode_round_trip_and_box():
    obj = TuningObjective(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING)
    u = np.random.default_rng(1).random((100, 6))
    x = obj.decode(u)
    assert np.all((x[:, :4] >= 0.001 - 1e-15) & (x[:, :4] <= 0.05 + 1e-15))
    assert np.all((x[:, 4:] > 0) & (x[:, 4:] < 1))
    np.testing.assert_allclose(obj.encode(x), u, atol=1e-12)


# ---------------------------------------------------------------------------
# GAINS.json
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tuned():
    return autotune(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING)


def test_gains_file_round_trip(tmp_path, tuned):
    path = save_gains(tmp_path / "GAINS.json", tuned)
    doc = json.loads(path.read_text())
    for key in ("c1", "c2", "V1_bar", "V2_bar", "L_p", "L_v", "L_f", "L_u", "beta", "alpha_0", "alpha_1", "alpha_2"):
        assert doc[key] == getattr(tuned.bounds, key)
    assert doc["method"] == "multistart" and doc["seed"] == 0 and doc["wall_time_s"] > 0
    assert doc["vehicle"]["mass"] == 0.033 and doc["a_max"] == list(A_MAX)
    loaded = load_gains(path, CRAZYFLIE_21)
    assert loaded.gains == tuned.gains
    assert loaded.bounds.L_p == tuned.bounds.L_p
    assert loaded.bounds.gamma1 == tuned.gamma1 and loaded.method == tuned.method
    # without a vehicle the file's own is used
    assert load_gains(path).vehicle.mass == 0.033


def _write(tmp_path, doc, text=None):
    p = tmp_path / "GAINS.json"
    p.write_text(text if text is not None else json.dumps(doc))
    return p


def test_gains_file_for_another_vehicle_is_refused(tmp_path, tuned):
    path = save_gains(tmp_path / "GAINS.json", tuned)
    with pytest.raises(QuadsafeError, match=r"vehicle\.mass"):
        load_gains(path, VehicleParams(mass=0.036))
    with pytest.raises(QuadsafeError, match=r"vehicle\.inertia"):
        load_gains(path, VehicleParams(inertia=(2.31e-5, 2.31e-5, 5e-5)))


def test_gains_file_with_edited_gain_or_bound_is_refused(tmp_path, tuned):
    doc = json.loads(save_gains(tmp_path / "GAINS.json", tuned).read_text())
    edited = json.loads(json.dumps(doc))
    edited["gains"]["kv"] *= 1.01  # the stored L_p no longer belongs to these gains
    with pytest.raises(QuadsafeError, match="L_p|c1"):
        load_gains(_write(tmp_path, edited), CRAZYFLIE_21)
    edited = json.loads(json.dumps(doc))
    edited["L_p"] = 0.1  # a bound claimed smaller than the gains give
    with pytest.raises(QuadsafeError, match="L_p"):
        load_gains(_write(tmp_path, edited), CRAZYFLIE_21)


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity"])
def test_gains_file_with_non_finite_number_is_refused(tmp_path, tuned, token):
    text = save_gains(tmp_path / "GAINS.json", tuned).read_text()
    key = f'"L_v": {tuned.bounds.L_v!r}'
    assert key in text
    with pytest.raises(QuadsafeError, match="non-finite|not finite"):
        load_gains(_write(tmp_path, None, text.replace(key, f'"L_v": {token}')), CRAZYFLIE_21)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.pop("gamma1"), "gamma1"),
        (lambda d: d.__setitem__("gamma2", 1.0), "gamma2"),
        (lambda d: d["gains"].__setitem__("kp", -1.0), "gains.kp"),
        (lambda d: d.__setitem__("version", 99), "version"),
        (lambda d: d.__setitem__("a_max", [1.0, 2.0]), "a_max"),
        (lambda d: d["initial_set"].__setitem__("psi_bar", 3.0), "initial_set.psi_bar"),
    ],
)
def test_gains_file_with_bad_field_names_it(tmp_path, tuned, mutate, field):
    doc = json.loads(save_gains(tmp_path / "GAINS.json", tuned).read_text())
    mutate(doc)
    with pytest.raises(ParameterError) as info:
        load_gains(_write(tmp_path, doc), CRAZYFLIE_21)
    assert info.value.field.endswith(field)
    assert "GAINS.json" in str(info.value)


def test_gains_file_not_json_or_missing_is_refused(tmp_path):
    with pytest.raises(QuadsafeError, match="JSON"):
        load_gains(_write(tmp_path, None, "{not json"))
    with pytest.raises(QuadsafeError, match="cannot read"):
        load_gains(tmp_path / "absent.json")


def test_gains_file_written_with_the_former_key_certificate_still_loads(tmp_path, tuned):
    doc = json.loads(save_gains(tmp_path / "GAINS.json", tuned).read_text())
    doc["certificate"] = doc.pop("initial_set")
    loaded = load_gains(_write(tmp_path, doc), CRAZYFLIE_21)
    assert loaded.bounds.initial_set == tuned.bounds.initial_set
    assert loaded.bounds.L_p == tuned.bounds.L_p
