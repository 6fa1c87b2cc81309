"""SO(3) toolkit (thesis 2.2-2.3 and appendix A): maps, conversions and their round trips."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from quadsafe_ros.geometry.so3 import (
    axis_angle_from_rotation,
    euler_zyx_from_rotation,
    exp_so3,
    hat,
    is_rotation,
    log_so3,
    orthogonality_error,
    project_to_so3,
    psi,
    quaternion_from_rotation,
    rotation_from_axis_angle,
    rotation_from_euler_zyx,
    rotation_from_quaternion,
    vee,
)

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, 3, elements=finite)
# Rotation vectors with angle strictly inside (0, pi): the log map is unique there.
rotvec = st.tuples(
    arrays(np.float64, 3, elements=st.floats(-1.0, 1.0)).filter(lambda a: np.linalg.norm(a) > 1e-3),
    st.floats(1e-6, np.pi - 1e-6),
).map(lambda t: t[0] / np.linalg.norm(t[0]) * t[1])
quat = arrays(np.float64, 4, elements=st.floats(-1.0, 1.0)).filter(lambda q: np.linalg.norm(q) > 1e-2)


def _rotation(v: np.ndarray) -> np.ndarray:
    return exp_so3(v)


@settings(deadline=None)
@given(vec3, vec3)
def test_hat_is_the_cross_product_and_vee_inverts_it(x: np.ndarray, y: np.ndarray) -> None:
    np.testing.assert_allclose(hat(x) @ y, np.cross(x, y), atol=1e-12)
    np.testing.assert_allclose(vee(hat(x)), x, atol=0)
    np.testing.assert_allclose(hat(x).T, -hat(x), atol=0)


@settings(deadline=None)
@given(vec3)
def test_exp_is_a_rotation(v: np.ndarray) -> None:
    assert is_rotation(exp_so3(v), tol=1e-9)


@settings(deadline=None)
@given(rotvec)
def test_log_inverts_exp(v: np.ndarray) -> None:
    np.testing.assert_allclose(log_so3(exp_so3(v)), v, atol=1e-8)


@settings(deadline=None)
@given(vec3)
def test_exp_of_log_is_identity_on_so3(v: np.ndarray) -> None:
    r = exp_so3(v)
    np.testing.assert_allclose(exp_so3(log_so3(r)), r, atol=1e-8)


@settings(deadline=None)
@given(
    st.floats(np.pi - 1e-4, np.pi),
    arrays(np.float64, 3, elements=st.floats(-1, 1)).filter(lambda a: np.linalg.norm(a) > 0.1),
)
def test_axis_angle_near_pi(angle: float, axis: np.ndarray) -> None:
    axis = axis / np.linalg.norm(axis)
    r = rotation_from_axis_angle(axis, angle)
    a2, t2 = axis_angle_from_rotation(r)
    # Near pi the axis is defined up to sign (a rotation by pi about a and -a coincide).
    np.testing.assert_allclose(rotation_from_axis_angle(a2, t2), r, atol=1e-6)
    assert abs(float(t2) - angle) < 1e-5


@settings(deadline=None)
@given(rotvec)
def test_axis_angle_round_trip(v: np.ndarray) -> None:
    angle = np.linalg.norm(v)
    axis, t = axis_angle_from_rotation(rotation_from_axis_angle(v / angle, angle))
    np.testing.assert_allclose(t, angle, atol=1e-8)
    np.testing.assert_allclose(axis, v / angle, atol=1e-6)


def test_axis_angle_matches_a3_and_the_trace_formula_a5() -> None:
    a = np.array([1.0, -2.0, 0.5])
    a /= np.linalg.norm(a)
    t = 0.9
    c, s = np.cos(t), np.sin(t)
    # (A.3) written out.
    r = np.array(
        [
            [c + a[0] ** 2 * (1 - c), a[0] * a[1] * (1 - c) - a[2] * s, a[0] * a[2] * (1 - c) + a[1] * s],
            [a[0] * a[1] * (1 - c) + a[2] * s, c + a[1] ** 2 * (1 - c), a[1] * a[2] * (1 - c) - a[0] * s],
            [a[0] * a[2] * (1 - c) - a[1] * s, a[1] * a[2] * (1 - c) + a[0] * s, c + a[2] ** 2 * (1 - c)],
        ]
    )
    np.testing.assert_allclose(rotation_from_axis_angle(a, t), r, atol=1e-14)
    assert np.isclose(np.arccos((np.trace(r) - 1) / 2), t)  # (A.5)


@settings(deadline=None)
@given(quat)
def test_quaternion_round_trip_xyzw(q: np.ndarray) -> None:
    q = q / np.linalg.norm(q)
    r = rotation_from_quaternion(q)
    assert is_rotation(r, tol=1e-9)
    q2 = quaternion_from_rotation(r)
    # q and -q are the same rotation; the toolkit returns w >= 0.
    assert q2[3] >= 0.0
    assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-8
    np.testing.assert_allclose(rotation_from_quaternion(q2), r, atol=1e-9)


def test_quaternion_is_in_ros_order() -> None:
    # A rotation by theta about z is (0, 0, sin(theta/2), cos(theta/2)) in (x, y, z, w).
    t = 0.7
    q = quaternion_from_rotation(rotation_from_axis_angle([0.0, 0.0, 1.0], t))
    np.testing.assert_allclose(q, [0.0, 0.0, np.sin(t / 2), np.cos(t / 2)], atol=1e-12)


def test_non_unit_quaternion_is_refused_unless_asked() -> None:
    with pytest.raises(ValueError, match="norm"):
        rotation_from_quaternion([0.0, 0.0, 0.0, 2.0])
    with pytest.raises(ValueError, match="non-finite"):
        rotation_from_quaternion([np.nan, 0.0, 0.0, 1.0])
    assert is_rotation(rotation_from_quaternion([0.0, 0.0, 0.0, 2.0], normalise=True))


euler = st.tuples(
    st.floats(-np.pi + 1e-3, np.pi - 1e-3),
    st.floats(-np.pi / 2 + 1e-2, np.pi / 2 - 1e-2),
    st.floats(-np.pi + 1e-3, np.pi - 1e-3),
)


@settings(deadline=None)
@given(euler)
def test_euler_zyx_round_trip_away_from_gimbal_lock(e: tuple[float, float, float]) -> None:
    r = rotation_from_euler_zyx(np.array(e))
    assert is_rotation(r, tol=1e-12)
    np.testing.assert_allclose(euler_zyx_from_rotation(r), e, atol=1e-7)


@settings(deadline=None)
@given(euler)
def test_euler_zyx_is_rz_ry_rx(e: tuple[float, float, float]) -> None:
    phi, theta, yaw = e
    rz = rotation_from_axis_angle([0.0, 0.0, 1.0], yaw)
    ry = rotation_from_axis_angle([0.0, 1.0, 0.0], theta)
    rx = rotation_from_axis_angle([1.0, 0.0, 0.0], phi)
    np.testing.assert_allclose(rotation_from_euler_zyx(np.array(e)), rz @ ry @ rx, atol=1e-12)  # (A.1)


@settings(deadline=None)
@given(vec3, arrays(np.float64, (3, 3), elements=st.floats(-1e-3, 1e-3)))
def test_project_to_so3_returns_the_nearest_rotation(v: np.ndarray, noise: np.ndarray) -> None:
    r = exp_so3(v)
    p = project_to_so3(r + noise)
    assert is_rotation(p, tol=1e-9)
    # Nearest in Frobenius norm: no worse than the rotation we perturbed, and a fixed point on SO(3).
    assert np.linalg.norm(p - (r + noise)) <= np.linalg.norm(r - (r + noise)) + 1e-12
    np.testing.assert_allclose(project_to_so3(r), r, atol=1e-9)


def test_project_to_so3_never_returns_a_reflection() -> None:
    m = np.diag([1.0, 1.0, -1.0])  # det -1
    assert np.linalg.det(project_to_so3(m)) > 0


@settings(deadline=None, max_examples=50)
@given(vec3, vec3)
def test_psi_is_a_quarter_of_the_frobenius_distance(a: np.ndarray, b: np.ndarray) -> None:
    r, rd = exp_so3(a), exp_so3(b)
    # Definition A.2.2 and (2.39): Psi = tr(I - R_d^T R)/2 = ||R - R_d||_F^2 / 4, in [0, 2].
    assert np.isclose(psi(r, rd), 0.25 * np.linalg.norm(r - rd) ** 2, atol=1e-12)
    assert -1e-12 <= psi(r, rd) <= 2.0 + 1e-12


def test_batched_calls_match_single_calls() -> None:
    rng = np.random.default_rng(3)
    v = rng.normal(size=(7, 3))
    r = exp_so3(v)
    for i in range(7):
        np.testing.assert_allclose(r[i], exp_so3(v[i]), atol=0)
        np.testing.assert_allclose(quaternion_from_rotation(r)[i], quaternion_from_rotation(r[i]), atol=0)
    assert orthogonality_error(r).shape == (7,)
