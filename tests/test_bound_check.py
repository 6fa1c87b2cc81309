"""The live verdict (validation.bound_check): each tracking sample against L_p, L_v and (4.48)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.validation.bound_check import BoundCheck, InitialValues

LAB = load_scenario("lab")
B = uniform_bounds(
    LAB.vehicle, ControlGains(0.05, 0.03, 0.005, 0.001), 0.5468, 0.6124, LAB.limits.a_max, LAB.initial_set
)


def _e(norm: float) -> np.ndarray:
    return np.array([norm, 0.0, 0.0])


@given(st.floats(0.0, 2.0), st.floats(0.0, 2.0))
def test_a_sample_breaks_exactly_the_uniform_bounds_it_exceeds(ep_ratio: float, ev_ratio: float) -> None:
    c = BoundCheck(B)
    v = c.check(1.0, _e(ep_ratio * B.L_p), _e(ev_ratio * B.L_v), None)
    assert any("L_p" in s for s in v.broken) == (ep_ratio * B.L_p > B.L_p)
    assert any("L_v" in s for s in v.broken) == (ev_ratio * B.L_v > B.L_v)
    assert v.ok == (not v.broken) and c.samples == 1 and c.violations == (0 if v.ok else 1)
    assert c.max_ratio == pytest.approx(ep_ratio)


def test_tolerance_is_relative_and_the_bound_without_initial_values_is_L_p() -> None:
    c = BoundCheck(B, tolerance=0.1)
    assert c.check(0.0, _e(1.05 * B.L_p), _e(0.0), None).ok
    assert not c.check(0.0, _e(1.15 * B.L_p), _e(0.0), None).ok
    assert c.position_bound(3.0, None) == B.L_p


def test_the_time_varying_bound_warns_unless_enforced() -> None:
    x, y = 1e-5, 1e-6
    t = 2.0
    bound = float(B.position_bound(x, y, t))
    assert bound < B.L_p  # started near the trajectory: (4.48) is sharper than L_p
    ep = _e(bound + 0.002)
    warn = BoundCheck(B, time_varying_slack=0.001)
    v = warn.check(t, ep, _e(0.0), (x, y))
    assert v.ok and v.time_varying_exceeded is not None and warn.time_varying_exceedances == 1
    assert BoundCheck(B, time_varying_slack=0.003).check(t, ep, _e(0.0), (x, y)).time_varying_exceeded is None
    strict = BoundCheck(B, enforce_time_varying=True)
    v = strict.check(t, ep, _e(0.0), (x, y))
    assert not v.ok and "(4.48)" in v.broken[0] and strict.violations == 1


def test_bad_settings_name_the_parameter() -> None:
    with pytest.raises(ParameterError, match="violation_tolerance"):
        BoundCheck(B, tolerance=-1.0)
    with pytest.raises(ParameterError, match="time_varying_slack"):
        BoundCheck(B, time_varying_slack=float("nan"))


def test_initial_values_come_from_the_first_sample_at_the_start() -> None:
    iv = InitialValues(history_s=1.0)
    for k in range(10):
        iv.record(0.1 * k, float(k), 10.0 * k)
    assert iv.start(0.45) == "own sample" and iv.value == (5.0, 50.0)
    # news of a start not yet sampled: the controller's values when it gives them, else the next sample
    late = InitialValues()
    late.record(0.0, 1.0, 1.0)
    assert late.start(0.5, (7.0, 8.0)) == "controller" and late.value == (7.0, 8.0)
    pending = InitialValues()
    pending.record(0.0, 1.0, 1.0)
    assert pending.start(0.5) == "pending" and pending.value is None
    assert pending.record(0.4, 2.0, 2.0) is None  # before the start: not V(0)
    assert pending.record(0.6, 3.0, 3.0) == (3.0, 3.0) and pending.value == (3.0, 3.0)


def test_the_history_is_bounded() -> None:
    iv = InitialValues(history_s=0.5)
    for k in range(1000):
        iv.record(0.01 * k, float(k), 0.0)
    assert iv.start(0.0) == "own sample"
    assert iv.value is not None and iv.value[0] >= 949  # samples older than 0.5 s were dropped
