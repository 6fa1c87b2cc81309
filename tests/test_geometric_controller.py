"""The geometric controller (2.23) with R_d (2.28) and exact omega_d, omega_d_dot (2.26)-(2.27).

The central specification is Proposition 2.4.1: with this controller the errors
obey (2.29)-(2.32) exactly. The closed loop is simulated with the flight model
(2.5)-(2.8) and at every checked time the time derivative of each error (along
the closed-loop vector field) is compared with the proposition's right-hand side.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import (
    ControllerSingularity,
    ControlOutput,
    desired_attitude,
    geometric_controller,
)
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import euler_zyx_from_rotation, exp_so3, hat, rotation_from_axis_angle, vee
from quadsafe_ros.model.dynamics import dynamics
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.trajectories.reference import Circle, Hover

V = CRAZYFLIE_21
SEED_GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)
E3 = np.array([0.0, 0.0, 1.0])


class Wiggle:
    """p_d = c + A sin(w t + phi) per axis, psi_d = 0.6 sin(0.8 t): every derivative nonzero."""

    duration = 10.0
    amp = np.array([0.6, 0.4, 0.3])
    w = np.array([1.1, 1.7, 0.9])
    phi = np.array([0.0, 0.5, 1.0])
    c = np.array([0.0, 0.0, 1.0])

    def flat_output(self, t: ArrayLike) -> FlatOutput:
        t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        arg = self.w * t + self.phi
        d = [self.amp * self.w**k * np.sin(arg + k * np.pi / 2) for k in range(5)]
        ts = t[:, 0]
        return FlatOutput(
            d[0] + self.c,
            d[1],
            d[2],
            d[3],
            d[4],
            0.6 * np.sin(0.8 * ts),
            0.48 * np.cos(0.8 * ts),
            -0.384 * np.sin(0.8 * ts),
        )


def _perturbed_states(traj: Wiggle, t: float, n: int, seed: int) -> QuadState:
    rng = np.random.default_rng(seed)
    d = traj.flat_output(t)
    return QuadState.from_arrays(
        d.p + rng.uniform(-0.3, 0.3, (n, 3)),
        d.v + rng.uniform(-0.2, 0.2, (n, 3)),
        exp_so3(rng.uniform(-0.6, 0.6, (n, 3))),
        rng.uniform(-1.0, 1.0, (n, 3)),
    )


def _error_rates(
    x: np.ndarray, t: float, traj: Wiggle, gains: ControlGains, attitude: str, h: float = 1e-6
) -> tuple[ControlOutput, dict[str, np.ndarray]]:
    """Controller output at (x, t) and d/dt of e_p, e_v, e_R, e_w, Psi along the closed-loop field.

    Central difference with the state moved along x_dot: the O(h^2) curvature terms
    cancel, so this is the exact derivative up to O(h^2) and rounding.
    """
    state = QuadState.from_vector(x)
    out = geometric_controller(state, traj.flat_output(t), gains, V, attitude)
    x_dot = dynamics(x, out.f, out.tau, V)
    plus = geometric_controller(QuadState.from_vector(x + h * x_dot), traj.flat_output(t + h), gains, V, attitude)
    minus = geometric_controller(QuadState.from_vector(x - h * x_dot), traj.flat_output(t - h), gains, V, attitude)
    rates = {
        name: (getattr(plus.errors, name) - getattr(minus.errors, name)) / (2 * h)
        for name in ("e_p", "e_v", "e_R", "e_w", "Psi")
    }
    return out, rates


def _check_proposition_2_4_1(x: np.ndarray, t: float, traj: Wiggle, gains: ControlGains, attitude: str) -> None:
    out, rate = _error_rates(x, t, traj, gains, attitude)
    e = out.errors
    state = QuadState.from_vector(x)
    m = V.mass
    b3 = state.R[:, :, 2]
    norm_fd = np.linalg.norm(out.F_d, axis=1, keepdims=True)
    b3d = out.F_d / norm_fd
    delta_f = norm_fd * (np.sum(b3d * b3, axis=1, keepdims=True) * b3 - b3d)  # (2.34)
    RtRd = np.swapaxes(state.R, 1, 2) @ out.R_d
    C = 0.5 * (np.trace(RtRd, axis1=1, axis2=2)[:, None, None] * np.eye(3) - RtRd)  # (2.33)
    expected = {
        "e_p": e.e_v,  # (2.29)
        "e_v": -(gains.kp * e.e_p + gains.kv * e.e_v - delta_f) / m,  # (2.30)
        "e_R": (C @ e.e_w[:, :, None])[:, :, 0],  # (2.31)
        "e_w": (-gains.kR * e.e_R - gains.kw * e.e_w) @ V.J_inv.T,  # (2.32)
        "Psi": np.sum(e.e_R * e.e_w, axis=1),  # (2.41)
    }
    for name, want in expected.items():
        scale = max(float(np.abs(want).max()), 1e-3 * float(np.abs(rate[name]).max()), 1e-12)
        err = float(np.abs(rate[name] - want).max())
        assert err <= 1e-5 * scale + 1e-9, f"{name} at t={t}: |d/dt - rhs| = {err:.3g} (scale {scale:.3g})"


@pytest.mark.parametrize("attitude", ["minimal", "yaw"])
def test_closed_loop_obeys_proposition_2_4_1_at_every_checked_step(attitude: str) -> None:
    traj = Wiggle()
    x0 = _perturbed_states(traj, 0.0, 1, seed=1).to_vector()[0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        out = geometric_controller(QuadState.from_vector(x), traj.flat_output(t), SEED_GAINS, V, attitude)
        return dynamics(x, out.f, out.tau, V)[0]

    t_check = np.linspace(0.0, 3.0, 16)
    sol = solve_ivp(rhs, (0.0, 3.0), x0, t_eval=t_check, rtol=1e-9, atol=1e-11)
    assert sol.success
    for k, t in enumerate(sol.t):
        _check_proposition_2_4_1(sol.y[:, k][None], float(t), traj, SEED_GAINS, attitude)


@pytest.mark.parametrize("attitude", ["minimal", "yaw"])
def test_proposition_2_4_1_holds_for_a_batch_far_from_the_trajectory(attitude: str) -> None:
    traj = Wiggle()
    gains = ControlGains(kp=0.4, kv=0.15, kR=0.01, kw=0.002)
    for t in (0.3, 2.1, 5.7):
        _check_proposition_2_4_1(_perturbed_states(traj, t, 16, seed=int(10 * t)).to_vector(), t, traj, gains, attitude)


def test_the_check_detects_an_inexact_omega_d_dot() -> None:
    """Sensitivity of the specification: without the trajectory's snap, (2.32) visibly fails."""
    traj = Wiggle()
    x = _perturbed_states(traj, 1.0, 1, seed=4).to_vector()

    class NoSnap(Wiggle):
        def flat_output(self, t: ArrayLike) -> FlatOutput:
            return dataclasses.replace(super().flat_output(t), s=np.zeros((np.atleast_1d(t).size, 3)))

    out, rate = _error_rates(x, 1.0, traj, SEED_GAINS, "minimal")
    wrong = geometric_controller(QuadState.from_vector(x), NoSnap().flat_output(1.0), SEED_GAINS, V)
    want = (-SEED_GAINS.kR * out.errors.e_R - SEED_GAINS.kw * out.errors.e_w) @ V.J_inv.T
    np.testing.assert_allclose(rate["e_w"], want, rtol=1e-5, atol=1e-9)
    assert not np.allclose(wrong.omega_d_dot, out.omega_d_dot, rtol=1e-3)


def test_tau_and_f_match_a_literal_reading_of_2_23() -> None:
    traj = Wiggle()
    state = _perturbed_states(traj, 0.8, 5, seed=7)
    d = traj.flat_output(0.8)
    out = geometric_controller(state, d, SEED_GAINS, V)
    J, m, g = V.J, V.mass, V.gravity
    for i in range(state.n):
        R, w = state.R[i], state.w[i]
        F_d = -SEED_GAINS.kp * (state.p[i] - d.p[0]) - SEED_GAINS.kv * (state.v[i] - d.v[0]) + m * g * E3 + m * d.a[0]
        Rd, wd, wdd = out.R_d[i], out.omega_d[i], out.omega_d_dot[i]
        e_R = 0.5 * vee(Rd.T @ R - R.T @ Rd)
        e_w = w - R.T @ Rd @ wd
        tau = (
            -SEED_GAINS.kR * e_R
            - SEED_GAINS.kw * e_w
            + np.cross(w, J @ w)
            - J @ hat(w) @ R.T @ Rd @ wd
            + J @ R.T @ Rd @ wdd
        )
        np.testing.assert_allclose(out.F_d[i], F_d, atol=1e-15)
        assert out.f[i] == pytest.approx(F_d @ R @ E3, abs=1e-15)
        np.testing.assert_allclose(out.tau[i], tau, atol=1e-17, rtol=1e-9)
        np.testing.assert_allclose(out.errors.e_R[i], e_R, atol=1e-14)
        np.testing.assert_allclose(out.errors.e_w[i], e_w, atol=1e-14)
        assert out.errors.Psi[i] == pytest.approx(0.5 * np.trace(np.eye(3) - Rd.T @ R), abs=1e-14)


@pytest.mark.parametrize("attitude", ["minimal", "yaw"])
def test_one_code_path_for_batches_and_single_states(attitude: str) -> None:
    traj = Wiggle()
    state = _perturbed_states(traj, 2.0, 6, seed=2)
    d1 = traj.flat_output(2.0)
    batch = geometric_controller(state, d1, SEED_GAINS, V, attitude)
    # One desired row per run gives the same as a broadcast row.
    rows = traj.flat_output(np.full(6, 2.0))
    per_row = geometric_controller(state, rows, SEED_GAINS, V, attitude)
    for i in range(6):
        single = geometric_controller(state[i], d1, SEED_GAINS, V, attitude)
        for fld in ("f", "tau", "F_d", "R_d", "omega_d", "omega_d_dot"):
            np.testing.assert_allclose(getattr(batch, fld)[i], getattr(single, fld)[0], rtol=1e-13, atol=1e-18)
            np.testing.assert_allclose(getattr(per_row, fld)[i], getattr(single, fld)[0], rtol=1e-13, atol=1e-18)


def test_hover_at_rest_commands_m_g_and_no_torque() -> None:
    out = geometric_controller(
        QuadState.from_arrays([[1.0, 2.0, 1.5]]), Hover([1.0, 2.0, 1.5]).flat_output(0.0), SEED_GAINS, V
    )
    assert out.f[0] == pytest.approx(V.mass * V.gravity, rel=1e-15)
    np.testing.assert_allclose(out.tau, 0.0, atol=1e-20)
    np.testing.assert_allclose(out.R_d[0], np.eye(3), atol=1e-15)
    assert out.errors.Psi[0] == pytest.approx(0.0, abs=1e-15)


forces = arrays(np.float64, 3, elements=st.floats(-1.0, 1.0)).filter(
    lambda f: np.linalg.norm(f) > 1e-2 and f[2] > -0.95 * np.linalg.norm(f)
)
derivs = arrays(np.float64, 3, elements=st.floats(-1.0, 1.0))


@settings(max_examples=25, deadline=None)
@given(forces, derivs, derivs, st.floats(-3.0, 3.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_desired_attitude_is_a_rotation_with_exact_rates(
    F: np.ndarray, Fd: np.ndarray, Fdd: np.ndarray, psi: float, psi_dot: float, psi_ddot: float
) -> None:
    """R_d^T R_d = I, det R_d = 1, b3d = F/||F||, and (2.26)-(2.27) agree with differentiating R_d(t)."""
    for attitude in ("minimal", "yaw"):

        def at(t: float, attitude: str = attitude) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            y = (psi + psi_dot * t + 0.5 * psi_ddot * t * t, psi_dot + psi_ddot * t, psi_ddot)
            return desired_attitude(
                F + Fd * t + 0.5 * Fdd * t * t,
                Fd + Fdd * t,
                Fdd,
                attitude=attitude,
                psi=y[0],
                psi_dot=y[1],
                psi_ddot=y[2],
            )

        y_c = np.array([-np.sin(psi), np.cos(psi), 0.0])
        if attitude == "yaw" and np.linalg.norm(np.cross(y_c, F / np.linalg.norm(F))) < 0.1:
            continue  # near the singularity of (2.45) finite differences are ill-conditioned
        R, w, wd = at(0.0)
        R = R[0]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(R[:, 2], F / np.linalg.norm(F), atol=1e-12)
        h = 1e-6
        Rp, wp, _ = at(h)
        Rm, wm, _ = at(-h)
        np.testing.assert_allclose(w[0], vee(R.T @ (Rp[0] - Rm[0]) / (2 * h)), atol=1e-5)  # (2.26)
        np.testing.assert_allclose(wd[0], (wp[0] - wm[0]) / (2 * h), atol=1e-4)  # (2.27)
        if attitude == "yaw" and F[2] > 0.1 * np.linalg.norm(F):
            # Upright, the ZYX yaw of (2.45) is psi_d (upside down it is psi_d + pi). With b3d
            # nearly horizontal the ZYX angles are in gimbal lock and yaw is not defined.
            assert euler_zyx_from_rotation(R)[2] == pytest.approx(np.arctan2(np.sin(psi), np.cos(psi)), abs=1e-9)


@settings(deadline=None)
@given(forces)
def test_minimal_attitude_is_2_28_with_the_misprint_fixed(F: np.ndarray) -> None:
    R = desired_attitude(F, np.zeros(3), np.zeros(3))[0][0]
    n = np.linalg.norm(F)
    F1, F2, F3 = F
    b1 = np.array([F3 + F2**2 / (n + F3), -F1 * F2 / (n + F3), -F1]) / n
    b2 = np.array([-F1 * F2 / (n + F3), F3 + F1**2 / (n + F3), -F2]) / n  # second entry squared (seed-facts)
    np.testing.assert_allclose(R, np.column_stack([b1, b2, F / n]), atol=1e-12)
    # It is the minimal rotation taking e3 to b3d: about e3 x b3d by the angle between them.
    axis = np.cross(E3, F / n)
    if np.linalg.norm(axis) > 1e-6:
        np.testing.assert_allclose(R, rotation_from_axis_angle(axis, np.arccos(F3 / n)), atol=1e-9)


def test_refuses_zero_desired_force_naming_the_run() -> None:
    # a_d = -g e3 at zero error: F_d = 0 (free fall commanded).
    state = QuadState.from_arrays(np.zeros((4, 3)))
    d = FlatOutput.constant(np.zeros(3), k=4)
    d.a[2] = [0.0, 0.0, -V.gravity]
    with pytest.raises(ControllerSingularity, match=r"\|\|F_d\|\|.*run 2") as exc:
        geometric_controller(state, d, SEED_GAINS, V)
    assert exc.value.runs.tolist() == [2]


def test_refuses_force_pointing_down_through_the_singular_direction() -> None:
    state = QuadState.from_arrays(np.zeros((3, 3)))
    d = FlatOutput.constant(np.zeros(3), k=3)
    d.a[[0, 2]] = [0.0, 0.0, -2.0 * V.gravity]  # F_d = -m g e3
    with pytest.raises(ControllerSingularity, match="straight down.*2 runs") as exc:
        geometric_controller(state, d, SEED_GAINS, V)
    assert exc.value.runs.tolist() == [0, 2]
    # The yaw-following attitude is defined there (upside down, heading psi_d).
    out = geometric_controller(state, d, SEED_GAINS, V, attitude="yaw")
    assert np.all(np.isfinite(out.tau)) and np.all(np.isfinite(out.R_d))
    np.testing.assert_allclose(out.R_d[0][:, 2], -E3, atol=1e-15)


def test_yaw_attitude_refuses_force_along_y_c() -> None:
    F = np.array([0.0, 0.3, 0.0])  # along y_C for psi = 0
    with pytest.raises(ControllerSingularity, match="y_C"):
        desired_attitude(F, np.zeros(3), np.zeros(3), attitude="yaw", psi=0.0, psi_dot=0.0, psi_ddot=0.0)
    R = desired_attitude(F, np.zeros(3), np.zeros(3))[0]
    assert np.all(np.isfinite(R))


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
def test_never_nan_non_finite_input_is_an_error() -> None:
    state = QuadState.from_arrays(np.zeros((2, 3)))
    state.w[1, 0] = np.nan
    with pytest.raises(ParameterError, match=r"state\.w"):
        geometric_controller(state, Hover([0, 0, 0]).flat_output(0.0), SEED_GAINS, V)
    d = Hover([0, 0, 0]).flat_output(0.0)
    d.s[0, 1] = np.inf
    with pytest.raises(ParameterError, match=r"desired\.s"):
        geometric_controller(QuadState.from_arrays(np.zeros((1, 3))), d, SEED_GAINS, V)


def test_bad_arguments_are_refused() -> None:
    state = QuadState.from_arrays(np.zeros((3, 3)))
    with pytest.raises(ParameterError, match="desired"):
        geometric_controller(state, Hover([0, 0, 0]).flat_output([0.0, 1.0]), SEED_GAINS, V)
    with pytest.raises(ParameterError, match="attitude"):
        geometric_controller(state, Hover([0, 0, 0]).flat_output(0.0), SEED_GAINS, V, attitude="sideways")


def test_tracks_a_circle_in_closed_loop() -> None:
    """Not just consistent: with the thesis's gains the vehicle converges onto a circle."""
    traj = Circle((0.0, 0.0), radius=0.5, period=4.0, height=1.0, ramp=1.0, turns=1.0)
    gains = ControlGains(kp=0.3, kv=0.1, kR=0.005, kw=0.001)
    x0 = QuadState.from_arrays(traj.flat_output(0.0).p + [0.1, -0.1, -0.1]).to_vector()[0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        out = geometric_controller(QuadState.from_vector(x), traj.flat_output(t), gains, V)
        return dynamics(x, out.f, out.tau, V)[0]

    sol = solve_ivp(rhs, (0.0, traj.duration), x0, rtol=1e-6, atol=1e-9)
    err0 = np.linalg.norm(x0[:3] - traj.flat_output(0.0).p[0])
    err_end = np.linalg.norm(sol.y[:3, -1] - traj.flat_output(traj.duration).p[0])
    assert err_end < 0.05 * err0
