"""The mocap measurement model (quadsafe_ros.sim.measurement): noise statistics, latency, dropouts."""

from __future__ import annotations

import numpy as np
import pytest

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3, log_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.sim import MocapMeasurementModel, MocapSample

DT = 0.002  # 500 Hz physics


def state_at(k: int) -> QuadState:
    """A distinct true state per physics step: climbing and turning."""
    return QuadState.from_arrays([0.1, -0.2, 1.0 + 0.001 * k], [0.0, 0.0, 0.5], exp_so3([0.0, 0.0, 0.01 * k]))


def test_without_perturbations_the_pose_is_the_truth_and_no_random_number_is_drawn() -> None:
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    model = MocapMeasurementModel(DT, rng=rng)
    model.reset(state_at(0))
    for k in range(1, 50):
        model.record(k, state_at(k))
        sample = model.measure(k)
        assert isinstance(sample, MocapSample) and not model.last_dropped
        assert sample.step == k and sample.t == k * DT
        np.testing.assert_array_equal(sample.p, state_at(k).p[0])
        np.testing.assert_array_equal(sample.R, state_at(k).R[0])
        assert model.truth is not None
        np.testing.assert_array_equal(model.truth.p, state_at(k).p)
    assert rng.bit_generator.state == before


def test_noise_has_the_configured_standard_deviations() -> None:
    sigma_p, sigma_R, n = 0.01, 0.02, 4000
    model = MocapMeasurementModel(
        DT, rng=np.random.default_rng(7), position_noise_std=sigma_p, attitude_noise_std=sigma_R
    )
    truth = state_at(3)
    model.reset(truth)
    dp, dR = [], []
    for _ in range(n):
        s = model.measure(0)
        assert s is not None
        dp.append(s.p - truth.p[0])
        dR.append(log_so3(truth.R[0].T @ s.R))  # the body-frame rotation vector of the noise
        assert abs(np.linalg.det(s.R) - 1.0) < 1e-12
    dp_a, dR_a = np.array(dp), np.array(dR)
    # Sample std within 5 % (its relative standard error is 1/sqrt(2n) = 1.1 %), mean within 4 standard errors.
    np.testing.assert_allclose(dp_a.std(axis=0), sigma_p, rtol=0.05)
    np.testing.assert_allclose(dR_a.std(axis=0), sigma_R, rtol=0.05)
    assert np.all(np.abs(dp_a.mean(axis=0)) < 4 * sigma_p / np.sqrt(n))
    assert np.all(np.abs(dR_a.mean(axis=0)) < 4 * sigma_R / np.sqrt(n))
    # Independent axes: the correlation coefficients are those of white noise.
    corr = np.corrcoef(dp_a.T)
    assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 4 / np.sqrt(n))


def test_latency_delays_by_exactly_the_rounded_number_of_physics_steps() -> None:
    for latency, steps in ((0.03, 15), (0.0031, 2), (0.0009, 0), (0.0, 0)):
        # A pose every physics step: the model keeps the states of every step.
        model = MocapMeasurementModel(DT, rng=np.random.default_rng(0), latency_s=latency, steps_per_pose=1)
        assert model.latency_steps == steps
        model.reset(state_at(0))
        for k in range(1, 100):
            model.record(k, state_at(k))
            s = model.measure(k)
            if k < steps:
                assert s is None and not model.last_dropped  # nothing measured yet: the stream starts late
                continue
            assert s is not None and s.step == k - steps and s.t == (k - steps) * DT
            np.testing.assert_array_equal(s.p, state_at(k - steps).p[0])
            np.testing.assert_array_equal(s.R, state_at(k - steps).R[0])


def test_latency_with_only_the_states_the_sim_node_records() -> None:
    # The node records at pose instants (every 5 steps) and latency before each (here 7 steps).
    model = MocapMeasurementModel(DT, rng=np.random.default_rng(0), latency_s=7 * DT, steps_per_pose=5)
    model.reset(state_at(0))
    for k in range(1, 200):
        if k % 5 == 0 or (k + 7) % 5 == 0:
            model.record(k, state_at(k))
        if k % 5 == 0 and k >= 7:
            s = model.measure(k)
            assert s is not None and s.step == k - 7
            np.testing.assert_array_equal(s.p, state_at(k - 7).p[0])


def test_dropouts_lose_the_configured_fraction_of_frames() -> None:
    q, n = 0.3, 10000
    model = MocapMeasurementModel(DT, rng=np.random.default_rng(3), dropout_probability=q)
    model.reset(state_at(0))
    lost = 0
    for _ in range(n):
        s = model.measure(0)
        assert (s is None) == model.last_dropped
        lost += model.last_dropped
    # Binomial: standard deviation sqrt(q (1 - q) / n) = 0.0046.
    assert lost / n == pytest.approx(q, abs=0.015)


def test_one_seed_one_stream() -> None:
    def stream(seed: int) -> list[tuple[float, ...]]:
        model = MocapMeasurementModel(
            DT,
            rng=np.random.default_rng(seed),
            position_noise_std=0.01,
            attitude_noise_std=0.01,
            dropout_probability=0.2,
        )
        model.reset(state_at(0))
        out = []
        for _ in range(200):
            s = model.measure(0)
            out.append(() if s is None else (*s.p, *s.R.ravel()))
        return out

    assert stream(5) == stream(5)
    assert stream(5) != stream(6)


def test_bad_settings_are_refused_by_name() -> None:
    rng = np.random.default_rng(0)
    cases: list[tuple[dict[str, object], str]] = [
        ({"dt": 0.0}, "dt"),
        ({"position_noise_std": -0.1}, "position_noise_std"),
        ({"attitude_noise_std": float("nan")}, "attitude_noise_std"),
        ({"latency_s": -0.01}, "latency_s"),
        ({"dropout_probability": 1.0}, "dropout_probability"),
        ({"dropout_probability": True}, "dropout_probability"),
        ({"steps_per_pose": 0}, "steps_per_pose"),
        ({"rng": np.random.RandomState(0)}, "rng"),
    ]
    for override, field in cases:
        kwargs: dict[str, object] = {"dt": DT, "rng": rng}
        kwargs.update(override)
        with pytest.raises(ParameterError) as exc:
            MocapMeasurementModel(**kwargs)  # type: ignore[arg-type]
        assert exc.value.field == field
    model = MocapMeasurementModel(DT, rng=rng)
    with pytest.raises(ParameterError):
        model.truth  # noqa: B018  (nothing recorded yet)
    with pytest.raises(ParameterError):
        model.record(0, QuadState.from_arrays([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]))  # one vehicle only
