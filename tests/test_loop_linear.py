"""The linear comparison of the loop bounds (docs/loop_bounds.md section 10, L25-L33).

- the kernels and free responses against brute force: the linear error systems (L25), (L28)
  integrated by their exact matrix exponentials under adversarial bounded inputs from the
  worst initial states stay below the convolution bounds (L26), (L29);
- the quadrature (L33) against a grid four times finer;
- the bounds against the other structures (tighter than the thesis's even for the ideal loop);
- closed loop: the sampled, delayed, noisy loop (offboard, 1 kHz, 1 ms, noise) from demanding
  certified initial states stays inside L_p', L_v', L_f' and the time-varying L_p'(t), and the
  input errors inside their envelopes; the loop certificate (sim/sampled_loop) passes against them;
- the lab loop is refused with the failing condition.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm
from test_loop_bounds import FAST, LIMITS, TUNED, VEHICLE, _simulate_offboard

from quadsafe_ros.bounds import LoopNotAdmissible, MotionLimits, loop_bounds, uniform_bounds
from quadsafe_ros.bounds.initial_set import sample_certified_initial_states
from quadsafe_ros.bounds.loop_envelopes import Env
from quadsafe_ros.bounds.loop_linear import QUAD_MARGIN, conv, env_curve, fit_env, linear_kernels
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.parameters import InitialSetParams, LoopParams
from quadsafe_ros.trajectories.reference import Hover, Polynomial


@pytest.fixture(scope="module")
def tuned():
    g, g1, g2 = TUNED
    return uniform_bounds(VEHICLE, g, g1, g2, LIMITS, InitialSetParams())


@pytest.fixture(scope="module")
def damped():
    """Gains with a faster translational decay (a short grid, so a fine one is affordable)."""
    return uniform_bounds(VEHICLE, ControlGains(0.05, 0.08, 0.05, 0.002), 0.5468, 0.6124, LIMITS, InitialSetParams())


def _worst_input(h: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """The input that attains the convolution at the last grid time: bound(s) sign(h(t - s))."""
    return bound * np.sign(h[::-1])


def test_translation_kernels_bound_the_exact_linear_error_system(tuned) -> None:
    """(L25)-(L26): e_p, e_v, kp e_p + kv e_v under a bounded force from the ellipse V1(0) = x stay below the bounds."""
    K = linear_kernels(tuned)
    m, kp, kv = VEHICLE.mass, tuned.gains.kp, tuned.gains.kv
    A = np.array([[0.0, 1.0], [-kp / m, -kv / m]])
    dt = K.dt
    n = 4000  # 4 s
    t = K.t[:n]
    u = Env(2e-3, 5e-3)
    mu = 3.0
    ub = env_curve(u, mu, t)
    rng = np.random.default_rng(1)
    M2 = tuned.M1p[np.ix_([0, 3], [0, 3])]
    w, V = np.linalg.eigh(M2)
    Mis = (V / np.sqrt(w)) @ V.T
    x = tuned.V1_bar
    Ph = expm(A * dt)
    # the signed impulse response of e_p to the force (K.h_p is its modulus)
    signed = np.empty(n)
    P = np.eye(2)
    for k in range(n):
        signed[k] = (P @ np.array([0.0, 1.0 / m]))[0]
        P = Ph @ P
    assert np.allclose(np.abs(signed), K.h_p[:n], rtol=1e-9, atol=1e-12)
    for trial in range(6):
        # initial state on the ellipse V1 = x (one axis per direction), input the worst for e_p at t_n
        d = rng.normal(size=2)
        z0 = math.sqrt(x) * Mis @ (d / np.linalg.norm(d))
        # the input that maximises e_p(t_n), or a random one within the bound
        force = _worst_input(signed, ub) / m if trial < 3 else rng.uniform(-1.0, 1.0, n) * ub / m
        z = np.zeros((n, 2))
        z[0] = z0
        # exact hold of the force over each step, the convolution's trapezoid is then an approximation
        # of the same integral (the bound carries QUAD_MARGIN)
        Gam = np.linalg.solve(A, (Ph - np.eye(2))) @ np.array([0.0, 1.0])
        for k in range(1, n):
            z[k] = Ph @ z[k - 1] + Gam * 0.5 * (force[k - 1] + force[k])
        for name, row in (("p", [1.0, 0.0]), ("v", [0.0, 1.0]), ("f", [kp, kv])):
            val = np.abs(z @ np.asarray(row))
            bound = math.sqrt(x) * K.free[name][:n] + conv(K.h[name][:n], ub, dt)
            assert np.all(val <= bound * (1.0 + 1e-9) + 1e-15), (name, trial, float(np.max(val / bound)))
    # the worst input reaches the forced part of the bound (it is the convolution, not more)
    force = _worst_input(signed, ub) / m
    z = np.zeros((n, 2))
    for k in range(1, n):
        z[k] = Ph @ z[k - 1] + Gam * 0.5 * (force[k - 1] + force[k])
    assert abs(z[-1, 0]) >= conv(K.h_p[:n], ub, dt)[-1] / (1.0 + QUAD_MARGIN) * 0.99


def test_attitude_kernels_bound_the_linear_attitude_system_from_the_certified_set(tuned) -> None:
    """(L28)-(L29a): per axis of J, e_R and e_w from the certified initial set under a bounded torque."""
    K = linear_kernels(tuned)
    kR, kw = tuned.gains.kR, tuned.gains.kw
    iset = tuned.initial_set
    s0 = iset.alpha_psi * iset.psi_bar
    ER0 = math.sqrt(s0 * (2.0 - s0))
    EW0 = math.sqrt(2.0 * kR * (1.0 - iset.alpha_psi) * iset.psi_bar)
    dt = K.dt
    n = 1500
    t = K.t[:n]
    u = Env(5e-5, 4e-4)
    mu = 5.0
    ub = env_curve(u, mu, t)
    bound_R = K.g_R[:n] + K.env_conv("Rd", u, mu)[:n]
    bound_W = K.g_W[:n] + K.env_conv("Wd", u, mu)[:n]
    rng = np.random.default_rng(2)
    J = np.diag(VEHICLE.J)
    for _ in range(20):
        eR = rng.normal(size=3)
        eR *= ER0 / np.linalg.norm(eR)
        ew = rng.normal(size=3)
        ew *= EW0 / math.sqrt(ew @ (J * ew))
        sgn = rng.choice([-1.0, 1.0], size=(n, 3))
        torque = sgn * ub[:, None] / math.sqrt(3.0)  # ||d|| <= ub
        x = np.zeros((n, 6))
        x[0] = np.concatenate([eR, ew])
        for i in range(3):
            A = np.array([[0.0, 1.0], [-kR / J[i], -kw / J[i]]])
            Ph = expm(A * dt)
            Gam = np.linalg.solve(A, Ph - np.eye(2)) @ np.array([0.0, 1.0 / J[i]])
            zi = np.array([eR[i], ew[i]])
            for k in range(1, n):
                zi = Ph @ zi + Gam * 0.5 * (torque[k - 1, i] + torque[k, i])
                x[k, i], x[k, 3 + i] = zi
        assert np.all(np.linalg.norm(x[:, :3], axis=1) <= bound_R + 1e-15)
        assert np.all(np.linalg.norm(x[:, 3:], axis=1) <= bound_W + 1e-15)
        assert np.all(np.linalg.norm(x[:, :2], axis=1) <= K.g_Rt[:n] + K.env_conv("Rd_t", u, mu)[:n] + 1e-15)


def test_the_quadrature_is_within_its_margin_against_a_finer_grid(damped) -> None:
    """(L33): the trapezoid rule on the 1 ms grid against a grid four times finer: within a tenth of QUAD_MARGIN."""
    coarse = linear_kernels(damped, 1e-3)
    fine = linear_kernels(damped, 2.5e-4)
    assert fine.dt < coarse.dt / 3.0
    u = Env(1e-3, 4e-3)
    mu = 4.0
    for name in ("p", "v", "f", "a", "F"):
        c = conv(coarse.h[name], env_curve(u, mu, coarse.t), coarse.dt)
        f = conv(fine.h[name], env_curve(u, mu, fine.t), fine.dt)
        f_at = np.interp(coarse.t, fine.t, f)
        assert np.max(np.abs(c - f_at)) <= 0.1 * QUAD_MARGIN * np.max(f), name
        assert abs(coarse.l1[name] - fine.l1[name]) <= 0.1 * QUAD_MARGIN * fine.l1[name], name
    for name in ("Rd", "Wd", "Rr", "Wr", "Rd_t"):
        c = coarse.env_conv(name, u, mu)
        f = np.interp(coarse.t, fine.t, fine.env_conv(name, u, mu))
        assert np.max(np.abs(c - f)) <= 0.1 * QUAD_MARGIN * np.max(f), name
    # env_conv (the O(n) recursion) is conv (the FFT) of the same envelope
    k = coarse.env_conv("Rd", u, mu)
    assert np.allclose(k, conv(coarse.kernel("Rd"), env_curve(u, mu, coarse.t), coarse.dt), rtol=1e-9, atol=1e-15)


def test_fit_env_dominates_the_curve() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    curve = 0.2 + 0.5 * t * np.exp(-3.0 * t)  # peaks late
    e = fit_env(curve, 0.2, 1.5, t)
    assert np.all(curve <= env_curve(e, 1.5, t) * (1.0 + 1e-12))
    assert e.c == 0.2 and e.s < 1.0


def test_the_linear_bound_is_tighter_than_the_lyapunov_ones(tuned) -> None:
    lin = loop_bounds(tuned, FAST, motion=MotionLimits.hover(), structure="linear")
    v1 = loop_bounds(tuned, FAST, motion=MotionLimits.hover(), structure="V1")
    assert lin.L_p < v1.L_p and lin.L_v < v1.L_v
    # below the thesis's ideal-loop bound, for the sampled loop
    assert lin.L_p < tuned.L_p
    # never below the free response of the initial set (V1(0) = V1_bar, no input at all)
    K = linear_kernels(tuned)
    assert lin.L_p >= math.sqrt(tuned.V1_bar) * float(K.a_p.max())
    # the time-varying bound peaks at L_p' and starts at the initial set's worst ||e_p(0)||
    t = np.linspace(0.0, 3.0 * K.T, 4001)
    pb = lin.position_bound(tuned.V1_bar, tuned.V2_bar, t)
    assert float(pb.max()) <= lin.L_p * (1.0 + 1e-12)
    assert pb[0] == pytest.approx(math.sqrt(tuned.V1_bar) * K.a_p[0] * (1.0 + QUAD_MARGIN), rel=1e-3)
    d = lin.to_dict()
    assert d["structure"] == "linear" and d["L_p"] == lin.L_p


@pytest.mark.parametrize("trajectory_kind", ["hover", "polynomial"])
def test_the_sampled_delayed_noisy_loop_stays_within_the_linear_bounds(tuned, trajectory_kind) -> None:
    """Closed loop (offboard, 1 kHz, 1 ms, noise), demanding certified starts (||e_w(0)|| up to 2.5 rad/s per axis)."""
    rng = np.random.default_rng(11)
    p0 = np.array([0.5, 0.5, 1.0])
    if trajectory_kind == "hover":
        traj = Hover(p0, duration=10.0)
    else:
        traj = Polynomial.rest_to_rest(p0, p0 + np.array([0.3, -0.2, 0.1]), 8.0)
    motion = MotionLimits.of_trajectory(traj)
    lb = loop_bounds(tuned, FAST, motion=motion, structure="linear")
    sample = sample_certified_initial_states(
        traj, tuned, 6, rng, p_halfwidth=0.05, v_halfwidth=0.05, R_halfwidth=0.05, w_halfwidth=2.5
    )
    rec = _simulate_offboard(tuned, FAST, traj, sample.states, rng, duration=2.0)
    t = rec["t"][:, None]
    assert np.all(rec["e_p"] <= lb.L_p)
    assert np.all(rec["e_v"] <= lb.L_v)
    assert np.all(rec["Psi"] <= lb.psi_hat)
    # the time-varying bound L_p'(V1_bar, t) at the samples' times since the start
    assert np.all(rec["e_p"] <= lb.position_bound(tuned.V1_bar, 0.0, t))
    env = lb.errors.envelopes
    assert env is not None
    bound_f = env.df.c + env.df.q * np.exp(-lb.mu * t)
    bound_tau = env.dtau.c + env.dtau.q * np.exp(-lb.mu * t)
    assert np.all(rec["df"] <= bound_f)
    assert np.all(rec["dtau"] <= bound_tau)
    assert rec["e_p"].max() > 1e-3


def test_the_loop_certificate_passes_against_the_linear_bounds(tuned) -> None:
    """The sampled loop of sim/sampled_loop (offboard, 1 kHz, 1 ms, noise) checked sample by sample against them."""
    from quadsafe_ros.validation.loop_checks import LOOP_CHECKS
    from quadsafe_ros.validation.monte_carlo import certify

    traj = Polynomial.rest_to_rest(np.array([0.5, 0.5, 1.0]), np.array([0.8, 0.3, 1.1]), 6.0)
    lb = loop_bounds(tuned, FAST, motion=MotionLimits.of_trajectory(traj), structure="linear")
    cert = certify(traj, tuned, runs=4, seed=3, t_final=3.0, loop=FAST, loop_bounds=lb)
    assert cert.certified, cert.reasons
    assert int(cert.violations[:, LOOP_CHECKS.index("p(t)")].sum()) == 0
    assert cert.checked_bounds.L_p == lb.L_p


def test_the_lab_loop_is_refused_by_the_linear_comparison_with_its_condition(tuned) -> None:
    with pytest.raises(LoopNotAdmissible) as err:
        loop_bounds(tuned, LoopParams(), motion=MotionLimits.hover(), structure="linear", explain=False)
    assert err.value.reason


def test_the_linear_comparison_refuses_given_errors(tuned) -> None:
    from quadsafe_ros.bounds import InputErrorBounds, loop_bounds_from_errors
    from quadsafe_ros.errors import ParameterError

    with pytest.raises(ParameterError, match="structure"):
        loop_bounds_from_errors(tuned, InputErrorBounds(0.0, 0.0, {}), structure="linear")


def test_the_margin_rule_names_the_bound_it_uses(tuned) -> None:
    from quadsafe_ros.bounds import margin_for_loop
    from quadsafe_ros.bounds.loop_report import IDEAL, LOOP, NOT_COVERED

    hover = MotionLimits.hover()
    ideal = margin_for_loop(tuned, LoopParams.ideal(), hover)
    assert ideal.which == IDEAL and ideal.margin == tuned.L_p and "ideal loop" in ideal.line()
    # the lab loop in a hover: the linear comparison does not admit it, the lifted bound's closure (L58-L66) covers it
    lab = margin_for_loop(tuned, LoopParams(), hover)
    assert lab.which == LOOP and lab.loop_bounds is not None and lab.loop_bounds.structure == "lifted"
    assert lab.margin == lab.loop_bounds.L_p < tuned.L_p and "lifted loop, section 11" in lab.line()
    # ... along a moving reference no proven bound covers it
    moving = margin_for_loop(tuned, LoopParams(), MotionLimits(accel=0.5, jerk=1.0, snap=5.0, speed=0.5))
    assert moving.which == NOT_COVERED and moving.margin == tuned.L_p and moving.reason
    assert "NOT covered" in moving.line()
    fast = margin_for_loop(tuned, FAST, hover)
    assert fast.which == LOOP and fast.loop_bounds is not None and fast.margin == fast.loop_bounds.L_p
    assert "L_p'" in fast.line() and f"{tuned.L_p:.4f}" in fast.line()
