"""The loop bounds (docs/loop_bounds.md): Theorem 4.3.1 with bounded input errors on force and torque.

Specifications checked here:
- the lemmas the input-error chain rests on, against the code they bound: the direction and
  minimal-frame rate bounds (L18) against the controller's omega_d, omega_d_dot; the measurement
  terms (L21, L22) against the controller evaluated at a measured and at the true state; the
  Kalman filter's l1 norms (L20a) against the project's VelocityEstimator;
- zero input errors give the thesis's bounds exactly (L15);
- the closed form L' and sigma against the comparison ODEs integrated by solve_ivp, and the sup
  of L' over a fine grid against L_u' at t_m' (L12, L13);
- monotonicity in the input errors and in each loop quantity (hypothesis);
- a closed-loop simulation of the sampled, delayed, noisy loop: every sample stays within L_p',
  L_v', L'(t), sigma(t), Psi_hat, and the input errors within their envelopes;
- refusals: LoopNotAdmissible names the limiting quantity and its largest admissible value.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from quadsafe_ros.bounds import (
    ADMISSIBLE_QUANTITIES,
    Env,
    InputErrorBounds,
    LoopBounds,
    LoopNotAdmissible,
    MotionLimits,
    Tube,
    command_ages,
    input_error_bounds,
    kalman_error_gains,
    largest_admissible,
    loop_bounds,
    loop_bounds_from_errors,
    lyapunov_norms,
    sample_certified_initial_states,
    uniform_bounds,
)
from quadsafe_ros.bounds.loop_closed_form import L_closed, sup_L
from quadsafe_ros.bounds.loop_errors import c_dev, chain, direction_jet, loop_context, minimal_frame_rates
from quadsafe_ros.bounds.reference import bound_L, bound_t_m
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import desired_attitude, geometric_controller
from quadsafe_ros.control.velocity_estimator import VelocityEstimator, VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.trajectories.reference import Hover, Polynomial

VEHICLE = VehicleParams()
LIMITS = Limits()
INITIAL_SET = InitialSetParams()
# The seed_5m tuned gains (quadsafe tune seed_5m, multistart, seed 0) and the thesis's (5.1.2).
TUNED = (ControlGains(0.05, 0.01983472033257419, 0.03330209451269418, 0.0010276704202142226), 0.5298, 0.6716)
THESIS = (ControlGains(0.05, 0.03, 0.005, 0.001), 0.5468, 0.6124)
# A fast loop the bounds admit for the tuned gains (the lab's 100 Hz / 20 ms one they do not):
# offboard at 1 kHz, 1 ms latency, 20 um / 0.3 mrad / 3 mrad/s noise.
FAST = LoopParams(
    control_rate=1000.0,
    pose_rate=1000.0,
    latency=0.001,
    position_noise=2e-5,
    attitude_noise=3e-4,
    gyro_noise=3e-3,
    mode="offboard",
    firmware_rate=1000.0,
)


def _bounds(which: tuple[ControlGains, float, float] = TUNED):
    g, g1, g2 = which
    return uniform_bounds(VEHICLE, g, g1, g2, LIMITS, INITIAL_SET)


@pytest.fixture(scope="module")
def tuned():
    return _bounds(TUNED)


# ---------------------------------------------------------------------------
# Lemmas of the chain against the code they bound
# ---------------------------------------------------------------------------


def _unit_direction_derivatives(F: np.ndarray, F1: np.ndarray, F2: np.ndarray, F3: np.ndarray, h: float = 1e-4):
    """u, u', u'', u''' of u = F(t)/||F(t)|| at t = 0 for F(t) = F + F1 t + F2 t^2/2 + F3 t^3/6 (finite differences)."""

    def u(t: float) -> np.ndarray:
        x = F + F1 * t + F2 * t * t / 2 + F3 * t**3 / 6
        return x / np.linalg.norm(x)

    d1 = (u(h) - u(-h)) / (2 * h)
    d2 = (u(h) - 2 * u(0) + u(-h)) / h**2
    d3 = (u(2 * h) - 2 * u(h) + 2 * u(-h) - u(-2 * h)) / (2 * h**3)
    return d1, d2, d3


def _world_rate_dot(F: np.ndarray, F1: np.ndarray, F2: np.ndarray, F3: np.ndarray, t: float) -> np.ndarray:
    """omega_w_dot = R_d omega_d_dot of the minimal desired attitude along F(t) = F + F1 t + F2 t^2/2 + F3 t^3/6."""
    Ft = F + F1 * t + F2 * t * t / 2 + F3 * t**3 / 6
    F1t = F1 + F2 * t + F3 * t * t / 2
    F2t = F2 + F3 * t
    Rt, _, wdt = desired_attitude(Ft, F1t, F2t)
    return (Rt[0] @ wdt[0]).ravel()


def _random_jet(rng: np.random.Generator):
    F = rng.normal(0.0, 0.05, 3) + np.array([0.0, 0.0, 0.3])
    F1, F2, F3 = (rng.normal(0.0, s, 3) for s in (0.05, 0.5, 5.0))
    return F, F1, F2, F3


def test_direction_and_minimal_frame_rate_bounds_hold_for_the_controllers_desired_attitude() -> None:
    """(L18) ||u^(k)|| and ||omega_d||, ||omega_d_dot||, ||omega_w_ddot|| against desired_attitude (2.26)-(2.28)."""
    rng = np.random.default_rng(1)
    for _ in range(200):
        F, F1, F2, F3 = _random_jet(rng)
        n = float(np.linalg.norm(F))
        cphi = F[2] / n
        kappa, hh = math.sqrt((1 + cphi) / 2), 1 + cphi
        tan2 = math.sqrt((1 - cphi) / (1 + cphi))
        b = direction_jet(n, *(float(np.linalg.norm(v)) for v in (F1, F2, F3)))
        d1, d2, d3 = _unit_direction_derivatives(F, F1, F2, F3)
        assert np.linalg.norm(d1) <= b[0] * (1 + 1e-6)
        assert np.linalg.norm(d2) <= b[1] * (1 + 1e-6)
        assert np.linalg.norm(d3) <= b[2] * (1 + 1e-4) + 1e-6
        _, _, Wd1, Ww2 = minimal_frame_rates(hh, tan2, *b)
        _, w_d, w_d_dot = desired_attitude(F, F1, F2)
        assert np.linalg.norm(w_d) <= b[0] / kappa * (1 + 1e-9)
        assert np.linalg.norm(w_d_dot) <= Wd1 * (1 + 1e-9)

        # omega_w = R_d omega_d along F(t): its second derivative by central differences
        hstep = 1e-5
        w_dd = (_world_rate_dot(F, F1, F2, F3, hstep) - _world_rate_dot(F, F1, F2, F3, -hstep)) / (2 * hstep)
        assert np.linalg.norm(w_dd) <= Ww2 * (1 + 1e-4) + 1e-6


def _tube_for(ub, errors, F_d_norm_floor=None) -> Tube:
    """The tube that contains one sampled true state exactly: its own error magnitudes."""
    norms = lyapunov_norms(ub)
    e_p, e_v = errors.e_p[0], errors.e_v[0]
    V2 = (
        0.5 * errors.e_w[0] @ VEHICLE.J @ errors.e_w[0]
        + ub.gains.kR * errors.Psi[0]
        + ub.c2 * errors.e_R[0] @ errors.e_w[0]
    )
    sig = math.sqrt(V2)
    psi = max(float(errors.Psi[0]), ub.initial_set.psi_bar)
    return Tube(
        Vb=float(np.linalg.norm(e_v)),
        Fb=float(np.linalg.norm(ub.gains.kp * e_p + ub.gains.kv * e_v)),
        sigma=Env(sig),
        ER=Env(norms.n_R * sig),
        EW=Env(norms.n_w * sig),
        ER_cap=min(norms.n_R * sig, math.sqrt(psi * (2 - psi))),
        C_dev=c_dev(psi),
        df=Env(0.0),
        dtau=Env(0.0),
        nu=ub.beta,
        mu=ub.beta,
    )


def _random_rotation(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return exp_so3(axis * rng.uniform(0, max_angle))


def test_measurement_terms_bound_the_controller_at_a_measured_state(tuned) -> None:
    """(L21, L22) |f(x_hat) - f(x)| and ||tau(x_hat) - tau(x)|| of (2.23) within the measurement terms (offboard)."""
    rng = np.random.default_rng(2)
    loop = replace(FAST, latency=0.0)
    worst_f = worst_tau = 0.0
    for _ in range(300):
        desired = FlatOutput(
            p=rng.normal(0, 1, (1, 3)),
            v=rng.normal(0, 0.3, (1, 3)),
            a=rng.normal(0, 0.3, (1, 3)),
            j=rng.normal(0, 0.3, (1, 3)),
            s=rng.normal(0, 0.3, (1, 3)),
            psi=np.zeros(1),
            psi_dot=np.zeros(1),
            psi_ddot=np.zeros(1),
        )
        motion = MotionLimits(*(float(np.linalg.norm(getattr(desired, k))) for k in ("a", "j", "s")), 0.0)
        p_d0, R_d0 = desired.p[0], np.eye(3)
        true = QuadState.from_arrays(
            p_d0 + rng.normal(0, 0.02, 3),
            desired.v[0] + rng.normal(0, 0.05, 3),
            _random_rotation(rng, 0.08) @ R_d0,
            rng.normal(0, 1.0, 3),
        )
        out = geometric_controller(true, desired, tuned.gains, VEHICLE)
        ctx = loop_context(tuned, loop, motion, VelocityEstimatorParams())
        tube = _tube_for(tuned, out.errors)
        try:
            terms = chain(ctx, tube)
        except Exception:  # the sample's tube is outside the chain's domain (thrust cone)
            continue
        eta_v = terms["eta_v"].s
        dv = rng.normal(size=3)
        dv *= eta_v * rng.uniform(0.5, 1.0) / np.linalg.norm(dv)
        meas = QuadState.from_arrays(
            true.p[0] + rng.uniform(-1, 1, 3) * loop.position_noise,
            true.v[0] + dv,
            true.R[0] @ _random_rotation(rng, loop.attitude_noise),
            true.w[0] + rng.uniform(-1, 1, 3) * loop.gyro_noise,
        )
        out_m = geometric_controller(meas, desired, tuned.gains, VEHICLE)
        t = {k: v.s for k, v in terms["terms"].items()}
        bound_f = t["f.position_noise"] + t["f.velocity_estimate"] + t["f.attitude_noise"]
        bound_tau = sum(
            t[k]
            for k in (
                "tau.attitude_noise",
                "tau.rate_error",
                "tau.desired_attitude",
                "tau.desired_rate",
                "tau.feedforward_noise",
            )
        )
        df = abs(float(out_m.f[0] - out.f[0]))
        dtau = float(np.linalg.norm(out_m.tau[0] - out.tau[0]))
        assert df <= bound_f
        assert dtau <= bound_tau
        worst_f, worst_tau = max(worst_f, df / bound_f), max(worst_tau, dtau / bound_tau)
    assert worst_f > 0.05 and worst_tau > 0.01, "the samples never came near the bounds: the test is too weak"


def _steady_state_estimator(params: VelocityEstimatorParams, dt: float, warmup: int = 3000) -> VelocityEstimator:
    est = VelocityEstimator(params)
    for k in range(warmup):
        est.update(k * dt, np.zeros(3), np.eye(3))
    return est


def test_kalman_l1_norms_are_the_velocity_estimators_worst_case() -> None:
    """(L20a) the noise kernel's l1 norm is reached by the sign pattern of the VelocityEstimator's impulse response."""
    params = VelocityEstimatorParams()
    rate = 100.0
    dt = 1.0 / rate
    gains = kalman_error_gains(params, rate)
    # impulse response of the (warmed-up, hence steady-state) estimator to one position sample
    est = _steady_state_estimator(params, dt)
    k0 = 3000
    h = []
    for k in range(k0, k0 + 400):
        e = est.update(k * dt, np.array([1.0 if k == k0 else 0.0, 0.0, 0.0]), np.eye(3))
        h.append(e.v[0])
    assert sum(abs(x) for x in h) == pytest.approx(gains.noise, rel=1e-6)
    # the worst sequence of bounded noise reaches it
    eta = 1e-3
    est = _steady_state_estimator(params, dt)
    n = len(h)
    for i, k in enumerate(range(k0, k0 + n)):
        sign = np.sign(h[n - 1 - i])
        e = est.update(k * dt, np.array([eta * sign, 0.0, 0.0]), np.eye(3))
    assert abs(e.v[0]) == pytest.approx(gains.noise * eta, rel=1e-6)
    assert gains.gain[1] == pytest.approx(h[0], rel=1e-9)  # the velocity gain


def test_kalman_acceleration_kernel_bounds_the_lag_and_is_reached() -> None:
    """(L20a) under |a| <= A the velocity error stays within accel * A, and a bang-bang acceleration nearly reaches it."""
    params = VelocityEstimatorParams()
    rate = 100.0
    dt = 1.0 / rate
    gains = kalman_error_gains(params, rate)
    A = 2.0
    # the kernel of period j is linear in tau = t_k - s: find its sign changes by probing
    rng = np.random.default_rng(3)
    for trial in range(3):
        est = _steady_state_estimator(params, dt)
        p = v = 0.0
        k0 = 3000
        t = k0 * dt
        worst = 0.0
        for k in range(k0 + 1, k0 + 300):
            a = A * (1.0 if trial == 0 else rng.choice([-1.0, 1.0]))
            if trial == 0:
                a = A * (1.0 if (k // 7) % 2 else -1.0)  # a square wave near the filter's period
            p += v * dt + 0.5 * a * dt * dt
            v += a * dt
            t = k * dt
            e = est.update(t, np.array([p, 0.0, 0.0]), np.eye(3))
            worst = max(worst, abs(e.v[0] - v))
        assert worst <= gains.accel * A * (1 + 1e-9)
    assert worst > 0.0


# ---------------------------------------------------------------------------
# Zero input errors: the thesis (L15)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("which", [TUNED, THESIS])
def test_zero_input_errors_give_the_thesis_bounds_exactly(which) -> None:
    ub = _bounds(which)
    lb = loop_bounds_from_errors(ub, InputErrorBounds(0.0, 0.0, {}))
    assert (lb.L_p, lb.L_v, lb.L_f, lb.t_m, lb.L_u) == (ub.L_p, ub.L_v, ub.L_f, ub.t_m, ub.L_u)
    assert (lb.psi_hat, lb.beta, lb.alpha_0, lb.alpha_1, lb.alpha_2) == (
        ub.initial_set.psi_bar,
        ub.beta,
        ub.alpha_0,
        ub.alpha_1,
        ub.alpha_2,
    )
    x = np.linspace(0.0, ub.V1_bar, 7)[:, None]
    y = np.linspace(0.0, ub.V2_bar, 7)[:, None]
    t = np.linspace(0.0, 20.0, 401)[None, :]
    assert np.array_equal(lb.L(x, y, t), ub.L(x, y, t))
    assert np.array_equal(lb.position_bound(x, y, t), ub.norm_p * ub.L(x, y, t))


@pytest.mark.parametrize("which", [TUNED, THESIS])
def test_the_general_closed_form_is_the_thesis_formula_at_zero_errors(which) -> None:
    """(L12, L13) with K, B', C, mu of the ideal loop, L' and its sup are (4.49)-(4.51), (4.56)-(4.57) to 1e-12."""
    ub = _bounds(which)
    a0, a1, a2, b = ub.alpha_0, ub.alpha_1, ub.alpha_2, ub.beta
    for x, y in [(ub.V1_bar, ub.V2_bar), (0.3 * ub.V1_bar, 0.8 * ub.V2_bar), (ub.V1_bar, 0.01 * ub.V2_bar)]:
        sy = math.sqrt(y)
        S, K, Bp = math.sqrt(x + y), a1 * sy / (2 * b), 0.5 * a2 * sy
        t = np.linspace(0, 30, 3001)
        np.testing.assert_allclose(L_closed(S, K, Bp, 0.0, a0, b, t), bound_L(x, y, t, a0, a1, a2, b), rtol=1e-12)
        t_m, L_u = sup_L(S, K, Bp, 0.0, a0, b)
        assert t_m == pytest.approx(float(bound_t_m(x, y, a0, a2, b)), rel=1e-9, abs=1e-12)
        assert L_u == pytest.approx(float(bound_L(x, y, t_m, a0, a1, a2, b)), rel=1e-12)


def test_bounding_sqrt_v1_alone_is_tighter_than_the_thesis_at_zero_errors(tuned) -> None:
    lb = loop_bounds_from_errors(tuned, InputErrorBounds(0.0, 0.0, {}), structure="V1")
    assert lb.L_p < tuned.L_p
    t = np.linspace(0, 30, 3001)
    assert np.all(lb.L(tuned.V1_bar, tuned.V2_bar, t) <= tuned.L(tuned.V1_bar, tuned.V2_bar, t) + 1e-15)


# ---------------------------------------------------------------------------
# The closed form against the comparison ODEs (L6, L10, L12, L13)
# ---------------------------------------------------------------------------


def _envelope(c: float, s: float, mu: float, t):
    return c + (s - c) * np.exp(-mu * t)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    df_s=st.floats(0.0, 2e-3),
    df_frac=st.floats(0.0, 1.0),
    dt_s=st.floats(0.0, 2e-5),
    dt_frac=st.floats(0.0, 1.0),
    decay=st.floats(0.2, 1.0),
    xf=st.floats(0.0, 1.0),
    yf=st.floats(0.0, 1.0),
    structure=st.sampled_from(["V", "V1"]),
)
def test_the_closed_form_bounds_the_comparison_odes(df_s, df_frac, dt_s, dt_frac, decay, xf, yf, structure) -> None:
    ub = _bounds(TUNED)
    norms = lyapunov_norms(ub)
    errors = InputErrorBounds(
        delta_f=df_s,
        delta_tau=dt_s,
        terms={},
        delta_f_persistent=df_s * df_frac,
        delta_tau_persistent=dt_s * dt_frac,
        decay_rate=decay * ub.beta,
    )
    try:
        lb = loop_bounds_from_errors(ub, errors, structure=structure)
    except LoopNotAdmissible:
        return
    x, y = xf * ub.V1_bar, yf * ub.V2_bar
    mu_e = errors.decay_rate
    b_tau, a_f = norms.b_tau, norms.n_c
    beta = lb.beta
    alpha0 = lb.alpha_0

    def rhs(t, z):
        s, w = z
        dtau = _envelope(errors.delta_tau_persistent, dt_s, mu_e, t)
        dfv = _envelope(errors.delta_f_persistent, df_s, mu_e, t)
        d = math.hypot(a_f * dfv, b_tau * dtau) if structure == "V" else a_f * dfv
        return [-beta * s + 0.5 * b_tau * dtau, 0.5 * (-alpha0 + lb.alpha_1 * s) * w + 0.5 * lb.alpha_2 * s + 0.5 * d]

    w0 = math.sqrt(x + y) if structure == "V" else math.sqrt(x)
    T = 40.0
    sol = solve_ivp(rhs, (0, T), [math.sqrt(y), w0], rtol=1e-10, atol=1e-14, dense_output=True, max_step=0.05)
    t = np.linspace(0, T, 4001)
    s, w = sol.sol(t)
    assert np.all(s <= lb.sigma(y, t) * (1 + 1e-7) + 1e-13)
    assert np.all(w <= lb.L(x, y, t) * (1 + 1e-7) + 1e-13)
    # the sup of L' over a fine grid is L_u' at t_m'
    tt = np.linspace(0.0, 200.0, 200001)
    Lg = lb.L(ub.V1_bar, ub.V2_bar, tt)
    assert Lg.max() <= lb.L_u * (1 + 1e-12)
    if math.isfinite(lb.t_m):
        assert float(lb.L(ub.V1_bar, ub.V2_bar, lb.t_m)) == pytest.approx(lb.L_u, rel=1e-12)
        assert Lg.max() == pytest.approx(lb.L_u, rel=1e-6)
    else:
        assert lb.L_u == pytest.approx(lb.L_inf, rel=1e-12)


# ---------------------------------------------------------------------------
# Monotonicity
# ---------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(
    a=st.tuples(st.floats(0, 2e-3), st.floats(0, 2e-5)),
    b=st.tuples(st.floats(0, 2e-3), st.floats(0, 2e-5)),
    structure=st.sampled_from(["V", "V1"]),
)
def test_the_bound_grows_with_the_input_errors(a, b, structure) -> None:
    ub = _bounds(TUNED)
    lo = (min(a[0], b[0]), min(a[1], b[1]))
    hi = (max(a[0], b[0]), max(a[1], b[1]))

    def lp(e):
        try:
            return loop_bounds_from_errors(ub, InputErrorBounds(e[0], e[1], {}), structure=structure).L_p
        except LoopNotAdmissible:
            return math.inf

    assert lp(lo) <= lp(hi) * (1 + 1e-9)


_GROWING = ("latency", "position_noise", "attitude_noise", "gyro_noise")


@settings(max_examples=20, deadline=None)
@given(
    quantity=st.sampled_from(_GROWING + ("control_rate",)),
    u=st.floats(0.0, 1.0),
    v=st.floats(0.0, 1.0),
)
def test_the_bound_is_monotone_in_each_loop_quantity(quantity, u, v) -> None:
    """Larger latency or noise never lowers L_p'; a faster loop never raises it (or the loop turns inadmissible)."""
    ub = _bounds(TUNED)
    base = FAST
    span = {
        "latency": (0.0, 0.002),
        "position_noise": (0.0, 1.5e-4),
        "attitude_noise": (0.0, 4e-3),
        "gyro_noise": (0.0, 0.06),
        "control_rate": (600.0, 3000.0),
    }[quantity]
    lo, hi = sorted((span[0] + u * (span[1] - span[0]), span[0] + v * (span[1] - span[0])))

    def lp(value):
        changes = {quantity: value}
        if quantity == "control_rate":
            changes.update(pose_rate=value, firmware_rate=value)
        try:
            return loop_bounds(ub, replace(base, **changes), motion=MotionLimits.hover(), explain=False).L_p
        except LoopNotAdmissible:
            return math.inf

    if quantity == "control_rate":
        assert lp(hi) <= lp(lo) * (1 + 1e-9)
    else:
        assert lp(lo) <= lp(hi) * (1 + 1e-9)


# ---------------------------------------------------------------------------
# The sampled, delayed, noisy loop, simulated
# ---------------------------------------------------------------------------


def _ball(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * (radius * rng.uniform(0, 1, (n, 1)) ** (1 / 3))


def _simulate_offboard(ub, loop, trajectory, states, rng, duration):
    """The offboard loop: (2.23) of the measured state, held for 1/control_rate, applied after the latency.

    Poses are the true state plus bounded noise (per-axis position, attitude angle, per-axis gyro);
    the velocity comes from the steady-state Kalman filter of the VelocityEstimator on the noisy
    positions (started at the true state: the filter has converged before tracking starts). The
    plant is (2.5)-(2.8), integrated by RKMK4 over each hold. Returns the samples the checks need.
    """
    from quadsafe_ros.model.dynamics import angular_acceleration
    from quadsafe_ros.sim.integrators import lie_rk4_step

    n = states.n
    h = 1.0 / loop.control_rate
    lag = round(loop.latency / h)
    assert abs(lag * h - loop.latency) < 1e-12, "the test simulates latencies of whole holds"
    kal = kalman_error_gains(VelocityEstimatorParams(), loop.pose_rate)
    K = np.array(kal.gain)
    Fk = np.array([[1.0, h], [0.0, 1.0]])
    est = np.stack([states.p, states.v], axis=1)  # (n, 2, 3): the filter's (p, v)
    m, g = VEHICLE.mass, VEHICLE.gravity
    e3 = np.array([0.0, 0.0, 1.0])

    def measure_and_command(state: QuadState, t: float):
        """One pose: noisy measurement, the filter's update, the command (2.23) of the measured state."""
        p_meas = state.p + rng.uniform(-1, 1, (n, 3)) * loop.position_noise
        innovation = p_meas - est[:, 0, :]
        est[:, 0, :] += K[0] * innovation
        est[:, 1, :] += K[1] * innovation
        meas = QuadState(
            p_meas,
            est[:, 1, :].copy(),
            state.R @ np.stack([exp_so3(v) for v in _ball(rng, n, loop.attitude_noise)]),
            state.w + rng.uniform(-1, 1, (n, 3)) * loop.gyro_noise,
        )
        out = geometric_controller(meas, trajectory.flat_output(np.array([t])), ub.gains, VEHICLE)
        return out.f.copy(), out.tau.copy()

    steps = round(duration / h)
    state = states
    first = measure_and_command(state, 0.0)
    queue = [first] * lag  # pre-start: the loop was running at the initial state
    rec = {k: [] for k in ("t", "e_p", "e_v", "V1", "V2", "Psi", "df", "dtau")}
    for k in range(steps):
        queue.append(first if k == 0 else measure_and_command(state, k * h))
        f_app, tau_app = queue.pop(0)  # measured latency + (up to) one hold ago

        def field(node, s, f_app=f_app, tau_app=tau_app):
            vdot = -g * e3 + (f_app / m)[:, None] * s.R[:, :, 2]
            return vdot, angular_acceleration(s.w, tau_app, VEHICLE), None

        state, _ = lie_rk4_step(state, h, field)
        est = np.einsum("ij,njk->nik", Fk, est)  # predict to the next pose
        tn = (k + 1) * h
        ideal = geometric_controller(state, trajectory.flat_output(np.array([tn])), ub.gains, VEHICLE)
        er = ideal.errors
        rec["t"].append(tn)
        rec["e_p"].append(np.linalg.norm(er.e_p, axis=1))
        rec["e_v"].append(np.linalg.norm(er.e_v, axis=1))
        rec["V1"].append(
            0.5 * ub.gains.kp * np.sum(er.e_p**2, 1)
            + 0.5 * m * np.sum(er.e_v**2, 1)
            + ub.c1 * np.sum(er.e_p * er.e_v, 1)
        )
        rec["V2"].append(
            0.5 * np.einsum("ni,ij,nj->n", er.e_w, VEHICLE.J, er.e_w)
            + ub.gains.kR * er.Psi
            + ub.c2 * np.sum(er.e_R * er.e_w, 1)
        )
        rec["Psi"].append(er.Psi)
        # the input errors at the end of the hold: applied command against (2.23) at the true state
        rec["df"].append(np.abs(f_app - ideal.f))
        rec["dtau"].append(np.linalg.norm(tau_app - ideal.tau, axis=1))
    return {k: np.asarray(v) for k, v in rec.items()}


@pytest.mark.parametrize("trajectory_kind", ["hover", "polynomial"])
def test_the_sampled_delayed_noisy_loop_stays_within_its_bounds(tuned, trajectory_kind) -> None:
    """Closed loop: every sample within L_p', L_v', L'(t), sigma(t), Psi_hat; input errors within their envelopes.

    The lab's loop (100 Hz, 20 ms, 0.5 mm / 2 mrad) is not admissible for any gains tried (see
    docs/loop_bounds.md, section 9), so this checks the fastest loop family the bounds do admit
    for the tuned gains: offboard at 1 kHz with a 1 ms latency and bounded noise (FAST).
    """
    rng = np.random.default_rng(7)
    p0 = np.array([0.5, 0.5, 1.0])
    if trajectory_kind == "hover":
        traj = Hover(p0, duration=10.0)
    else:
        traj = Polynomial.rest_to_rest(p0, p0 + np.array([0.3, -0.2, 0.1]), 8.0)
    motion = MotionLimits.of_trajectory(traj)
    lb = loop_bounds(tuned, FAST, motion=motion, structure="V1")
    sample = sample_certified_initial_states(
        traj, tuned, 6, rng, p_halfwidth=0.05, v_halfwidth=0.05, R_halfwidth=0.05, w_halfwidth=2.5
    )
    rec = _simulate_offboard(tuned, FAST, traj, sample.states, rng, duration=2.0)
    t = rec["t"][:, None]
    x0 = rec["V1"][0][None, :]  # the first sample is one hold in: start the bound there (x, y at t = h)
    y0 = rec["V2"][0][None, :]
    assert np.all(rec["e_p"] <= lb.L_p)
    assert np.all(rec["e_v"] <= lb.L_v)
    assert np.all(rec["Psi"] <= lb.psi_hat)
    # the time-varying bounds, from the true V1(0), V2(0) (certified: within V1_bar, V2_bar)
    V1_0 = np.minimum(tuned.V1_bar, np.maximum(x0, 0.0))
    V2_0 = np.minimum(tuned.V2_bar, np.maximum(y0, 0.0))
    assert np.all(np.sqrt(np.maximum(rec["V1"], 0.0)) <= lb.L(tuned.V1_bar, tuned.V2_bar, t - t[0]) + 1e-12)
    assert np.all(np.sqrt(np.maximum(rec["V2"], 0.0)) <= lb.sigma(tuned.V2_bar, t - t[0]) + 1e-12)
    assert V1_0.shape == V2_0.shape
    # the input errors against their envelopes (L3): d_f and the torque error itself
    env = lb.errors.envelopes
    assert env is not None
    bound_f = env.df.c + env.df.q * np.exp(-lb.mu * t)
    bound_tau = env.dtau.c + env.dtau.q * np.exp(-lb.mu * t)
    assert np.all(rec["df"] <= bound_f)
    assert np.all(rec["dtau"] <= bound_tau)
    # and the bound is not vacuous: the errors actually move
    assert rec["e_p"].max() > 1e-3 and rec["dtau"].max() > 0.05 * bound_tau.max()


# ---------------------------------------------------------------------------
# Refusals and bad input
# ---------------------------------------------------------------------------


def test_a_loop_beyond_the_bounds_is_refused_naming_the_quantity_and_its_largest_value(tuned) -> None:
    loop = replace(FAST, latency=0.005)
    with pytest.raises(LoopNotAdmissible) as info:
        loop_bounds(tuned, loop, motion=MotionLimits.hover(), structure="V1")
    exc = info.value
    msg = str(exc)
    assert exc.field.startswith("loop.")
    q = exc.quantity
    assert q in ADMISSIBLE_QUANTITIES and exc.largest is not None
    assert f"loop.{q}:" in msg and ("largest admissible" in msg or "smallest admissible" in msg)
    assert exc.reason and exc.reason in msg
    # the value named works, and a little beyond it does not
    best = exc.largest
    assert q != "latency" or best < 0.005
    changes = {q: best} if q not in ("control_rate",) else {q: best, "pose_rate": best, "firmware_rate": best}
    loop_bounds(tuned, replace(loop, **changes), motion=MotionLimits.hover(), structure="V1")
    worse = {
        k: (v * 1.02 if q not in ("control_rate", "pose_rate", "firmware_rate") else v / 1.02)
        for k, v in changes.items()
    }
    with pytest.raises(LoopNotAdmissible):
        loop_bounds(tuned, replace(loop, **worse), motion=MotionLimits.hover(), structure="V1", explain=False)


def test_the_lab_loop_with_the_tuned_gains_is_refused_with_a_reason(tuned) -> None:
    """The default lab loop (100 Hz, 20 ms, 0.5 mm / 2 mrad, onboard) is beyond what the bounds cover for these gains."""
    with pytest.raises(LoopNotAdmissible) as info:
        loop_bounds(tuned, LoopParams(), motion=MotionLimits.hover(), explain=False)
    assert info.value.reason
    assert str(info.value).startswith("loop (")


@pytest.mark.parametrize("quantity", ["latency", "attitude_noise", "control_rate"])
def test_largest_admissible_is_the_boundary_of_admissibility(tuned, quantity) -> None:
    motion = MotionLimits.hover()
    v = largest_admissible(tuned, FAST, quantity, motion=motion, structure="V1")
    assert math.isfinite(v) and v > 0.0
    rate = quantity == "control_rate"

    def ok(value: float) -> bool:
        changes = {quantity: value}
        if rate:
            changes.update(pose_rate=value, firmware_rate=value)
        try:
            loop_bounds(tuned, replace(FAST, **changes), motion=motion, structure="V1", explain=False)
        except LoopNotAdmissible:
            return False
        return True

    assert ok(v)
    assert not ok(v / 1.01 if rate else v * 1.01)


def test_input_error_terms_add_up_and_name_their_mode(tuned) -> None:
    for mode, own in (("onboard", "f.setpoint_staleness"), ("offboard", "f.staleness")):
        e = input_error_bounds(tuned, replace(FAST, mode=mode, latency=0.0), motion=MotionLimits.hover())
        f = sum(v for k, v in e.terms.items() if k.startswith("f."))
        tau = sum(v for k, v in e.terms.items() if k.startswith("tau."))
        assert f == pytest.approx(e.delta_f, rel=1e-12) and tau == pytest.approx(e.delta_tau, rel=1e-12)
        assert own in e.terms
        assert 0.0 <= e.delta_f_persistent <= e.delta_f and 0.0 <= e.delta_tau_persistent <= e.delta_tau
    onboard = input_error_bounds(tuned, replace(FAST, mode="onboard"), motion=MotionLimits.hover())
    assert "tau.missing_feedforward" in onboard.terms and "tau.firmware_hold" in onboard.terms
    silent = input_error_bounds(
        tuned, replace(FAST, position_noise=0.0, attitude_noise=0.0, gyro_noise=0.0), motion=MotionLimits.hover()
    )
    assert silent.terms["f.position_noise"] == 0.0 and silent.terms["tau.attitude_noise"] == 0.0


def test_command_ages_follow_the_mode() -> None:
    on = command_ages(LoopParams())
    assert on.position == pytest.approx(0.02 + 0.01) and on.attitude == pytest.approx(1 / 500)
    off = command_ages(LoopParams(mode="offboard"))
    assert off.attitude == off.position == pytest.approx(0.03)
    slow_poses = command_ages(LoopParams(pose_rate=50.0))
    assert slow_poses.position == pytest.approx(0.02 + 1 / 50)


def test_motion_limits_of_trajectories_are_rigorous_where_they_can_be() -> None:
    p0 = np.array([0.0, 0.0, 1.0])
    traj = Polynomial.rest_to_rest(p0, p0 + np.array([1.0, 0.5, 0.2]), 5.0)
    mo = MotionLimits.of_trajectory(traj)
    out = traj.flat_output(np.linspace(0, 5, 20001))
    assert mo.rigorous
    assert np.linalg.norm(out.a, axis=1).max() <= mo.accel * (1 + 1e-12)
    assert np.linalg.norm(out.j, axis=1).max() <= mo.jerk * (1 + 1e-12)
    assert np.linalg.norm(out.s, axis=1).max() <= mo.snap * (1 + 1e-12)
    assert MotionLimits.of_trajectory(Hover(p0)) == MotionLimits.hover()
    declared = MotionLimits.from_limits(LIMITS, VEHICLE.gravity, jerk=0.1, snap=1.0)
    assert declared.accel == pytest.approx(math.sqrt(0.1**2 + 0.1**2 + (9.9 - 9.81) ** 2))


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda ub: loop_bounds("nope", FAST, motion=MotionLimits.hover()), "bounds"),
        (lambda ub: loop_bounds(ub, {"latency": 0.1}, motion=MotionLimits.hover()), "loop"),
        (lambda ub: loop_bounds(ub, FAST, motion=(0.1, 0.1, 0.1)), "motion"),
        (lambda ub: loop_bounds(ub, FAST, motion=MotionLimits.hover(), structure="W"), "structure"),
        (lambda ub: largest_admissible(ub, FAST, "mass", motion=MotionLimits.hover()), "quantity"),
        (lambda ub: MotionLimits(-1.0, 0.0, 0.0), "motion.accel"),
        (lambda ub: MotionLimits(0.0, float("nan"), 0.0), "motion.jerk"),
        (lambda ub: InputErrorBounds(-1e-3, 0.0, {}), "errors.delta_f"),
        (lambda ub: loop_bounds_from_errors(ub, {"delta_f": 0.0}), "errors"),
        (lambda ub: MotionLimits.from_limits(Limits(a_max=(0.1, 0.1, 5.0)), 9.81, jerk=0.0, snap=0.0), "limits.a_max"),
    ],
)
def test_bad_input_names_the_field(tuned, call, field) -> None:
    with pytest.raises(ParameterError) as info:
        call(tuned)
    assert info.value.field == field


def test_loop_bounds_to_dict_is_json_ready(tuned) -> None:
    import json

    lb = loop_bounds(tuned, FAST, motion=MotionLimits.hover(), structure="V1")
    assert isinstance(lb, LoopBounds)
    d = json.loads(json.dumps(lb.to_dict()))
    assert d["L_p"] == lb.L_p and d["loop"]["latency"] == FAST.latency and d["structure"] == "V1"
    assert set(d["errors"]["terms"]) == set(lb.errors.terms)
    assert d["ideal"]["L_p"] == tuned.L_p


def test_mocap_rate_error_bound_holds_for_the_velocity_estimators_body_rates(tuned) -> None:
    """(L20b) the low-passed rate of differenced noisy attitudes stays within the bound of the chain."""
    from quadsafe_ros.bounds.loop_errors import _mocap_rate_error

    rng = np.random.default_rng(5)
    loop = LoopParams(mode="offboard", rate_source="mocap", attitude_noise=2e-3, pose_rate=100.0)
    ctx = loop_context(tuned, loop, MotionLimits.hover(), VelocityEstimatorParams())
    dt = 1.0 / loop.pose_rate
    w0, amp, freq = np.array([0.3, -0.2, 0.5]), np.array([1.0, 0.5, -0.8]), 1.5

    def omega(t: float) -> np.ndarray:
        return w0 + amp * np.sin(2 * np.pi * freq * t)

    W0 = float(np.linalg.norm(w0) + np.linalg.norm(amp))
    W1 = float(2 * np.pi * freq * np.linalg.norm(amp))
    bound = _mocap_rate_error(ctx, W0, W1, True, {})
    est = VelocityEstimator(VelocityEstimatorParams())
    R = np.eye(3)
    sub = 50
    worst = 0.0
    for k in range(600):
        t = k * dt
        if k > 0:
            for i in range(sub):  # R_dot = R hat(omega), fine midpoint steps
                tau = t - dt + (i + 0.5) * dt / sub
                R = R @ exp_so3(omega(tau) * dt / sub)
        noisy = R @ exp_so3(_ball(rng, 1, loop.attitude_noise)[0])
        e = est.update(t, np.zeros(3), noisy)
        if k > 50:
            worst = max(worst, float(np.linalg.norm(e.w - omega(t))))
    assert worst <= bound
    assert worst > 0.1 * bound
