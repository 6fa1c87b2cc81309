"""Differential flatness (2.45)-(2.78): the flat states and inputs reproduce the flat output."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import geometric_controller
from quadsafe_ros.geometry.so3 import euler_zyx_from_rotation, vee
from quadsafe_ros.model.dynamics import dynamics
from quadsafe_ros.model.flatness import FlatnessSingularity, flat_states
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.trajectories.reference import Circle, Polynomial

V = CRAZYFLIE_21
GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)


def _aggressive() -> Polynomial:
    """Not at rest anywhere: every derivative up to snap and the yaw rate are nonzero over [0, 3]."""
    return Polynomial(
        [[0.0, 0.8, 0.5, -0.3, 0.04, 0.01], [1.0, -0.4, 0.9, 0.1, -0.08, 0.006], [1.0, 0.2, -0.3, 0.2, -0.05, 0.004]],
        duration=3.0,
        yaw=[0.3, 0.7, -0.4, 0.1],
    )


TRAJECTORIES = {
    "rest_to_rest_with_yaw": Polynomial.rest_to_rest([0.0, 0.0, 1.0], [1.5, -1.0, 2.0], 3.0, psi0=0.0, psi1=1.2),
    "aggressive": _aggressive(),
    "tilted_heavy": Polynomial(
        [[0.0, 0.0, 2.0], [0.0, 1.0, -1.5, 0.4], [1.0, 0.0, 0.5]], duration=3.0, yaw=[-0.5, 0.8]
    ),
}


@pytest.mark.parametrize("name", list(TRAJECTORIES))
def test_open_loop_flat_inputs_fly_the_flat_output(name: str) -> None:
    """Feed f(t), tau(t) of (2.47), (2.78) into (2.5)-(2.8) from the flat initial state: the vehicle follows."""
    traj = TRAJECTORIES[name]
    x0 = flat_states(traj.flat_output(0.0), V).to_state().to_vector()[0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        fs = flat_states(traj.flat_output(t), V)
        return dynamics(x, fs.f, fs.tau, V)[0]

    t_eval = np.linspace(0.0, traj.duration, 31)
    sol = solve_ivp(rhs, (0.0, traj.duration), x0, t_eval=t_eval, rtol=1e-11, atol=1e-12, method="DOP853")
    assert sol.success
    ref = flat_states(traj.flat_output(t_eval), V)
    pos_err = np.linalg.norm(sol.y[:3].T - ref.p, axis=1)
    # The open loop is only marginally stable: what is left is integration error.
    assert pos_err.max() < 1e-7, pos_err.max()
    R = sol.y[6:15].T.reshape(-1, 3, 3)
    assert np.abs(R - ref.R).max() < 1e-6
    np.testing.assert_allclose(sol.y[15:].T, ref.omega, atol=1e-6)


@pytest.mark.parametrize("name", list(TRAJECTORIES))
def test_flat_states_satisfy_the_kinematics(name: str) -> None:
    """R_dot = R hat(omega) (2.7), omega_dot = d omega/dt and v = p_dot along the flat output."""
    traj = TRAJECTORIES[name]
    t = np.linspace(0.1, traj.duration - 0.1, 9)
    h = 1e-5
    fs, fp, fm = (flat_states(traj.flat_output(t + dt), V) for dt in (0.0, h, -h))
    R_dot = (fp.R - fm.R) / (2 * h)
    np.testing.assert_allclose(vee(np.swapaxes(fs.R, 1, 2) @ R_dot), fs.omega, atol=1e-7)
    np.testing.assert_allclose((fp.omega - fm.omega) / (2 * h), fs.omega_dot, atol=1e-6)
    np.testing.assert_allclose((fp.f - fm.f) / (2 * h), fs.f_dot, atol=1e-9)
    # The thrust direction and the yaw: R e3 along a + g e3 (2.6), ZYX yaw = psi (2.46).
    d = traj.flat_output(t)
    z = d.a + [0.0, 0.0, V.gravity]
    np.testing.assert_allclose(fs.R[:, :, 2], z / np.linalg.norm(z, axis=1, keepdims=True), atol=1e-14)
    np.testing.assert_allclose(euler_zyx_from_rotation(fs.R)[:, 2], np.angle(np.exp(1j * d.psi)), atol=1e-12)
    np.testing.assert_allclose(fs.f, V.mass * np.linalg.norm(z, axis=1), rtol=1e-14)


def test_torque_is_2_78_with_a_full_inertia_matrix() -> None:
    vehicle = VehicleParams(inertia=((2.3e-5, 1e-6, -5e-7), (1e-6, 2.5e-5, 2e-7), (-5e-7, 2e-7, 4.1e-5)))
    fs = flat_states(_aggressive().flat_output(np.array([0.5, 1.5])), vehicle)
    J = vehicle.J
    for k in range(2):
        w = fs.omega[k]
        np.testing.assert_allclose(fs.tau[k], J @ fs.omega_dot[k] + np.cross(w, J @ w), rtol=1e-12)


@pytest.mark.parametrize("name", list(TRAJECTORIES))
def test_zero_tracking_error_agrees_with_the_yaw_following_controller(name: str) -> None:
    traj = TRAJECTORIES[name]
    t = np.linspace(0.0, traj.duration, 7)
    d = traj.flat_output(t)
    fs = flat_states(d, V)
    out = geometric_controller(fs.to_state(), d, GAINS, V, attitude="yaw")
    np.testing.assert_allclose(out.errors.e_p, 0.0, atol=1e-15)
    np.testing.assert_allclose(out.errors.e_R, 0.0, atol=1e-14)
    np.testing.assert_allclose(out.R_d, fs.R, atol=1e-14)
    np.testing.assert_allclose(out.omega_d, fs.omega, atol=1e-12)
    np.testing.assert_allclose(out.omega_d_dot, fs.omega_dot, atol=1e-11)
    np.testing.assert_allclose(out.f, fs.f, rtol=1e-13)
    np.testing.assert_allclose(out.tau, fs.tau, rtol=1e-9, atol=1e-18)


@pytest.mark.parametrize("name", list(TRAJECTORIES))
def test_zero_tracking_error_agrees_with_the_minimal_controller_for_its_yaw(name: str) -> None:
    """The minimal R_d (2.28) has some heading psi(t); with that psi, flatness gives the same R, f, omega."""
    traj = TRAJECTORIES[name]
    t = np.linspace(0.0, traj.duration, 7)
    d = traj.flat_output(t)
    # The controller's R_d at zero position error depends on the state only through b3 = R e3.
    probe = flat_states(d, V)
    out = geometric_controller(probe.to_state(), d, GAINS, V, attitude="minimal")
    phi, theta, yaw = euler_zyx_from_rotation(out.R_d).T
    w = out.omega_d
    # ZYX kinematics: psi_dot = (w_y sin phi + w_z cos phi) / cos theta.
    yaw_dot = (w[:, 1] * np.sin(phi) + w[:, 2] * np.cos(phi)) / np.cos(theta)
    d_min = FlatOutput(d.p, d.v, d.a, d.j, d.s, yaw, yaw_dot, np.zeros_like(yaw))
    fs = flat_states(d_min, V)
    np.testing.assert_allclose(fs.R, out.R_d, atol=1e-13)
    np.testing.assert_allclose(fs.f, out.f, rtol=1e-13)
    np.testing.assert_allclose(fs.omega, out.omega_d, atol=1e-12)  # including (2.50)'s w_z
    # w_x_dot, w_y_dot do not involve psi_ddot (rows 1-2 of 2.77).
    np.testing.assert_allclose(fs.omega_dot[:, :2], out.omega_d_dot[:, :2], atol=1e-11)


def test_circle_has_the_expected_centripetal_tilt() -> None:
    c = Circle((0.0, 0.0), radius=1.0, period=2 * np.pi, height=1.0)  # 1 rad/s, 1 m/s^2 inward
    fs = flat_states(c.flat_output(np.array([1.0])), V)
    tilt = np.arccos(fs.R[0, 2, 2])
    assert tilt == pytest.approx(np.arctan(1.0 / V.gravity), rel=1e-12)
    assert fs.f[0] == pytest.approx(V.mass * np.hypot(1.0, V.gravity), rel=1e-12)


def test_free_fall_and_thrust_along_y_c_have_no_flat_state() -> None:
    d = FlatOutput.constant(np.zeros(3), k=3)
    d.a[1] = [0.0, 0.0, -V.gravity]
    with pytest.raises(FlatnessSingularity, match="sample 1") as exc:
        flat_states(d, V)
    assert exc.value.samples.tolist() == [1]
    d = FlatOutput.constant(np.zeros(3), k=2)
    d.a[0] = [0.0, 1.0, -V.gravity]  # z_B = e2 = y_C at psi = 0
    with pytest.raises(FlatnessSingularity, match="y_C"):
        flat_states(d, V)


def test_flat_state_is_a_valid_quad_state() -> None:
    fs = flat_states(_aggressive().flat_output(np.linspace(0, 3, 5)), V)
    st = fs.to_state()
    assert isinstance(st, QuadState) and st.n == 5
    np.testing.assert_allclose(np.swapaxes(st.R, 1, 2) @ st.R, np.broadcast_to(np.eye(3), (5, 3, 3)), atol=1e-14)
