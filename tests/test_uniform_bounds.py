"""Specification of the uniform bounds (Theorem 4.3.1, Corollaries 1-3) and the Lyapunov functions."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds import bound_L, bound_t_m, theorem_421_bound, uniform_bounds
from quadsafe_ros.bounds.lyapunov import V1, V2, V, V1_from_arrays, ew_energy
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3, psi, vee
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits

CERT = InitialSetParams()  # the seed's Psi_bar = 0.005, alpha_psi = 0.4, V1_bar = 1e-4
A_MAX = Limits().a_max  # the seed's [0.1, 0.1, 9.9]
SEED_GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)  # thesis 5.1.2 (rounded)
SEED_G1, SEED_G2 = 0.5468, 0.6124

log_gain = st.floats(min_value=math.log(1e-3), max_value=math.log(0.1))
gamma = st.floats(min_value=0.02, max_value=0.98)
rotvec = st.tuples(*[st.floats(-math.pi, math.pi)] * 3)
j_eig = st.floats(min_value=1e-5, max_value=1e-4)


def _vehicle(j: tuple[float, float, float], r: tuple[float, float, float], mass: float = 0.033) -> VehicleParams:
    Q = exp_so3(np.array(r))
    J = Q @ np.diag(j) @ Q.T
    return VehicleParams(mass=mass, inertia=tuple(tuple(row) for row in 0.5 * (J + J.T)))


def _bounds_or_reject(vehicle, gains, g1, g2, cert=CERT):
    try:
        return uniform_bounds(vehicle, gains, g1, g2, A_MAX, cert)
    except ParameterError as exc:
        # Only an overflowing figure is an acceptable refusal for valid inputs.
        assert "not finite" in exc.problem, exc
        assume(False)
        raise


def test_seed_gains_give_the_seed_facts_figures():
    b = uniform_bounds(CRAZYFLIE_21, SEED_GAINS, SEED_G1, SEED_G2, A_MAX, CERT)
    lam = CRAZYFLIE_21.lambda_min_J
    # c1, c2 by thesis 4.4.1, written out independently here.
    c1 = SEED_G1 * min(math.sqrt(0.05 * 0.033), 4 * 0.033 * 0.05 * 0.03 / (0.03**2 + 4 * 0.033 * 0.05))
    c2 = SEED_G2 * min(math.sqrt(0.005 * lam), 4 * lam * 0.005 * 0.001 / (0.001**2 + 4 * lam * 0.005))
    assert b.c1 == pytest.approx(c1, rel=1e-12)
    assert b.c2 == pytest.approx(c2, rel=1e-12)
    # V2_bar (4.61) with lambda_min(J), per seed-facts.
    v2 = (0.005 + 2 * c2 * math.sqrt(0.005 * 0.4 * 0.6 / lam)) * 0.005
    assert b.V2_bar == pytest.approx(v2, rel=1e-12)
    # seed-facts: "the published (rounded) gains give L_p of about 0.333 m".
    assert b.L_p == pytest.approx(0.333, abs=1e-3)
    assert b.L_p == pytest.approx(b.norm_p * b.L_u, rel=1e-14)
    assert b.alpha_0 < 2 * b.beta  # first case of (4.57) for these gains
    assert b.t_m > 0


def test_L_u_is_the_maximum_of_L_over_a_fine_grid_at_the_seed_gains():
    b = uniform_bounds(CRAZYFLIE_21, SEED_GAINS, SEED_G1, SEED_G2, A_MAX, CERT)
    t = np.linspace(0.0, 20.0, 400_001)
    L = b.L(b.V1_bar, b.V2_bar, t)
    assert b.L_u >= L.max() * (1 - 1e-12)
    assert b.L_u == pytest.approx(L.max(), rel=1e-8)
    assert b.t_m == pytest.approx(t[np.argmax(L)], abs=2 * (t[1] - t[0]))


def test_t_m_second_case_alpha0_equals_two_beta():
    # For these gains lambda_min(M1^-1/2 W1 M1^-1/2) > 2 beta, so alpha_0 = 2 beta exactly.
    g = ControlGains(0.03592779, 0.00752526, 0.00150103, 0.01465919)
    b = uniform_bounds(CRAZYFLIE_21, g, 0.49462295, 0.62427582, A_MAX, CERT)
    assert b.alpha_0 == 2 * b.beta
    x, y = b.V1_bar, b.V2_bar
    expected = 2 * (b.alpha_2 * math.sqrt(y) - b.alpha_0 * math.sqrt(x + y)) / (b.alpha_0 * b.alpha_2 * math.sqrt(y))
    assert b.t_m == pytest.approx(max(expected, 0.0), rel=1e-12)
    t = np.linspace(0.0, 5 * b.t_m, 200_001)
    L = b.L(x, y, t)
    assert b.L_u == pytest.approx(L.max(), rel=1e-8)
    assert b.L_u >= L.max() * (1 - 1e-12)


def test_t_m_third_case_y_zero_and_clamped_first_case():
    b = uniform_bounds(CRAZYFLIE_21, SEED_GAINS, SEED_G1, SEED_G2, A_MAX, CERT)
    assert float(b.t_m_of(1e-4, 0.0)) == 0.0  # y = 0: L decreases from t = 0
    t = np.linspace(0, 10, 10001)
    assert np.all(np.diff(b.L(1e-4, 0.0, t)) <= 0)
    # A large x with a small y: the max(., 0) of the first case is active.
    assert float(b.t_m_of(1.0, 1e-12)) == 0.0
    assert np.all(np.diff(b.L(1.0, 1e-12, t)) <= 0)


@settings(max_examples=60, deadline=None)
@given(
    a0=st.floats(1e-3, 10.0),
    frac=st.floats(0.0, 1.0),
    a1=st.floats(0.0, 100.0),
    a2=st.floats(0.1, 100.0),
    x=st.floats(0.0, 1e-2),
    y=st.floats(1e-8, 1e-2),
)
def test_t_m_maximises_L_for_any_coefficients(a0, frac, a1, a2, x, y):
    """Both nontrivial cases of (4.57), including alpha_0 / 2 arbitrarily close to beta."""
    beta = a0 / 2 + frac * 5.0  # beta >= alpha_0 / 2, as alpha_0 = min(., 2 beta) guarantees
    assume(a1 * math.sqrt(y) / (2 * beta) < 100)  # keep the prefactor of (4.50) representable
    tm = float(bound_t_m(x, y, a0, a2, beta))
    horizon = max(4 * tm, 40.0 / a0)
    t = np.linspace(0.0, horizon, 100_001)
    L = bound_L(x, y, t, a0, a1, a2, beta)
    Lm = float(bound_L(x, y, tm, a0, a1, a2, beta))
    assert np.isfinite(Lm)
    assert Lm >= L.max() * (1 - 1e-9)
    # and it is attained where the grid peaks (within the grid's resolution)
    assert Lm <= L.max() * (1 + 1e-4)


def test_t_m_is_continuous_across_the_two_cases():
    x, y, a2, beta = 1e-4, 4e-5, 60.0, 3.0
    at_equal = float(bound_t_m(x, y, 2 * beta, a2, beta))
    near = float(bound_t_m(x, y, 2 * beta * (1 - 1e-7), a2, beta))
    assert near == pytest.approx(at_equal, rel=1e-5)


@settings(max_examples=40, deadline=None)
@given(
    lk=st.tuples(log_gain, log_gain, log_gain, log_gain), g1=gamma, g2=gamma, j=st.tuples(j_eig, j_eig, j_eig), r=rotvec
)
def test_matrices_are_positive_definite_for_random_valid_gains(lk, g1, g2, j, r):
    vehicle = _vehicle(j, r)
    gains = ControlGains(*(math.exp(v) for v in lk))
    b = _bounds_or_reject(vehicle, gains, g1, g2)
    for name in ("M1p", "W1p", "M21p", "M22p", "W2p"):
        mat = getattr(b, name)
        assert mat.shape == (6, 6)
        np.testing.assert_allclose(mat, mat.T, rtol=0, atol=1e-15 * np.abs(mat).max())
        assert np.linalg.eigvalsh(mat).min() > 0, name
    # (4.41), (4.42) strictly
    lam = vehicle.lambda_min_J
    assert (
        0
        < b.c1
        < min(
            math.sqrt(gains.kp * vehicle.mass),
            4 * vehicle.mass * gains.kp * gains.kv / (gains.kv**2 + 4 * vehicle.mass * gains.kp),
        )
    )
    assert 0 < b.c2 < min(math.sqrt(gains.kR * lam), 4 * lam * gains.kR * gains.kw / (gains.kw**2 + 4 * lam * gains.kR))
    assert 0 < b.alpha_0 <= 2 * b.beta
    assert b.L_p > 0 and b.L_v > 0 and b.L_f > 0


@settings(max_examples=40, deadline=None)
@given(
    lk=st.tuples(log_gain, log_gain, log_gain, log_gain),
    g1=gamma,
    g2=gamma,
    ep=st.tuples(*[st.floats(-0.5, 0.5)] * 3),
    ev=st.tuples(*[st.floats(-0.5, 0.5)] * 3),
    ew=st.tuples(*[st.floats(-3, 3)] * 3),
    rd=rotvec,
    dr=st.tuples(*[st.floats(-0.07, 0.07)] * 3),
    j=st.tuples(j_eig, j_eig, j_eig),
    r=rotvec,
)
def test_lyapunov_functions_obey_the_sandwich_bounds(lk, g1, g2, ep, ev, ew, rd, dr, j, r):
    """V1 = z1^T M'_1 z1 (4.43), and z2^T M'_21 z2 <= V2 <= z2^T M'_22 z2 (4.46) while Psi <= Psi_bar."""
    vehicle = _vehicle(j, r)
    gains = ControlGains(*(math.exp(v) for v in lk))
    b = _bounds_or_reject(vehicle, gains, g1, g2)
    R_d = exp_so3(np.array(rd))
    R = R_d @ exp_so3(np.array(dr))
    Psi = float(psi(R, R_d))
    assume(Psi <= CERT.psi_bar)
    e_R = vee(R_d.T @ R - R.T @ R_d) / 2

    class Errs:
        pass

    errs = Errs()
    errs.e_p, errs.e_v, errs.e_R, errs.e_w = (np.array([x]) for x in (ep, ev, e_R, ew))
    errs.Psi = np.array([Psi])
    z1 = np.concatenate([ep, ev])
    z2 = np.concatenate([e_R, ew])
    assert float(V1(errs, b)[0]) == pytest.approx(z1 @ b.M1p @ z1, rel=1e-10, abs=1e-18)
    v2 = float(V2(errs, b)[0])
    # Psi = (3 - tr R_d^T R) / 2 is rounded at the 1e-16 level: allow kR times that.
    scale = abs(z2 @ b.M22p @ z2) + 1e-6 * gains.kR
    assert z2 @ b.M21p @ z2 <= v2 + 1e-9 * scale
    assert v2 <= z2 @ b.M22p @ z2 + 1e-9 * scale
    assert float(V(errs, b)[0]) == pytest.approx(float(V1(errs, b)[0]) + v2, rel=1e-12, abs=1e-18)


def test_lyapunov_functions_are_batched_over_leading_axes():
    b = uniform_bounds(CRAZYFLIE_21, SEED_GAINS, SEED_G1, SEED_G2, A_MAX, CERT)
    rng = np.random.default_rng(3)
    ep, ev = rng.normal(size=(2, 7, 5, 3))
    out = V1_from_arrays(ep, ev, 0.05, 0.033, b.c1)
    assert out.shape == (7, 5)
    assert out[3, 2] == pytest.approx(V1_from_arrays(ep[3, 2], ev[3, 2], 0.05, 0.033, b.c1))
    ew = rng.normal(size=(4, 3))
    np.testing.assert_allclose(ew_energy(ew, CRAZYFLIE_21.J), 0.5 * np.sum(ew * (ew @ CRAZYFLIE_21.J), axis=1))


def test_V2_bar_bounds_V2_on_the_certified_initial_set():
    """(4.61): any e_R, e_w meeting (4.35)-(4.36) has V2 <= V2_bar."""
    b = uniform_bounds(CRAZYFLIE_21, SEED_GAINS, SEED_G1, SEED_G2, A_MAX, CERT)
    rng = np.random.default_rng(7)
    n = 20000
    # Psi = alpha_psi Psi_bar and e_w on the energy boundary, aligned with e_R: the worst case.
    ang = np.arccos(1 - CERT.alpha_psi * CERT.psi_bar)  # Psi = 1 - cos(angle)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    R = exp_so3(axis * ang)
    I = np.broadcast_to(np.eye(3), R.shape)
    e_R = vee(np.swapaxes(I, 1, 2) @ R - np.swapaxes(R, 1, 2) @ I) / 2
    energy = SEED_GAINS.kR * (1 - CERT.alpha_psi) * CERT.psi_bar
    d = rng.normal(size=(n, 3))
    d /= np.sqrt(np.einsum("ni,ij,nj->n", d, CRAZYFLIE_21.J, d))[:, None]
    e_w = d * math.sqrt(2 * energy)

    class Errs:
        pass

    errs = Errs()
    errs.e_p = errs.e_v = np.zeros((n, 3))
    errs.e_R, errs.e_w, errs.Psi = e_R, e_w, psi(R, I)
    assert V2(errs, b).max() <= b.V2_bar * (1 + 1e-12)


def test_decay_and_time_varying_bound_helpers():
    b = uniform_bounds(CRAZYFLIE_21, SEED_GAINS, SEED_G1, SEED_G2, A_MAX, CERT)
    t = np.array([0.0, 1.0, 2.0])
    np.testing.assert_allclose(b.V2_decay(2e-5, t), 2e-5 * np.exp(-2 * b.beta * t))
    # L(x, y, 0) = e^{alpha_1 sqrt(y) / (2 beta)} sqrt(x + y) (4.50) since L2(y, 0) = 0.
    x, y = 3e-5, 1e-5
    assert float(b.L(x, y, 0.0)) == pytest.approx(math.exp(b.alpha_1 * math.sqrt(y) / (2 * b.beta)) * math.sqrt(x + y))
    # L_u is monotone in x and y: a smaller initial V gives a smaller uniform bound.
    assert float(b.L_u_of(x, y)) < b.L_u


@pytest.mark.parametrize("value", [0.0, 1.0, -0.1, 1.5, float("nan"), float("inf")])
@pytest.mark.parametrize("which", ["gamma1", "gamma2"])
def test_gamma_outside_open_unit_interval_is_refused(which, value):
    kw = {"gamma1": SEED_G1, "gamma2": SEED_G2, which: value}
    with pytest.raises(ParameterError) as info:
        uniform_bounds(CRAZYFLIE_21, SEED_GAINS, kw["gamma1"], kw["gamma2"], A_MAX, CERT)
    assert info.value.field == which


@pytest.mark.parametrize(
    ("field", "value"), [("psi_bar", 0.0), ("psi_bar", 2.0), ("alpha_psi", 0.0), ("alpha_psi", 1.0), ("V1_bar", 0.0)]
)
def test_certificate_parameters_out_of_range_are_refused(field, value):
    with pytest.raises(ParameterError) as info:
        InitialSetParams(**{field: value})
    assert info.value.field == f"initial_set.{field}"
    # and a stale instance that bypassed validation is refused by the bounds too
    cert = InitialSetParams()
    object.__setattr__(cert, field, value)
    with pytest.raises(ParameterError) as info:
        uniform_bounds(CRAZYFLIE_21, SEED_GAINS, SEED_G1, SEED_G2, A_MAX, cert)
    assert info.value.field == f"initial_set.{field}"


@pytest.mark.parametrize("kp", [0.0, -0.01, float("nan")])
def test_non_positive_gain_is_refused(kp):
    with pytest.raises(ParameterError) as info:
        ControlGains(kp, 0.03, 0.005, 0.001)
    assert info.value.field == "gains.kp"
    g = replace(SEED_GAINS)
    object.__setattr__(g, "kp", kp)
    with pytest.raises(ParameterError):
        uniform_bounds(CRAZYFLIE_21, g, SEED_G1, SEED_G2, A_MAX, CERT)


@pytest.mark.parametrize("a_max", [(0.1, 0.1), (0.1, -0.1, 9.9), (0.1, float("nan"), 9.9)])
def test_bad_a_max_is_refused(a_max):
    with pytest.raises(ParameterError) as info:
        uniform_bounds(CRAZYFLIE_21, SEED_GAINS, SEED_G1, SEED_G2, a_max, CERT)
    assert info.value.field == "limits.a_max"


def test_singular_matrix_is_refused_naming_it():
    # gamma1 -> 1 makes c1 hit the bound of (4.41): W'_1 becomes singular in floating point.
    with pytest.raises(ParameterError) as info:
        uniform_bounds(CRAZYFLIE_21, SEED_GAINS, 1 - 1e-15, SEED_G2, A_MAX, CERT)
    assert "W'_1" in info.value.field
    assert "positive definite" in info.value.problem


def test_overflowing_bound_is_refused_not_returned_as_inf():
    # Very soft attitude gains with stiff position gains: e^{alpha_1 sqrt(y) / (2 beta)} overflows.
    with pytest.raises(ParameterError) as info:
        uniform_bounds(CRAZYFLIE_21, ControlGains(0.0362, 5.65, 5.26e-4, 5.54), 0.2386, 0.4959, A_MAX, CERT)
    assert "not finite" in info.value.problem


@settings(max_examples=30, deadline=None)
@given(
    lk=st.tuples(log_gain, log_gain, log_gain, log_gain),
    g1=gamma,
    g2=gamma,
    ep=st.tuples(*[st.floats(-0.1, 0.1)] * 3),
    ev=st.tuples(*[st.floats(-0.1, 0.1)] * 3),
)
def test_theorem_421_bound_bounds_the_initial_position_error(lk, g1, g2, ep, ev):
    """(4.14): sqrt(V(0) / lambda_min(M_1)) >= ||e_p(0)|| whenever V(0) is the true V(0) (V2 >= 0)."""
    gains = ControlGains(*(math.exp(v) for v in lk))
    b = _bounds_or_reject(CRAZYFLIE_21, gains, g1, g2)
    v0 = float(V1_from_arrays(np.array(ep), np.array(ev), gains.kp, 0.033, b.c1))
    old = theorem_421_bound(
        CRAZYFLIE_21, gains, b.c1, b.c2, V0=v0, B=0.033 * float(np.linalg.norm(A_MAX)), psi_bar=0.005
    )
    assert old.e_p_max >= np.linalg.norm(ep) * (1 - 1e-12)


def test_theorem_421_bound_at_the_seed_gains_reports_its_conditions():
    b = uniform_bounds(CRAZYFLIE_21, SEED_GAINS, SEED_G1, SEED_G2, A_MAX, CERT)
    old = theorem_421_bound(
        CRAZYFLIE_21,
        SEED_GAINS,
        b.c1,
        b.c2,
        V0=b.V1_bar + b.V2_bar,
        B=0.033 * float(np.linalg.norm(A_MAX)),
        psi_bar=0.005,
    )
    lam_M1 = float(np.linalg.eigvalsh(0.5 * np.array([[0.05, -b.c1], [-b.c1, 0.033]])).min())
    assert old.e_p_max == pytest.approx(math.sqrt((b.V1_bar + b.V2_bar) / lam_M1))
    assert old.alpha == pytest.approx(math.sqrt(0.005 * 1.995))
    assert old.conditions_hold == (len(old.failed) == 0)
    with pytest.raises(ParameterError):
        theorem_421_bound(CRAZYFLIE_21, SEED_GAINS, b.c1, b.c2, V0=1e-4, B=1.0, psi_bar=1.5)
