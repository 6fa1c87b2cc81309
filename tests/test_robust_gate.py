"""Specification of the arming gate under measurement noise (docs/loop_bounds.md section 12, G1-G9).

Each bound is checked against brute force: the attitude lemmas (G4, G5) on random rotations and
forces, the estimator's error bounds (G1, G2) on the filter itself, the robust test (G3-G7) on
true states sampled within the error bounds of estimates it accepts, and the gate as flown in the
lab hover (the sampled loop, onboard firmware, 0.5 mm and 1 mm + 2 mrad mocap noise).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds.initial_set import certified_initial
from quadsafe_ros.bounds.loop_bounds import LoopNotAdmissible
from quadsafe_ros.bounds.loop_measurements import kalman_error_gains
from quadsafe_ros.bounds.lyapunov import V1_from_arrays
from quadsafe_ros.bounds.robust_gate import (
    GATE_ESTIMATOR,
    HoverLimits,
    RobustArmingGate,
    desired_attitude_shift,
    estimate_error_bounds,
    gate_room,
    kalman_state_error_gains,
    largest_gate_noise,
    psi_upper,
    require_gate_admissible,
    robust_margins,
)
from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import geometric_controller
from quadsafe_ros.control.tracking_errors import TrackingErrors
from quadsafe_ros.control.velocity_estimator import BatchVelocityEstimator
from quadsafe_ros.crazyflie.onboard_firmware import firmware_lee_law
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3, log_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams
from quadsafe_ros.sim import simulate_loop
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.trajectories.reference import Hover

A_MAX = Limits().a_max
TUNED = uniform_bounds(
    CRAZYFLIE_21, ControlGains(0.05, 0.0197, 0.0333, 0.001027), 0.5294, 0.6715, A_MAX, InitialSetParams()
)
SEED = uniform_bounds(CRAZYFLIE_21, ControlGains(0.05, 0.03, 0.005, 0.001), 0.5468, 0.6124, A_MAX, InitialSetParams())
LAB = LoopParams()  # 100 Hz, 20 ms, 0.5 mm + 2 mrad, onboard
P0 = np.array([0.0, 0.0, 1.0])
HOVER = FlatOutput.constant(P0, 0.0)


def _ball(rng: np.random.Generator, r: float, n: int, surface: float = 0.3) -> np.ndarray:
    """n vectors in the ball of radius r, a fraction ``surface`` of them on its sphere (the worst cases)."""
    x = rng.normal(size=(n, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    scale = np.where(rng.uniform(size=(n, 1)) < surface, 1.0, rng.uniform(size=(n, 1)) ** (1.0 / 3.0))
    return x * r * scale


def _angle(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    return np.linalg.norm(log_so3(np.swapaxes(A, -1, -2) @ B), axis=-1)


def _psi(Rd: np.ndarray, R: np.ndarray) -> np.ndarray:
    return 0.5 * (3.0 - np.trace(np.swapaxes(Rd, -1, -2) @ R, axis1=-2, axis2=-1))


# --------------------------------------------------------------------------- (G4), (G5)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 3.0), st.floats(0.0, 0.5), st.floats(0.0, 0.5))
def test_psi_under_rotations_of_r_and_r_d_is_bounded_by_g4(seed: int, theta: float, a: float, b: float) -> None:
    rng = np.random.default_rng(seed)
    n = 400
    Rd = exp_so3(_ball(rng, math.pi, n))
    R = Rd @ exp_so3(_ball(rng, theta, n, surface=1.0))
    R2 = R @ exp_so3(_ball(rng, a, n))  # the true attitude within a of the measured one
    Rd2 = exp_so3(_ball(rng, b, n)) @ Rd  # R_d within b (either side: the metric is bi-invariant)
    bound = psi_upper(_psi(Rd, R), a + b)
    assert np.all(_psi(Rd2, R2) <= bound + 1e-12)
    # and it is reached: aligned perturbations add their angles
    if theta + a <= math.pi:
        axis = log_so3(np.swapaxes(Rd, -1, -2) @ R)
        unit = axis / np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-300)
        if theta > 1e-6:
            np.testing.assert_allclose(_psi(Rd, R @ exp_so3(a * unit)), psi_upper(_psi(Rd, R), a), atol=1e-9)


def _desired_R(F: np.ndarray) -> np.ndarray:
    """The controller's minimal R_d (2.28) of the desired force F (N, 3): e_p chosen so that F_d = F."""
    m, kp = SEED.vehicle.mass, SEED.gains.kp
    n = F.shape[0]
    e_p = (m * SEED.vehicle.gravity * np.array([0.0, 0.0, 1.0]) - F) / kp
    state = QuadState(P0 + e_p, np.zeros((n, 3)), np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3)))
    out = geometric_controller(state, HOVER, SEED.gains, SEED.vehicle)
    np.testing.assert_allclose(out.F_d, F, atol=1e-9)
    return out.R_d


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 1.2), st.floats(0.001, 0.9))
def test_the_minimal_desired_attitude_moves_at_most_g5_under_a_force_error(seed: int, tilt: float, rel: float) -> None:
    rng = np.random.default_rng(seed)
    n = 300
    mg = SEED.vehicle.mass * SEED.vehicle.gravity
    axis = _ball(rng, 1.0, n, surface=1.0) * np.array([1.0, 1.0, 0.0])
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    F = (exp_so3(tilt * axis) @ np.array([0.0, 0.0, 1.0])) * mg * rng.uniform(0.5, 1.5, (n, 1))
    dF = rel * np.linalg.norm(F, axis=1)
    bound, _ = desired_attitude_shift(F, dF)
    F2 = F + _ball(rng, 1.0, n, surface=0.7) * dF[:, None]
    assert np.all(_angle(_desired_R(F), _desired_R(F2)) <= bound + 1e-9)


# --------------------------------------------------------------------------- (G1), (G2)


def test_the_kalman_error_bounds_hold_for_the_filter_and_are_nearly_reached() -> None:
    g = kalman_state_error_gains(GATE_ESTIMATOR, 100.0)
    assert g.noise_v == pytest.approx(21.4, rel=0.01)  # the controller's filter: 67.6 (L20a)
    eta, A, dt, steps = 1e-3, 0.3, 0.01, 300
    err = estimate_error_bounds(replace(LAB, position_noise=eta), GATE_ESTIMATOR, HoverLimits(accel=A))
    rng = np.random.default_rng(0)
    n = 256
    # the last run: no acceleration, the noise of each axis the sign of its velocity kernel (the worst case)
    K = np.array(kalman_error_gains(GATE_ESTIMATOR, 100.0).gain)
    Phi = (np.eye(2) - np.outer(K, [1.0, 0.0])) @ np.array([[1.0, dt], [0.0, 1.0]])
    kern = [(np.linalg.matrix_power(Phi, j) @ K)[1] for j in range(steps)]
    f = BatchVelocityEstimator(GATE_ESTIMATOR)
    p, v = np.zeros((n, 3)), np.zeros((n, 3))
    f.start(0.0, p, v, np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3)), period=dt)
    worst_p = worst_v = 0.0
    for k in range(1, steps + 1):
        a = _ball(rng, A, n)
        a[-1] = 0.0
        p, v = p + v * dt + 0.5 * a * dt * dt, v + a * dt  # a constant over each period
        noise = rng.uniform(-eta, eta, (n, 3))
        noise[-1] = eta * np.sign(kern[steps - k])
        f.update(k * dt, p + noise, None)
        worst_p = max(worst_p, float(np.max(np.linalg.norm(f.x[:, 0] - p, axis=1))))
        worst_v = max(worst_v, float(np.max(np.linalg.norm(f.x[:, 1] - v, axis=1))))
    assert worst_p <= err.position and worst_v <= err.velocity
    reached = float(np.linalg.norm(f.x[-1, 1] - v[-1]))
    assert reached == pytest.approx(math.sqrt(3.0) * g.noise_v * eta, rel=1e-3)  # the noise part is reached


def test_the_starting_transient_is_part_of_the_bounds_and_decays() -> None:
    err = estimate_error_bounds(LAB)
    assert err.at(0).velocity >= err.velocity + err.hover.speed * 0.99
    assert err.at(400) == err and err.at(100).velocity < err.velocity * 1.01


# --------------------------------------------------------------------------- (G3)-(G7)


def _estimates(rng: np.random.Generator, n: int, scale: float) -> QuadState:
    return QuadState(
        P0 + _ball(rng, 0.05 * scale, n),
        _ball(rng, 0.06 * scale, n),
        exp_so3(_ball(rng, 0.05 * scale, n)),
        _ball(rng, 0.5 * scale, n),
    )


@pytest.mark.parametrize("bounds", [TUNED, SEED], ids=["tuned", "seed"])
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(0.05, 1.0))
def test_every_true_state_within_the_error_bounds_of_an_accepted_estimate_is_in_the_initial_set(
    bounds, seed: int, scale: float
) -> None:
    rng = np.random.default_rng(seed)
    err = estimate_error_bounds(LAB)
    est = _estimates(rng, 64, scale)
    out = geometric_controller(est, HOVER, bounds.gains, bounds.vehicle)
    ok = robust_margins(out, HOVER, bounds, err).ok
    for i in np.flatnonzero(ok):
        m = 300
        true = QuadState(
            est.p[i] + _ball(rng, err.position, m),
            est.v[i] + _ball(rng, err.velocity, m),
            est.R[i] @ exp_so3(_ball(rng, err.attitude, m)),
            est.w[i] + _ball(rng, err.rate, m),
        )
        errors = geometric_controller(true, HOVER, bounds.gains, bounds.vehicle).errors
        assert np.all(certified_initial(errors, bounds)), f"estimate {i} accepted, a hidden true state is outside"


def test_the_robust_test_is_needed_the_estimate_test_alone_admits_true_states_outside() -> None:
    rng = np.random.default_rng(3)
    err = estimate_error_bounds(LAB)
    est = _estimates(rng, 4000, 0.5)
    out = geometric_controller(est, HOVER, TUNED.gains, TUNED.vehicle)
    plain = certified_initial(out.errors, TUNED)
    robust = robust_margins(out, HOVER, TUNED, err).ok
    assert np.all(plain[robust])  # robust implies plain
    assert robust.sum() > 50  # not vacuous
    # an estimate inside (4.62) near its V1 boundary hides true states outside it: push (e_p, e_v) along V1's gradient
    mg = robust_margins(out, HOVER, TUNED, err)
    near = np.flatnonzero(plain & (mg.V1_max < mg.V1))
    e = out.errors
    i = near[np.argmax(V1_from_arrays(e.e_p[near], e.e_v[near], TUNED.gains.kp, TUNED.vehicle.mass, TUNED.c1))]
    kp, m, c1 = TUNED.gains.kp, TUNED.vehicle.mass, TUNED.c1
    gp, gv = kp * e.e_p[i] + c1 * e.e_v[i], m * e.e_v[i] + c1 * e.e_p[i]
    dp, dv = err.position * gp / np.linalg.norm(gp), err.velocity * gv / np.linalg.norm(gv)
    true = QuadState(est.p[i : i + 1] + dp, est.v[i : i + 1] + dv, est.R[i : i + 1], est.w[i : i + 1])
    assert not certified_initial(geometric_controller(true, HOVER, TUNED.gains, TUNED.vehicle).errors, TUNED)[0]


# --------------------------------------------------------------------------- (G8), (G9)


def test_the_lab_loop_leaves_the_gate_room_and_larger_noise_is_refused_naming_the_largest() -> None:
    assert gate_room(TUNED, LAB).ok and gate_room(SEED, LAB).ok
    assert require_gate_admissible(TUNED, LoopParams.ideal()) is None
    largest = largest_gate_noise(TUNED, LAB, "position_noise")
    assert 0.001 < largest < 0.002  # 1.31 mm for the lab's initial set
    assert gate_room(TUNED, replace(LAB, position_noise=largest)).ok
    assert not gate_room(TUNED, replace(LAB, position_noise=largest * 1.01)).ok
    with pytest.raises(LoopNotAdmissible) as exc:
        require_gate_admissible(TUNED, replace(LAB, position_noise=0.005))
    assert exc.value.field == "loop.position_noise" and exc.value.largest == pytest.approx(largest, rel=2e-3)
    assert f"exceeds the largest {largest:.4g} m" in str(exc.value) and "(4.62)" in str(exc.value)
    with pytest.raises(LoopNotAdmissible) as exc:
        require_gate_admissible(SEED, replace(LAB, attitude_noise=0.01))
    assert exc.value.field == "loop.attitude_noise" and 0.002 < exc.value.largest < 0.01
    assert gate_room(SEED, replace(LAB, attitude_noise=exc.value.largest)).ok


def test_bad_gate_inputs_are_refused_naming_the_field() -> None:
    with pytest.raises(ParameterError, match="hover.accel"):
        HoverLimits(accel=float("nan"))
    with pytest.raises(ParameterError, match="attitude"):
        RobustArmingGate(LAB, attitude="yaw")
    with pytest.raises(ParameterError, match="quantity"):
        largest_gate_noise(TUNED, LAB, "latency")


def test_the_gate_restarts_on_a_gap_and_never_passes_a_non_finite_pose() -> None:
    gate = RobustArmingGate(LAB)
    assert not gate.check(HOVER, TUNED)  # nothing heard
    for k in range(200):
        gate.observe(k * 0.01, P0, np.eye(3))
    assert gate.check(HOVER, TUNED)
    gate.observe(2.5, P0, np.eye(3))  # a gap: the estimator restarts, its start's error is back
    assert not gate.check(HOVER, TUNED)
    gate.observe(2.51, [np.nan, 0.0, 1.0], np.eye(3))
    assert not gate.check(HOVER, TUNED)


# --------------------------------------------------------------------------- the lab hover, flown


@pytest.mark.parametrize(
    ("noise", "model", "tf"),
    [(0.0005, "bounded", 4.0), (0.001, "bounded", 4.0), (0.001, "gaussian", 6.0)],
    ids=["0.5mm", "1mm", "1mm-gaussian"],
)
def test_the_lab_hover_arms_within_seconds_under_noise_and_the_true_state_is_certified(
    noise: float, model: str, tf: float
) -> None:
    """The sampled loop's lab hover (onboard firmware, 20 ms) with the gate hearing mocap noise.

    ``bounded``: errors within the declared bounds (H3): wherever the gate holds, the truth is in
    (4.62). ``gaussian``: as sim_node draws them with noise_distribution:=gaussian, Gaussians whose std is the bound (the
    issue's measured case, where the estimate gate never holds): the robust gate still arms.
    """
    loop = replace(LAB, position_noise=noise)
    x0 = QuadState(
        np.array([[0.01, -0.01, 1.005]]), np.zeros((1, 3)), exp_so3(np.array([[0.01, 0.0, 0.0]])), np.zeros((1, 3))
    )
    r = simulate_loop(
        x0, Hover(P0, duration=tf), TUNED.gains, CRAZYFLIE_21, loop, rng=np.random.default_rng(1),
        t_final=tf, record_dt=0.01, onboard_law=firmware_lee_law(TUNED),
    )  # fmt: skip
    # the hover assumption of (G2) on the simulated truth
    hv = HoverLimits()
    dt = np.diff(r.t)[:, None]
    assert np.max(np.linalg.norm(np.diff(r.v[:, 0], axis=0) / dt, axis=1)) <= hv.accel
    assert np.max(np.linalg.norm(r.w[:, 0], axis=1)) <= hv.rate
    # the gate hears the mocap: the truth plus errors
    rng = np.random.default_rng(2)
    n = r.t.size
    if model == "bounded":
        p_meas = r.p[:, 0] + rng.uniform(-noise, noise, (n, 3))
        R_meas = r.R[:, 0] @ exp_so3(_ball(rng, loop.attitude_noise, n))
    else:
        p_meas = r.p[:, 0] + rng.normal(0.0, noise, (n, 3))
        R_meas = r.R[:, 0] @ exp_so3(rng.normal(0.0, loop.attitude_noise, (n, 3)))
    gate = RobustArmingGate(loop)
    held = np.zeros(n, dtype=bool)
    for k in range(n):
        gate.observe(r.t[k], p_meas[k], R_meas[k])
        held[k] = gate.holds(HOVER, TUNED, valid=True, t=r.t[k], start_time=0.0)
    truth = TrackingErrors(*(getattr(r.errors, f)[:, 0] for f in ("e_p", "e_v", "e_R", "e_w", "Psi")))
    inside = certified_initial(truth, TUNED)
    if model == "bounded":
        assert np.all(inside[held])  # wherever the gate holds, the true state is in (4.62)
    run = 0
    armed = None
    for k in range(n):
        run = run + 1 if held[k] else 0
        if run > 50:  # held for arm_hold_s = 0.5 s
            armed = k
            break
    assert armed is not None and r.t[armed] < tf - 0.5, f"did not arm (held {held.mean():.0%} of poses)"
    assert inside[armed]


def test_the_controllers_gate_is_robust_where_the_gains_leave_it_room_else_the_estimates() -> None:
    from quadsafe_ros.bounds.initial_set import WEBOTS_GATE
    from quadsafe_ros.bounds.robust_gate import LoopArmingGate

    gate = LoopArmingGate(LAB, "minimal", WEBOTS_GATE)
    assert "error bounds" in gate.select(TUNED) and gate.active
    assert gate_room(TUNED, LAB, holding=True).ok and not gate_room(SEED, LAB, holding=True).ok
    note = gate.select(SEED)  # kR = 0.005: the e_w budget 1.5e-5 cannot hold the differenced rates' error
    assert not gate.active and "NOT certified" in note and "e_w 1.26" in note
    for loop, attitude, why in ((LoopParams.ideal(), "minimal", "exact poses"), (LAB, "yaw", "minimal R_d only")):
        g = LoopArmingGate(loop, attitude, WEBOTS_GATE)
        assert why in g.select(TUNED) and not g.active
    # the estimate gate is the thresholds' test on the controller's errors
    zero = geometric_controller(
        QuadState(P0[None], np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3))), HOVER, SEED.gains, SEED.vehicle
    ).errors
    assert gate.holds(zero, HOVER, SEED, valid=True, t=1.0, start_time=0.0)
    assert not gate.holds(zero, HOVER, SEED, valid=False, t=1.0, start_time=0.0)
    gate.select(TUNED)  # the robust gate has heard nothing yet: it does not hold whatever the errors
    assert not gate.holds(zero, HOVER, TUNED, valid=True, t=1.0, start_time=0.0)
