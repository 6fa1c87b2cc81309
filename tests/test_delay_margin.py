"""The lifted linearisation of the sampled, delayed loop and its delay margin (bounds/delay_margin.py).

The specification: (1) the linearisation is the derivative of the real controllers
(geometric_controller (2.23), the firmware's Lee) at hover; (2) the lifted discrete model
is the continuous linear loop with the hold and the latency, sample for sample, checked
against a fine-step simulation that uses the project's own VelocityEstimator; (3) the
delay margin is where the spectral radius crosses 1, and it reproduces the figures issue 11
measured; (4) properties (margin monotone in kR offboard, continuity in the latency); (5) the
nonlinear loop (rigid body, geometric_controller, the estimator) is stable below the margin
and diverges above it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds.delay_margin import (
    MAX_LATENCY,
    delay_margin,
    kalman_gain,
    linear_torque,
    sampled_loop,
    spectral_radius,
)
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import geometric_controller
from quadsafe_ros.control.velocity_estimator import VelocityEstimator, VelocityEstimatorParams
from quadsafe_ros.crazyflie.firmware_gains import lee_firmware_control, lee_firmware_gains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3, log_so3
from quadsafe_ros.model.dynamics import dynamics
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.trajectories.flat_output import FlatOutput

V = CRAZYFLIE_21
THESIS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)
TUNED = ControlGains(kp=0.05, kv=0.01975, kR=0.03330, kw=0.001028)  # issue 11's "tuned gains"
MOCAP = LoopParams(mode="offboard", rate_source="mocap")
GYRO = LoopParams(mode="offboard", rate_source="gyro")
ONBOARD = LoopParams()  # the default: onboard, gyro, 100 Hz, 20 ms


# ---------------------------------------------------------------------------
# (1) The linearisation is the derivative of the controllers at hover
# ---------------------------------------------------------------------------


def _hover_state(p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), theta=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)) -> QuadState:
    return QuadState.from_arrays(np.array(p), np.array(v), exp_so3(np.array(theta)), np.array(w))


def _jacobian(f, n: int, h: float = 1e-6) -> np.ndarray:
    return np.array([(f(h * e) - f(-h * e)) / (2 * h) for e in np.eye(n)]).T


@pytest.mark.parametrize("gains", [THESIS, TUNED, ControlGains(0.3, 0.1, 0.02, 0.004)])
def test_linear_torque_is_the_derivative_of_the_geometric_controller_at_hover(gains):
    vehicle = VehicleParams(mass=0.04, inertia=(2.0e-5, 3.0e-5, 5.0e-5))  # J_xx != J_yy
    hover = FlatOutput.constant(np.zeros(3))

    def out(state: QuadState):
        return geometric_controller(state, hover, gains, vehicle)

    # x-pitch: (x, v_x, theta_2, w_2) -> tau_2
    def pitch(d):
        return out(_hover_state((d[0], 0, 0), (d[1], 0, 0), (0, d[2], 0), (0, d[3], 0))).tau[0, 1]

    np.testing.assert_allclose(_jacobian(pitch, 4), linear_torque(gains, vehicle, 3.0e-5), rtol=1e-6)

    # y-roll: (y, v_y, -theta_1, -w_1) -> -tau_1
    def roll(d):
        return -out(_hover_state((0, d[0], 0), (0, d[1], 0), (-d[2], 0, 0), (-d[3], 0, 0))).tau[0, 0]

    np.testing.assert_allclose(_jacobian(roll, 4), linear_torque(gains, vehicle, 2.0e-5), rtol=1e-6)

    # z: (z, v_z) -> f - m g; yaw: (theta_3, w_3) -> tau_3
    def thrust(d):
        return out(_hover_state((0, 0, d[0]), (0, 0, d[1]))).f[0]

    np.testing.assert_allclose(_jacobian(thrust, 2), [-gains.kp, -gains.kv], rtol=1e-6)

    def yaw(d):
        return out(_hover_state(theta=(0, 0, d[0]), w=(0, 0, d[1]))).tau[0, 2]

    np.testing.assert_allclose(_jacobian(yaw, 2), [-gains.kR, -gains.kw], rtol=1e-6)


def test_onboard_linear_torque_is_the_derivative_of_the_firmware_lee_at_hover():
    gains = TUNED
    fw = lee_firmware_gains(gains, V)
    zero = np.zeros(3)

    def pitch(d):
        state = _hover_state((d[0], 0, 0), (d[1], 0, 0), (0, d[2], 0), (0, d[3], 0))
        return lee_firmware_control(state, fw, zero, zero, zero, 0.0).torque[0, 1]

    np.testing.assert_allclose(_jacobian(pitch, 4), linear_torque(gains, V, float(V.J[1, 1]), "onboard"), rtol=1e-5)


def test_kalman_gain_is_the_velocity_estimators_converged_gain():
    est_params = VelocityEstimatorParams()
    h = 0.01
    est = VelocityEstimator(est_params)
    for k in range(500):  # at rest: the covariance converges, the estimate stays 0
        est.update(k * h, np.zeros(3), np.eye(3))
    e = est.update(500 * h, np.array([1e-3, 0.0, 0.0]), np.eye(3))
    np.testing.assert_allclose([e.p[0] / 1e-3, e.v[0] / 1e-3], kalman_gain(h, est_params), rtol=1e-9)


# ---------------------------------------------------------------------------
# (2) The lifted model is the continuous loop with hold and latency
# ---------------------------------------------------------------------------

DT = 1e-4  # fine step of the reference simulation; the hold, the latencies and 1/firmware_rate are multiples of it


def _rk4(A: np.ndarray, B: np.ndarray, x: np.ndarray, u: float, dt: float) -> np.ndarray:
    def f(y):
        return A @ y + B * u

    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _fine_response(axis: str, gains: ControlGains, loop: LoopParams, tau: float, x0, steps: int, exact: bool):
    """Simulate one axis of the linear continuous loop at DT: a kick x0 at t = 0 from rest.

    The controller is written out here from its definition, not from the lifted model:
    the pose of time t_k - tau (rest before 0), the project's VelocityEstimator for
    position, velocity and (mocap) body rates, a gyro read at t_k, or, onboard, the
    firmware's attitude loop at firmware_rate on the fresh attitude and theta_d from the
    delayed position loop.
    """
    m, g = V.mass, V.gravity
    h = 1.0 / loop.control_rate
    n_h, n_tau = round(h / DT), round(tau / DT)
    assert abs(n_h * DT - h) < 1e-12 and abs(n_tau * DT - tau) < 1e-12
    if axis == "x-pitch":
        J = float(V.J[1, 1])
        A = np.array([[0, 1, 0, 0], [0, 0, g, 0], [0, 0, 0, 1], [0, 0, 0, 0]], dtype=float)
        B = np.array([0, 0, 0, 1 / J])
    elif axis == "yaw":
        J = float(V.J[2, 2])
        A, B = np.array([[0, 1], [0, 0]], dtype=float), np.array([0, 1 / J])
    else:
        A, B = np.array([[0, 1], [0, 0]], dtype=float), np.array([0, 1 / m])
    onboard = loop.mode == "onboard" and not exact
    n_fw = round(1.0 / loop.firmware_rate / DT)
    traj = [np.array(x0, dtype=float)]

    def at(i: int) -> np.ndarray:  # the state at time i DT (at rest before 0)
        return traj[i] if i >= 0 else np.zeros(len(x0))

    def pose(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if axis == "x-pitch":
            return np.array([x[0], 0, 0]), exp_so3(np.array([0, x[2], 0]))
        if axis == "yaw":
            return np.zeros(3), exp_so3(np.array([0, 0, x[0]]))
        return np.array([0, 0, x[0]]), np.eye(3)

    est = VelocityEstimator()
    for k in range(-400, 0):  # converge the filter at rest
        est.update(k * h - tau, *pose(np.zeros(len(x0))))
    K = linear_torque(gains, V, float(V.J[1, 1]))
    u = 0.0
    theta_d = 0.0
    for k in range(steps):
        i0 = k * n_h
        xd = at(i0 - n_tau)  # the pose taken at t_k - tau
        x = traj[i0]
        if onboard:
            if axis == "x-pitch":
                theta_d = -(gains.kp * xd[0] + gains.kv * xd[1]) / (m * g)
            elif axis == "z":
                u = -gains.kp * xd[0] - gains.kv * xd[1]
        elif exact:
            if axis == "x-pitch":
                u = float(K @ xd)
            elif axis == "yaw":
                u = -gains.kR * xd[0] - gains.kw * xd[1]
            else:
                u = -gains.kp * xd[0] - gains.kv * xd[1]
        else:
            e = est.update(k * h - tau, *pose(xd))
            if axis == "x-pitch":
                w = x[3] if loop.rate_source == "gyro" else e.w[1]
                u = float(K @ np.array([e.p[0], e.v[0], xd[2], w]))
            elif axis == "yaw":
                w = x[1] if loop.rate_source == "gyro" else e.w[2]
                u = -gains.kR * xd[0] - gains.kw * w
            else:
                u = -gains.kp * e.p[2] - gains.kv * e.v[2]
        for j in range(n_h):
            i = i0 + j
            if onboard and axis != "z" and j % n_fw == 0:  # the firmware's loop on the fresh state
                xi = traj[i]
                u = -gains.kR * (xi[-2] - theta_d) - gains.kw * xi[-1]
            traj.append(_rk4(A, B, traj[i], u, DT))
    return np.array(traj[::n_h][: steps + 1])


CASES = [
    ("mocap", MOCAP, False),
    ("gyro", GYRO, False),
    ("exact", LoopParams(mode="offboard"), True),
    ("onboard", ONBOARD, False),
]


# (yaw onboard has no delayed measurement: the firmware's loop alone, checked below)
LIFT_CASES = [(*c, a) for c in CASES for a in ("x-pitch", "yaw", "z") if not (c[0] == "onboard" and a == "yaw")]


@pytest.mark.parametrize(("label", "loop", "exact", "axis"), LIFT_CASES, ids=[f"{c[0]}-{c[3]}" for c in LIFT_CASES])
@pytest.mark.parametrize("tau", [0.0, 0.0137, 0.02, 0.0062])
def test_lifted_model_is_the_continuous_loop_with_hold_and_latency(label, loop, exact, axis, tau):
    """Kick response of the lifted model = fine-step simulation of the continuous loop, sample for sample."""
    gains = TUNED if label != "onboard" else THESIS
    # small: the pose carries exp(hat(theta)) and the estimator its log, linear only for |d theta| < pi
    x0 = 1e-3 * np.array({"x-pitch": [0.05, -0.1, 0.02, 0.3], "yaw": [0.02, 0.3], "z": [0.05, -0.1]}[axis])
    steps = 40
    model = sampled_loop(gains, V, loop, tau, measurement="exact" if exact else "loop").axis(axis)
    lifted = model.response(np.array(x0), steps)
    fine = _fine_response(axis, gains, loop, tau, x0, steps, exact)
    scale = np.max(np.abs(fine), axis=0)
    np.testing.assert_allclose(lifted / scale, fine / scale, atol=1e-9)


def test_onboard_yaw_is_the_firmware_loop_alone():
    loop = ONBOARD
    ax = sampled_loop(TUNED, V, loop).axis("yaw")
    assert ax.delay_steps == 0 and ax.measured == 0
    Jz, hf = float(V.J[2, 2]), 1.0 / loop.firmware_rate
    # one firmware step: x' = (Phi - Gamma K) x with the exact ZOH of the double integrator
    Phi = np.array([[1, hf], [0, 1]])
    Gam = np.array([[hf**2 / 2 / Jz], [hf / Jz]])
    step = Phi - Gam @ np.array([[TUNED.kR, TUNED.kw]])
    np.testing.assert_allclose(ax.matrix, np.linalg.matrix_power(step, round(loop.firmware_rate / loop.control_rate)))


def test_fast_exact_loop_has_the_eigenvalues_of_the_continuous_error_dynamics():
    """At 10 kHz, no latency, exact state: the eigenvalues are exp(lambda h) of Proposition 2.4.1's linear loop."""
    loop = LoopParams.ideal()
    h = 1.0 / loop.control_rate
    ax = sampled_loop(TUNED, V, loop, 0.0, measurement="exact").axis("x-pitch")
    m, g, J = V.mass, V.gravity, float(V.J[1, 1])
    kp, kv, kR, kw = TUNED.kp, TUNED.kv, TUNED.kR, TUNED.kw
    # (e_p, e_v, e_R, e_R'): m e_v' = -kp e_p - kv e_v + m g e_R, J e_R'' = -kR e_R - kw e_R'
    Acl = np.array([[0, 1, 0, 0], [-kp / m, -kv / m, g, 0], [0, 0, 0, 1], [0, 0, -kR / J, -kw / J]])
    want = np.sort_complex(np.linalg.eigvals(Acl))
    z = np.linalg.eigvals(ax.matrix)
    z = z[np.abs(z) > 0.5]  # the rest are the zeros of the (redundant, at tau = 0) measurement register
    got = np.sort_complex(np.log(z) / h)
    np.testing.assert_allclose(got, want, rtol=5e-3)


# ---------------------------------------------------------------------------
# (3) The delay margin, and the figures issue 11 measured
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("rate", [30.0, 100.0, 500.0])
@pytest.mark.parametrize("loop", [MOCAP, GYRO, ONBOARD], ids=["mocap", "gyro", "onboard"])
def test_thesis_gains_are_stable_without_latency(loop, rate):
    lp = LoopParams(**{**loop.__dict__, "control_rate": rate, "pose_rate": rate, "firmware_rate": max(500.0, rate)})
    assert spectral_radius(THESIS, V, lp, 0.0) < 1.0
    assert spectral_radius(THESIS, V, lp, 0.0, measurement="exact") < 1.0


def test_issue_11_figures_are_reproduced():
    """Issue 11: tuned gains, 100 Hz: 2.2 ms (mocap rates), 29.9 ms (gyro), 14.3 ms (exact state); thesis gains fly 10 ms, not 20."""
    assert delay_margin(TUNED, V, MOCAP) == pytest.approx(0.0022, abs=0.00005)
    assert delay_margin(TUNED, V, GYRO) == pytest.approx(0.0299, abs=0.00005)
    assert delay_margin(TUNED, V, GYRO, measurement="exact") == pytest.approx(0.0143, abs=0.00005)
    thesis = delay_margin(THESIS, V, MOCAP)
    assert 0.010 < thesis < 0.020


@pytest.mark.parametrize("loop", [MOCAP, GYRO, ONBOARD], ids=["mocap", "gyro", "onboard"])
def test_delay_margin_is_where_the_spectral_radius_reaches_one(loop):
    margin = delay_margin(TUNED, V, loop)
    assert 0.0 < margin < MAX_LATENCY
    for tau in np.linspace(0.0, margin - 1e-5, 25):
        assert spectral_radius(TUNED, V, loop, float(tau)) < 1.0
    assert spectral_radius(TUNED, V, loop, margin + 2e-6) >= 1.0


def test_delay_margin_caps_and_zero():
    # the position loop alone (attitude onboard) of slow gains stays stable beyond a small cap
    assert delay_margin(THESIS, V, ONBOARD, max_latency=0.05) == 0.05
    # kw h / J far above 2: the sampled rate loop diverges at any latency
    wild = ControlGains(0.05, 0.02, 0.03, 0.03)
    assert spectral_radius(wild, V, GYRO, 0.0) > 1.0
    assert delay_margin(wild, V, GYRO) == 0.0


def test_spectral_radius_is_continuous_across_whole_hold_periods():
    h = 0.01
    for k in (1, 2, 3):
        below = spectral_radius(TUNED, V, GYRO, k * h - 1e-10)
        at = spectral_radius(TUNED, V, GYRO, k * h)
        above = spectral_radius(TUNED, V, GYRO, k * h + 1e-10)
        assert below == pytest.approx(at, abs=1e-6) and above == pytest.approx(at, abs=1e-6)


def test_default_latency_is_the_loops():
    lp = LoopParams(mode="offboard", rate_source="gyro", latency=0.013)
    assert spectral_radius(TUNED, V, lp) == spectral_radius(TUNED, V, lp, 0.013)


@settings(max_examples=25, deadline=None)
@given(
    kp=st.floats(0.005, 0.3),
    kv=st.floats(0.005, 0.1),
    kw=st.floats(0.0006, 0.0025),
    kR=st.tuples(st.floats(0.002, 0.08), st.floats(0.002, 0.08)),
    which=st.sampled_from(["mocap", "gyro", "exact"]),
)
def test_offboard_margin_does_not_grow_with_kR(kp, kv, kw, kR, which):
    """Offboard the attitude loop limits the margin: a stiffer kR (faster attitude loop) never buys latency."""
    lo, hi = sorted(kR)
    loop = MOCAP if which == "mocap" else GYRO
    meas = "exact" if which == "exact" else "loop"
    a = delay_margin(ControlGains(kp, kv, lo, kw), V, loop, measurement=meas)
    b = delay_margin(ControlGains(kp, kv, hi, kw), V, loop, measurement=meas)
    assert b <= a + 2e-6


def test_bad_input_names_the_field():
    with pytest.raises(ParameterError) as info:
        spectral_radius(TUNED, V, GYRO, -0.001)
    assert info.value.field == "latency"
    with pytest.raises(ParameterError) as info:
        spectral_radius(TUNED, V, GYRO, 0.0, measurement="perfect")  # type: ignore[arg-type]
    assert info.value.field == "measurement"
    with pytest.raises(ParameterError) as info:
        delay_margin(TUNED, V, GYRO, max_latency=0.0)
    assert info.value.field == "max_latency"
    with pytest.raises(ParameterError) as info:
        spectral_radius(TUNED, V, GYRO, math.nan)
    assert info.value.field == "latency"


# ---------------------------------------------------------------------------
# (5) The guarantee on the nonlinear loop: stable below the margin, not above it
# ---------------------------------------------------------------------------


def _nonlinear_tilt(gains: ControlGains, loop: LoopParams, tau: float, exact: bool, T: float = 1.5):
    """Tilt (rad) at the start and its maximum over the last 0.5 s, rigid body (2.5)-(2.8) under geometric_controller.

    RK4 at 0.5 ms; commands held for 1 / control_rate and computed from the pose of t_k - tau
    (hover at rest before 0, then a 3 mrad pitch kick), through the project's VelocityEstimator
    unless ``exact`` (the delayed exact state); with gyro rates the body rate of t_k.
    """
    dt, h = 5e-4, 1.0 / loop.control_rate
    n_h, n_tau = round(h / dt), round(tau / dt)
    assert abs(n_tau * dt - tau) < 1e-12
    hover = FlatOutput.constant(np.zeros(3))
    x0 = QuadState.from_arrays(np.zeros(3), np.zeros(3), exp_so3(np.array([0.0, 0.003, 0.0]))).to_vector()[0]
    rest = QuadState.from_arrays(np.zeros(3)).to_vector()[0]
    est = VelocityEstimator()
    for k in range(-400, 0):
        est.update(k * h - tau, np.zeros(3), np.eye(3))
    traj = [x0]
    f, tq = np.array([V.mass * V.gravity]), np.zeros((1, 3))
    tilt = []
    for i in range(round(T / dt)):
        if i % n_h == 0:
            xd = QuadState.from_vector((traj[i - n_tau] if i >= n_tau else rest).copy())
            if exact:
                s = xd
            else:
                e = est.update(i * dt - tau, xd.p[0], xd.R[0])
                w = traj[i][15:18] if loop.rate_source == "gyro" else e.w
                s = QuadState(e.p[None], e.v[None], xd.R, np.asarray(w)[None].copy())
            out = geometric_controller(s, hover, gains, V)
            f, tq = out.f, out.tau
        x = traj[i]
        k1 = dynamics(x, f, tq, V)[0]
        k2 = dynamics(x + 0.5 * dt * k1, f, tq, V)[0]
        k3 = dynamics(x + 0.5 * dt * k2, f, tq, V)[0]
        k4 = dynamics(x + dt * k3, f, tq, V)[0]
        traj.append(x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
        tilt.append(float(np.linalg.norm(log_so3(traj[-1][6:15].reshape(3, 3)))))
    return tilt[0], max(tilt[-round(0.5 / dt) :])


@pytest.mark.parametrize(
    ("which", "tau", "stable"),
    [
        ("exact", 0.0115, True),  # margin 14.3 ms
        ("exact", 0.0180, False),
        ("gyro", 0.0240, True),  # margin 29.9 ms
        ("gyro", 0.0420, False),
        ("mocap", 0.0010, True),  # margin 2.2 ms
        ("mocap", 0.0050, False),
    ],
)
def test_the_nonlinear_loop_is_stable_below_the_margin_and_not_above(which, tau, stable):
    loop = MOCAP if which == "mocap" else GYRO
    exact = which == "exact"
    margin = delay_margin(TUNED, V, loop, measurement="exact" if exact else "loop")
    assert (tau < margin) == stable
    start, late = _nonlinear_tilt(TUNED, loop, tau, exact)
    if stable:
        assert late < 0.5 * start
    else:
        assert late > 5.0 * start
