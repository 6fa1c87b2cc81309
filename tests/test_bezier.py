"""Piecewise Bezier curves (thesis 3.9-3.11): basis, derivatives, evaluation, protocol."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as npoly

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.trajectories.bezier import (
    PiecewiseBezier,
    bernstein_basis,
    derivative_control_points,
    difference_matrix,
)
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory

seeds = st.integers(0, 2**32 - 1)


def _monomial_to_bezier(a: np.ndarray, duration: float) -> np.ndarray:
    """Control points of p(t) = sum_j a_j t^j on [0, duration] (a: (n+1, 3)), by the classical
    identity eta^j = sum_{k >= j} C(k, j) / C(n, j) b_k^n(eta). Independent of the module."""
    n = a.shape[0] - 1
    scaled = a * (duration ** np.arange(n + 1))[:, None]  # coefficients in eta = t / duration
    c = np.zeros_like(a)
    for k in range(n + 1):
        for j in range(k + 1):
            c[k] += math.comb(k, j) / math.comb(n, j) * scaled[j]
    return c


@given(n=st.integers(0, 20), eta=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=20))
def test_bernstein_basis_is_a_nonnegative_partition_of_unity(n: int, eta: list[float]) -> None:
    b = bernstein_basis(n, np.array(eta))
    assert b.shape == (len(eta), n + 1)
    assert np.all(b >= 0)
    np.testing.assert_allclose(b.sum(axis=1), 1.0, rtol=1e-12)


def test_bernstein_basis_matches_the_definition() -> None:
    # (3.10): b_i^N(eta) = C(N, i) (1 - eta)^(N - i) eta^i
    eta = 0.3
    got = bernstein_basis(4, eta)[0]
    want = [math.comb(4, i) * (1 - eta) ** (4 - i) * eta**i for i in range(5)]
    np.testing.assert_allclose(got, want, rtol=1e-14)


def test_difference_matrix_gives_forward_differences() -> None:
    c = np.array([1.0, 4.0, 9.0, 16.0, 25.0])
    np.testing.assert_allclose(difference_matrix(5, 1) @ c, np.diff(c))
    np.testing.assert_allclose(difference_matrix(5, 2) @ c, [2.0, 2.0, 2.0])
    with pytest.raises(ParameterError, match="bezier.order"):
        difference_matrix(5, 5)


@settings(max_examples=40, deadline=None)
@given(seed=seeds, n=st.integers(4, 16), duration=st.floats(0.05, 50.0))
def test_derivatives_match_the_polynomial_they_represent(seed: int, n: int, duration: float) -> None:
    """Position and derivatives up to snap equal those of the monomial-form polynomial."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n + 1, 3)) / duration ** np.arange(n + 1)[:, None]
    curve = PiecewiseBezier(_monomial_to_bezier(a, duration)[None], [duration])
    t = np.linspace(0.0, duration, 13)
    out = curve.flat_output(t)
    for r, got in enumerate((out.p, out.v, out.a, out.j, out.s)):
        coeffs = npoly.polyder(a, m=r, axis=0) if r else a
        want = npoly.polyval(t, coeffs).T
        scale = np.max(np.abs(want)) + 1.0 / duration**r
        np.testing.assert_allclose(got, want, atol=1e-8 * scale)


@settings(max_examples=30, deadline=None)
@given(seed=seeds, segments=st.integers(1, 6), points=st.integers(2, 15))
def test_derivative_control_points_are_scaled_differences(seed: int, segments: int, points: int) -> None:
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(segments, points, 3))
    d = rng.uniform(0.1, 10.0, segments)
    n = points - 1
    for r in range(min(4, n) + 1):
        got = derivative_control_points(c, d, r)
        want = np.diff(c, n=r, axis=1) * (math.perm(n, r) / d[:, None, None] ** r)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=seeds, segments=st.integers(1, 5))
def test_scalar_and_vector_evaluation_agree_and_pick_the_right_segment(seed: int, segments: int) -> None:
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(segments, 15, 3))
    d = rng.uniform(0.5, 5.0, segments)
    curve = PiecewiseBezier(c, d)
    t = np.sort(rng.uniform(0.0, curve.duration, 25))
    vec = curve.flat_output(t)
    knots = np.concatenate(([0.0], np.cumsum(d)))
    for k, tk in enumerate(t):
        one = curve.flat_output(float(tk))
        for name in ("p", "v", "a", "j", "s"):
            want = getattr(vec, name)[k]
            np.testing.assert_allclose(getattr(one, name)[0], want, rtol=0, atol=1e-12 * (1 + np.abs(want).max()))
        # Segment i covers [t_{i-1}, t_i]: evaluate it directly through the basis (3.11).
        i = min(int(np.searchsorted(knots, tk, side="right")) - 1, segments - 1)
        eta = (tk - knots[i]) / d[i]
        np.testing.assert_allclose(vec.p[k], bernstein_basis(14, eta)[0] @ c[i], rtol=1e-12, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=seeds)
def test_curve_stays_in_the_hull_of_its_control_points(seed: int) -> None:
    """The convex hull property the LP's containment constraint relies on (3.2)."""
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(3, 15, 3))
    curve = PiecewiseBezier(c, [1.0, 2.0, 0.5])
    t = np.linspace(0, curve.duration, 400)
    seg = np.minimum(np.searchsorted(curve.knots, t, side="right") - 1, 2)
    p = curve.positions(t)
    assert np.all(p >= c.min(axis=1)[seg] - 1e-12)
    assert np.all(p <= c.max(axis=1)[seg] + 1e-12)


def test_outside_the_mission_the_endpoints_are_held_at_rest() -> None:
    rng = np.random.default_rng(1)
    c = rng.normal(size=(2, 10, 3))
    curve = PiecewiseBezier(c, [1.0, 1.5], psi=0.3)
    out = curve.flat_output(np.array([-5.0, -1e-9, 2.5 + 1e-9, 100.0]))
    np.testing.assert_array_equal(out.p[:2], np.tile(c[0, 0], (2, 1)))
    np.testing.assert_array_equal(out.p[2:], np.tile(c[-1, -1], (2, 1)))
    for name in ("v", "a", "j", "s"):
        assert np.all(getattr(out, name) == 0.0)
    np.testing.assert_array_equal(out.psi, 0.3)
    assert np.all(out.psi_dot == 0) and np.all(out.psi_ddot == 0)
    single = curve.flat_output(-1.0)
    np.testing.assert_array_equal(single.p[0], c[0, 0])
    assert np.all(single.v == 0)


def test_implements_the_desired_trajectory_protocol() -> None:
    curve = PiecewiseBezier(np.zeros((1, 10, 3)), [2.0])
    assert isinstance(curve, DesiredTrajectory)
    assert curve.duration == 2.0
    assert curve.flat_output(np.array([0.0, 1.0])).k == 2


@pytest.mark.parametrize(
    ("cps", "durations", "field"),
    [
        (np.zeros((2, 10)), [1.0, 1.0], "trajectory.control_points"),
        (np.zeros((2, 10, 3)), [1.0], "trajectory.durations"),
        (np.zeros((2, 10, 3)), [1.0, 0.0], "trajectory.durations"),
        (np.zeros((2, 10, 3)), [1.0, np.inf], "trajectory.durations"),
        (np.full((1, 10, 3), np.nan), [1.0], "trajectory.control_points"),
        (np.zeros((1, 1, 3)), [1.0], "trajectory.control_points"),
    ],
)
def test_bad_curves_are_refused_naming_the_field(cps: np.ndarray, durations: list[float], field: str) -> None:
    with pytest.raises(ParameterError, match=field.replace(".", r"\.")):
        PiecewiseBezier(cps, durations)


def test_bad_times_are_refused() -> None:
    curve = PiecewiseBezier(np.zeros((1, 10, 3)), [1.0])
    with pytest.raises(ParameterError, match="t"):
        curve.flat_output(np.nan)
    with pytest.raises(ParameterError, match="t"):
        curve.flat_output(np.array([0.0, np.inf]))
    with pytest.raises(ParameterError, match="1-D"):
        curve.flat_output(np.zeros((2, 2)))
