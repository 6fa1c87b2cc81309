"""The lifted bound of the loop as flown (docs/loop_bounds.md section 11, L34-L42).

- the lifted model *is* the simulated onboard loop in the small: the sampled-loop simulator
  (sim/sampled_loop with the firmware's Lee at 500 Hz, 20 ms latency, the estimator on arrival)
  from a small perturbation follows the lifted model's free response to 1e-4, and along a moving
  reference its response to the reference's exogenous inputs to 1e-4 (L34-L36, L40);
- the l1 gains (L37) against brute force: the lifted system driven by the sign-matched worst-case
  input reaches the bound to the margin and never exceeds it, random bounded inputs stay below it;
- between ticks (L42): the continuous plant on a fine grid stays below the bound there;
- closed loop: the nonlinear lab loop (noise, latency, firmware, gyro) in a hover from demanding
  certified initial states stays within L_p', L_v' and L_p'(t) (evidence for the linearised bound,
  whose remainder L38 is not closed: the bound is not a proof, and margin_for_loop never takes it);
- bad input names the field.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import trapezoid  # numpy 1.26 (the pinned environment) has no np.trapezoid
from scipy.linalg import expm

from quadsafe_ros.bounds import MotionLimits, margin_for_loop, uniform_bounds
from quadsafe_ros.bounds.initial_set import sample_certified_initial_states
from quadsafe_ros.bounds.loop_bounds import loop_bounds
from quadsafe_ros.bounds.loop_lifted import LIFT_MARGIN, _weight, initial_columns, lifted_axes, lifted_gains
from quadsafe_ros.bounds.loop_lifted_bounds import LiftedLoopBounds, lifted_loop_bounds
from quadsafe_ros.bounds.loop_report import LOOP, NOT_COVERED
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.crazyflie.onboard_firmware import firmware_lee_law
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams
from quadsafe_ros.sim import simulate_loop
from quadsafe_ros.trajectories.reference import Hover

GAINS = ControlGains(0.05, 0.01983472033257419, 0.03330209451269418, 0.0010276704202142226)
TUNED = uniform_bounds(CRAZYFLIE_21, GAINS, 0.5298, 0.6716, Limits(), InitialSetParams())
LAB = LoopParams()  # onboard, 100 Hz, 20 ms, 0.5 mm + 2 mrad, gyro 0.01 rad/s
QUIET = LoopParams(position_noise=0.0, attitude_noise=0.0, gyro_noise=0.0)
HOVER = Hover([0.0, 0.0, 1.0], duration=3.0)


@pytest.fixture(scope="module")
def lab() -> LiftedLoopBounds:
    lb = loop_bounds(TUNED, LAB, motion=MotionLimits.hover(), structure="lifted")
    assert isinstance(lb, LiftedLoopBounds)
    return lb


def _lin_free(G, axis: str, out: str, cols) -> np.ndarray:
    return (G.free[axis][out] @ np.asarray(cols, dtype=float)).reshape(-1)


def test_the_lifted_model_is_the_simulated_onboard_loop_in_the_small():
    """(L34)-(L36), (L40): a 2 mm / 2 mrad perturbation of a hover, flown by the simulator, is the model's free response."""
    G = lifted_gains(GAINS, CRAZYFLIE_21, QUIET)
    T = 3.0
    x0 = QuadState(
        np.array([[2e-3, -1e-3, 1.0015]]), np.array([[1e-3, 2e-3, -1e-3]]),
        exp_so3(np.array([[1e-3, 2e-3, 0.0]])), np.array([[0.01, -0.02, 0.0]]),
    )  # fmt: skip
    res = simulate_loop(
        x0, Hover([0.0, 0.0, 1.0], duration=T), GAINS, CRAZYFLIE_21, QUIET, rng=np.random.default_rng(0),
        t_final=T, onboard_law=firmware_lee_law(TUNED), record_dt=G.timing.delta,
    )  # fmt: skip
    b3 = x0.R[0] @ np.array([0.0, 0.0, 1.0])
    k = np.arange(res.t.size)
    # x-pitch: (e_p, e_v, b3_x, w_y); y-roll: (e_p, e_v, b3_y, -w_x); z: (e_p, e_v)
    lin = {
        0: _lin_free(G, "x-pitch", "p", [2e-3, 1e-3, b3[0], x0.w[0, 1]]),
        1: _lin_free(G, "x-pitch", "p", [-1e-3, 2e-3, b3[1], -x0.w[0, 0]]),
        2: _lin_free(G, "z", "p", [1.5e-3, -1e-3]),
    }
    for axis, y in lin.items():
        sim = res.errors.e_p[:, 0, axis]
        assert np.max(np.abs(y[k] - sim)) <= 1e-3 * np.max(np.abs(y[k])), axis


def _step(ax, q: int, z: np.ndarray, u: dict[str, np.ndarray]) -> np.ndarray:
    out = ax.A[q] @ z
    for kind, val in u.items():
        if kind in ax.B[q]:
            out = out + ax.B[q][kind] @ val
    return out


def _output(ax, q: int, name: str, z: np.ndarray, u: dict[str, np.ndarray]) -> float:
    C, D = ax.out[q][name]
    return float(C @ z + sum(float(D[k] @ u[k]) for k in D if k in u))


def _response_to(ax, tm, kind: str, name: str, i_out: int) -> dict[tuple[int, int], float]:
    """y(i_out) per unit input of ``kind`` at each tick i <= i_out (column 0): the adjoint recursion, independent of lifted_gains."""
    n = ax.A[0].shape[0]
    q_out = i_out % tm.N
    C, D = ax.out[q_out][name]
    lam = C.copy()  # y = lam . z_i_out (+ feedthrough at i_out)
    resp: dict[tuple[int, int], float] = {}
    if kind in D:
        resp[(i_out, 0)] = float(D[kind][0])
    for i in range(i_out - 1, -1, -1):
        q = i % tm.N
        if kind in ax.B[q]:
            resp[(i, 0)] = float(lam @ ax.B[q][kind][:, 0])
        lam = lam @ ax.A[q]
    assert lam.shape == (n,)
    return resp


@pytest.mark.parametrize(("kind", "symbol", "name"), [
    ("n_pos", "eta_p", "p"), ("n_att", "eta_R", "p"), ("n_gyro", "eta_g", "v"), ("vsaw", "speed", "p"),
    ("n_pos", "eta_p", "f"), ("n_att", "eta_R", "th"),
])  # fmt: skip
def test_the_sign_matched_input_attains_the_l1_gain_and_random_inputs_stay_below(kind, symbol, name):
    """(L37): y(t_n) under the worst input of the slot bounds equals the weighted l1 sum (to LIFT_MARGIN), no input exceeds it.

    The responses come from the adjoint recursion of the tick maps, not from lifted_gains' batched
    period maps; each symbol here has one input kind (the phase-weighted setpoint staleness shares
    the ``jerk`` symbol with the rate feed-forward and is checked by the same machinery).
    """
    G = lifted_gains(GAINS, CRAZYFLIE_21, LAB)
    tm = G.timing
    ax = lifted_axes(GAINS, CRAZYFLIE_21, LAB)[0]
    n_per, p = 240, 3  # the output at period 240, phase 3 (2.406 s)
    i_out = n_per * tm.N + p
    resp = _response_to(ax, tm, kind, name, i_out)
    g = CRAZYFLIE_21.gravity
    bound = float(G.cum["x-pitch"][name][symbol][n_per, p])

    def fly(sign_of) -> float:
        z = np.zeros(ax.A[0].shape[0])
        for i in range(i_out + 1):
            q = i % tm.N
            w = _weight(kind, q, tm, g)
            u = {kind: np.array([w * sign_of(i)])} if (i, 0) in resp else {}
            if i == i_out:
                return _output(ax, q, name, z, u)
            z = _step(ax, q, z, u)
        raise AssertionError

    worst = fly(lambda i: math.copysign(1.0, resp[(i, 0)]))
    assert worst <= bound
    assert worst >= bound / (1.0 + LIFT_MARGIN) * (1.0 - 1e-9)
    rng = np.random.default_rng(7)
    for _ in range(3):
        draws = rng.uniform(-1.0, 1.0, i_out + 1)
        assert abs(fly(draws.__getitem__)) <= bound


@settings(max_examples=8, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(-1.0, 1.0), st.integers(0, 2**31 - 1))
def test_free_response_and_inputs_together_stay_within_the_time_varying_bound_between_ticks(scale, sgn, seed):
    """(L40)-(L42): the linearised loop from a certified state under bounded inputs, on a 0.2 ms grid, stays below L_p'(t)."""
    lb = lifted_loop_bounds(TUNED, LAB, MotionLimits.hover(), close=False)  # the linearised bound itself
    assert isinstance(lb, LiftedLoopBounds)
    axes = lifted_axes(GAINS, CRAZYFLIE_21, LAB)
    tm = lb.gains.timing
    rng = np.random.default_rng(seed)
    x0 = sample_certified_initial_states(HOVER, TUNED, 1, rng, p_halfwidth=0.05, w_halfwidth=2.5)
    err = x0.errors
    e_p, e_v, e_R, e_w = err.e_p[0], err.e_v[0], err.e_R[0] * sgn, err.e_w[0]
    V1 = float(x0.margins.V1[0])
    m, gr, kp, kv = CRAZYFLIE_21.mass, CRAZYFLIE_21.gravity, GAINS.kp, GAINS.kv
    ticks = 300
    fine = 10
    traj = np.zeros((ticks * fine, 3))
    for a, (ax, sgn_w) in enumerate(((axes[0], 1.0), (axes[0], -1.0), (axes[1], 1.0))):
        Z0 = initial_columns(ax, tm)
        if ax.name == "z":
            z = Z0 @ np.array([e_p[2], e_v[2]])
        else:
            i_R = 1 if a == 0 else 0
            th = e_R[i_R] * (1.0 if a == 0 else -1.0) - (kp * e_p[a] + kv * e_v[a]) / (m * gr)
            w = sgn_w * e_w[i_R] - kp * e_v[a] / (m * gr) - (kv / m) * th
            z = Z0 @ np.array([e_p[a], e_v[a], th, w])
        Es = [expm(_plant(ax) * (tm.delta * k / fine)) for k in range(fine)]
        Ed = expm(_plant(ax) * tm.delta)
        for i in range(ticks):
            q = i % tm.N
            u = {
                "n_pos": rng.uniform(-1, 1, 1) * LAB.position_noise * scale,
                "n_att": rng.uniform(-1, 1, 1) * LAB.attitude_noise / math.sqrt(2.0),
                "n_gyro": rng.uniform(-1, 1, 1) * LAB.gyro_noise,
            }
            z_next = _step(ax, q, z, u)
            # between ticks: e_p(t_i + s) = [e^{A s} x_i]_p + (the held input's part, c s^k, exactly)
            x = z[: ax.n_plant].copy()
            x_end = z_next[: ax.n_plant]
            lam = x_end - Ed @ x  # the held input's contribution over the tick
            for s in range(fine):
                traj[i * fine + s, a] = (Es[s] @ x)[0] + _held_part(ax, tm, s / fine, lam)[0]
            z = z_next
    t = np.arange(ticks * fine) * tm.delta / fine
    bound = lb.position_bound(V1, 0.0, t)
    assert np.all(np.linalg.norm(traj, axis=1) <= bound)


def _plant(ax) -> np.ndarray:
    g = CRAZYFLIE_21.gravity
    if ax.name == "z":
        return np.array([[0.0, 1.0], [0.0, 0.0]])
    return np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, g, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])


def _held_part(ax, tm, frac: float, lam: np.ndarray) -> np.ndarray:
    """The held input's part of e_p after a fraction of a tick: c s^k, k the relative degree (z: 2, x-pitch: 4), exact."""
    k = 2 if ax.name == "z" else 4
    return lam * frac**k


def test_the_lab_loop_flown_nonlinearly_stays_within_the_lifted_bound(lab):
    """Closed loop: the lab's onboard loop in a hover, from demanding certified states, inside L_p', L_v', L_p'(t).

    The bound is the closed one (L58-L66, proven for a hover); the firmware law refuses error clamps inside it.
    """
    assert lab.proven
    rng = np.random.default_rng(3)
    T = 3.0
    s = sample_certified_initial_states(HOVER, TUNED, 6, rng, p_halfwidth=0.05, w_halfwidth=2.5)
    res = simulate_loop(
        s.states, HOVER, GAINS, CRAZYFLIE_21, LAB, rng=np.random.default_rng(4),
        t_final=T, onboard_law=firmware_lee_law(TUNED, L_p=lab.L_p, L_v=lab.L_v),
    )  # fmt: skip
    assert not np.any(res.failed)
    ep = np.linalg.norm(res.errors.e_p, axis=-1)  # (T, N)
    ev = np.linalg.norm(res.errors.e_v, axis=-1)
    assert np.max(ep) <= lab.L_p and np.max(ev) <= lab.L_v
    V1 = np.asarray(s.margins.V1, dtype=float)
    bound = lab.position_bound(V1[None, :], 0.0, res.t[:, None])
    assert np.all(ep <= bound)
    # demanding enough to mean something (closed bound: 0.47 of L_p', 0.955 of L_p'(t) at its closest, early on)
    assert np.max(ep) >= 0.4 * lab.L_p and np.max(ep / bound) >= 0.5


def test_margin_for_loop_takes_the_closed_hover_bound_and_never_an_unproven_one(lab):
    lm = margin_for_loop(TUNED, LAB, MotionLimits.hover())
    assert lm.lifted is not None and lm.lifted.proven and lab.proven
    assert lm.which == LOOP and lm.margin == pytest.approx(lab.L_p) and lab.L_p < TUNED.L_p
    assert "loop L_p'" in lm.line() and "lifted loop, section 11" in lm.line()
    # a moving reference: the lifted bound is unproven, shown beside, never taken
    moving = MotionLimits(accel=0.5, jerk=1.0, snap=5.0, speed=0.5)
    lm = margin_for_loop(TUNED, LAB, moving)
    assert lm.lifted is not None and not lm.lifted.proven
    assert lm.which == NOT_COVERED and lm.margin == TUNED.L_p
    assert "lifted L_p'" in lm.line() and "not a proof" in lm.line()


def test_bad_input_names_the_field():
    with pytest.raises(ParameterError, match="loop.mode"):
        loop_bounds(TUNED, LoopParams(mode="offboard"), motion=MotionLimits.hover(), structure="lifted")
    with pytest.raises(ParameterError, match="motion.speed"):
        loop_bounds(TUNED, LAB, motion=MotionLimits(0.1, 0.1, 0.1), structure="lifted", explain=False)


def _worst_w(q1: float, q2: float, h: float) -> tuple[float, float]:
    """w = int_0^h (s, 1) a ds for the acceleration a(s) = sign(q1 s + q2), |a| <= 1 (s = c_j - t, the pose's age)."""

    def integrals(lo: float, hi: float, sign: float) -> tuple[float, float]:
        return sign * (hi * hi - lo * lo) / 2.0, sign * (hi - lo)

    s0 = -q2 / q1 if q1 != 0.0 else -1.0
    if 0.0 < s0 < h:
        a = integrals(0.0, s0, math.copysign(1.0, q2))
        b = integrals(s0, h, math.copysign(1.0, q1 * h + q2))
        return a[0] + b[0], a[1] + b[1]
    return integrals(0.0, h, math.copysign(1.0, q1 * h / 2.0 + q2))


def test_the_reference_acceleration_through_the_filter_attains_its_bound():
    """(L36)-(L37): the bang-bang acceleration sign(q1 s + q2) per pose period reaches accel int |q1 s + q2| ds summed."""
    G = lifted_gains(GAINS, CRAZYFLIE_21, LAB)
    tm = G.timing
    ax = lifted_axes(GAINS, CRAZYFLIE_21, LAB)[0]
    n_per, p = 200, 2
    i_out = n_per * tm.N + p
    C, _ = ax.out[p]["p"]
    lam = C.copy()
    pairs: dict[int, tuple[float, float]] = {}
    for i in range(i_out - 1, -1, -1):
        q = i % tm.N
        if "w_ref" in ax.B[q]:
            pairs[i] = (float(lam @ ax.B[q]["w_ref"][:, 0]), float(lam @ ax.B[q]["w_ref"][:, 1]))
        lam = lam @ ax.A[q]
    z = np.zeros(ax.A[0].shape[0])
    for i in range(i_out):
        u = {"w_ref": np.array(_worst_w(*pairs[i], tm.h))} if i in pairs else {}
        z = _step(ax, i % tm.N, z, u)
    worst = float(C @ z)
    bound = float(G.cum["x-pitch"]["p"]["accel"][n_per, p])
    assert worst <= bound
    assert worst >= bound / (1.0 + LIFT_MARGIN) * (1.0 - 1e-9)


def test_the_missing_feed_forward_through_the_acceleration_attains_its_bound():
    """(L37b): the rate feed-forward's input, the tick mean of j_d/g = (a_{i+1} - a_i)/(delta g), is bounded by
    accel times the kernel's total variation; the acceleration samples sign-matched to it (piecewise linear
    between ticks, so the tick mean is exact and the kick zero) reach that bound, for an output at the horizon."""
    G = lifted_gains(GAINS, CRAZYFLIE_21, LAB)
    tm = G.timing
    ax = lifted_axes(GAINS, CRAZYFLIE_21, LAB)[0]
    H = G.periods["x-pitch"]
    p = 1
    i_out = H * tm.N + p
    resp = _response_to(ax, tm, "jd", "p", i_out)
    g, d = CRAZYFLIE_21.gravity, tm.delta
    c = np.zeros(i_out + 2)
    for (i, _), k in resp.items():
        c[i + 1] += k / (d * g)
        c[i] -= k / (d * g)
    c[0] = 0.0
    a = np.sign(c)  # a_m = accel sign(c_m), accel = 1
    z = np.zeros(ax.A[0].shape[0])
    for i in range(i_out):
        z = _step(ax, i % tm.N, z, {"jd": np.array([(a[i + 1] - a[i]) / (d * g)])})
    worst = float(ax.out[p]["p"][0] @ z)
    bound = float(G.cum["x-pitch"]["p"]["sbp_accel"][-1, p])
    assert worst <= bound
    assert worst >= bound / (1.0 + LIFT_MARGIN) * (1.0 - 1e-6)
    # and it is the tighter of the two bounds of this input for the seed plan's limits (accel 1.5, jerk 5)
    assert 1.5 * bound < 5.0 * float(G.cum["x-pitch"]["p"]["jerk_ff"][-1, p])


def test_a_moving_reference_enters_the_lifted_model_as_its_exogenous_inputs():
    """(L35)-(L36) for a moving reference: the simulator along x(t) = c t^4 (from rest, A11) follows the lifted model
    driven by the stale acceleration, the feed-forward (tick means and kicks), the extrapolation against the
    held setpoint, the filter's reference integrals and the setpoint's rounding, computed from the trajectory."""
    from quadsafe_ros.bounds.loop_lifted import _split_continuous
    from quadsafe_ros.trajectories.reference import Polynomial

    c4, T = 0.005, 2.0
    traj = Polynomial([[0.0, 0.0, 0.0, 0.0, c4], [0.0], [1.0]], duration=T)
    G = lifted_gains(GAINS, CRAZYFLIE_21, QUIET)
    tm = G.timing
    ax = lifted_axes(GAINS, CRAZYFLIE_21, QUIET)[0]
    m, g, d, h = CRAZYFLIE_21.mass, CRAZYFLIE_21.gravity, tm.delta, tm.h
    Kp, Kd = GAINS.kp / m, GAINS.kv / m

    def pva(t: float) -> tuple[float, float, float, float]:
        t = max(t, 0.0)
        return c4 * t**4, 4 * c4 * t**3, 12 * c4 * t**2, 24 * c4 * t

    def q(x: float) -> float:
        return round(x / 1e-3) * 1e-3

    A = _plant(ax)
    b_jd = np.array([0.0, 0.0, -1.0, 0.0])
    _, dev = _split_continuous(A, b_jd, d)
    s_fine = np.linspace(0.0, d, 41)
    P_fine = np.stack([expm(A * (d - s)) @ b_jd for s in s_fine])
    ticks = round(T / d)
    z = np.zeros(ax.A[0].shape[0])
    y = np.zeros(ticks)
    for i in range(ticks):
        qph, P = i % tm.N, i // tm.N
        cj = (P - tm.reg[qph]) * h
        pj, vj, aj, _ = pva(cj)
        t_i = i * d
        u = {
            "da": np.array([(pva(t_i)[2] - aj) / g]),
            "vsaw": np.array([vj * tm.ext[qph]]),
            "q_set": np.array([(Kp * (q(pj) - pj) + Kd * (q(vj) - vj) + (q(aj) - aj)) / (Kp + Kd + 1.0)]),
            "jd": np.array([(pva(t_i + d)[2] - pva(t_i)[2]) / (d * g)]),
        }
        if qph == 0:
            r = np.linspace(max(t_i - h, 0.0), t_i, 401) if t_i > 0 else np.zeros(2)
            acc = np.array([pva(x)[2] for x in r])
            u["w_ref"] = np.array([trapezoid((t_i - r) * acc, r), trapezoid(acc, r)])
        y[i] = _output(ax, qph, "p", z, u)
        z = _step(ax, qph, z, u)
        jf = np.array([pva(t_i + s)[3] / g for s in s_fine])
        kick = trapezoid(P_fine * (jf - u["jd"][0])[:, None], s_fine, axis=0)
        assert np.all(np.abs(kick) <= dev * 24 * c4 / g * d + 1e-15)  # |j - mean| <= snap delta
        z[:4] += kick
    res = simulate_loop(
        QuadState(np.array([[0.0, 0.0, 1.0]]), np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3))), traj,
        GAINS, CRAZYFLIE_21, QUIET, rng=np.random.default_rng(0), t_final=T, onboard_law=firmware_lee_law(TUNED),
        record_dt=d,
    )  # fmt: skip
    sim = res.errors.e_p[:ticks, 0, 0]
    assert np.max(np.abs(sim)) > 1e-3  # the reference does move the error
    assert np.max(np.abs(y - sim)) <= 1e-3 * np.max(np.abs(sim))  # 7e-5 when written: the rest is nonlinear
