"""Specification of the simulator: quadsafe_ros.sim (closed_loop, integrators, rigid_body, batch).

The integrator is checked against the closed-form torque-free motion of an
axisymmetric rigid body (order 4, R on SO(3)); the closed loop against what the
controller (2.23) guarantees (errors decay from the thesis's initial set, 5.1.4);
the batch against single runs; failures and bad input against the contract.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.geometry.so3 import exp_so3, orthogonality_error
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.sim import RigidBodySim, SimResult, lie_rk4_step, motor_saturation, simulate
from quadsafe_ros.trajectories.reference import Circle, Hover

VEHICLE = VehicleParams()
SEED_GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)


# --------------------------------------------------------------------------- integrator


def torque_free_axisymmetric(R0: np.ndarray, w0: np.ndarray, J: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form (R(t), omega(t)) of a torque-free body with J = diag(J1, J1, J3).

    With L = R0 J w0 (constant in the world frame) and lam = (J3 - J1) / J1 w3:
    R(t) = exp(t hat(L / J1)) R0 exp(-t lam hat(e3)), omega(t) = exp(-t lam hat(e3))^T... in body axes
    omega(t) = R(t)^T L / J1 - lam e3, which solves (2.7)-(2.8) with tau = 0.
    """
    J1, J3 = J[0, 0], J[2, 2]
    L = R0 @ J @ w0
    lam = (J3 - J1) / J1 * w0[2]
    R = exp_so3(t * L / J1) @ R0 @ exp_so3(-t * lam * np.array([0.0, 0.0, 1.0]))
    w = R.T @ L / J1 - lam * np.array([0.0, 0.0, 1.0])
    return R, w


def spin(R0: np.ndarray, w0: np.ndarray, dt: float, t: float) -> RigidBodySim:
    sim = RigidBodySim(QuadState.from_arrays([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], R0, w0), VEHICLE, max_substep=dt)
    for _ in range(round(t / dt)):
        sim.step(0.0, np.zeros(3), dt)
    return sim


def test_lie_rk4_is_fourth_order_on_torque_free_motion() -> None:
    R0 = exp_so3(np.array([0.3, -0.2, 0.5]))
    w0 = np.array([2.0, -1.0, 3.0])
    R_ref, w_ref = torque_free_axisymmetric(R0, w0, VEHICLE.J, 1.0)
    errs = []
    for dt in (0.04, 0.02, 0.01):
        s = spin(R0, w0, dt, 1.0).state
        errs.append(np.linalg.norm(s.R[0] - R_ref) + np.linalg.norm(s.w[0] - w_ref))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((rates > 3.6) & (rates < 4.6)), (errs, rates)
    assert errs[-1] < 1e-7


@settings(max_examples=15, deadline=None)
@given(
    rv=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    w0=st.lists(st.floats(-8.0, 8.0), min_size=3, max_size=3),
)
def test_lie_rk4_keeps_R_on_SO3_and_conserves_momentum(rv: list[float], w0: list[float]) -> None:
    R0 = exp_so3(np.array(rv))
    w = np.array(w0)
    s = spin(R0, w, 0.01, 1.0).state
    assert orthogonality_error(s.R[0]) < 1e-13
    assert np.linalg.det(s.R[0]) == pytest.approx(1.0, abs=1e-13)
    # Angular momentum R J w (world frame) and kinetic energy are first integrals of (2.7)-(2.8).
    L0, L1 = R0 @ VEHICLE.J @ w, s.R[0] @ VEHICLE.J @ s.w[0]
    assert np.linalg.norm(L1 - L0) <= 1e-6 * max(np.linalg.norm(L0), 1e-9) + 1e-12
    E0, E1 = w @ VEHICLE.J @ w, s.w[0] @ VEHICLE.J @ s.w[0]
    assert pytest.approx(E0, rel=1e-6, abs=1e-15) == E1


def test_rigid_body_sim_free_fall_and_hover_are_exact() -> None:
    # f = 0: p(t) = p0 + v0 t - g t^2 / 2 e3, which RK4 integrates exactly.
    v0 = np.array([0.3, -0.1, 1.0])
    sim = RigidBodySim(QuadState.from_arrays([1.0, 2.0, 3.0], v0), VEHICLE)
    for _ in range(50):
        sim.step(0.0, [0.0, 0.0, 0.0], 0.02)
    t = sim.t
    assert t == pytest.approx(1.0)
    expected = np.array([1.0, 2.0, 3.0]) + v0 * t - 0.5 * VEHICLE.gravity * t**2 * np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(sim.state.p[0], expected, atol=1e-12)
    # f = m g, level, at rest: stays put.
    sim = RigidBodySim(QuadState.from_arrays([0.0, 0.0, 1.0]), VEHICLE)
    sim.step(VEHICLE.mass * VEHICLE.gravity, np.zeros(3), 0.5)
    np.testing.assert_allclose(sim.state.p[0], [0.0, 0.0, 1.0], atol=1e-13)


def test_rigid_body_sim_substeps_are_the_shared_integrator() -> None:
    x0 = QuadState.from_arrays([0.0, 0.0, 1.0], [0.1, 0.0, 0.0], exp_so3(np.array([0.1, 0.0, 0.2])), [0.5, -0.3, 0.2])
    f, tau = 0.3, np.array([1e-6, -2e-6, 5e-7])
    sim = RigidBodySim(x0, VEHICLE, max_substep=0.005)
    s = sim.step(f, tau, 0.02)  # four sub-steps of 0.005

    def field(node: int, st_: QuadState) -> tuple[np.ndarray, np.ndarray, None]:
        from quadsafe_ros.model.dynamics import dynamics_state

        _, v_dot, _, w_dot = dynamics_state(st_, np.array([f]), tau[None], VEHICLE)
        return v_dot, w_dot, None

    ref = x0
    for _ in range(4):
        ref, _ = lie_rk4_step(ref, 0.005, field)
    np.testing.assert_array_equal(s.to_vector(), ref.to_vector())


def test_rigid_body_sim_input_hook_and_bad_commands() -> None:
    def no_thrust(t: float, f: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros_like(f), tau

    sim = RigidBodySim(QuadState.from_arrays([0.0, 0.0, 2.0]), VEHICLE, input_hook=no_thrust)
    sim.step(1.0, np.zeros(3), 0.1)  # commanded 1 N, the hook cuts it: free fall
    assert sim.state.p[0, 2] == pytest.approx(2.0 - 0.5 * VEHICLE.gravity * 0.01, abs=1e-12)
    for f, tau, dt, fld in (
        (np.nan, np.zeros(3), 0.01, "f"),
        (0.3, [0.0, np.inf, 0.0], 0.01, "tau"),
        (0.3, np.zeros(3), 0.0, "dt"),
        (0.3, np.zeros(3), -0.01, "dt"),
        (0.3, np.zeros(3), float("nan"), "dt"),
    ):
        with pytest.raises(ParameterError) as exc:
            sim.step(f, tau, dt)
        assert exc.value.field == fld
    before = sim.state.to_vector()
    with pytest.raises(ParameterError):
        sim.step(np.nan, np.zeros(3), 0.01)
    np.testing.assert_array_equal(sim.state.to_vector(), before)  # a refused command changes nothing
    with pytest.raises(ParameterError) as exc:
        RigidBodySim(QuadState(np.full((1, 3), np.nan), np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3))))
    assert exc.value.field == "initial.p"
    with pytest.raises(QuadsafeError):
        RigidBodySim(QuadState.from_arrays([0.0, 0.0, 1.0]), VEHICLE).step(1e300, [1e300, 0.0, 0.0], 1.0)


# --------------------------------------------------------------------------- closed loop


def initial_states(p_d0: np.ndarray, n: int, seed: int = 0) -> QuadState:
    """Initial states sampled as in thesis 5.1.4 around p_d(0)."""
    rng = np.random.default_rng(seed)
    return QuadState.from_arrays(
        p_d0 + rng.uniform(-0.2, 0.2, (n, 3)),
        rng.uniform(-0.05, 0.05, (n, 3)),
        exp_so3(rng.uniform(-0.05, 0.05, (n, 3))),
        rng.uniform(-0.05, 0.05, (n, 3)),
    )


def circle() -> Circle:
    return Circle((0.0, 0.0), radius=0.5, period=20.0, height=1.0, turns=1.5, ramp=5.0)


def assert_converges(r: SimResult) -> None:
    """Errors decay window by window, end small, and never exceed their start by much."""
    assert not r.failed.any(), r.failure_message
    e_p = np.linalg.norm(r.errors.e_p, axis=-1)  # (T, N)
    windows = np.array_split(np.arange(r.t.size), 4)
    env = np.array([e_p[w].max(axis=0) for w in windows])  # (4, N) envelope per quarter
    assert np.all(np.diff(env, axis=0) < 0.0), env
    assert np.all(e_p[-1] < 0.01 * e_p[0])
    e_v0 = np.linalg.norm(r.errors.e_v[0], axis=-1)
    # The translational loop (2.29)-(2.30) is a damped oscillator with natural frequency sqrt(kp / m):
    # the error cannot grow beyond its start plus what the initial velocity error carries.
    w_n = np.sqrt(SEED_GAINS.kp / VEHICLE.mass)
    assert np.all(e_p.max(axis=0) <= e_p[0] + 2.0 * e_v0 / w_n + 1e-9)
    assert np.all(r.errors.Psi[-1] < 1e-6)
    assert np.all(np.linalg.norm(r.errors.e_w[-1], axis=-1) < 1e-3)
    assert np.all((r.f > 0.0) & (r.f < VEHICLE.thrust_max))


def test_hover_converges_from_the_thesis_initial_set() -> None:
    target = np.array([0.5, 0.5, 1.0])
    x0 = initial_states(target, 6)
    r = simulate(x0, Hover(target, duration=20.0), SEED_GAINS, VEHICLE, dt=0.01)
    assert r.p.shape == (r.t.size, 6, 3)
    assert_converges(r)


def test_circle_tracking_converges() -> None:
    traj = circle()
    x0 = initial_states(traj.flat_output(0.0).p[0], 4, seed=1)
    r = simulate(x0, traj, SEED_GAINS, VEHICLE, t_final=20.0, dt=0.01)
    assert_converges(r)
    np.testing.assert_allclose(r.p_d, traj.flat_output(r.t).p)
    np.testing.assert_allclose(r.errors.e_p, r.p - r.p_d[:, None, :], atol=1e-12)


def test_the_two_integrators_agree_on_a_short_run() -> None:
    traj = circle()
    x0 = initial_states(traj.flat_output(0.0).p[0], 3, seed=2)
    lie = simulate(x0, traj, SEED_GAINS, VEHICLE, t_final=4.0, dt=0.005, record_dt=0.1)
    rk = simulate(x0, traj, SEED_GAINS, VEHICLE, t_final=4.0, method="rk45", record_dt=0.1, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(lie.t, rk.t, atol=1e-12)
    np.testing.assert_allclose(lie.p, rk.p, atol=1e-8)
    np.testing.assert_allclose(lie.v, rk.v, atol=1e-8)
    np.testing.assert_allclose(lie.R, rk.R, atol=1e-7)
    np.testing.assert_allclose(lie.w, rk.w, atol=1e-6)
    np.testing.assert_allclose(lie.f, rk.f, atol=1e-9)
    assert rk.dt is None and lie.dt == 0.005


def test_lie_rk4_stays_on_SO3_where_rk45_drifts_and_reports_it() -> None:
    traj = circle()
    x0 = initial_states(traj.flat_output(0.0).p[0], 1, seed=3)
    lie = simulate(x0, traj, SEED_GAINS, VEHICLE, dt=0.02, record_dt=0.5)  # 35 s, 1750 steps
    rk = simulate(x0, traj, SEED_GAINS, VEHICLE, method="rk45", record_dt=0.5)
    assert lie.t[-1] == pytest.approx(traj.duration)
    assert lie.orthogonality_drift[0] < 1e-12
    assert np.all(orthogonality_error(lie.R) < 1e-12)
    # rk45 integrates R as 9 numbers: its drift is measured on what it returns, not hidden.
    assert rk.orthogonality_drift[0] == pytest.approx(orthogonality_error(rk.R).max())
    assert rk.orthogonality_drift[0] > 1e-12 > lie.orthogonality_drift[0]


def test_a_batch_of_n_equals_n_single_runs() -> None:
    traj = circle()
    x0 = initial_states(traj.flat_output(0.0).p[0], 4, seed=4)
    batch = simulate(x0, traj, SEED_GAINS, VEHICLE, t_final=2.0, dt=0.01)
    for i in range(4):
        one = simulate(x0[i], traj, SEED_GAINS, VEHICLE, t_final=2.0, dt=0.01)
        for name in ("p", "v", "R", "w", "f", "tau"):
            np.testing.assert_allclose(getattr(batch, name)[:, i], getattr(one, name)[:, 0], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(batch.errors.e_R[:, i], one.errors.e_R[:, 0], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(batch.errors.Psi[:, i], one.errors.Psi[:, 0], rtol=1e-12, atol=1e-16)


@pytest.mark.parametrize("method", ["lie_rk4", "rk45"])
def test_a_singular_run_is_flagged_and_frozen_while_the_others_fly_on(method: str) -> None:
    target = np.array([0.0, 0.0, 1.0])
    x0 = initial_states(target, 4, seed=5)
    # Run 2 starts 10 m above the target: F_d = (0, 0, m g - 10 kp) points straight down, where the
    # minimal desired attitude (2.28) is singular.
    x0.p[2] = target + [0.0, 0.0, 10.0]
    x0.v[2] = 0.0
    traj = Hover(target, duration=3.0)
    r = simulate(x0, traj, SEED_GAINS, VEHICLE, method=method, dt=0.01)
    assert r.failed.tolist() == [False, False, True, False]
    assert r.failure_time[2] == 0.0 and np.isnan(r.failure_time[[0, 1, 3]]).all()
    msg = r.failure_message[2]
    assert msg is not None and "singular" in msg
    assert r.failure_message[0] is None
    np.testing.assert_array_equal(r.p[:, 2], np.broadcast_to(x0.p[2], r.p[:, 2].shape))  # frozen
    assert np.isnan(r.f[:, 2]).all() and np.isnan(r.errors.e_p[:, 2]).all()
    others = simulate(x0[np.array([0, 1, 3])], traj, SEED_GAINS, VEHICLE, method=method, dt=0.01)
    tol = 1e-12 if method == "lie_rk4" else 1e-6  # rk45's step control sees the whole stacked vector
    np.testing.assert_allclose(r.p[:, [0, 1, 3]], others.p, atol=tol)
    assert np.isfinite(r.f[:, [0, 1, 3]]).all()


def test_a_run_that_diverges_mid_flight_is_flagged_and_the_others_continue() -> None:
    target = np.array([0.0, 0.0, 1.0])
    x0 = initial_states(target, 3, seed=6)

    def broken_motor(t: float, f: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if t >= 1.0 and f.shape[0] == 3:
            f = f.copy()
            f[1] = np.nan  # run 1's thrust becomes garbage at t = 1 s
        return f, tau

    r = simulate(x0, Hover(target, duration=2.0), SEED_GAINS, VEHICLE, dt=0.01, input_hook=broken_motor)
    assert r.failed.tolist() == [False, True, False]
    assert 1.0 - 0.01 <= r.failure_time[1] <= 1.0 + 0.01
    assert np.isfinite(r.p[:, 1]).all()  # frozen at its last finite state, never NaN
    ok = simulate(x0[np.array([0, 2])], Hover(target, duration=2.0), SEED_GAINS, VEHICLE, dt=0.01)
    np.testing.assert_allclose(r.p[:, [0, 2]], ok.p, atol=1e-12)


def test_the_input_hook_is_what_the_plant_receives() -> None:
    # Cut all thrust and torque: whatever the controller commands, the vehicle falls freely.
    def off(t: float, f: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros_like(f), np.zeros_like(tau)

    x0 = QuadState.from_arrays([[0.0, 0.0, 5.0]])
    r = simulate(x0, Hover([0.0, 0.0, 5.0], duration=1.0), SEED_GAINS, VEHICLE, dt=0.01, record_dt=0.1, input_hook=off)
    assert np.all(r.f == 0.0) and np.all(r.tau == 0.0)
    np.testing.assert_allclose(r.p[:, 0, 2], 5.0 - 0.5 * VEHICLE.gravity * r.t**2, atol=1e-12)


def test_record_grid_and_defaults() -> None:
    traj = Hover([0.0, 0.0, 1.0], duration=1.003)
    x0 = QuadState.from_arrays([[0.05, 0.0, 1.0], [0.0, -0.05, 1.0]])
    r = simulate(x0, traj, SEED_GAINS, VEHICLE, dt=0.01, record_dt=0.1)
    np.testing.assert_allclose(r.t, np.append(np.arange(11) * 0.1, 1.003))  # t_final = duration, recorded
    T = r.t.size
    assert r.R.shape == (T, 2, 3, 3) and r.errors.Psi.shape == (T, 2) and r.tau.shape == (T, 2, 3)
    assert r.p_d.shape == (T, 3) and r.orthogonality_drift.shape == (2,) and r.wall_time > 0.0
    np.testing.assert_allclose(r.p[0], x0.p)
    r2 = simulate(x0, traj, SEED_GAINS, VEHICLE, t_final=0.5, dt=0.005)
    np.testing.assert_allclose(np.diff(r2.t), 0.05)  # default record_dt


def test_bad_input_raises_parameter_error_naming_the_field() -> None:
    traj = Hover([0.0, 0.0, 1.0], duration=1.0)
    good = QuadState.from_arrays([[0.0, 0.0, 1.0]])
    nan_p = QuadState(np.array([[0.0, np.nan, 1.0]]), np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3)))
    nan_w = QuadState(np.zeros((1, 3)), np.zeros((1, 3)), np.eye(3)[None], np.array([[0.0, 0.0, np.inf]]))
    skew = QuadState(np.zeros((1, 3)), np.zeros((1, 3)), (np.eye(3) * 1.1)[None], np.zeros((1, 3)))

    def wrong_shape(t: float, f: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return f[:0], tau

    cases: list[tuple[dict[str, object], str]] = [
        ({"initial": nan_p}, "initial.p"),
        ({"initial": nan_w}, "initial.w"),
        ({"initial": skew}, "initial.R"),
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.01}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"t_final": -1.0}, "t_final"),
        ({"t_final": float("inf")}, "t_final"),
        ({"record_dt": 0.013}, "record_dt"),
        ({"record_dt": 0.0}, "record_dt"),
        ({"method": "euler"}, "method"),
        ({"method": "rk45", "rtol": 0.0}, "rtol"),
        ({"method": "rk45", "atol": -1.0}, "atol"),
        ({"attitude": "sideways"}, "attitude"),
        ({"trajectory": object()}, "trajectory"),
        ({"input_hook": 3}, "input_hook"),
        ({"input_hook": wrong_shape}, "input_hook"),
    ]
    for override, fld in cases:
        kwargs: dict[str, object] = {"initial": good, "trajectory": traj, "gains": SEED_GAINS, "vehicle": VEHICLE}
        kwargs.update(override)
        with pytest.raises(ParameterError) as exc:
            simulate(**kwargs)  # type: ignore[arg-type]
        assert exc.value.field == fld, (override, exc.value)


def test_motor_saturation_caps_every_motor_at_full_pwm() -> None:
    # Full PWM on all four motors is pwm_max / kappa newtons in total (thesis 5.3.3: PWM = kappa f).
    f_full = VEHICLE.pwm_max / VEHICLE.kappa_pwm
    sim = RigidBodySim(QuadState.from_arrays([0.0, 0.0, 1.0]), VEHICLE, saturate_motors=True)
    sim.step(2.0, np.zeros(3), 0.01)  # asks for 2 N, far beyond the motors
    assert sim.last_saturated.tolist() == [True]
    assert sim.state.v[0, 2] == pytest.approx((f_full / VEHICLE.mass - VEHICLE.gravity) * 0.01, rel=1e-9)
    sim.step(VEHICLE.mass * VEHICLE.gravity, np.zeros(3), 0.01)
    assert sim.last_saturated.tolist() == [False]
    # In the closed loop: a vehicle 8 m below its target asks for more than the motors give.
    target = np.array([0.0, 0.0, 9.0])
    x0 = QuadState.from_arrays([[0.0, 0.0, 1.0], [0.05, 0.0, 9.0]])
    r = simulate(x0, Hover(target, duration=2.0), SEED_GAINS, VEHICLE, dt=0.01, input_hook=motor_saturation(VEHICLE))
    assert np.all(r.f <= f_full * (1 + 1e-12))
    assert r.f[0, 0] == pytest.approx(f_full, rel=1e-12)
    # Run 1 needs f = m g (level, F_d horizontal part only): unsaturated, up to the PWM rounding of
    # half a unit per motor, 4 * 0.5 / (4 kappa) newtons.
    assert r.f[0, 1] == pytest.approx(VEHICLE.mass * VEHICLE.gravity, abs=0.5 / VEHICLE.kappa_pwm + 1e-12)


def test_workers_split_the_batch_and_give_the_same_result() -> None:
    target = np.array([0.0, 0.0, 1.0])
    x0 = initial_states(target, 5, seed=7)
    x0.p[3] = target + [0.0, 0.0, 10.0]  # singular from the start (see above), in the second group
    x0.v[3] = 0.0
    traj = Hover(target, duration=1.0)
    one = simulate(x0, traj, SEED_GAINS, VEHICLE, dt=0.01)
    two = simulate(x0, traj, SEED_GAINS, VEHICLE, dt=0.01, workers=2)
    assert two.stats.get("workers") == 2
    for name in ("p", "v", "R", "w", "f", "tau"):
        np.testing.assert_array_equal(getattr(two, name), getattr(one, name))
    np.testing.assert_array_equal(two.errors.Psi, one.errors.Psi)
    np.testing.assert_array_equal(two.orthogonality_drift, one.orthogonality_drift)
    assert two.failed.tolist() == one.failed.tolist() == [False, False, False, True, False]
    assert two.failure_message == one.failure_message
    rk = simulate(x0, traj, SEED_GAINS, VEHICLE, method="rk45", workers=2)
    assert rk.failed.tolist() == [False, False, False, True, False]

    def wrong_shape(t: float, f: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return f[:0], tau

    with pytest.raises(ParameterError) as exc:  # an error inside a worker reaches the caller intact
        simulate(x0, traj, SEED_GAINS, VEHICLE, input_hook=wrong_shape, workers=2)
    assert exc.value.field == "input_hook"
    with pytest.raises(ParameterError) as exc:
        simulate(x0, traj, SEED_GAINS, VEHICLE, workers=-1)
    assert exc.value.field == "workers"
