"""The one validator of numbers and vectors (quadsafe_ros.values): one rule everywhere.

A number is an int, a float or a numpy real scalar, finite; a bool or a string never is.
Every constructor that takes numbers from a file applies the same rule, so ``mass: true``
or ``kp: "0.05"`` is refused with the field named, wherever it is written.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.plan_file import PlanError
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits, PlannerParams
from quadsafe_ros.trajectories.reference import Hover
from quadsafe_ros.values import finite_array, finite_number, integer, is_number, vec3

NOT_NUMBERS = [True, False, np.bool_(True), "0.5", b"1", None, [1.0], {"a": 1}, 1j]


@given(st.floats(allow_nan=False, allow_infinity=False) | st.integers(-(10**6), 10**6))
def test_every_finite_real_is_a_number(x: float) -> None:
    assert is_number(x)
    assert finite_number("f", x) == float(x)
    assert finite_number("f", np.float64(x)) == float(x)


@pytest.mark.parametrize("value", NOT_NUMBERS)
def test_bools_strings_and_containers_are_not_numbers(value: object) -> None:
    assert not is_number(value)
    with pytest.raises(ParameterError) as info:
        finite_number("x.y", value)
    assert info.value.field == "x.y"
    assert "must be a number" in info.value.problem


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, np.float64("nan")])
def test_non_finite_is_refused(value: float) -> None:
    with pytest.raises(ParameterError, match="must be finite"):
        finite_number("x", value)


def test_sign_constraints_and_error_factory() -> None:
    with pytest.raises(ParameterError, match="> 0"):
        finite_number("x", 0.0, positive=True)
    with pytest.raises(ParameterError, match=">= 0"):
        finite_number("x", -1e-300, nonneg=True)
    assert finite_number("x", 0, nonneg=True) == 0.0
    with pytest.raises(PlanError) as info:
        finite_number("duration", "long", error=PlanError)
    assert info.value.field == "duration"


def test_integers() -> None:
    assert integer("n", 3) == 3
    assert integer("n", np.int64(3), minimum=3) == 3
    for bad in (True, 3.0, "3", None):
        with pytest.raises(ParameterError, match="must be an integer"):
            integer("n", bad)
    with pytest.raises(ParameterError, match=">= 4"):
        integer("n", 3, minimum=4)


def test_vec3_names_the_bad_entry() -> None:
    assert vec3("p", [1, 2.5, np.float32(3)]) == (1.0, 2.5, 3.0)
    assert vec3("p", np.array([1.0, 2.0, 3.0])) == (1.0, 2.0, 3.0)
    with pytest.raises(ParameterError) as info:
        vec3("p", [1.0, True, 3.0])
    assert info.value.field == "p[1]"
    for bad in ([1.0, 2.0], "abc", np.zeros(4), 3.0):
        with pytest.raises(ParameterError) as info:
            vec3("p", bad)
        assert info.value.field == "p"


def test_finite_array_shape_and_kind() -> None:
    a = finite_array("a", [[1, 2, 3]], (None, 3))
    assert a.dtype == np.float64 and a.shape == (1, 3)
    with pytest.raises(ParameterError, match="shaped"):
        finite_array("a", [1, 2, 3], (None, 3))
    with pytest.raises(ParameterError, match="must be numbers"):
        finite_array("a", [[True, False, True]], (None, 3))
    with pytest.raises(ParameterError, match="non-finite"):
        finite_array("a", [[1.0, math.nan, 0.0]], (None, 3))


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: VehicleParams(mass=True), "vehicle.mass"),
        (lambda: VehicleParams(mass="0.03"), "vehicle.mass"),
        (lambda: ControlGains(True, 1.0, 1.0, 1.0), "gains.kp"),
        (lambda: Limits(v_max=(1.0, True, 1.0)), "limits.v_max[1]"),
        (lambda: InitialSetParams(psi_bar=True), "initial_set.psi_bar"),
        (lambda: PlannerParams(max_vertices=True), "planner.max_vertices"),
        (lambda: Hover([0.0, 0.0, 1.0], psi=True), "hover.psi"),
    ],
)
def test_every_constructor_applies_the_same_bool_rule(make: object, field: str) -> None:
    with pytest.raises(ParameterError) as info:
        make()  # type: ignore[operator]
    assert info.value.field == field
