"""The closure of the hover remainder, (L58)-(L66) of docs/loop_bounds.md: each step against brute force.

- (L58)-(L61) the certified initial set's exact map into the lifted coordinates (b3_xy(0), the rate pair,
  the twist psi(0), w_z(0)) differs from the linear map (L40) by at most the bounds, for states built through
  the geometric controller's own R_d(0) and omega_d(0) (hypothesis);
- (L64) the blocked convolution bounds the slot-by-slot response (L57.2) and equals it on the near lags;
  (L63) the late bound covers the response beyond the window of the window's inputs and the later ones;
- (L65) the lab hover closes: the strict post-fixed point is re-checked here, the bound is proven and lies
  between the linearised bound and the ideal loop's; a 10x initial set is refused, naming the quantity that
  does not contract; a moving reference stays unproven.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds import MotionLimits, uniform_bounds
from quadsafe_ros.bounds import lifted_closure as lc
from quadsafe_ros.bounds.lifted_initial import certified_set_radii, initial_map_bounds
from quadsafe_ros.bounds.lifted_remainder import twist_angle
from quadsafe_ros.bounds.loop_envelopes import Inadmissible
from quadsafe_ros.bounds.loop_lifted_bounds import CLOSED_HOVER, NOT_CLOSED_MOVING, lifted_loop_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import geometric_controller
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams
from quadsafe_ros.trajectories.reference import Hover

GAINS = ControlGains(0.05, 0.01983472033257419, 0.03330209451269418, 0.0010276704202142226)
VEH = CRAZYFLIE_21
TUNED = uniform_bounds(VEH, GAINS, 0.5298, 0.6716, Limits(), InitialSetParams())
LAB = LoopParams()
M, G = VEH.mass, VEH.gravity
D0 = Hover([0.0, 0.0, 1.0], duration=3.0).flat_output(np.array([0.0]))

vec = st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3))).map(np.array)


def _scaled(v: np.ndarray, r: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (r / n) if n > 1e-9 else np.zeros(3)


@settings(max_examples=150, deadline=None)
@given(vec, st.floats(0.0, 1.0), vec, st.floats(0.0, 1.0), vec, st.floats(0.0, 0.5), vec, st.floats(0.0, 4.0))
def test_the_exact_initial_map_stays_within_its_bounds(ep, sp, ev, sv, phi, a, w, sw):
    """(L58)-(L61): from (e_p, e_v, R = R_d(0) exp(hat(phi)), w) the thesis's errors (2.17)-(2.20), then the lifted
    coordinates exactly, against the linear map (L40) plus the bounds at the sample's own radii."""
    e_p, e_v, ph, w = _scaled(ep, sp), _scaled(ev, sv), _scaled(phi, a), _scaled(w, sw)
    p = D0.p[:1] + e_p
    probe = QuadState(p, e_v[None], np.eye(3)[None], np.zeros((1, 3)))
    R_d = geometric_controller(probe, D0, GAINS, VEH, "minimal").R_d[0]  # depends on (e_p, e_v) only
    R = R_d @ exp_so3(ph)
    err = geometric_controller(QuadState(p, e_v[None], R[None], w[None]), D0, GAINS, VEH, "minimal").errors
    eR, ew = err.e_R[0], err.e_w[0]
    F_fb = GAINS.kp * e_p + GAINS.kv * e_v
    theta_lin = np.array([eR[1], -eR[0]]) - F_fb[:2] / (M * G)
    omega_lin = np.array([ew[1], -ew[0]]) - GAINS.kp * e_v[:2] / (M * G) - GAINS.kv / M * theta_lin
    F = float(np.linalg.norm(F_fb))
    if F / (M * G - F) >= 0.9:  # outside the lemma's domain (refused there, see the next test)
        return
    b = initial_map_bounds(F, float(np.linalg.norm(e_v)), float(np.linalg.norm(ph)), abs(float(ew[2])),
                           GAINS.kp, GAINS.kv, M, G)  # fmt: skip
    tol = 1e-12
    assert np.linalg.norm(R[:2, 2] - theta_lin) <= b.theta + tol
    assert np.linalg.norm(np.array([w[1], -w[0]]) - omega_lin) <= b.omega + tol
    assert abs(twist_angle(R)) <= b.psi + tol
    assert abs(w[2]) <= b.w_z + tol
    assert np.linalg.norm(R[:2, 2]) <= b.tilt + tol


def test_the_initial_map_of_the_certified_set_is_second_order_and_refuses_outside_its_domain():
    F, V, A, EWxy, EWz = certified_set_radii(TUNED)
    b = initial_map_bounds(F, V, A, EWz, GAINS.kp, GAINS.kv, M, G)
    # the certified set: ||e_R|| <= 0.063 rad, ||e_w|| <= 2.9 rad/s; the map's error is far below both
    assert pytest.approx(0.0633, abs=1e-3) == A and EWxy == pytest.approx(2.94, abs=0.01)
    assert b.theta < 0.03 * A and b.omega < 0.003 * EWxy and b.psi < 1.01 * A + 1e-3
    with pytest.raises(Inadmissible, match="force feedback") as info:
        initial_map_bounds(M * G, V, A, EWz, GAINS.kp, GAINS.kv, M, G)
    assert info.value.quantity == "initial_set"


def _slot_by_slot(K: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(L57.2) sum_{r >= 1} K[r, p] max_q R[k - r, q] + K[0, p] max_{q < p} R[k, q], by loops."""
    n, N = R.shape
    out = np.zeros((n, N))
    Rm = R.max(axis=1)
    for k in range(n):
        for p in range(N):
            out[k, p] = sum(K[r, p] * Rm[k - r] for r in range(1, k + 1)) + (K[0, p] * R[k, :p].max() if p else 0.0)
    return out


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_the_blocked_response_bounds_the_slot_by_slot_one_and_equals_it_near(seed):
    rng = np.random.default_rng(seed)
    H, N, n = 400, 5, 330
    K = rng.uniform(0.0, 1.0, (H + 1, N)) * np.exp(-np.arange(H + 1) / 80.0)[:, None]
    R = rng.uniform(0.0, 1.0, (n, N)) * np.exp(-np.arange(n) / 15.0)[:, None] + 0.01 * rng.uniform(size=(n, N))
    exact = _slot_by_slot(K, R)
    near = 40
    blocked = lc.blocked_response(K, R, near=near)
    assert np.all(blocked >= exact * (1.0 - 1e-12))
    np.testing.assert_allclose(blocked[: near + 1], exact[: near + 1], rtol=1e-12, atol=1e-15)
    assert np.max(blocked / np.maximum(exact, 1e-300)) < 1.5  # the blocks cost little


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 0.05))
def test_the_late_bound_covers_the_response_beyond_the_window(seed, RL):
    """(L63): the window's inputs then RL on every later interval, convolved slot by slot up to the horizon."""
    rng = np.random.default_rng(seed)
    H, N, n = 300, 5, 120
    K = rng.uniform(0.0, 1.0, (H + 1, N)) * np.exp(-np.arange(H + 1) / 60.0)[:, None]
    R = rng.uniform(0.0, 1.0, (n, N)) * np.exp(-np.arange(n) / 10.0)[:, None]
    full = np.concatenate([R, np.full((H - n, N), RL)])
    exact = _slot_by_slot(K, full)[n:]
    assert lc.late_response(K, R, RL) >= float(exact.max()) * (1.0 - 1e-12)


@pytest.fixture(scope="module")
def closed():
    lb = lifted_loop_bounds(TUNED, LAB, MotionLimits.hover())
    lin = lifted_loop_bounds(TUNED, LAB, MotionLimits.hover(), close=False)
    return lb, lin


def test_the_lab_hover_closes_with_a_strict_post_fixed_point(closed):
    lb, lin = closed
    assert lb.proven and lb.remainder == CLOSED_HOVER and not lin.proven
    c = lb.closure
    assert c.ratio <= 1.0
    # the certificate re-checked: (1 + eps) Phi(X) <= X on every tick of the window and beyond it
    mp = lc._Maps(TUNED, LAB, lb.gains, c.window)
    X = {k: c.tube[k] for k in lc.TUBE_KEYS}
    XL = {k: c.late[k] for k in lc.TUBE_KEYS}
    P, PL, _, _ = mp.phi(X, XL)
    for k in lc.TUBE_KEYS:
        assert np.all((1.0 + lc.CLOSURE_EPS) * P[k] <= X[k]) and (1.0 + lc.CLOSURE_EPS) * PL[k] <= XL[k], k
    # above the linearised bound (the remainder costs), below the ideal loop's and the figure
    assert lin.L_p < lb.L_p < TUNED.L_p < 0.2589 and lin.L_v < lb.L_v
    assert lb.L_p == pytest.approx(0.110, abs=0.005)
    # the time-varying bound: the closed tube, at least the linear one at every time
    t = np.linspace(0.0, 30.0, 301)
    assert np.all(lb.position_bound(TUNED.V1_bar, 0.0, t) >= lin.position_bound(TUNED.V1_bar, 0.0, t) - 1e-12)


def test_a_ten_times_larger_initial_set_is_refused_naming_the_quantity():
    big = uniform_bounds(VEH, GAINS, 0.5298, 0.6716, Limits(), InitialSetParams(psi_bar=0.05))
    lb = lifted_loop_bounds(big, LAB, MotionLimits.hover())
    assert not lb.proven and lb.refused.startswith("closure.")
    assert "does not contract" in lb.remainder and "refused" in lb.remainder
    assert lc.NAMES[lb.refused.split(".")[1]] in lb.remainder


def test_a_moving_reference_stays_unproven_and_says_why():
    lb = lifted_loop_bounds(TUNED, LAB, MotionLimits(accel=1.0, jerk=2.0, snap=10.0, speed=1.0))
    assert not lb.proven and lb.remainder == NOT_CLOSED_MOVING and lb.closure is None
    assert math.isfinite(lb.L_p)


def test_the_yaw_response_bounds_the_held_torque_yaw_loop_at_every_tick():
    """(L57.1), (L64): the yaw loop driven, tick by tick, by the sign-matched torque within R stays below the response
    the closure charges at that tick (the input on [t_m, t_m+1) acts from t_m+1 on: causal)."""
    from scipy.linalg import expm

    from quadsafe_ros.bounds.lifted_remainder import yaw_gains
    from quadsafe_ros.bounds.loop_lifted import _zoh

    kR, kw, Jz, d = GAINS.kR, GAINS.kw, float(VEH.J[2, 2]), 0.002
    mp = object.__new__(lc._Maps)
    mp.y, mp.N = yaw_gains(kR, kw, Jz, d, ticks=500), 5
    R = np.exp(-np.arange(500) / 30.0) * np.random.default_rng(1).uniform(0.5, 1.0, 500)
    resp = mp._yaw("psi", "t_rem", R.reshape(100, 5)).reshape(-1)
    Ac = np.array([[0.0, 1.0], [0.0, 0.0]])
    Gt = _zoh(Ac, np.array([0.0, 1.0 / Jz]), d)[1]
    A = expm(Ac * d) + np.outer(Gt, [-kR, -kw])
    assert resp[0] == pytest.approx(float(R.max()) * (mp.y.tail["psi"]["t_rem"]))  # nothing has acted yet
    for T in (1, 2, 5, 40, 200, 499):
        c = np.array([(np.linalg.matrix_power(A, T - 1 - m) @ Gt)[0] for m in range(T)])
        assert float(np.sum(np.abs(c) * R[:T])) <= resp[T] * (1.0 + 1e-12)
