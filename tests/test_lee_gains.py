"""Certified gains -> ctrlLee: the conversion reproduces (2.23) through the firmware's own formula.

The reference for the firmware is lee_firmware_control, a transcription of
bitcraze/crazyflie-firmware src/modules/src/controller/controller_lee.c; the reference
for the thesis is quadsafe_ros.control.geometric_controller (2.23).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import geometric_controller
from quadsafe_ros.crazyflie.firmware_gains import (
    LEE_CONTROLLER,
    certified_gains_from_lee,
    lee_firmware_control,
    lee_firmware_gains,
)
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams
from quadsafe_ros.trajectories.flat_output import FlatOutput

# The parameter names of PARAM_GROUP_START(ctrlLee) in controller_lee.c (firmware master).
FIRMWARE_CTRLLEE_PARAMS = {
    "KR_x",
    "KR_y",
    "KR_z",
    "KI_x",
    "KI_y",
    "KI_z",
    "Kw_x",
    "Kw_y",
    "Kw_z",
    "J_x",
    "J_y",
    "J_z",
    "Kpos_Px",
    "Kpos_Py",
    "Kpos_Pz",
    "Kpos_P_limit",
    "Kpos_Dx",
    "Kpos_Dy",
    "Kpos_Dz",
    "Kpos_D_limit",
    "Kpos_Ix",
    "Kpos_Iy",
    "Kpos_Iz",
    "Kpos_I_limit",
    "mass",
}

gain = st.floats(1e-4, 1.0)
mass = st.floats(0.02, 2.0)
inertia = st.floats(1e-6, 1e-2)


def _random_states(rng: np.random.Generator, n: int, tilt: float = 0.6) -> QuadState:
    p = rng.normal(0.0, 0.3, (n, 3))
    v = rng.normal(0.0, 0.5, (n, 3))
    R = exp_so3(rng.normal(0.0, tilt, (n, 3)))
    w = rng.normal(0.0, 1.0, (n, 3))
    return QuadState(p, v, R, w)


def test_parameter_names_are_the_firmwares() -> None:
    fw = lee_firmware_gains(ControlGains(0.05, 0.03, 0.005, 0.001), CRAZYFLIE_21)
    names = {k.split(".", 1)[1] for k in fw.parameters()}
    assert names == FIRMWARE_CTRLLEE_PARAMS
    assert all(k.startswith("ctrlLee.") for k in fw.parameters())
    assert LEE_CONTROLLER == 5


def test_integral_gains_are_zeroed_before_the_feedback_gains_change() -> None:
    keys = list(lee_firmware_gains(ControlGains(0.05, 0.03, 0.005, 0.001), CRAZYFLIE_21).parameters())
    integral = re.compile(r"ctrlLee\.(Kpos_I[xyz]|KI_[xyz])$")
    feedback = re.compile(r"ctrlLee\.(Kpos_P[xyz]|Kpos_D[xyz]|KR_[xyz]|Kw_[xyz])$")
    last_integral = max(i for i, k in enumerate(keys) if integral.match(k))
    first_feedback = min(i for i, k in enumerate(keys) if feedback.match(k))
    assert last_integral < keys.index("ctrlLee.mass") < first_feedback


@settings(max_examples=60, deadline=None)
@given(kp=gain, kv=gain, kR=gain, kw=gain, m=mass, jx=inertia, jz=inertia, seed=st.integers(0, 2**31))
def test_firmware_thrust_and_force_equal_the_thesis(
    kp: float, kv: float, kR: float, kw: float, m: float, jx: float, jz: float, seed: int
) -> None:
    """f = F_d . R e3 with F_d = -kp e_p - kv e_v + m g e3 + m a_d (2.23) equals the firmware's
    mass * (acc_d + Kpos_D (v_d - v) + Kpos_P (p_d - p)) . R e3 with Kpos = k / m."""
    vehicle = VehicleParams(mass=m, inertia=(jx, jx, jz))
    gains = ControlGains(kp, kv, kR, kw)
    rng = np.random.default_rng(seed)
    state = _random_states(rng, 16)
    desired = FlatOutput.constant(rng.normal(0, 0.3, 3), psi=float(rng.uniform(-3, 3)))
    desired.v[:] = rng.normal(0, 0.5, 3)
    desired.a[:] = rng.normal(0, 0.5, 3)
    out = geometric_controller(state, desired, gains, vehicle, attitude="yaw")
    fw = lee_firmware_gains(gains, vehicle)
    ref = lee_firmware_control(state, fw, desired.p[0], desired.v[0], desired.a[0], desired.psi[0])
    np.testing.assert_allclose(ref.thrust, out.f, rtol=1e-9, atol=1e-12 * m)
    np.testing.assert_allclose(m * ref.F_d, out.F_d, rtol=1e-9, atol=1e-12 * m)


@settings(max_examples=60, deadline=None)
@given(kp=gain, kv=gain, kR=gain, kw=gain, jx=inertia, jy=inertia, jz=inertia, seed=st.integers(0, 2**31))
def test_firmware_torque_is_the_feedback_part_of_2_23(
    kp: float, kv: float, kR: float, kw: float, jx: float, jy: float, jz: float, seed: int
) -> None:
    """For the same R_d and omega_d, the firmware's -KR eR - Komega (w - R^T R_d w_d) + w x J w
    equals (2.23)'s torque minus its feed-forward -J(hat(w) R^T R_d w_d - R^T R_d w_d_dot):
    KR = kR and Komega = kw with no inertia scaling, and the same error conventions."""
    vehicle = VehicleParams(inertia=(jx, jy, jz))
    gains = ControlGains(kp, kv, kR, kw)
    rng = np.random.default_rng(seed)
    state = _random_states(rng, 16)
    desired = FlatOutput.constant(rng.normal(0, 0.3, 3))
    desired.j[:] = rng.normal(0, 0.3, 3)
    desired.s[:] = rng.normal(0, 0.3, 3)
    out = geometric_controller(state, desired, gains, vehicle)
    fw = lee_firmware_gains(gains, vehicle)
    ref = lee_firmware_control(
        state, fw, desired.p[0], desired.v[0], desired.a[0], 0.0, R_des=out.R_d, omega_des=out.omega_d
    )
    J = vehicle.J
    RtRd = np.swapaxes(state.R, -1, -2) @ out.R_d
    q = np.einsum("nij,nj->ni", RtRd, out.omega_d)
    q_dot = np.einsum("nij,nj->ni", RtRd, out.omega_d_dot)
    feedforward = -(np.cross(state.w, q) @ J.T) + q_dot @ J.T
    np.testing.assert_allclose(ref.torque, out.tau - feedforward, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(ref.omega_r, q, rtol=1e-12, atol=1e-15)


def test_firmware_desired_attitude_follows_the_setpoint_yaw() -> None:
    """At hover the firmware's R_des is the yaw rotation of the setpoint; tilted, its b3 is F_d."""
    fw = lee_firmware_gains(ControlGains(0.05, 0.03, 0.005, 0.001), CRAZYFLIE_21)
    hover = QuadState(np.zeros((1, 3)), np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3)))
    out = lee_firmware_control(hover, fw, [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.7)
    np.testing.assert_allclose(out.R_des[0], exp_so3(np.array([0.0, 0.0, 0.7])), atol=1e-12)
    out = lee_firmware_control(hover, fw, [0, 0, 0], [0, 0, 0], [1.0, 0.0, 0.0], 0.0)
    b3 = np.array([1.0, 0.0, 9.81]) / np.hypot(1.0, 9.81)
    np.testing.assert_allclose(out.R_des[0][:, 2], b3, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(kp=gain, kv=gain, kR=gain, kw=gain, m=mass)
def test_mass_enters_the_position_gains_only(kp: float, kv: float, kR: float, kw: float, m: float) -> None:
    g = ControlGains(kp, kv, kR, kw)
    fw = lee_firmware_gains(g, VehicleParams(mass=m))
    assert fw.Kpos_P == pytest.approx((kp / m,) * 3, rel=1e-12)
    assert fw.Kpos_D == pytest.approx((kv / m,) * 3, rel=1e-12)
    assert (kR, kR, kR) == fw.KR and fw.Komega == (kw, kw, kw)
    heavier = lee_firmware_gains(ControlGains(2 * kp, 2 * kv, kR, kw), VehicleParams(mass=2 * m))
    assert heavier.Kpos_P == pytest.approx(fw.Kpos_P, rel=1e-12) and heavier.KR == fw.KR


@settings(max_examples=40, deadline=None)
@given(kp=gain, kv=gain, kR=gain, kw=gain, m=mass)
def test_round_trip_through_float32(kp: float, kv: float, kR: float, kw: float, m: float) -> None:
    """What the vehicle stores (float32) reads back as the certified gains to float32 precision."""
    g = ControlGains(kp, kv, kR, kw)
    params = {k: float(np.float32(v)) for k, v in lee_firmware_gains(g, VehicleParams(mass=m)).parameters().items()}
    back, m_back, J_back = certified_gains_from_lee(params)
    for name in ("kp", "kv", "kR", "kw"):
        assert getattr(back, name) == pytest.approx(getattr(g, name), rel=5e-7)
    assert m_back == pytest.approx(m, rel=1e-7)
    np.testing.assert_allclose(J_back, np.diag(VehicleParams(mass=m).J), rtol=1e-7)


def test_read_back_refuses_what_is_not_the_certified_law() -> None:
    params = lee_firmware_gains(ControlGains(0.05, 0.03, 0.005, 0.001), CRAZYFLIE_21).parameters()
    with pytest.raises(ParameterError, match=r"ctrlLee\.Kpos_P"):
        certified_gains_from_lee({**params, "ctrlLee.Kpos_Py": params["ctrlLee.Kpos_Px"] * 1.1})
    with pytest.raises(ParameterError, match=r"ctrlLee\.KI_z.*integral"):
        certified_gains_from_lee({**params, "ctrlLee.KI_z": 0.03})
    with pytest.raises(ParameterError, match=r"ctrlLee\.mass.*missing"):
        certified_gains_from_lee({k: v for k, v in params.items() if k != "ctrlLee.mass"})


def test_refusals_name_the_field() -> None:
    g = ControlGains(0.05, 0.03, 0.005, 0.001)
    skew = VehicleParams(inertia=((2.3e-5, 1e-6, 0), (1e-6, 2.3e-5, 0), (0, 0, 4e-5)))
    with pytest.raises(ParameterError, match=r"vehicle\.inertia.*diagonal"):
        lee_firmware_gains(g, skew)
    with pytest.raises(ParameterError, match=r"vehicle\.gravity"):
        lee_firmware_gains(g, VehicleParams(gravity=9.80665))
    with pytest.raises(ParameterError, match=r"position_error_limit.*certified bound"):
        lee_firmware_gains(g, CRAZYFLIE_21, position_error_limit=0.2, L_p=0.25)
    with pytest.raises(ParameterError, match=r"velocity_error_limit"):
        lee_firmware_gains(g, CRAZYFLIE_21, velocity_error_limit=float("nan"))
    fw = lee_firmware_gains(g, CRAZYFLIE_21, position_error_limit=0.3, L_p=0.25, L_v=0.5)
    assert fw.Kpos_P_limit == 0.3 and fw.Kpos_D_limit == 100.0


def test_position_error_clamp_is_the_firmwares() -> None:
    """Beyond Kpos_P_limit the firmware's force saturates: the reason lee_firmware_gains checks it against L_p."""
    g = ControlGains(0.05, 0.03, 0.005, 0.001)
    fw = lee_firmware_gains(g, CRAZYFLIE_21, position_error_limit=0.1)
    far = QuadState(np.array([[0.0, 0.0, -1.0]]), np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3)))
    near = QuadState(np.array([[0.0, 0.0, -0.1]]), np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3)))
    a = lee_firmware_control(far, fw, [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.0)
    b = lee_firmware_control(near, fw, [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.0)
    assert a.thrust[0] == pytest.approx(b.thrust[0], rel=1e-12)
