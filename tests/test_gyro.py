"""The rate gyro (quadsafe_ros.sim.gyro): bias, white noise, the error bound, one seed one stream."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.sim import GyroModel

DT = 0.002  # the firmware's 500 Hz


def test_an_ideal_gyro_reads_the_rates_and_draws_nothing() -> None:
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    g = GyroModel(rng=rng)
    w = np.array([0.1, -2.0, 3.5])
    np.testing.assert_array_equal(g.measure(w, DT), w)
    assert g.error_bound == 0.0 and rng.bit_generator.state == before
    assert GyroModel.from_error_bound(0.0, rng=rng).error_bound == 0.0


def test_constant_bias_and_white_noise_have_their_statistics() -> None:
    g = GyroModel(rng=np.random.default_rng(4), noise_std=0.003, bias=[0.002, -0.001, 0.0005])
    w = np.array([0.2, 0.0, -0.4])
    err = np.array([g.measure(w, DT) - w for _ in range(6000)])
    # The mean is the bias (standard error 0.003 / sqrt(6000) = 4e-5), the spread the noise.
    np.testing.assert_allclose(err.mean(axis=0), [0.002, -0.001, 0.0005], atol=2e-4)
    np.testing.assert_allclose(err.std(axis=0), 0.003, rtol=0.05)
    np.testing.assert_array_equal(g.bias, [[0.002, -0.001, 0.0005]])  # constant: no walk (one run)


@settings(max_examples=60, deadline=None)
@given(
    bound=st.floats(1e-4, 0.5),
    seed=st.integers(0, 2**32 - 1),
    walk=st.floats(0.0, 0.1),
    w=st.lists(st.floats(-30.0, 30.0), min_size=3, max_size=3),
)
def test_the_error_never_exceeds_the_loop_bound(bound: float, seed: int, walk: float, w: list[float]) -> None:
    """from_error_bound(gyro_noise): |omega_meas - omega| <= gyro_noise per axis, every read, walk or not."""
    g = GyroModel.from_error_bound(bound, rng=np.random.default_rng(seed), random_walk=walk)
    assert g.error_bound == pytest.approx(bound)
    wa = np.asarray(w)
    for _ in range(200):
        e = g.measure(wa, DT) - wa
        assert np.all(np.abs(e) <= bound * (1 + 1e-12) + 1e-12 * np.abs(wa).max())
        assert np.all(np.abs(g.bias) <= bound / 2)


def test_the_bias_random_walk_wanders_with_its_density_and_stays_bounded() -> None:
    density, bound = 0.002, 0.01
    g = GyroModel(rng=np.random.default_rng(2), bias=np.zeros(3), bias_bound=bound, bias_random_walk=density)
    steps = []
    prev = g.bias[0]
    for _ in range(20000):
        g.measure(np.zeros(3), DT)
        b = g.bias[0]
        steps.append(b - prev)
        prev = b
    s = np.array(steps)
    inside = np.all(np.abs(s) < 1e-6 + density * math.sqrt(DT) * 10, axis=1)
    # Away from the clip, each step is N(0, density^2 dt) per axis.
    np.testing.assert_allclose(s[inside].std(axis=0), density * math.sqrt(DT), rtol=0.1)
    assert np.all(np.abs(g.bias) <= bound)


def test_one_seed_one_stream() -> None:
    def stream(seed: int) -> list[float]:
        g = GyroModel.from_error_bound(0.01, rng=np.random.default_rng(seed), random_walk=0.001)
        return [float(x) for _ in range(50) for x in g.measure(np.ones(3), DT)]

    assert stream(3) == stream(3)
    assert stream(3) != stream(4)


def test_bad_settings_are_refused_by_name() -> None:
    rng = np.random.default_rng(0)
    cases: list[tuple[dict[str, object], str]] = [
        ({"noise_std": -1.0}, "noise_std"),
        ({"noise_std": True}, "noise_std"),
        ({"noise_clip": 0.0}, "noise_clip"),
        ({"noise_clip": float("nan")}, "noise_clip"),
        ({"bias_bound": -0.1}, "bias_bound"),
        ({"bias": [0.1, 0.0]}, "bias"),
        ({"bias": [0.1, 0.0, 0.0], "bias_bound": 0.05}, "bias"),
        ({"bias_random_walk": 0.01}, "bias_random_walk"),  # a walk needs a bound to stay in
        ({"rng": np.random.RandomState(0)}, "rng"),
    ]
    for override, field in cases:
        kwargs: dict[str, object] = {"rng": rng}
        kwargs.update(override)
        with pytest.raises(ParameterError) as exc:
            GyroModel(**kwargs)  # type: ignore[arg-type]
        assert exc.value.field == field
    with pytest.raises(ParameterError, match="^gyro_noise"):
        GyroModel.from_error_bound(-0.01, rng=rng)
    with pytest.raises(ParameterError, match="^dt"):
        GyroModel(rng=rng, bias_bound=0.01, bias_random_walk=0.01).measure(np.zeros(3), 0.0)


def test_n_runs_are_n_one_run_gyros_and_the_shapes_say_which() -> None:
    """One batched model: run i of N reads as the one-run gyro on run i's Generator, (N, 3) in and out."""
    seeds = np.random.SeedSequence(11).spawn(4)
    batch = GyroModel.from_error_bound(0.02, rng=[np.random.default_rng(s) for s in seeds], random_walk=0.003)
    singles = [GyroModel.from_error_bound(0.02, rng=np.random.default_rng(s), random_walk=0.003) for s in seeds]
    w = np.random.default_rng(0).normal(size=(4, 3))
    for _ in range(50):
        out = batch.measure(w, DT)
        assert out.shape == (4, 3)
        for i, g in enumerate(singles):
            np.testing.assert_array_equal(out[i], g.measure(w[i], DT))
    assert batch.n == 4 and batch.bias.shape == (4, 3)
    with pytest.raises(ParameterError, match="^omega"):
        batch.measure(np.zeros(3), DT)  # four runs need four rows
    sampled = GyroModel.within_bound(np.random.default_rng(1).spawn(4), np.random.default_rng(2).spawn(4), 0.02)
    assert sampled.error_bound == pytest.approx(0.02)
    assert np.all(np.abs(sampled.measure(w) - w) <= 0.02 * (1 + 1e-12))
