"""The plausibility model of received poses (control.measurement_plausibility): properties and edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.control.measurement_plausibility import (
    Implausible,
    MeasurementGate,
    PlausibilityParams,
    Plausible,
)
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.geometry.so3 import exp_so3

LAB = load_scenario("lab")
PARAMS = PlausibilityParams.for_vehicle(LAB.vehicle, LAB.limits.v_max)
NOW = 1000.0
DT = 0.01


def stream(seed: int, n: int) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """A physically possible flight: speed under v_max, body rates under 5 rad/s, stamps 10 ms apart, in the past."""
    rng = np.random.default_rng(seed)
    p = np.array([0.0, 0.0, 1.0])
    v = np.zeros(3)
    R = np.eye(3)
    out = []
    t = NOW - n * DT - 1.0
    for _ in range(n):
        a = rng.uniform(-5.0, 5.0, 3)
        v = np.clip(v + a * DT, -1.0, 1.0)
        p = p + v * DT
        R = R @ exp_so3(rng.uniform(-5.0, 5.0, 3) * DT)
        t += DT
        out.append((t, p.copy(), R.copy()))
    return out


def test_physical_defaults_come_from_the_vehicle_and_the_limits() -> None:
    assert PARAMS.speed_max == pytest.approx(2.0 * math.sqrt(3.0))  # lab v_max = (1, 1, 1)
    assert PARAMS.accel_max == pytest.approx(3.0 * LAB.vehicle.gravity)  # f_max = 2 m g, plus g
    assert PARAMS.rate_max == pytest.approx(math.radians(2000.0))


@pytest.mark.parametrize(
    "field, value",
    [("speed_max", 0.0), ("accel_max", float("nan")), ("position_noise", -1.0), ("future_tolerance_s", math.inf)],
)
def test_bad_parameters_are_refused_by_name(field: str, value: float) -> None:
    with pytest.raises(ParameterError, match=f"plausibility.{field}"):
        PlausibilityParams(**{field: value})
    with pytest.raises(ParameterError, match="plausibility.max_consecutive"):
        PlausibilityParams(max_consecutive=0)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 60))
def test_a_physically_possible_stream_is_accepted_whole(seed: int, n: int) -> None:
    gate = MeasurementGate(PARAMS)
    for t, p, R in stream(seed, n):
        v = gate.assess(NOW, t, p, R, flying=True)
        assert isinstance(v, Plausible), v
        known = gate.known_at()
        assert known is not None and known <= min(t, NOW)
    assert gate.counts["accepted"] == n and gate.implausible == 0


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    where=st.integers(1, 38),
    kind=st.sampled_from(["future", "out_of_order", "position_jump", "attitude_jump", "malformed"]),
    size=st.floats(1.0, 1e6),
)
def test_one_bad_sample_is_dropped_and_never_poisons_the_rest(seed: int, where: int, kind: str, size: float) -> None:
    """Whatever one bad sample says, the samples after it are judged against the last good one."""
    gate = MeasurementGate(PARAMS)
    samples = stream(seed, 40)
    for i, (t, p, R) in enumerate(samples):
        if i == where:
            if kind == "future":
                bad = gate.assess(NOW, NOW + PARAMS.future_tolerance_s + size, p, R, flying=True)
            elif kind == "out_of_order":
                bad = gate.assess(NOW, samples[where - 1][0] - size * 1e-6, p, R, flying=True)
            elif kind == "position_jump":
                bad = gate.assess(NOW, t - DT / 2, p + [0.1 + size * 1e-3, 0.0, 0.0], R, flying=True)
            elif kind == "attitude_jump":
                bad = gate.assess(NOW, t - DT / 2, p, R @ exp_so3([0.0, 0.0, 0.5 + size * 1e-7]), flying=True)
            else:
                bad = gate.reject("malformed", "pose.pose.orientation: norm 2", flying=True)
            assert isinstance(bad, Implausible) and bad.reason == kind and not bad.failsafe
        v = gate.assess(NOW, t, p, R, flying=True)
        assert isinstance(v, Plausible), (i, v)
        assert gate.consecutive == 0
    assert gate.counts[kind] == 1 and gate.implausible == 1 and gate.counts["accepted"] == 40


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 20), flying=st.booleans())
def test_only_a_persistent_fault_acts(n: int, flying: bool) -> None:
    gate = MeasurementGate(PlausibilityParams(max_consecutive=n))
    gate.assess(NOW, NOW - 1.0, [0.0, 0.0, 1.0], np.eye(3), flying=flying)
    for k in range(1, n + 1):
        v = gate.assess(NOW, NOW - 1.0 + 0.01 * k, [5.0, 0.0, 1.0], np.eye(3), flying=flying)  # 5 m off
        assert isinstance(v, Implausible) and v.consecutive == k and v.persistent == (k == n)
        assert v.failsafe == (k == n and flying)
    # Before the flight, a persistent fault re-anchors: the stream (really at 5 m) is taken up again.
    nxt = gate.assess(NOW, NOW - 1.0 + 0.01 * (n + 1), [5.0, 0.0, 1.0], np.eye(3), flying=flying)
    assert isinstance(nxt, Plausible) == (not flying)
    if not flying:
        assert isinstance(nxt, Plausible) and nxt.reanchored


def test_a_stamp_within_the_future_tolerance_is_known_at_the_clock() -> None:
    gate = MeasurementGate(PARAMS)
    assert isinstance(gate.assess(NOW, NOW + 0.02, [0.0, 0.0, 1.0], np.eye(3), flying=True), Plausible)
    assert gate.known_at() == NOW and gate.last_t == NOW + 0.02


def test_odometry_faster_than_any_flight_is_implausible() -> None:
    gate = MeasurementGate(PARAMS)
    v = gate.assess(NOW, NOW - 1.0, [0.0, 0.0, 1.0], np.eye(3), [50.0, 0.0, 0.0], flying=True)
    assert isinstance(v, Implausible) and v.reason == "speed"
    v = gate.assess(NOW, NOW - 1.0, [0.0, 0.0, 1.0], np.eye(3), [float("nan"), 0.0, 0.0], flying=True)
    assert isinstance(v, Implausible) and v.reason == "speed"


def test_a_jump_after_a_long_gap_is_possible_motion() -> None:
    """The allowed jump grows with the time since the last accepted sample (here 1 s: 3.46 m + 14.7 m)."""
    gate = MeasurementGate(PARAMS)
    gate.assess(NOW, NOW - 2.0, [0.0, 0.0, 1.0], np.eye(3), flying=True)
    assert isinstance(gate.assess(NOW, NOW - 1.0, [1.5, 0.0, 1.0], np.eye(3), flying=True), Plausible)
