"""Vehicle parameters: Crazyflie 2.1 defaults (thesis 5.1) and validation that names the field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams


def test_crazyflie_defaults_are_the_thesis_values() -> None:
    v = CRAZYFLIE_21
    assert v.mass == 0.033
    np.testing.assert_array_equal(np.diag(v.J), [2.31e-5, 2.31e-5, 4.125e-5])
    assert v.gravity == 9.81
    assert math.isclose(v.thrust_max, 2 * 0.033 * 9.81)  # f_max = 2 m g (seed-facts)
    assert v.kappa_pwm == 1.2e5
    np.testing.assert_allclose(v.J @ v.J_inv, np.eye(3), atol=1e-12)
    assert v.lambda_min_J == 2.31e-5


def test_diagonal_inertia_is_accepted() -> None:
    v = VehicleParams(inertia=(1e-5, 2e-5, 3e-5))
    np.testing.assert_array_equal(v.J, np.diag([1e-5, 2e-5, 3e-5]))


@pytest.mark.parametrize(
    ("kwargs", "field", "problem"),
    [
        ({"mass": 0.0}, "vehicle.mass", "> 0"),
        ({"mass": -0.03}, "vehicle.mass", "> 0"),
        ({"mass": float("nan")}, "vehicle.mass", "finite"),
        ({"gravity": float("inf")}, "vehicle.gravity", "finite"),
        ({"arm_length": 0.0}, "vehicle.arm_length", "> 0"),
        ({"torque_to_thrust": -1.0}, "vehicle.torque_to_thrust", "> 0"),
        ({"kappa_pwm": float("nan")}, "vehicle.kappa_pwm", "finite"),
        ({"mass": "heavy"}, "vehicle.mass", "number"),
        ({"inertia": (1e-5, -1e-5, 1e-5)}, "vehicle.inertia", "positive definite"),
        ({"inertia": ((1e-5, 2e-5, 0), (2e-5, 1e-5, 0), (0, 0, 1e-5))}, "vehicle.inertia", "positive definite"),
        ({"inertia": ((1e-5, 1e-6, 0), (0, 1e-5, 0), (0, 0, 1e-5))}, "vehicle.inertia", "symmetric"),
        ({"inertia": (1e-5, float("nan"), 1e-5)}, "vehicle.inertia", "non-finite"),
        ({"inertia": (1e-5, 1e-5)}, "vehicle.inertia", "shape"),
    ],
)
def test_invalid_parameters_name_the_field(kwargs: dict[str, object], field: str, problem: str) -> None:
    with pytest.raises(ParameterError) as exc:
        VehicleParams(**kwargs)  # type: ignore[arg-type]
    assert exc.value.field == field
    assert problem in exc.value.problem


def test_from_mapping_names_the_section_and_rejects_unknown_keys() -> None:
    v = VehicleParams.from_mapping(
        {"mass": 0.03, "inertia_diagonal": [1.4e-5, 1.4e-5, 2.2e-5]}, where="scenario.vehicle"
    )
    assert v.mass == 0.03
    with pytest.raises(ParameterError) as exc:
        VehicleParams.from_mapping({"mass": -1.0}, where="scenario.vehicle")
    assert exc.value.field == "scenario.vehicle.mass"
    with pytest.raises(ParameterError) as exc:
        VehicleParams.from_mapping({"masss": 0.03})
    assert exc.value.field == "vehicle.masss"


def test_round_trip_through_a_plain_dict() -> None:
    v = VehicleParams(mass=0.03, inertia=(1.4e-5, 1.4e-5, 2.2e-5), arm_length=0.043)
    d = v.to_dict()
    back = VehicleParams.from_mapping(d)
    assert back.to_dict() == d
    assert back.thrust_max == v.thrust_max
    np.testing.assert_array_equal(back.J, v.J)
