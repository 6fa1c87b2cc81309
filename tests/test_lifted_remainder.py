"""The hover remainder of the lifted loop, (L43)-(L52) of docs/loop_bounds.md: each lemma against brute force.

- (L43) the decomposition *is* the firmware's Lee law on the rigid body: linear torque + remainder equals
  the firmware's torque less the plant's w x J w, m F_d . b3^ b3 - m g e3 equals the lifted force plus
  r_F, and b3' (finite differences of R exp(h hat(w))) equals the lifted rate plus r_R;
- every bound (L44)-(L52) holds over random rotations, rates, noises and force feedbacks (hypothesis),
  and the exact forms (L45, L48, L49b) are equalities;
- the lifted bound says which case holds: a moving reference unproven (L38), the closure (L58-L66) for a hover.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds import MotionLimits, uniform_bounds
from quadsafe_ros.bounds import lifted_remainder as lr
from quadsafe_ros.bounds.loop_bounds import loop_bounds
from quadsafe_ros.bounds.loop_lifted_bounds import LiftedLoopBounds, lifted_loop_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.crazyflie.firmware_gains import lee_firmware_control, lee_firmware_gains
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams

GAINS = ControlGains(0.05, 0.01983472033257419, 0.03330209451269418, 0.0010276704202142226)
VEH = CRAZYFLIE_21
J = np.asarray(VEH.J, dtype=float)
G = VEH.gravity
M = VEH.mass

vec = st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3))).map(np.array)


def _scaled(v: np.ndarray, r: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (r / n) if n > 1e-9 else np.zeros(3)


@st.composite
def hover_states(draw):
    rot = _scaled(draw(vec), draw(st.floats(0.0, 0.6)))
    w = _scaled(draw(vec), draw(st.floats(0.0, 5.0)))
    n_R = _scaled(draw(vec), draw(st.floats(0.0, 0.01)))
    n_g = draw(vec) * draw(st.floats(0.0, 0.02))
    fb = _scaled(draw(vec), draw(st.floats(0.0, 3.0)))
    return exp_so3(rot), w, n_R, n_g, fb


@settings(max_examples=60, deadline=None)
@given(hover_states())
def test_the_decomposition_is_the_firmware_law_on_the_rigid_body(x):
    R, w, n_R, n_g, fb = x
    rem = lr.exact_remainders(R, w, n_R, n_g, fb, J, G, M, GAINS.kR, GAINS.kw)
    fw = lee_firmware_gains(GAINS, VEH)
    # the firmware sees R^ = R exp(n), w^ = w + n_g, and makes F_d = g e3 + fb (p_d - p^ = fb / Kp, v = 0, a_d = 0)
    est = QuadState(np.zeros((1, 3)), np.zeros((1, 3)), (R @ exp_so3(n_R))[None], (w + n_g)[None])
    out = lee_firmware_control(est, fw, fb / np.asarray(fw.Kpos_P), np.zeros(3), np.zeros(3), 0.0)
    tau, f = out.torque[0], float(out.thrust[0])
    plant = tau - np.cross(w, J @ w)  # J w' = tau - w x J w
    assert np.allclose([plant[1], -plant[0]], rem["tau_lin"] + rem["T"], rtol=0, atol=1e-12)
    acc = f / M * R[:, 2] - G * np.array([0.0, 0.0, 1.0])  # v'
    lin = np.array([G * R[0, 2], G * R[1, 2], fb[2]])
    assert np.allclose(M * acc, M * lin + rem["F"], atol=1e-12)
    h = 1e-7
    b3dot = ((R @ exp_so3(h * w))[:, 2] - (R @ exp_so3(-h * w))[:, 2]) / (2 * h)
    assert np.allclose(b3dot[:2], np.array([w[1], -w[0]]) + rem["rate"], atol=1e-6)
    assert np.allclose(rem["n_att"], (R @ exp_so3(n_R))[:2, 2] - R[:2, 2], atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(hover_states())
def test_each_lemma_holds_and_the_exact_forms_are_equalities(x):
    R, w, n_R, n_g, fb = x
    tol = 1e-12
    b3, b3h = R[:, 2], (R @ exp_so3(n_R))[:, 2]
    eta = float(np.linalg.norm(n_R))
    assert np.linalg.norm(b3h - b3) <= lr.noise_tilt_bound(eta) + tol <= eta + 2 * tol  # (L44)
    s, sh = float(np.linalg.norm(b3[:2])), float(np.linalg.norm(b3h[:2]))
    assert math.isclose(1.0 - b3[2], lr.one_minus_cos_tilt(s), rel_tol=1e-9, abs_tol=1e-15)  # (L45)
    rem = lr.exact_remainders(R, w, n_R, n_g, fb, J, G, M, GAINS.kR, GAINS.kw)
    Fxy, Fz = lr.force_remainder_bound(s, sh, float(np.linalg.norm(fb[:2])), abs(fb[2]), G, M)  # (L46)
    assert np.linalg.norm(rem["F"][:2]) <= Fxy + tol and abs(rem["F"][2]) <= Fz + tol
    skew = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    ang = math.atan2(float(np.linalg.norm(skew)), 0.5 * (np.trace(R) - 1.0))  # accurate near 0 (arccos is not)
    assert np.linalg.norm(rem["rate"]) <= lr.rate_remainder_bound(ang, float(np.linalg.norm(w[:2]))) + tol  # (L47)
    # (L49) swing-twist: angle(R) <= arccos(b3_z) + |psi|
    psi = abs(lr.twist_angle(R))
    assert ang <= math.acos(b3[2]) + psi + 1e-9
    alpha = math.atan2(s, b3[2])
    assert np.linalg.norm(rem["rate"]) <= lr.rate_remainder_split(alpha, psi, float(np.linalg.norm(w[:2]))) + tol
    wz = float(w[2])
    gy = lr.gyro_cross_bound(J[0, 0], J[2, 2], wz, float(np.linalg.norm(w[:2])), float(np.max(np.abs(n_g))))
    c = np.cross(w + n_g, J @ (w + n_g)) - np.cross(w, J @ w)
    assert np.linalg.norm(c[:2]) <= gy + tol  # (L51)
    fbn = float(np.linalg.norm(fb))
    bound = lr.torque_remainder_bound(GAINS.kR, s, psi, eta, float(np.linalg.norm(fb[:2])), fbn, G, gy)
    assert np.linalg.norm(rem["T"]) <= bound + tol  # (L52)


@settings(max_examples=100, deadline=None)
@given(st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3))), st.floats(0.0, 0.7))
def test_the_attitude_error_lemma_is_exact(v, r):
    phi = _scaled(np.asarray(v), r)
    E = exp_so3(phi)
    e = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    u = E[:, 2] - np.array([0.0, 0.0, 1.0])
    got = float(np.hypot(e[1] - u[0], e[0] + u[1]))
    a = float(np.linalg.norm(phi))
    exact = 0.0 if a < 1e-9 else (1 - math.cos(a)) * abs(phi[2]) * float(np.linalg.norm(phi[:2])) / a**2
    assert math.isclose(got, exact, rel_tol=1e-7, abs_tol=1e-14)  # (L48), exactly
    assert got <= lr.attitude_error_remainder(a) + 1e-15


@settings(max_examples=100, deadline=None)
@given(st.floats(0.0, 2 * math.pi), st.floats(0.0, 1.2), st.floats(0.0, 3.0))
def test_the_desired_attitude_twist_and_direction(ph, a, fbn):
    z = np.array([math.sin(a) * math.cos(ph), math.sin(a) * math.sin(ph), math.cos(a)])
    Rd = lr.firmware_desired_attitude(z)
    psi_d = lr.twist_angle(Rd)
    exact = math.asin(-z[0] * z[1] / (math.sqrt(1 - z[0] ** 2) * (1 + z[2])))
    assert math.isclose(psi_d, exact, rel_tol=1e-9, abs_tol=1e-12)  # (L49b), exactly
    assert abs(psi_d) <= lr.desired_twist(math.sin(a)) + 1e-12
    fb = fbn * np.array([math.cos(ph) * math.sin(a), math.sin(ph) * math.sin(a), math.cos(a) * (1 if ph < 3 else -1)])
    F = G * np.array([0.0, 0.0, 1.0]) + fb
    err = float(np.linalg.norm(F[:2] / np.linalg.norm(F) - fb[:2] / G))
    assert err <= lr.desired_direction_error(float(np.linalg.norm(fb[:2])), float(np.linalg.norm(fb)), G) + 1e-14


def test_the_lifted_bound_says_which_case_holds():
    """A moving reference stays unproven (first-order remainders, L38); the linearised hover bound alone (close=False)
    is unproven and says which lemmas hold; the closed hover bound is tests/test_lifted_closure.py's."""
    ub = uniform_bounds(VEH, GAINS, 0.5298, 0.6716, Limits(), InitialSetParams())
    moving = loop_bounds(
        ub, LoopParams(), motion=MotionLimits(accel=1.0, jerk=2.0, snap=10.0, speed=1.0), structure="lifted"
    )
    assert isinstance(moving, LiftedLoopBounds)
    assert not moving.proven and "(L38)" in moving.remainder and "first-order" in moving.remainder
    hover = lifted_loop_bounds(ub, LoopParams(), MotionLimits.hover(), close=False)
    assert not hover.proven and "L43-L56" in hover.remainder


def _quat(R: np.ndarray) -> np.ndarray:
    from quadsafe_ros.geometry.so3 import quaternion_from_rotation

    x, y, z, w = np.asarray(quaternion_from_rotation(R), dtype=float).reshape(4)  # ROS order, w >= 0
    return np.array([w, x, y, z])


@settings(max_examples=100, deadline=None)
@given(hover_states(), hover_states())
def test_the_yaw_lemmas(x, y):
    R, w, n_R, _, _ = x
    R2 = y[0]
    b3 = R[:, 2]
    alpha = math.acos(float(np.clip(b3[2], -1.0, 1.0)))
    psi = lr.twist_angle(R)
    h = 1e-6
    dpsi = (lr.twist_angle(R @ exp_so3(h * w)) - lr.twist_angle(R @ exp_so3(-h * w))) / (2 * h)
    assert abs(dpsi - w[2]) <= lr.twist_rate_remainder_bound(alpha, float(np.linalg.norm(w[:2]))) + 1e-6  # (L53)
    e_z = 0.5 * (R[1, 0] - R[0, 1])
    assert math.isclose(e_z, math.cos(alpha / 2) ** 2 * math.sin(psi), abs_tol=1e-12)  # (L54), exactly
    assert abs(e_z - psi) <= lr.yaw_error_remainder(alpha, psi) + 1e-12
    # (L55) twist of a product of swings
    S1 = lr._swing(R[:, 2])
    S2 = lr._swing(R2[:, 2])
    a1 = math.atan2(float(np.linalg.norm(R[:2, 2])), R[2, 2])  # accurate near 0 (acos is not)
    a2 = math.atan2(float(np.linalg.norm(R2[:2, 2])), R2[2, 2])
    assert abs(lr.twist_angle(S1.T @ S2)) <= lr.swing_product_twist_bound(a1, a2) + 1e-9
    assert abs(2 * math.atan2(_quat(R)[3], _quat(R)[0]) - psi) < 1e-9  # psi = 2 atan2(q_z, q_w)
    # (L55) psi(R2^T R) = psi(R) - psi(R2) + psi(S2^T S1), and the noise's twist |nu| <= |n|
    lhs = lr.twist_angle(R2.T @ R)
    rhs = psi - lr.twist_angle(R2) + lr.twist_angle(S2.T @ S1)
    assert abs(math.remainder(lhs - rhs, 2 * math.pi)) < 1e-9
    assert abs(lr.twist_angle(exp_so3(n_R))) <= float(np.linalg.norm(n_R)) + 1e-15
    # (L56) along R exp(t hat(n)) with a larger step
    phi = 20.0 * n_R
    a = float(np.linalg.norm(phi))
    amax = alpha + a
    d = abs(lr.twist_angle(R @ exp_so3(phi)) - psi)
    assert d <= lr.twist_lipschitz_bound(a, amax) + 1e-12


def _lifted_setup():
    from dataclasses import replace

    from quadsafe_ros.bounds.loop_lifted import lifted_axes, lifted_gains

    loop = LoopParams()
    G = lifted_gains(GAINS, VEH, replace(loop, position_noise=0.0, attitude_noise=0.0, gyro_noise=0.0))
    return G, lifted_axes(GAINS, VEH, loop)[0]


def _slot_responses(ax, N: int, kind: str, periods: int, out: str) -> tuple[np.ndarray, np.ndarray]:
    """Brute force: y at every tick (rows) per slot (columns: the input at tick m, then its kicks), and each slot's tick."""
    n = ax.A[0].shape[0]
    ticks = periods * N
    kick = ax.kick[kind]
    cols = ticks * (1 + ax.n_plant)
    Z = np.zeros((n, cols))
    Y = np.zeros((ticks, cols))
    tick_of = np.repeat(np.arange(ticks), 1 + ax.n_plant)
    weight = np.tile(np.concatenate([[1.0], kick[: ax.n_plant]]), ticks)
    for i in range(ticks):
        q = i % N
        Y[i] = ax.out[q][out][0] @ Z
        Z = ax.A[q] @ Z
        base = i * (1 + ax.n_plant)
        Z[:, base] += ax.B[q][kind][:, 0]
        for c in range(ax.n_plant):
            Z[c, base + 1 + c] += 1.0
    return Y * weight[None, :], tick_of


def test_the_causal_response_to_a_time_varying_remainder_is_attained_and_never_exceeded():
    """(L57.2) against brute force: sign-matched remainder sequences of a decaying, per-period envelope attain it
    (to LIFT_MARGIN), random ones stay below, at every tick; and it uses the past only."""
    from quadsafe_ros.bounds.loop_lifted import LIFT_MARGIN

    G, ax = _lifted_setup()
    N = G.timing.N
    periods = 40
    rng = np.random.default_rng(7)
    for kind, sym in (("t_rem", "T_rem"), ("f_rem", "F_rem"), ("r_rem", "R_rem")):
        env = 1e-4 * (0.2 + np.exp(-np.arange(periods) / 6.0))  # per period: as a decaying transient
        R = np.repeat(env[:, None], N, axis=1)
        bound = lr.causal_response(G, "x-pitch", "p", sym, R).reshape(-1)
        Y, tick_of = _slot_responses(ax, N, kind, periods, "p")
        Rs = R.reshape(-1)[tick_of]
        attained = np.abs(Y) @ Rs  # the sign-matched sequence for each output tick
        assert np.all(attained <= bound * (1 + 1e-9) + 1e-18)
        assert np.all(bound <= attained * (1 + LIFT_MARGIN) * (1 + 1e-9) + 1e-18)
        for _ in range(5):
            y = Y @ (rng.uniform(-1.0, 1.0, Rs.size) * Rs)
            assert np.all(np.abs(y) <= bound + 1e-18)
        # causality: a remainder from tick m on changes nothing before tick m + 1
        R2 = R.copy()
        R2[20:] *= 10.0
        b2 = lr.causal_response(G, "x-pitch", "p", sym, R2).reshape(-1)
        assert np.array_equal(b2[: 20 * N + 1], bound[: 20 * N + 1]) and b2[20 * N + 2] > bound[20 * N + 2]


def test_the_yaw_loop_kernels_are_attained_by_sign_matched_inputs_and_match_the_held_torque_loop():
    """(L57.1) against brute force: the tick-held yaw loop (exact between ticks) driven by sign-matched inputs
    attains each kernel's sum (to LIFT_MARGIN), random bounded inputs stay below; the free response is the loop's."""
    from scipy.linalg import expm

    from quadsafe_ros.bounds.loop_lifted import LIFT_MARGIN

    delta, Jz = 0.002, float(J[2, 2])
    y = lr.yaw_gains(GAINS.kR, GAINS.kw, Jz, delta, ticks=600)
    assert y.radius < 1.0
    Ad = expm(np.array([[0.0, 1.0], [0.0, 0.0]]) * delta)
    G_tau = np.array([delta**2 / (2 * Jz), delta / Jz])

    def run(x0, nu, ng, tr):
        x = np.asarray(x0, dtype=float)
        out = [x.copy()]
        for i in range(len(nu)):
            tau = -GAINS.kR * (x[0] + nu[i]) - GAINS.kw * (x[1] + ng[i]) + tr[i]
            x = Ad @ x + G_tau * tau
            out.append(x.copy())
        return np.array(out)

    T = 300
    traj = run([0.01, -0.5], np.zeros(T), np.zeros(T), np.zeros(T))
    assert np.allclose(traj[:T, 0], y.free["psi"][:T] @ [0.01, -0.5], atol=1e-12)
    assert np.allclose(traj[:T, 1], y.free["wz"][:T] @ [0.01, -0.5], atol=1e-12)
    rng = np.random.default_rng(5)
    for sym, which in (("nu", 0), ("n_g", 1), ("t_rem", 2)):
        for o, row in (("psi", 0), ("wz", 1)):
            imp = []
            for m in range(T):
                u = np.zeros((3, T))
                u[which, m] = 1.0
                imp.append(run([0.0, 0.0], *u)[T, row])
            imp = np.array(imp)
            u = np.zeros((3, T))
            u[which] = np.sign(imp)
            got = abs(run([0.0, 0.0], *u)[T, row])
            bound = float(y.kernel[o][sym][1 : T + 1].sum())
            assert got <= bound * (1 + 1e-9) and bound <= got * (1 + LIFT_MARGIN) * (1 + 1e-9)
            u[which] = rng.uniform(-1, 1, T)
            assert abs(run([0.0, 0.0], *u)[T, row]) <= bound
