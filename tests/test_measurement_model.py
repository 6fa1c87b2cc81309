"""The mocap measurement model (quadsafe_ros.sim.measurement): noise statistics, exact latency, dropouts."""

from __future__ import annotations

import numpy as np
import pytest

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3, log_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.sim import MocapMeasurementModel, MocapSample

DT = 0.002  # 500 Hz physics
A = np.array([0.3, -0.1, 0.2])  # m/s^2
V0 = np.array([0.0, 0.2, 0.5])  # m/s
W = np.array([0.1, -0.3, 0.5])  # rad/s (body), constant


def truth(t: float) -> QuadState:
    """A true motion the interpolation reproduces exactly: constant acceleration, constant body rate."""
    p = np.array([0.1, -0.2, 1.0]) + V0 * t + 0.5 * A * t**2
    return QuadState.from_arrays(p, V0 + A * t, exp_so3(W * t), W)


def state_at(k: int) -> QuadState:
    """The true state at physics step k."""
    return truth(k * DT)


def test_without_perturbations_the_pose_is_the_truth_and_no_random_number_is_drawn() -> None:
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    model = MocapMeasurementModel(rng=rng)
    model.reset(state_at(0))
    for k in range(1, 50):
        model.record(k * DT, state_at(k))
        sample = model.measure(k * DT)
        assert isinstance(sample, MocapSample) and not model.last_dropped
        assert sample.t == k * DT
        np.testing.assert_array_equal(sample.p, state_at(k).p[0])
        np.testing.assert_array_equal(sample.R, state_at(k).R[0])
        assert model.truth is not None
        np.testing.assert_array_equal(model.truth.p, state_at(k).p)
    assert rng.bit_generator.state == before


def noise_samples(model: MocapMeasurementModel, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` poses of one fixed true state: the position errors and the body-frame rotation vectors of the noise."""
    truth = state_at(3)
    model.reset(truth)
    dp, dR = [], []
    for _ in range(n):
        s = model.measure(0.0)
        assert s is not None
        dp.append(s.p - truth.p[0])
        dR.append(log_so3(truth.R[0].T @ s.R))
        assert abs(np.linalg.det(s.R) - 1.0) < 1e-12
    return np.array(dp), np.array(dR)


def test_gaussian_noise_has_the_configured_standard_deviations() -> None:
    sigma_p, sigma_R, n = 0.01, 0.02, 4000
    model = MocapMeasurementModel(
        rng=np.random.default_rng(7), position_noise=sigma_p, attitude_noise=sigma_R, noise_distribution="gaussian"
    )
    dp_a, dR_a = noise_samples(model, n)
    # Sample std within 5 % (its relative standard error is 1/sqrt(2n) = 1.1 %), mean within 4 standard errors.
    np.testing.assert_allclose(dp_a.std(axis=0), sigma_p, rtol=0.05)
    np.testing.assert_allclose(dR_a.std(axis=0), sigma_R, rtol=0.05)
    assert np.all(np.abs(dp_a.mean(axis=0)) < 4 * sigma_p / np.sqrt(n))
    assert np.all(np.abs(dR_a.mean(axis=0)) < 4 * sigma_R / np.sqrt(n))
    # Independent axes: the correlation coefficients are those of white noise.
    corr = np.corrcoef(dp_a.T)
    assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 4 / np.sqrt(n))


@pytest.mark.parametrize("latency", [0.03, 0.005, 0.0031, 0.0009, 0.0])
def test_latency_is_exact_in_time(latency: float) -> None:
    """The pose at t is stamped t - latency exactly (0.005 s is 5 ms, not 4 or 6 at 500 Hz) and
    reports the state at that instant: recorded there, or interpolated between the physics steps."""
    for record_there in (True, False):
        model = MocapMeasurementModel(rng=np.random.default_rng(0), latency_s=latency)
        assert model.latency_s == latency
        model.reset(truth(0.0))
        for k in range(1, 100):
            t = k * DT
            if record_there:  # what the sim node does: stop at every measurement instant it passes
                for j in range(k, k + round(latency / DT) + 2):
                    tm = model.measurement_time(j * DT)
                    if t - DT + 1e-12 < tm < t - 1e-12:
                        model.record(tm, truth(tm))
            model.record(t, truth(t))
            s = model.measure(t)
            if t - latency < -1e-12:
                assert s is None and not model.last_dropped  # nothing measured yet: the stream starts late
                continue
            assert s is not None
            assert s.t == pytest.approx(t - latency, abs=1e-15)
            exact = truth(t - latency)
            np.testing.assert_allclose(s.p, exact.p[0], atol=1e-12)  # cubic Hermite: exact for this motion
            np.testing.assert_allclose(s.R, exact.R[0], atol=1e-12)  # geodesic: exact for a constant rate


def test_the_state_at_a_recorded_instant_is_that_record() -> None:
    model = MocapMeasurementModel(rng=np.random.default_rng(0), latency_s=7 * DT)
    model.reset(state_at(0))
    for k in range(1, 200):
        if k % 5 == 0 or (k + 7) % 5 == 0:  # pose instants and latency before each, as the sim node
            model.record(k * DT, state_at(k))
        if k % 5 == 0 and k >= 7:
            s = model.measure(k * DT)
            assert s is not None and s.t == pytest.approx((k - 7) * DT, abs=1e-15)
            np.testing.assert_array_equal(s.p, state_at(k - 7).p[0])


def test_the_history_keeps_only_what_the_latency_needs() -> None:
    model = MocapMeasurementModel(rng=np.random.default_rng(0), latency_s=0.02)
    model.reset(state_at(0))
    for k in range(1, 5000):
        model.record(k * DT, state_at(k))
    assert len(model._history) <= round(0.02 / DT) + 2
    assert model.state_at(-1.0) is None  # before the oldest kept: nothing
    # The same instant recorded twice: the later word replaces the earlier.
    model.record(5000 * DT, state_at(1))
    model.record(5000 * DT, state_at(5000))
    np.testing.assert_array_equal(model.truth.p, state_at(5000).p)
    with pytest.raises(ParameterError, match="^t:"):
        model.record(0.0, state_at(0))  # back in time


def test_dropouts_lose_the_configured_fraction_of_frames() -> None:
    q, n = 0.3, 10000
    model = MocapMeasurementModel(rng=np.random.default_rng(3), dropout_probability=q)
    model.reset(state_at(0))
    lost = 0
    for _ in range(n):
        s = model.measure(0.0)
        assert (s is None) == model.last_dropped
        lost += model.last_dropped
    # Binomial: standard deviation sqrt(q (1 - q) / n) = 0.0046.
    assert lost / n == pytest.approx(q, abs=0.015)


@pytest.mark.parametrize("distribution", ["truncated_normal", "uniform"])
def test_bounded_noise_stays_inside_the_declared_bounds_and_fills_them(distribution: str) -> None:
    """The loop bounds assume |n_p,i| <= position_noise and ||n_R|| <= attitude_noise (LoopParams): the default draws."""
    bound_p, bound_R, n = 0.0005, 0.002, 4000
    model = MocapMeasurementModel(
        rng=np.random.default_rng(3), position_noise=bound_p, attitude_noise=bound_R, noise_distribution=distribution
    )
    dp, dR = noise_samples(model, n)
    dp_a, angle = np.abs(dp), np.linalg.norm(dR, axis=1)
    assert dp_a.max() <= bound_p * (1 + 1e-9) and angle.max() <= bound_R * (1 + 1e-9)
    assert dp_a.max(axis=0).min() > 0.9 * bound_p and angle.max() > 0.9 * bound_R  # the bounds are reached
    assert np.mean(dp, axis=0) == pytest.approx(np.zeros(3), abs=4 * bound_p / np.sqrt(n))


def test_the_default_distribution_is_the_bounded_one() -> None:
    assert MocapMeasurementModel(rng=np.random.default_rng(0)).noise_distribution == "truncated_normal"


def test_one_seed_one_stream() -> None:
    def stream(seed: int) -> list[tuple[float, ...]]:
        model = MocapMeasurementModel(
            rng=np.random.default_rng(seed),
            position_noise=0.01,
            attitude_noise=0.01,
            dropout_probability=0.2,
        )
        model.reset(state_at(0))
        out = []
        for _ in range(200):
            s = model.measure(0.0)
            out.append(() if s is None else (*s.p, *s.R.ravel()))
        return out

    assert stream(5) == stream(5)
    assert stream(5) != stream(6)


def test_bad_settings_are_refused_by_name() -> None:
    rng = np.random.default_rng(0)
    cases: list[tuple[dict[str, object], str]] = [
        ({"position_noise": -0.1}, "position_noise"),
        ({"attitude_noise": float("nan")}, "attitude_noise"),
        ({"noise_distribution": "cauchy"}, "noise_distribution"),
        ({"latency_s": -0.01}, "latency_s"),
        ({"dropout_probability": 1.0}, "dropout_probability"),
        ({"dropout_probability": True}, "dropout_probability"),
        ({"rng": np.random.RandomState(0)}, "rng"),
    ]
    for override, field in cases:
        kwargs: dict[str, object] = {"rng": rng}
        kwargs.update(override)
        with pytest.raises(ParameterError) as exc:
            MocapMeasurementModel(**kwargs)  # type: ignore[arg-type]
        assert exc.value.field == field
    model = MocapMeasurementModel(rng=rng)
    with pytest.raises(ParameterError):
        model.truth  # noqa: B018  (nothing recorded yet)
    with pytest.raises(ParameterError):
        model.record(0.0, QuadState.from_arrays([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]))  # one vehicle only
