"""Vehicle parameters as plain data (RotorPy-style), with Crazyflie 2.1 defaults.

Sources of every constant:
- mass, inertia: thesis 5.1 (Crazyflie 2.1 as flown in the thesis).
- arm_length 0.046 m, torque_to_thrust 0.0069929 m (2.1+ propellers):
  bitcraze/crazyflie-firmware ``src/platform/interface/platform_defaults_cf2.h``
  (ARM_LENGTH, THRUST2TORQUE).
- kappa_pwm 1.2e5 PWM/N: thesis 5.3.3 (fit of Bitcraze's Table 5.1).
- f_max = 2 m g: thesis 5.1.1.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.values import finite_number

__all__ = ["VehicleParams", "CRAZYFLIE_21"]


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body and actuator parameters of a quadrotor.

    ``inertia`` is the 3x3 moment of inertia J in the body frame (kg m^2); a
    3-vector is taken as its diagonal. Validation runs on construction, so an
    instance is always usable: mass > 0, J symmetric positive definite, all
    values finite.
    """

    mass: float = 0.033
    inertia: tuple[tuple[float, float, float], ...] = (
        (2.31e-5, 0.0, 0.0),
        (0.0, 2.31e-5, 0.0),
        (0.0, 0.0, 4.125e-5),
    )
    gravity: float = 9.81
    arm_length: float = 0.046
    torque_to_thrust: float = 0.0069929
    kappa_pwm: float = 1.2e5
    pwm_max: int = 65535
    f_max: float | None = None  # default 2 m g (thesis 5.1.1)
    name: str = field(default="crazyflie21", compare=False)

    def __post_init__(self) -> None:
        finite_number("vehicle.mass", self.mass, positive=True)
        finite_number("vehicle.gravity", self.gravity, positive=True)
        finite_number("vehicle.arm_length", self.arm_length, positive=True)
        finite_number("vehicle.torque_to_thrust", self.torque_to_thrust, positive=True)
        finite_number("vehicle.kappa_pwm", self.kappa_pwm, positive=True)
        if self.f_max is not None:
            finite_number("vehicle.f_max", self.f_max, positive=True)
        j = np.asarray(self.inertia, dtype=float)
        if j.shape == (3,):
            j = np.diag(j)
        if j.shape != (3, 3):
            raise ParameterError("vehicle.inertia", f"must be 3 values (diagonal) or a 3x3 matrix, got shape {j.shape}")
        if not np.all(np.isfinite(j)):
            raise ParameterError("vehicle.inertia", "contains a non-finite value")
        if not np.allclose(j, j.T, rtol=1e-9, atol=1e-15):
            raise ParameterError("vehicle.inertia", "must be symmetric")
        if np.linalg.eigvalsh(j).min() <= 0.0:
            raise ParameterError("vehicle.inertia", "must be positive definite")
        object.__setattr__(self, "inertia", tuple(tuple(float(x) for x in row) for row in j))

    @property
    def J(self) -> NDArray[np.float64]:
        """Inertia matrix J (3x3)."""
        return np.array(self.inertia, dtype=float)

    @property
    def J_inv(self) -> NDArray[np.float64]:
        return np.asarray(np.linalg.inv(self.J), dtype=np.float64)

    @property
    def lambda_min_J(self) -> float:
        return float(np.linalg.eigvalsh(self.J).min())

    @property
    def lambda_max_J(self) -> float:
        return float(np.linalg.eigvalsh(self.J).max())

    @property
    def thrust_max(self) -> float:
        """Maximum collective thrust f_max (N); 2 m g unless given."""
        return self.f_max if self.f_max is not None else 2.0 * self.mass * self.gravity

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], where: str = "vehicle") -> VehicleParams:
        """Build from a plain mapping (a YAML ``vehicle`` section); unknown keys are errors.

        ``inertia`` may be a 3x3 matrix or its diagonal; ``inertia_diagonal`` is
        accepted as the scenario files' spelling of the latter.
        """
        allowed = {f for f in cls.__dataclass_fields__}
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key == "inertia_diagonal":
                key = "inertia"
            if key not in allowed:
                raise ParameterError(f"{where}.{key}", f"unknown key (allowed: {', '.join(sorted(allowed))})")
            kwargs[key] = value
        if "inertia" in kwargs:
            inertia = kwargs["inertia"]
            if not isinstance(inertia, Sequence) or isinstance(inertia, str):
                raise ParameterError(f"{where}.inertia", f"must be a list, got {inertia!r}")
        try:
            return cls(**kwargs)
        except ParameterError as exc:
            raise ParameterError(exc.field.replace("vehicle", where, 1), exc.problem) from None

    def to_dict(self) -> dict[str, Any]:
        return {
            "mass": self.mass,
            "inertia": [list(row) for row in self.inertia],
            "gravity": self.gravity,
            "arm_length": self.arm_length,
            "torque_to_thrust": self.torque_to_thrust,
            "kappa_pwm": self.kappa_pwm,
            "pwm_max": self.pwm_max,
            "f_max": self.thrust_max,
            "name": self.name,
        }


CRAZYFLIE_21 = VehicleParams()
