"""Specification of the loop as flown (sim.sampled_loop): hold, exact latency, bounded errors, estimator, onboard Lee.

The closed-loop guarantee checks on the lab's trajectory (tuned gains, the lab's loop) are
in tests/test_certificate.py; here the simulator itself.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.velocity_estimator import BatchVelocityEstimator, VelocityEstimator, VelocityEstimatorParams
from quadsafe_ros.crazyflie.firmware_gains import lee_firmware_control, lee_firmware_gains
from quadsafe_ros.crazyflie.onboard_firmware import firmware_lee_law
from quadsafe_ros.crazyflie.setpoint_packing import full_state_from_flat, packed_values
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3, log_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams
from quadsafe_ros.sim import BoundedNoise, GyroModel, full_state_targets, simulate, simulate_loop
from quadsafe_ros.trajectories.reference import Circle, Hover

TUNED_GAINS = ControlGains(0.05, 0.0197, 0.0333, 0.001027)
TUNED = uniform_bounds(CRAZYFLIE_21, TUNED_GAINS, 0.5294, 0.6715, Limits().a_max, InitialSetParams())
CIRCLE = Circle((0.0, 0.0, 1.0), radius=0.5, period=30.0, ramp=6.0, turns=0.4)
HOVER = Hover([0.0, 0.0, 1.0], duration=1.0)
EXACT = dict(position_noise=0.0, attitude_noise=0.0, gyro_noise=0.0, rate_source="gyro")
# The velocity estimator trusting exact poses: a (nearly) two-point difference.
SHARP = VelocityEstimatorParams(position_noise=1e-9)


def _perturbed(n: int, seed: int = 0) -> QuadState:
    rng = np.random.default_rng(seed)
    d0 = CIRCLE.flat_output(np.array([0.0]))
    return QuadState(
        d0.p + rng.uniform(-0.05, 0.05, (n, 3)),
        rng.uniform(-0.02, 0.02, (n, 3)),
        exp_so3(rng.uniform(-0.02, 0.02, (n, 3))),
        rng.uniform(-0.02, 0.02, (n, 3)),
    )


def _at_rest(n: int = 1) -> QuadState:
    return QuadState(
        np.tile([0.0, 0.0, 1.0], (n, 1)), np.zeros((n, 3)), np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3))
    )


# --------------------------------------------------------------------------- the ideal limit


def test_a_fast_exact_undelayed_loop_converges_to_the_continuous_closed_loop():
    x0 = _perturbed(3)
    T = 2.0
    ref = simulate(x0, CIRCLE, TUNED_GAINS, CRAZYFLIE_21, t_final=T, dt=0.001, record_dt=0.01)
    errors = []
    for rate in (100.0, 200.0, 400.0):
        loop = LoopParams(control_rate=rate, pose_rate=rate, latency=0.0, mode="offboard", **EXACT)
        r = simulate_loop(
            x0, CIRCLE, TUNED_GAINS, CRAZYFLIE_21, loop, rng=np.random.default_rng(0), t_final=T, record_dt=0.01,
            estimator=SHARP, max_step=0.0025,
        )  # fmt: skip
        np.testing.assert_allclose(r.t, ref.t, atol=1e-9)
        assert not r.failed.any()
        errors.append(float(np.max(np.abs(r.p - ref.p))))
    # first order in the hold: the gap halves with the hold (ZOH and the differenced velocity)
    for coarse, fine in itertools.pairwise(errors):
        assert fine < 0.65 * coarse
    assert errors[-1] < 2e-4 and errors[0] < 1e-3


# --------------------------------------------------------------------------- exact latency


class _Impulse:
    """A ground controller: hover thrust, and a roll torque only in the command computed at ``at``."""

    def __init__(self, rate: float, at: float, torque: float) -> None:
        self.k = 0
        self.hit = round(at * rate)
        self.torque = torque

    def __call__(self, estimate, desired):
        n = estimate.n
        tau = np.zeros((n, 3))
        if self.k == self.hit:
            tau[:, 0] = self.torque
        self.k += 1
        return np.full(n, CRAZYFLIE_21.mass * CRAZYFLIE_21.gravity), tau


@pytest.mark.parametrize("latency", [0.0, 0.01373, 0.02])
def test_a_command_computed_at_t_k_acts_from_t_k_plus_latency_exactly(latency):
    rate, t_k, torque = 100.0, 0.1, 2e-6
    loop = LoopParams(control_rate=rate, pose_rate=rate, latency=latency, mode="offboard", **EXACT)
    r = simulate_loop(
        _at_rest(), HOVER, TUNED_GAINS, CRAZYFLIE_21, loop, rng=np.random.default_rng(0), t_final=0.14,
        record_dt=5e-4, offboard_law=_Impulse(rate, t_k, torque),
    )  # fmt: skip
    w_x = r.w[:, 0, 0]
    start = t_k + latency
    # the held torque acts on [t_k + L, t_k + L + 1/rate): omega_x ramps at tau / J_xx, exactly
    expected = (torque / CRAZYFLIE_21.J[0, 0]) * np.clip(r.t - start, 0.0, 1.0 / rate)
    np.testing.assert_allclose(w_x, expected, rtol=1e-9, atol=1e-15)
    assert np.all(w_x[r.t <= start + 1e-12] == 0.0) and w_x[-1] > 0.0


def test_the_latency_is_not_rounded_to_a_physics_step():
    # 5 ms at a 2 ms step: the command of 10 ms acts at 15 ms, not 14 ms (round-half-even of 2.5 steps) or 16 ms
    loop = LoopParams(control_rate=100.0, pose_rate=100.0, latency=0.005, mode="offboard", **EXACT)
    r = simulate_loop(
        _at_rest(), HOVER, TUNED_GAINS, CRAZYFLIE_21, loop, rng=np.random.default_rng(0), t_final=0.03,
        record_dt=5e-4, max_step=0.002, offboard_law=_Impulse(100.0, 0.01, 1e-6),
    )  # fmt: skip
    moving = r.t[r.w[:, 0, 0] > 0.0]
    assert moving[0] == pytest.approx(0.0155, abs=1e-9)


# --------------------------------------------------------------------------- bounded, seeded errors


@settings(max_examples=20)
@given(
    bound=st.floats(1e-6, 0.1),
    shape=st.sampled_from(["box", "ball"]),
    distribution=st.sampled_from(["uniform", "truncated_normal"]),
    seed=st.integers(0, 2**32 - 1),
)
def test_measurement_errors_stay_within_their_bounds(bound, shape, distribution, seed):
    gens = np.random.default_rng(seed).spawn(3)
    noise = BoundedNoise(gens, bound, shape=shape, distribution=distribution, block=16)
    draws = np.stack([noise.draw() for _ in range(40)])
    size = np.linalg.norm(draws, axis=-1) if shape == "ball" else np.abs(draws)
    assert np.all(size <= bound * (1 + 1e-12))
    assert np.max(size) > 0.4 * bound  # the bound is used, not a much smaller spread
    gyro = GyroModel.within_bound(np.random.default_rng(seed).spawn(3), np.random.default_rng(seed + 1).spawn(3), bound)
    w = np.random.default_rng(seed).normal(size=(3, 3))
    for _ in range(20):
        assert np.all(np.abs(gyro.measure(w) - w) <= bound * (1 + 1e-12))


def test_a_runs_errors_do_not_depend_on_its_batch():
    seeds = np.random.SeedSequence(7).spawn(3)
    three = BoundedNoise([np.random.default_rng(s) for s in seeds], 1e-3, block=8)
    alone = BoundedNoise([np.random.default_rng(seeds[1])], 1e-3, block=8)
    for _ in range(20):
        np.testing.assert_array_equal(three.draw()[1], alone.draw()[0])
    assert np.all(BoundedNoise([np.random.default_rng(0)], 0.0).draw() == 0.0)


NOISY_ONBOARD = LoopParams()  # the lab's: onboard 100 Hz, 20 ms, 0.5 mm + 2 mrad, gyro 0.01 rad/s


def _onboard(rng, **kw):
    return simulate_loop(
        _perturbed(3), CIRCLE, TUNED_GAINS, CRAZYFLIE_21, NOISY_ONBOARD, rng=rng, t_final=0.5,
        onboard_law=firmware_lee_law(TUNED), **kw,
    )  # fmt: skip


def test_the_same_generators_give_the_same_flight_and_others_another():
    a = _onboard(np.random.default_rng(5))
    b = _onboard(np.random.default_rng(5))
    c = _onboard(np.random.default_rng(6))
    np.testing.assert_array_equal(a.p, b.p)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert not np.array_equal(a.p, c.p)
    # the estimation errors stay within what the declared bounds allow (gyro rates: within gyro_noise per axis)
    err = a.stats["estimate_error_max"]
    assert 0.0 < err["w"] <= math.sqrt(3) * NOISY_ONBOARD.gyro_noise
    assert 0.0 < err["R"] <= NOISY_ONBOARD.attitude_noise * (1 + 1e-9)


def test_a_worker_split_does_not_change_a_run():
    gens = [np.random.default_rng(s) for s in np.random.SeedSequence(3).spawn(3)]
    one = _onboard([np.random.default_rng(s) for s in np.random.SeedSequence(3).spawn(3)])
    two = _onboard(gens, workers=2)
    np.testing.assert_allclose(two.p, one.p, rtol=0, atol=1e-12)


def test_the_batched_estimator_is_the_velocity_estimator():
    rng = np.random.default_rng(1)
    n, k, dt = 3, 30, 0.01
    p = np.cumsum(rng.normal(0.0, 0.01, (k, n, 3)), axis=0)
    R = exp_so3(np.cumsum(rng.normal(0.0, 0.02, (k, n, 3)), axis=0))
    batch = BatchVelocityEstimator()
    batch.start_cold(0.0, p[0], R[0])
    singles = [VelocityEstimator() for _ in range(n)]
    for i, est in enumerate(singles):
        est.update(0.0, p[0, i], R[0, i])
    for j in range(1, k):
        batch.update(j * dt, p[j], R[j])
        for i, est in enumerate(singles):
            out = est.update(j * dt, p[j, i], R[j, i])
            np.testing.assert_allclose(batch.x[i, 0], out.p, rtol=0, atol=1e-12)
            np.testing.assert_allclose(batch.x[i, 1], out.v, rtol=0, atol=1e-10)
            np.testing.assert_allclose(batch.w[i], out.w, rtol=0, atol=1e-10)


# --------------------------------------------------------------------------- onboard: the firmware's Lee


class _Spy:
    def __init__(self, law):
        self.law = law
        self.calls = []

    def __call__(self, estimate, setpoint):
        f, tau = self.law(estimate, setpoint)
        self.calls.append((estimate, setpoint, np.array(f, dtype=float), np.array(tau, dtype=float)))
        return f, tau


def test_onboard_the_firmware_lee_runs_at_firmware_rate_on_the_setpoint_in_force():
    loop = LoopParams(latency=0.013)
    spy = _Spy(firmware_lee_law(TUNED))
    T = 0.3
    r = simulate_loop(
        _perturbed(2), CIRCLE, TUNED_GAINS, CRAZYFLIE_21, loop, rng=np.random.default_rng(2), t_final=T,
        onboard_law=spy, record_dt=0.002,
    )  # fmt: skip
    ticks = np.arange(round(T * loop.firmware_rate) + 1) / loop.firmware_rate
    assert len(spy.calls) == ticks.size
    fw = lee_firmware_gains(TUNED_GAINS, CRAZYFLIE_21)
    for k in (0, 3, 7, 50, 149):
        est, sp, f, tau = spy.calls[k]
        # the setpoint of trajectory time c_j acts from c_j + latency: the last one sent by tick - latency
        j = max(0, math.floor((ticks[k] - loop.latency) * loop.control_rate + 1e-9))
        assert sp.t == pytest.approx(j / loop.control_rate)
        direct = lee_firmware_control(est, fw, sp.position, sp.velocity, sp.acceleration, sp.yaw, sp.yaw_rate)
        np.testing.assert_allclose(f, direct.thrust, rtol=1e-12)
        np.testing.assert_allclose(tau, direct.torque, rtol=1e-12, atol=1e-18)
        # ... and its output is what the plant receives until the next tick (records every tick here)
        np.testing.assert_allclose(r.tau[k], direct.torque, rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(r.f[k], direct.thrust, rtol=1e-12)
    # the firmware reads the gyro: rates within gyro_noise of the truth, at every tick
    est, *_ = spy.calls[100]
    assert np.all(np.abs(est.w - r.w[100]) <= loop.gyro_noise + 1e-12)


def test_the_setpoint_carries_what_the_radio_packs():
    times = np.array([0.0, 3.3, 7.25])
    targets = full_state_targets(CIRCLE, times, CRAZYFLIE_21)
    packed = full_state_from_flat(CIRCLE.flat_output(times), CRAZYFLIE_21)
    for tgt, sp in zip(targets, packed, strict=True):
        ints = packed_values(sp)
        np.testing.assert_allclose(
            np.round(np.concatenate([tgt.position, tgt.velocity, tgt.acceleration]) * 1e3), ints[:9]
        )
        np.testing.assert_allclose(np.round(tgt.body_rate * 1e3), ints[9:])
        R_sp = np.asarray(sp.quaternion)  # (x, y, z, w): the yaw of that attitude
        yaw = math.atan2(2 * (R_sp[3] * R_sp[2] + R_sp[0] * R_sp[1]), 1 - 2 * (R_sp[1] ** 2 + R_sp[2] ** 2))
        assert tgt.yaw == pytest.approx(yaw, abs=1e-12)
        assert np.allclose(log_so3(tgt.R.T @ tgt.R), 0.0)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("loop", "kwargs", "field"),
    [
        (LoopParams(), {}, "onboard_law"),
        (LoopParams(firmware_rate=250.0), {"onboard_law": firmware_lee_law(TUNED)}, "loop.firmware_rate"),
        (LoopParams(mode="offboard"), {"noise": "laplace"}, "noise"),
        (LoopParams(mode="offboard"), {"max_step": 0.0}, "max_step"),
        (LoopParams(mode="offboard"), {"record_dt": -1.0}, "record_dt"),
    ],
)
def test_a_loop_it_cannot_simulate_is_refused_naming_the_field(loop, kwargs, field):
    with pytest.raises(ParameterError) as info:
        simulate_loop(_at_rest(), HOVER, TUNED_GAINS, CRAZYFLIE_21, loop, rng=np.random.default_rng(0), **kwargs)
    assert info.value.field == field


def test_a_diverging_run_is_frozen_and_flagged_not_nan_everywhere():
    # kR 100x too stiff for a 20 ms delay offboard: the attitude loop diverges
    wild = ControlGains(0.05, 0.02, 3.0, 0.05)
    loop = LoopParams(mode="offboard", rate_source="mocap")
    r = simulate_loop(_perturbed(2), CIRCLE, wild, CRAZYFLIE_21, loop, rng=np.random.default_rng(0), t_final=3.0)
    assert r.failed.all() and all("t = " in m for m in r.failure_message)
    assert np.all(np.isfinite(r.p))
