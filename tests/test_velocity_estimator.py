"""The pose-to-velocity filter: unbiased on ramps, bounded noise, bounded lag."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.control.velocity_estimator import VelocityEstimator, VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3


@settings(max_examples=30, deadline=None)
@given(
    v=st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    w=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    rate=st.sampled_from([30.0, 100.0, 500.0]),
)
def test_constant_motion_is_recovered_exactly(v: list[float], w: list[float], rate: float) -> None:
    """A constant velocity and body rate (the filter's own model) converge to the truth."""
    est = VelocityEstimator()
    dt = 1.0 / rate
    v_true, w_true = np.array(v), np.array(w)
    out = None
    for k in range(int(3 * rate)):
        t = k * dt
        out = est.update(t, v_true * t, exp_so3(w_true * t))
    assert out is not None and out.valid
    np.testing.assert_allclose(out.v, v_true, atol=1e-6)
    np.testing.assert_allclose(out.w, w_true, atol=1e-6)


def test_noise_is_attenuated_compared_with_a_raw_difference() -> None:
    rng = np.random.default_rng(1)
    est = VelocityEstimator()
    dt, sigma = 0.01, 1e-3
    errs, raw = [], []
    prev = None
    for k in range(1000):
        t = k * dt
        p = np.array([0.5 * t, 0.0, 1.0]) + rng.normal(0.0, sigma, 3)
        out = est.update(t, p, np.eye(3))
        if k > 200:
            errs.append(out.v - [0.5, 0.0, 0.0])
            raw.append((p - prev) / dt - [0.5, 0.0, 0.0])
        prev = p
    rms_filter = float(np.sqrt(np.mean(np.square(errs))))
    rms_raw = float(np.sqrt(np.mean(np.square(raw))))
    assert rms_filter < 0.05 < rms_raw / 2


def test_step_lag_is_as_documented() -> None:
    """The module docstring promises a velocity-step lag of about 30 ms at 100 Hz."""
    est = VelocityEstimator()
    dt = 0.01
    p = np.zeros(3)
    t_cross = None
    for k in range(300):
        t = k * dt
        v = 1.0 if t >= 1.0 else 0.0
        out = est.update(t, p, np.eye(3))
        p = p + np.array([v, 0.0, 0.0]) * dt
        if t > 1.0 and t_cross is None and out.v[0] >= 1.0 - np.exp(-1.0):
            t_cross = t - 1.0
    assert t_cross is not None and 0.02 <= t_cross <= 0.04


def test_out_of_order_sample_is_refused() -> None:
    est = VelocityEstimator()
    est.update(1.0, np.zeros(3), np.eye(3))
    with pytest.raises(ParameterError, match="pose.stamp"):
        est.update(0.5, np.zeros(3), np.eye(3))


def test_bad_config_names_the_field() -> None:
    with pytest.raises(ParameterError, match="velocity_estimator.position_noise"):
        VelocityEstimatorParams(position_noise=-1.0)
