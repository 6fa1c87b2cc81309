"""LoopParams' time scales (hold, feedback_period, worst_age), read one way by every consumer, and its mode checks."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.bounds.delay_margin import sampled_loop
from quadsafe_ros.bounds.loop_measurements import command_ages
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import LoopParams

GAINS = ControlGains(0.05, 0.0197, 0.0333, 0.001027)


def _loop(base_hz: float, control_every: int, pose_every: int, latency: float) -> LoopParams:
    """Commands every ``control_every`` and poses every ``pose_every`` ticks of a ``base_hz`` clock (one divides the other)."""
    control, pose = base_hz / control_every, base_hz / pose_every
    mode = "offboard" if pose <= control else "onboard"  # offboard reads every pose: pose_rate <= control_rate
    return LoopParams(control_rate=control, pose_rate=pose, latency=latency, mode=mode, firmware_rate=500.0)


def _oldest_measurement(control_every: int, pose_every: int, latency_ticks: int, periods: int = 8) -> int:
    """The schedule itself, in ticks: the command computed at c_j from the newest pose taken at or before c_j
    acts from c_j + latency until c_{j+1} + latency; the largest age of that pose while its command acts.

    (The latency here is the compute-to-act delay of the sampled-loop simulator; the pose taken at c_j is
    used at once, so this latency is LoopParams' measurement-to-acting latency.)
    """
    span = periods * max(control_every, pose_every)
    oldest = 0
    for c in range(0, span, control_every):
        pose = (c // pose_every) * pose_every  # the newest pose at c
        oldest = max(oldest, c + control_every + latency_ticks - pose)  # just before the next command acts
    return oldest


@settings(max_examples=60, deadline=None)
@given(
    ratio=st.integers(1, 6),
    poses_slower=st.booleans(),
    unit=st.integers(2, 10),
    latency_ticks=st.integers(0, 40),
)
def test_worst_age_is_the_oldest_measurement_behind_the_acting_command(ratio, poses_slower, unit, latency_ticks):
    """worst_age = latency + feedback_period is reached by the schedule, and not exceeded (L16's A_pos)."""
    base_hz = 1000.0
    control_every, pose_every = (unit, unit * ratio) if poses_slower else (unit * ratio, unit)
    if base_hz / control_every > 500.0 or base_hz / pose_every > 1000.0:
        return
    loop = _loop(base_hz, control_every, pose_every, latency_ticks / base_hz)
    oldest = _oldest_measurement(control_every, pose_every, latency_ticks) / base_hz
    assert loop.worst_age == pytest.approx(oldest, rel=1e-12)
    assert loop.feedback_period == pytest.approx(max(control_every, pose_every) / base_hz, rel=1e-12)
    assert loop.feedback_period == max(loop.hold, 1.0 / loop.pose_rate)


@pytest.mark.parametrize(
    "loop",
    [
        LoopParams(),
        LoopParams(pose_rate=50.0),
        LoopParams(pose_rate=250.0, latency=0.013),
        LoopParams(mode="offboard", pose_rate=50.0, rate_source="mocap"),
        LoopParams(mode="offboard", control_rate=200.0, pose_rate=100.0, latency=0.0),
    ],
)
def test_the_loop_bounds_and_the_delay_margin_read_the_same_properties(loop):
    """One reading each: the loop bounds' A_pos is worst_age, the delay margin's h is feedback_period."""
    assert command_ages(loop).position == loop.worst_age
    assert sampled_loop(GAINS, CRAZYFLIE_21, loop).hold == loop.feedback_period
    assert loop.worst_age == loop.latency + loop.feedback_period


def test_mocap_rates_onboard_are_refused_by_name_and_allowed_offboard():
    with pytest.raises(ParameterError) as info:
        LoopParams(mode="onboard", rate_source="mocap")
    assert info.value.field == "loop.rate_source"
    assert "firmware's attitude loop reads its own gyro" in info.value.problem
    assert "rate_source: gyro" in info.value.problem and "offboard" in info.value.problem
    assert LoopParams(mode="offboard", rate_source="mocap").rate_source == "mocap"
