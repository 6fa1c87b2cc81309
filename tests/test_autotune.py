"""Specification of the gain autotuning (4.63) and its closed-form objective."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import json
import math
import sys
import types

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds import BoundProblem, closed_form_bounds, uniform_bounds
from quadsafe_ros.bounds.autotune import (
    KW_LOOP_LOWER,
    METHODS,
    GainBox,
    TuningObjective,
    autotune,
    simulated_annealing,
    straightforward_objective,
)
from quadsafe_ros.bounds.delay_margin import delay_margin
from quadsafe_ros.bounds.loop_tuning import NoAdmissibleGainsError, loop_bounds_available, tune_for_loop
from quadsafe_ros.bounds.reference import bound_t_m
from quadsafe_ros.cli import main
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.files.gains_file import load_gains, save_gains
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams, TuningParams

CERT = InitialSetParams()
A_MAX = Limits().a_max
SEED_TUNING = TuningParams()  # gains in [0.001, 0.05], weights (1, 0, 0), seed 0
SEED_L_P = 0.2589  # thesis 5.1.2: the seed's tuned bound
ATTAINABLE_L_P = 0.2122  # seed-facts: "a global optimizer over the same box reaches about 0.212 m"


def _t_m_sensitivity(ref, x: float) -> float:
    """sum_i |d t_m / d ln p_i| over the inputs p of (4.57) (alpha_0, alpha_2, beta, y = V2_bar), by differences.

    Steps keep D = 2 beta - alpha_0 >= 0 (beta up, alpha_0 down: alpha_0 = min(., 2 beta) may sit on 2 beta).
    """
    h = 1e-6

    def t(y=ref.V2_bar, a0=ref.alpha_0, a2=ref.alpha_2, b=ref.beta):
        return float(bound_t_m(x, y, a0, a2, b))

    t0 = t()
    one_sided = abs(t(b=ref.beta * (1 + h)) - t0) + abs(t(a0=ref.alpha_0 * (1 - h)) - t0)
    two_sided = 0.5 * (abs(t(a2=ref.alpha_2 * (1 + h)) - t(a2=ref.alpha_2 * (1 - h))))
    two_sided += 0.5 * abs(t(y=ref.V2_bar * (1 + h)) - t(y=ref.V2_bar * (1 - h)))
    return (one_sided + two_sided) / h


@settings(max_examples=60, deadline=None)
@example(  # a corner (kappa ~ 1e10) where t_m differs by 2e-6 relative, as its inputs may: failed at rel=1e-7
    lk=(math.log(1e-3), math.log(1e-3), math.log(1e-3), math.log(0.5)),
    g=(0.4034442046907006, 0.08756202774484494),
    j=(1e-05, 0.001, 1e-05),
    r=(-0.5086223496893867, -2.4226544846289446, -2.103136776974601),
    mass=2.0,
    w=(1.0, 0.0, 0.0),
)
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
    # t_m (4.57) is one function (bound_t_m) of (alpha_0, alpha_2, beta, V2_bar) on both sides:
    # it can differ by as much as those do (rel, as asserted above), amplified by its own
    # sensitivity to them (about 1 in relative terms, much more where ln(X/Y) or D cancels),
    # with a factor 2 for the first-order estimate.
    t_tol = 2.0 * _t_m_sensitivity(ref, CERT.V1_bar) * max(rel, 1e-9) + 1e-12
    assert abs(float(cf.t_m) - ref.t_m) <= t_tol, (float(cf.t_m), ref.t_m, t_tol)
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


# ---------------------------------------------------------------------------
# Tuning for the loop as flown: (4.63) subject to a delay margin (bounds/loop_tuning.py)
# ---------------------------------------------------------------------------

GYRO_LOOP = LoopParams(mode="offboard", rate_source="gyro")  # 100 Hz, 20 ms
MOCAP_LOOP = LoopParams(mode="offboard", rate_source="mocap")


@pytest.fixture(scope="module")
def tuned_gyro():
    # the ideal objective named: these figures stay Theorem 4.3.1's once the loop's bounds exist ("auto" takes them)
    return tune_for_loop(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, GYRO_LOOP, objective="ideal")


def test_loop_tuning_keeps_the_margin_and_with_gyro_rates_it_costs_nothing(tuned, tuned_gyro):
    """Issue 11: with gyro rates a 20 ms margin costs nothing (L_p 0.2123); here 1.5 x 20 ms is asked."""
    res = tuned_gyro
    assert res.loop == GYRO_LOOP and res.margin_factor == 1.5
    assert res.delay_margin_s >= 1.5 * GYRO_LOOP.latency
    assert res.delay_margin_s == delay_margin(res.gains, CRAZYFLIE_21, GYRO_LOOP)
    assert res.bounds.L_p <= 0.2123
    assert res.bounds.L_p <= tuned.bounds.L_p * (1 + 1e-4)  # the unconstrained optimum, to 1e-4
    assert res.objective_bounds == "ideal"


def test_the_default_loop_onboard_has_the_margin_of_the_thesis_gains_for_free(tuned):
    """The hardware default (onboard Lee at 500 Hz, gyro rates): the delay only slows the position loop."""
    res = tune_for_loop(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, LoopParams(), objective="ideal")
    assert res.delay_margin_s >= 1.5 * 0.020
    assert res.bounds.L_p <= tuned.bounds.L_p * (1 + 1e-6)  # unconstrained (the widened box: as good or better)


@pytest.mark.parametrize(
    ("latency", "issue_L_p"),
    [(0.005, 0.2179), (0.010, 0.2518)],  # issue 11, mocap rates, the seed's box
)
def test_mocap_rates_reproduce_issue_11s_constrained_figures_and_the_loop_box_beats_them(latency, issue_L_p):
    loop = LoopParams(mode="offboard", rate_source="mocap", latency=latency)
    seed_box = tune_for_loop(
        CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, loop, margin_factor=1.0, box=GainBox.from_tuning(SEED_TUNING),
        objective="ideal",
    )  # fmt: skip
    assert seed_box.delay_margin_s >= latency
    assert seed_box.bounds.L_p <= issue_L_p
    assert seed_box.bounds.L_p >= ATTAINABLE_L_P  # the margin is not free with mocap rates
    assert seed_box.gains.kw == pytest.approx(0.001, rel=1e-6)  # on the seed box's lower edge, as the issue saw
    wide = tune_for_loop(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, loop, margin_factor=1.0, objective="ideal")
    assert wide.box == GainBox.for_loop(SEED_TUNING)
    assert wide.delay_margin_s >= latency
    assert wide.bounds.L_p < seed_box.bounds.L_p
    assert KW_LOOP_LOWER <= wide.gains.kw < 0.001  # the widened edge is used, and it is not the new edge


def test_loop_no_gains_admit_is_refused_naming_the_latency_and_the_largest_that_works():
    with pytest.raises(NoAdmissibleGainsError) as info:
        tune_for_loop(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, MOCAP_LOOP, box=GainBox.from_tuning(SEED_TUNING))
    err = info.value
    assert str(err).startswith("loop.latency: 0.02 s")
    assert f"loop.latency <= {err.latency_limit:.4g} s would work" in str(err)
    assert 0.0 < err.latency_limit < MOCAP_LOOP.latency
    assert err.best_margin == pytest.approx(1.5 * err.latency_limit)
    assert delay_margin(err.best_gains, CRAZYFLIE_21, MOCAP_LOOP) >= err.best_margin - 1e-6
    # ... and a latency just below the value named does work
    ok = LoopParams(mode="offboard", rate_source="mocap", latency=0.99 * err.latency_limit)
    res = tune_for_loop(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, ok, box=GainBox.from_tuning(SEED_TUNING))
    assert res.delay_margin_s >= 1.5 * ok.latency


def test_margin_factor_below_one_and_unknown_objective_are_refused():
    with pytest.raises(ParameterError) as info:
        tune_for_loop(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, GYRO_LOOP, margin_factor=0.9)
    assert info.value.field == "margin_factor"
    with pytest.raises(ParameterError) as info:
        tune_for_loop(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, GYRO_LOOP, objective="best")
    assert info.value.field == "tuning.objective"


def test_gain_box_for_the_loop_lowers_only_kws_edge_and_validates():
    seed = GainBox.from_tuning(SEED_TUNING)
    assert seed.lower == (0.001,) * 4 and seed.upper == (0.05,) * 4
    loop = GainBox.for_loop(SEED_TUNING)
    assert loop.lower == (0.001, 0.001, 0.001, KW_LOOP_LOWER) and loop.upper == seed.upper
    # a scenario box already below the floor is kept
    low = TuningParams(gain_lower=1e-5, gain_upper=0.05)
    assert GainBox.for_loop(low) == GainBox.from_tuning(low)
    assert GainBox.from_dict(loop.to_dict()) == loop
    with pytest.raises(ParameterError) as info:
        GainBox((0.001, 0.001, 0.001, 0.06), (0.05,) * 4)
    assert info.value.field == "tuning.gain_box.kw"
    # the thesis's problem over the seed box is unchanged by the box's new type
    obj = TuningObjective(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, box=seed)
    u = np.random.default_rng(1).random((50, 6))
    np.testing.assert_array_equal(obj.batch(u), TuningObjective(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING).batch(u))


class _FakeLoopBounds:
    """A stand-in for bounds/loop_bounds.py: L_p' = L_p (1 + 200 kw), refusing kR > 0.04."""

    class LoopNotAdmissible(QuadsafeError):  # noqa: N818 (the name loop_bounds.py exports)
        pass

    class MotionLimits:
        @staticmethod
        def hover():
            return "hover"

    @staticmethod
    def loop_bounds(bounds, loop, **_options):
        if bounds.gains.kR > 0.04:
            raise _FakeLoopBounds.LoopNotAdmissible("loop: kR too stiff for this loop")
        k = 1.0 + 200.0 * bounds.gains.kw
        return types.SimpleNamespace(L_p=bounds.L_p * k, L_v=bounds.L_v * k, L_f=bounds.L_f * k)


@pytest.fixture
def fake_loop_bounds(monkeypatch):
    module = types.ModuleType("quadsafe_ros.bounds.loop_bounds")
    module.__spec__ = importlib.machinery.ModuleSpec("quadsafe_ros.bounds.loop_bounds", None)
    module.loop_bounds = _FakeLoopBounds.loop_bounds
    module.LoopNotAdmissible = _FakeLoopBounds.LoopNotAdmissible
    module.MotionLimits = _FakeLoopBounds.MotionLimits
    monkeypatch.setitem(sys.modules, "quadsafe_ros.bounds.loop_bounds", module)
    return module


def test_the_objective_is_the_loops_bounds_when_they_exist(fake_loop_bounds, tuned_gyro):
    assert loop_bounds_available()
    res = tune_for_loop(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, GYRO_LOOP, objective="auto")  # the loop's
    assert res.objective_bounds == "loop"
    fake = _FakeLoopBounds.loop_bounds(res.bounds, GYRO_LOOP)
    assert res.objective == pytest.approx(fake.L_p)
    assert res.delay_margin_s >= 1.5 * GYRO_LOOP.latency and res.gains.kR <= 0.04
    # it minimised the plugged-in objective: better on it than the ideal-tuned gains, and it paid in ideal L_p
    at_ideal = _FakeLoopBounds.loop_bounds(tuned_gyro.bounds, GYRO_LOOP).L_p
    assert res.objective < at_ideal
    assert res.gains.kw < tuned_gyro.gains.kw
    assert tuned_gyro.objective_bounds == "ideal"


def test_loop_objective_without_the_module_is_refused_naming_the_field(monkeypatch):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None)
    assert not loop_bounds_available()
    with pytest.raises(ParameterError) as info:
        tune_for_loop(CRAZYFLIE_21, A_MAX, CERT, SEED_TUNING, GYRO_LOOP, objective="loop")
    assert info.value.field == "tuning.objective"


# ---------------------------------------------------------------------------
# GAINS.json and `quadsafe tune` for the loop
# ---------------------------------------------------------------------------


def test_gains_file_records_the_loop_and_the_margin(tmp_path, tuned_gyro):
    path = save_gains(tmp_path / "GAINS.json", tuned_gyro)
    doc = json.loads(path.read_text())
    assert doc["loop"] == {k: getattr(GYRO_LOOP, k) for k in doc["loop"]} and set(doc["loop"]) == set(
        GYRO_LOOP.__dataclass_fields__
    )
    assert doc["delay_margin_s"] == tuned_gyro.delay_margin_s and doc["margin_factor"] == 1.5
    assert doc["gain_box"]["kw"] == [KW_LOOP_LOWER, 0.05]
    loaded = load_gains(path, CRAZYFLIE_21)
    assert loaded.loop == GYRO_LOOP and loaded.delay_margin_s == tuned_gyro.delay_margin_s
    assert loaded.margin_factor == 1.5
    # and it saves again as it loaded
    again = json.loads(save_gains(tmp_path / "AGAIN.json", loaded).read_text())
    assert again["loop"] == doc["loop"] and again["delay_margin_s"] == doc["delay_margin_s"]


def test_gains_file_without_the_loop_keys_loads_and_its_margin_is_computed(tmp_path, tuned):
    doc = json.loads(save_gains(tmp_path / "GAINS.json", tuned).read_text())
    assert "loop" not in doc and "delay_margin_s" not in doc  # the thesis's problem records no loop
    loaded = load_gains(_write(tmp_path, doc), CRAZYFLIE_21)
    assert loaded.loop == LoopParams() and loaded.margin_factor is None
    assert loaded.delay_margin_s == delay_margin(tuned.gains, CRAZYFLIE_21, LoopParams())
    with_loop = load_gains(_write(tmp_path, doc), CRAZYFLIE_21, GYRO_LOOP)
    assert with_loop.loop == GYRO_LOOP
    assert with_loop.delay_margin_s == delay_margin(tuned.gains, CRAZYFLIE_21, GYRO_LOOP)


def test_gains_file_refused_for_a_loop_whose_latency_exceeds_the_margin(tmp_path, tuned_gyro):
    path = save_gains(tmp_path / "GAINS.json", tuned_gyro)
    slow = LoopParams(mode="offboard", rate_source="gyro", latency=0.040)  # the margin is ~0.030 s
    with pytest.raises(QuadsafeError, match=r"loop\.latency: 0\.04 s is more than the delay margin") as info:
        load_gains(path, CRAZYFLIE_21, slow)
    assert f"{tuned_gyro.delay_margin_s:.4g} s" in str(info.value) and "GAINS.json" in str(info.value)
    with pytest.raises(QuadsafeError, match=r"loop\.latency: 0\.02 s is more than the delay margin"):
        load_gains(path, CRAZYFLIE_21, MOCAP_LOOP)  # the same gains, mocap rates: 2 ms of margin
    doc = json.loads(path.read_text())
    doc["loop"]["latency"] = 0.05  # a hand-edited loop
    with pytest.raises(QuadsafeError, match=r"loop\.latency"):
        load_gains(_write(tmp_path, doc), CRAZYFLIE_21)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.__setitem__("delay_margin_s", d["delay_margin_s"] * 1.1), "delay_margin_s"),
        (lambda d: d.pop("loop"), "loop"),
        (lambda d: d["loop"].__setitem__("rate_source", "radio"), "loop.rate_source"),
        (lambda d: d.__setitem__("margin_factor", 0.5), "margin_factor"),
    ],
)
def test_gains_file_with_bad_loop_keys_names_them(tmp_path, tuned_gyro, mutate, field):
    doc = json.loads(save_gains(tmp_path / "GAINS.json", tuned_gyro).read_text())
    mutate(doc)
    with pytest.raises(QuadsafeError) as info:
        load_gains(_write(tmp_path, doc), CRAZYFLIE_21)
    msg = str(info.value)
    assert f"{field}:" in msg and "GAINS.json" in msg


def test_quadsafe_tune_prints_the_margin_and_refuses_a_loop_no_gains_admit(tmp_path, capsys):
    scenario = tmp_path / "mocap.yaml"
    body = (
        "domain: {lower: [0, 0, 0], upper: [5, 5, 5]}\nstart: [0.5, 0.5, 1.0]\n"
        "target: {lower: [4, 4, 4], upper: [5, 5, 5]}\nobstacles: []\n"
    )
    scenario.write_text(body + "loop: {mode: offboard, rate_source: gyro, latency: 0.02}\n")
    out = tmp_path / "GAINS.json"
    assert main(["tune", str(scenario), "--out", str(out)]) == 0
    line = capsys.readouterr().out.strip()
    doc = json.loads(out.read_text())
    assert f"delay margin {doc['delay_margin_s']:.4g} s >= 1.5 x loop.latency 0.02 s" in line
    assert doc["loop"]["rate_source"] == "gyro" and doc["margin_factor"] == 1.5
    scenario.write_text(body + "loop: {mode: offboard, rate_source: mocap, latency: 0.02}\n")
    never = tmp_path / "NEVER.json"
    assert main(["tune", str(scenario), "--out", str(never), "--box", "seed"]) == 2
    err = capsys.readouterr().err
    assert "loop.latency: 0.02 s" in err and "would work" in err and not never.exists()
