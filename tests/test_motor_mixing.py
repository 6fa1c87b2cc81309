"""Motor mixing (2.1)-(2.4), the Crazyflie's physical mixing and the PWM command (thesis 5.3.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.motor_mixing import (
    LEGACY_MIX,
    crazyflie_mixing,
    crazyflie_mixing_inverse,
    fit_kappa,
    legacy_input_matrix,
    mixing_plus,
    mixing_plus_inverse,
    mixing_x,
    mixing_x_inverse,
    motor_forces,
    plus_to_x,
    pwm_command,
    pwm_to_wrench,
    wrench_from_motor_forces,
)
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams

V = CRAZYFLIE_21
geometry = st.tuples(st.floats(0.01, 0.5), st.floats(1e-4, 0.1))


@settings(deadline=None)
@given(geometry)
def test_printed_inverses_invert_the_mixings(dc: tuple[float, float]) -> None:
    d, c = dc
    np.testing.assert_allclose(mixing_plus(d, c) @ mixing_plus_inverse(d, c), np.eye(4), atol=1e-12)  # (2.1)(2.2)
    np.testing.assert_allclose(mixing_x(d, c) @ mixing_x_inverse(d, c), np.eye(4), atol=1e-12)  # (2.3)(2.4)
    np.testing.assert_allclose(crazyflie_mixing(d, c) @ crazyflie_mixing_inverse(d, c), np.eye(4), atol=1e-12)


def _wrench_matrix(positions: list[tuple[float, float]], spin_ccw: list[bool], c: float) -> np.ndarray:
    """Rigid-body wrench of 4 vertical thrusts: tau = sum r_i x (0, 0, f_i); CCW props react with -c f_i."""
    cols = []
    for (x, y), ccw in zip(positions, spin_ccw, strict=True):
        cols.append([1.0, y, -x, -c if ccw else c])
    return np.array(cols).T


def test_crazyflie_mixing_is_the_rigid_body_wrench_of_the_firmware_layout() -> None:
    d, c = V.arm_length, V.torque_to_thrust
    a = d / math.sqrt(2)
    # Firmware: M1 front-right, M2 back-right, M3 back-left, M4 front-left; M1, M3 counter-clockwise.
    expected = _wrench_matrix([(a, -a), (-a, -a), (-a, a), (a, a)], [True, False, True, False], c)
    np.testing.assert_allclose(crazyflie_mixing(d, c), expected, atol=1e-15)


def test_crazyflie_mixing_inverse_is_the_firmware_force_torque_mode() -> None:
    # powerDistributionForceTorque: arm = 0.707106781 ARM_LENGTH, parts 0.25/arm tau_x, 0.25/arm tau_y,
    # 0.25 f, 0.25 tau_z / THRUST2TORQUE; M1 = t - r - p - y, M2 = t - r + p + y, M3 = t + r + p - y, M4 = t + r - p + y.
    d, c = V.arm_length, V.torque_to_thrust
    f, tx, ty, tz = 0.3, 2e-4, -1e-4, 5e-5
    arm = 0.707106781 * d
    t, r, p, y = 0.25 * f, 0.25 / arm * tx, 0.25 / arm * ty, 0.25 * tz / c
    firmware = [t - r - p - y, t - r + p + y, t + r + p - y, t + r - p + y]
    np.testing.assert_allclose(crazyflie_mixing_inverse(d, c) @ [f, tx, ty, tz], firmware, rtol=1e-8)


def test_the_plus_and_x_layouts_of_the_thesis_are_the_same_arms_rotated_45_degrees() -> None:
    d, c = V.arm_length, V.torque_to_thrust
    # Motor positions read off the signs of (2.1) and (2.3) (tau_x = y f, tau_y = -x f).
    plus = [(-d, 0.0), (0.0, -d), (d, 0.0), (0.0, d)]
    a = d / math.sqrt(2)
    x_layout = [(-a, -a), (a, -a), (a, a), (-a, a)]
    np.testing.assert_allclose(mixing_plus(d, c)[1:3], _wrench_matrix(plus, [True] * 4, c)[1:3], atol=1e-15)
    np.testing.assert_allclose(mixing_x(d, c)[1:3], _wrench_matrix(x_layout, [True] * 4, c)[1:3], atol=1e-15)
    rz45 = plus_to_x()[1:3, 1:3]
    for p1, p2 in zip(plus, x_layout, strict=True):
        np.testing.assert_allclose(rz45 @ p1, p2, atol=1e-15)
    # So T2 T1^-1 is that rotation on (tau_x, tau_y); its -1 on yaw comes from the opposite spins of (2.1)/(2.3).
    prod = mixing_x(d, c) @ mixing_plus_inverse(d, c)
    np.testing.assert_allclose(prod[1:3, 1:3], rz45, atol=1e-15)
    assert prod[3, 3] == pytest.approx(-1.0)


def test_thesis_printed_product_is_t1_t2_inverse() -> None:
    # Thesis 5.3.3 prints T1 T2^-1 = [[1,0,0,0],[0,r,r,0],[0,-r,r,0],[0,0,0,-1]], r = sqrt(2)/2, independent of d, c.
    r = math.sqrt(2) / 2
    printed = np.array([[1, 0, 0, 0], [0, r, r, 0], [0, -r, r, 0], [0, 0, 0, -1.0]])
    for d, c in [(0.046, 0.0069929), (0.1, 0.02)]:
        np.testing.assert_allclose(mixing_plus(d, c) @ mixing_x_inverse(d, c), printed, atol=1e-15)
        # seed-facts' kappa T2 T1^-1 is its inverse, which is the mapping="thesis" legacy input.
        np.testing.assert_allclose(
            legacy_input_matrix(VehicleParams(arm_length=d, torque_to_thrust=c), mapping="thesis"),
            V.kappa_pwm * np.linalg.inv(printed),
            rtol=1e-12,
            atol=1e-9,
        )


def test_legacy_mix_is_the_firmware_power_distribution() -> None:
    thrust, roll, pitch, yaw = 30000.0, 200.0, -120.0, 50.0
    r, p = roll / 2, pitch / 2
    expected = [thrust - r + p + yaw, thrust - r - p - yaw, thrust + r - p + yaw, thrust + r + p - yaw]
    np.testing.assert_allclose(LEGACY_MIX @ [thrust, roll, pitch, yaw], expected)


def test_hover_drives_all_motors_equally_at_kappa_m_g() -> None:
    cmd = pwm_command(V.mass * V.gravity, np.zeros(3), V)
    assert cmd.pwm.dtype == np.uint16
    assert cmd.pwm.shape == (4,)
    np.testing.assert_allclose(cmd.pwm_exact, V.kappa_pwm * V.mass * V.gravity, rtol=1e-12)
    assert not cmd.saturated


@settings(deadline=None)
@given(st.floats(0.05, 0.45), arrays(np.float64, 3, elements=st.floats(-2e-4, 2e-4)), st.sampled_from(["plus", "x"]))
def test_physical_pwm_model_produces_the_commanded_wrench(f: float, tau: np.ndarray, frame: str) -> None:
    """Per motor f_i = pwm_i / (4 kappa) through the Crazyflie's rigid-body mixing gives back (f, tau)."""
    cmd = pwm_command(f, tau, V, frame=frame)  # type: ignore[arg-type]
    forces = cmd.pwm_exact / (4.0 * V.kappa_pwm)
    wrench_cf = crazyflie_mixing(V.arm_length, V.torque_to_thrust) @ forces
    tau_cf = plus_to_x()[1:, 1:] @ tau if frame == "plus" else tau
    np.testing.assert_allclose(wrench_cf, np.concatenate([[f], tau_cf]), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(motor_forces(f, tau, V, frame=frame), forces, rtol=1e-9, atol=1e-15)  # type: ignore[arg-type]
    f2, tau2 = wrench_from_motor_forces(forces, V, frame=frame)  # type: ignore[arg-type]
    assert f2 == pytest.approx(f, rel=1e-12)
    np.testing.assert_allclose(tau2, tau, atol=1e-15)


@settings(deadline=None)
@given(
    arrays(np.float64, 5, elements=st.floats(0.05, 0.45)),
    arrays(np.float64, (5, 3), elements=st.floats(-1e-4, 1e-4)),
    st.sampled_from(["physical", "thesis"]),
)
def test_inverse_of_forward_is_identity_when_unsaturated(f: np.ndarray, tau: np.ndarray, mapping: str) -> None:
    cmd = pwm_command(f, tau, V, mapping=mapping)  # type: ignore[arg-type]
    assert cmd.pwm.shape == (5, 4)
    assert not cmd.saturated.any()
    f2, tau2 = pwm_to_wrench(cmd.pwm_exact, V, mapping=mapping)  # type: ignore[arg-type]
    np.testing.assert_allclose(f2, f, rtol=1e-12)
    np.testing.assert_allclose(tau2, tau, atol=1e-14)
    # The uint16 command differs by at most half a count per motor.
    f3, tau3 = pwm_to_wrench(cmd.pwm, V, mapping=mapping)  # type: ignore[arg-type]
    per_count = np.abs(np.linalg.inv(legacy_input_matrix(V, mapping=mapping)) @ np.linalg.inv(LEGACY_MIX))  # type: ignore[arg-type]
    bound = 0.5 * per_count.sum(axis=1) + 1e-15
    assert np.all(np.abs(f3 - f) <= bound[0])
    assert np.all(np.abs(tau3 - tau) <= bound[1:])


def test_torque_signs_follow_the_crazyflie() -> None:
    # Nose up (negative tau_y in the Crazyflie frame): the front motors M1, M4 speed up.
    cmd = pwm_command(0.3, np.array([0.0, -1e-4, 0.0]), V, frame="x")
    assert cmd.pwm_exact[0] > cmd.pwm_exact[1] and cmd.pwm_exact[3] > cmd.pwm_exact[2]
    # Positive yaw torque: the clockwise propellers M2, M4 (their reaction is counter-clockwise) speed up.
    cmd = pwm_command(0.3, np.array([0.0, 0.0, 1e-5]), V, frame="x")
    assert cmd.pwm_exact[1] > cmd.pwm_exact[0] and cmd.pwm_exact[3] > cmd.pwm_exact[2]
    # Roll right (positive tau_x): the left motors M3, M4 speed up.
    cmd = pwm_command(0.3, np.array([1e-4, 0.0, 0.0]), V, frame="x")
    assert cmd.pwm_exact[2] > cmd.pwm_exact[1] and cmd.pwm_exact[3] > cmd.pwm_exact[0]


def test_saturation_is_clamped_and_reported() -> None:
    f = np.array([0.3, 2.0, 0.0, 0.3])
    tau = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 3e-3]], dtype=float)
    cmd = pwm_command(f, tau, V)
    assert cmd.saturated.tolist() == [False, True, False, True]
    assert cmd.pwm[1].tolist() == [65535] * 4
    assert cmd.pwm[2].tolist() == [0] * 4
    assert cmd.pwm.min() >= 0 and cmd.pwm.max() <= 65535
    assert np.any(cmd.pwm[3] == 0)  # the yaw torque drives two motors below zero


def test_firmware_cap_keeps_the_motor_differences() -> None:
    tau = np.array([2e-4, 0.0, 0.0])
    cmd = pwm_command(0.55, tau, V, frame="x", cap="firmware")
    assert cmd.saturated
    assert int(cmd.pwm.max()) == 65535
    diff_exact = cmd.pwm_exact - cmd.pwm_exact.max()
    np.testing.assert_allclose(cmd.pwm.astype(float) - 65535, diff_exact, atol=1.0)


@pytest.mark.parametrize(
    ("f", "tau", "field"),
    [(float("nan"), [0, 0, 0], "f"), (0.3, [0, float("inf"), 0], "tau"), (0.3, [0, 0], "tau")],
)
def test_non_finite_or_malformed_input_is_refused(f: float, tau: list[float], field: str) -> None:
    with pytest.raises(ParameterError) as exc:
        pwm_command(f, np.array(tau), V)
    assert exc.value.field == field


def test_bad_options_and_pwm_are_refused() -> None:
    with pytest.raises(ParameterError, match="frame"):
        pwm_command(0.3, np.zeros(3), V, frame="y")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="mapping"):
        pwm_command(0.3, np.zeros(3), V, mapping="magic")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="pwm"):
        pwm_to_wrench([1.0, 2.0, float("nan"), 3.0], V)


def test_kappa_fit_of_table_5_1_reproduces_the_thesis() -> None:
    kappa = fit_kappa()
    assert f"{kappa:.3e}" == "1.198e+05"
    assert round(kappa, -3) == V.kappa_pwm  # the thesis's rounded 1.2e5
