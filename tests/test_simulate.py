"""Specification of the simulator: quadsafe_ros.simulate.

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

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.gains import ControlGains
from quadsafe_ros.simulate import RigidBodySim, lie_rk4_step
from quadsafe_ros.so3 import exp_so3, orthogonality_error
from quadsafe_ros.state import QuadState
from quadsafe_ros.vehicle import VehicleParams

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
        from quadsafe_ros.dynamics import dynamics_state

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
