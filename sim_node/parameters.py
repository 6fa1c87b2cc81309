"""sim_node's vehicle and measurement parameters: their declarations, defaults from the scenario.

The simulated vehicle (mass, inertia, motor geometry: (2.5)-(2.8) and the motor map of thesis
5.3.3) and what the simulated mocap and gyro report (the loop as flown, ``LoopParams``) are
declared here, each defaulting to the scenario's value, so that an explicit parameter
overrides it. Wiring only: the values go to the core's VehicleParams, MocapMeasurementModel
and GyroModel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.sim.measurement import MOCAP_NOISE_DISTRIBUTIONS
from quadsafe_ros.transport import ParameterReader

__all__ = ["MeasurementParams", "declare_measurements", "declare_vehicle"]


def declare_vehicle(param: ParameterReader, sv: VehicleParams) -> VehicleParams:
    """The simulated vehicle, each field defaulting to the scenario's ``sv``."""
    mass = param("mass", sv.mass, "vehicle mass [kg] (default: the scenario's)", exclusive_minimum=0.0)
    inertia = param(
        "inertia_diagonal",
        [float(x) for x in np.diag(sv.J)],
        "J diagonal [kg m^2] (default: the scenario's)",
        exclusive_minimum=0.0,
        length=3,
    )
    gravity = param("gravity", sv.gravity, "[m/s^2]", exclusive_minimum=0.0)
    arm = param("arm_length", sv.arm_length, "motor arm [m] (firmware ARM_LENGTH)", exclusive_minimum=0.0)
    c_tf = param(
        "torque_to_thrust",
        sv.torque_to_thrust,
        "yaw torque / thrust [m] (firmware THRUST2TORQUE)",
        exclusive_minimum=0.0,
    )
    kappa = param("kappa_pwm", sv.kappa_pwm, "PWM per newton (thesis 5.3.3)", exclusive_minimum=0.0)
    return VehicleParams(
        mass=mass, inertia=tuple(inertia), gravity=gravity, arm_length=arm, torque_to_thrust=c_tf, kappa_pwm=kappa
    )


@dataclass(frozen=True)
class MeasurementParams:
    """What the simulated mocap and gyro report: noise, exact latency, the gyro's error bound."""

    position_noise: float
    attitude_noise: float
    noise_distribution: str
    latency_s: float
    gyro_noise: float
    gyro_bias_random_walk: float


def declare_measurements(param: ParameterReader, loop: LoopParams) -> MeasurementParams:
    """The measurement parameters, defaulting to the scenario's loop as flown."""
    position_noise = param(
        "position_noise",
        loop.position_noise,
        "pose position noise per axis [m]: its bound (truncated_normal, uniform) or std (gaussian) "
        "(default: loop.position_noise)",
        minimum=0.0,
    )
    attitude_noise = param(
        "attitude_noise",
        loop.attitude_noise,
        "pose attitude noise angle [rad]: its bound (truncated_normal, uniform) or per-axis std (gaussian) "
        "(default: loop.attitude_noise)",
        minimum=0.0,
    )
    distribution = param(
        "noise_distribution",
        "truncated_normal",
        "pose noise within the bounds the loop bounds assume (truncated_normal: sigma = bound / 2; uniform) "
        "or beyond them (gaussian)",
        choices=MOCAP_NOISE_DISTRIBUTIONS,
    )
    latency = param(
        "latency_s", loop.latency, "pose latency [s], exact (default: loop.latency)", minimum=0.0, maximum=1.0
    )
    gyro_noise = param(
        "gyro_noise",
        loop.gyro_noise,
        "gyro error bound per axis [rad/s]: bias + clipped noise (default: loop.gyro_noise)",
        minimum=0.0,
    )
    gyro_walk = param(
        "gyro_bias_random_walk", 0.0, "gyro bias random walk [rad/s/sqrt(s)] (kept within gyro_noise / 2)", minimum=0.0
    )
    if gyro_walk > 0.0 and gyro_noise == 0.0:
        gyro_walk = param._reject("gyro_bias_random_walk", "needs gyro_noise > 0 (the walk stays within it)", 0.0)
    return MeasurementParams(position_noise, attitude_noise, distribution, latency, gyro_noise, gyro_walk)
