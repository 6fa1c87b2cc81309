"""The flight model (2.5)-(2.8) on the 18-dimensional state, batched over runs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3, hat
from quadsafe_ros.model.dynamics import dynamics, dynamics_state
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams

V = CRAZYFLIE_21
E3 = np.array([0.0, 0.0, 1.0])


def _random_state(n: int, seed: int = 0) -> QuadState:
    rng = np.random.default_rng(seed)
    return QuadState.from_arrays(
        rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), exp_so3(rng.normal(size=(n, 3))), rng.normal(size=(n, 3))
    )


def test_matches_a_literal_reading_of_2_5_to_2_8() -> None:
    vehicle = VehicleParams(inertia=((2.3e-5, 1e-6, 0.0), (1e-6, 2.4e-5, 3e-7), (0.0, 3e-7, 4.1e-5)))
    s = _random_state(5)
    rng = np.random.default_rng(1)
    f, tau = rng.uniform(0, 0.6, 5), rng.normal(scale=1e-4, size=(5, 3))
    xd = dynamics(s.to_vector(), f, tau, vehicle)
    J, Jinv, m, g = vehicle.J, vehicle.J_inv, vehicle.mass, vehicle.gravity
    for i in range(5):
        R, w = s.R[i], s.w[i]
        np.testing.assert_allclose(xd[i, 0:3], s.v[i], atol=0)  # (2.5)
        np.testing.assert_allclose(xd[i, 3:6], -g * E3 + f[i] * R @ E3 / m, rtol=1e-14)  # (2.6)
        np.testing.assert_allclose(xd[i, 6:15], (R @ hat(w)).reshape(9), atol=1e-15)  # (2.7), row-major
        np.testing.assert_allclose(xd[i, 15:18], -Jinv @ np.cross(w, J @ w) + Jinv @ tau[i], rtol=1e-10)  # (2.8)


def test_state_form_and_vector_form_agree_and_single_equals_batch() -> None:
    s = _random_state(4, seed=3)
    f, tau = np.full(4, 0.3), np.tile([1e-5, -2e-5, 3e-6], (4, 1))
    xd = dynamics(s.to_vector(), f, tau, V)
    p_dot, v_dot, R_dot, w_dot = dynamics_state(s, f, tau, V)
    np.testing.assert_array_equal(np.concatenate([p_dot, v_dot, R_dot.reshape(4, 9), w_dot], axis=1), xd)
    for i in range(4):
        np.testing.assert_allclose(dynamics(s.to_vector()[i], f[i : i + 1], tau[i : i + 1], V)[0], xd[i], rtol=1e-15)


def test_flow_is_tangent_to_so3() -> None:
    s = _random_state(6, seed=5)
    _, _, R_dot, _ = dynamics_state(s, np.zeros(6), np.zeros((6, 3)), V)
    sym = np.swapaxes(s.R, 1, 2) @ R_dot + np.swapaxes(R_dot, 1, 2) @ s.R
    np.testing.assert_allclose(sym, 0.0, atol=1e-14)


def test_free_fall_and_hover() -> None:
    s = _random_state(2, seed=7)
    _, v_dot, _, _ = dynamics_state(s, np.zeros(2), np.zeros((2, 3)), V)
    np.testing.assert_allclose(v_dot, np.tile(-V.gravity * E3, (2, 1)), atol=0)
    level = QuadState.from_arrays(np.zeros((1, 3)))
    xd = dynamics(level.to_vector(), np.array([V.mass * V.gravity]), np.zeros((1, 3)), V)
    np.testing.assert_allclose(xd, 0.0, atol=1e-15)


def test_torque_free_tumbling_conserves_momentum_and_energy() -> None:
    """With f = 0, tau = 0: world angular momentum R J w and kinetic energy w.Jw/2 are invariants of (2.7)-(2.8)."""
    s = QuadState.from_arrays(np.zeros((1, 3)), None, exp_so3([[0.3, -0.2, 0.5]]), [[3.0, -1.0, 2.0]])
    J = V.J

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        return dynamics(x, np.zeros(1), np.zeros((1, 3)), V)[0]

    sol = solve_ivp(rhs, (0.0, 5.0), s.to_vector()[0], rtol=1e-11, atol=1e-12, t_eval=np.linspace(0, 5, 11))
    R = sol.y[6:15].T.reshape(-1, 3, 3)
    w = sol.y[15:].T
    momentum = (R @ (w @ J.T)[:, :, None])[:, :, 0]
    energy = 0.5 * np.sum(w * (w @ J.T), axis=1)
    np.testing.assert_allclose(momentum, np.broadcast_to(momentum[0], momentum.shape), rtol=1e-7, atol=1e-14)
    np.testing.assert_allclose(energy, energy[0], rtol=1e-8)


def test_bad_state_vector_is_refused() -> None:
    with pytest.raises(ParameterError, match="x"):
        dynamics(np.zeros((2, 17)), np.zeros(2), np.zeros((2, 3)), V)
