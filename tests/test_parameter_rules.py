"""parameter_rules: the constraints of a parameter and the live/read-only registry both backends use."""

from __future__ import annotations

import array
import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.transport.parameter_rules import LiveParameters, ParameterConstraints, plain_value


class Log:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def debug(self, msg: str) -> None:
        self.lines.append(("debug", msg))

    def info(self, msg: str) -> None:
        self.lines.append(("info", msg))

    def warning(self, msg: str) -> None:
        self.lines.append(("warning", msg))

    def error(self, msg: str) -> None:
        self.lines.append(("error", msg))


def test_problems_name_the_rule_and_the_value() -> None:
    assert ParameterConstraints(exclusive_minimum=0.0).problem(-3.0) == "must be > 0.0, got -3.0"
    assert ParameterConstraints(exclusive_minimum=0.0).problem(0.0) == "must be > 0.0, got 0.0"
    assert ParameterConstraints(minimum=0.0, maximum=0.999).problem(1.5) == "must be <= 0.999, got 1.5"
    assert ParameterConstraints(choices=("pose", "odom")).problem("x") == "must be one of ['pose', 'odom'], got 'x'"
    assert ParameterConstraints(length=3).problem([1.0, 2.0]) == "must have 3 elements, got 2"
    assert ParameterConstraints(minimum=0.0).problem(math.nan) == "must not be NaN"
    assert ParameterConstraints(minimum=0.0).problem([1.0, -1.0]) == "must be >= 0.0, got [1.0, -1.0]"
    assert ParameterConstraints(minimum=1).problem(True) is None  # a bool is never a number
    assert ParameterConstraints(exclusive_minimum=0.0).problem(math.inf) is None  # e.g. arm_timeout_s = inf
    assert ParameterConstraints(length=3).problem(array.array("d", [0.0, 0.0, 0.0])) is None  # rclpy's arrays


def test_the_rule_in_words_and_as_a_ros_range() -> None:
    assert ParameterConstraints(choices=("clip", "firmware")).text() == "one of ['clip', 'firmware']"
    assert ParameterConstraints(minimum=0.0, maximum=0.999).text() == ">= 0.0 and <= 0.999"
    assert ParameterConstraints(length=3, minimum=0.0).text(array_value=True) == "each element >= 0.0; 3 elements"
    assert ParameterConstraints().text() == ""
    assert ParameterConstraints(exclusive_minimum=0.0).numeric_range("double") == (0.0, math.inf)
    assert ParameterConstraints(maximum=1.0).numeric_range("double") == (-math.inf, 1.0)
    assert ParameterConstraints(minimum=1, maximum=65535).numeric_range("integer") == (1, 65535)
    assert ParameterConstraints(exclusive_minimum=0).numeric_range("integer") == (1, 2**63 - 1)
    assert ParameterConstraints(minimum=-1).numeric_range("integer") == (-1, 2**63 - 1)
    assert ParameterConstraints(choices=("a",)).numeric_range("string") is None
    assert ParameterConstraints().numeric_range("double") is None
    assert ParameterConstraints(minimum=0.0).numeric_range("double_array") is None  # ROS ranges are for scalars


bounds = st.one_of(st.none(), st.floats(-1e6, 1e6))


@given(bounds, bounds, bounds, st.floats(allow_nan=True, allow_infinity=True))
def test_the_ros_range_never_refuses_a_value_the_rule_accepts(
    minimum: float | None, maximum: float | None, exclusive: float | None, x: float
) -> None:
    """rclpy checks the descriptor's range before our callback: it must not be stricter than the rule."""
    rule = ParameterConstraints(minimum=minimum, maximum=maximum, exclusive_minimum=exclusive)
    rng = rule.numeric_range("double")
    if rule.problem(x) is None and rng is not None:
        assert rng[0] <= x <= rng[1]


@given(
    st.one_of(st.none(), st.floats(-1e6, 1e6)),
    st.one_of(st.none(), st.floats(-1e6, 1e6)),
    st.one_of(st.none(), st.floats(-1e6, 1e6)),
    st.integers(-(10**7), 10**7),
)
def test_the_integer_range_is_exactly_the_rule(
    minimum: float | None, maximum: float | None, exclusive: float | None, n: int
) -> None:
    rule = ParameterConstraints(minimum=minimum, maximum=maximum, exclusive_minimum=exclusive)
    rng = rule.numeric_range("integer")
    if rng is not None:
        assert (rule.problem(n) is None) == (rng[0] <= n <= rng[1])


def test_plain_value_turns_rclpy_arrays_into_lists() -> None:
    assert plain_value(array.array("q", [1, 2])) == [1, 2] and plain_value((1.0,)) == [1.0]
    assert plain_value("x") == "x"


def registry() -> tuple[LiveParameters, Log, list[Any]]:
    log = Log()
    live = LiveParameters("/cf1/node", log)
    live.declared("timeout", "double", ParameterConstraints(exclusive_minimum=0.0))
    live.declared("mode", "string", ParameterConstraints(choices=("pose", "odom")))
    applied: list[Any] = []
    live.register("timeout", applied.append)
    return live, log, applied


def test_before_the_first_spin_every_declared_parameter_may_change_and_nothing_is_applied() -> None:
    live, _, applied = registry()
    assert live.check("mode", "odom") is None and live.check("timeout", 0.5) is None
    assert live.apply([("timeout", 0.5)]) is None and applied == []
    assert live.check("mode", "sideways") == "mode: must be one of ['pose', 'odom'], got 'sideways'"
    assert live.check("timeout", 1) == "timeout: expects type double, got 1 of type integer"
    assert live.check("use_sim_time", True) is None  # not ours: rclpy's TimeSource


def test_once_spinning_only_registered_parameters_change_and_are_applied() -> None:
    live, log, applied = registry()
    assert live.freeze() == ["mode"]
    assert live.read_only("mode") and not live.read_only("timeout")
    assert "read-only" in (live.check("mode", "odom") or "")
    assert live.check("timeout", -3.0) == "timeout: must be > 0.0, got -3.0"
    assert live.check("timeout", 0.25) is None and live.apply([("timeout", 0.25)]) is None
    assert applied == [0.25] and ("info", "parameter 'timeout' set to 0.25 (applied live)") in log.lines
    with pytest.raises(ParameterError, match="before the node spins"):
        live.register("mode", applied.append)


def test_an_applier_that_refuses_refuses_the_change() -> None:
    log = Log()
    live = LiveParameters("/n", log)
    live.declared("timeout", "double", ParameterConstraints(exclusive_minimum=0.0))

    def refuse(value: float) -> None:
        if not math.isfinite(value):
            raise QuadsafeError("must be finite")

    live.register("timeout", refuse)
    live.freeze()
    assert live.check("timeout", math.inf) is None
    assert live.apply([("timeout", math.inf)]) == "timeout: must be finite"
    assert log.lines[-1][0] == "warning"


def test_registering_an_undeclared_parameter_is_an_error() -> None:
    live = LiveParameters("/n", Log())
    with pytest.raises(ParameterError, match="'nope' of /n: declare it before"):
        live.register("nope", print)
