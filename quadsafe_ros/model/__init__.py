"""The vehicle model (thesis chapter 2): parameters, state, rigid-body dynamics, flatness, motors.

Vehicle (:mod:`~quadsafe_ros.model.vehicle`)
    VehicleParams               mass, inertia J, arm length, torque/thrust ratio, kappa (plain data)
    CRAZYFLIE_21                the Crazyflie 2.1 defaults
State (:mod:`~quadsafe_ros.model.state`)
    QuadState, STATE_DIM        (p, v, R, omega), batched over runs (thesis 2.2)
Dynamics (:mod:`~quadsafe_ros.model.dynamics`)
    dynamics, dynamics_state, rotation_rate, angular_acceleration      (2.5)-(2.8)
Differential flatness (:mod:`~quadsafe_ros.model.flatness`)
    flat_states, FlatStates, FlatnessSingularity, THRUST_TOL, HEADING_TOL   (2.44)-(2.78)
Motor mixing and PWM (:mod:`~quadsafe_ros.model.motor_mixing`)
    mixing_plus, mixing_x, crazyflie_mixing (and inverses), plus_to_x   (2.1)-(2.4)
    pwm_command, PwmCommand, pwm_to_wrench, legacy_input_matrix, LEGACY_MIX   (thesis 5.3.3)
    motor_forces, wrench_from_motor_forces, fit_kappa, TABLE_5_1_PWM_PERCENT, TABLE_5_1_THRUST_GRAMS
"""

from quadsafe_ros.model.dynamics import angular_acceleration, dynamics, dynamics_state, rotation_rate
from quadsafe_ros.model.flatness import HEADING_TOL, THRUST_TOL, FlatnessSingularity, FlatStates, flat_states
from quadsafe_ros.model.motor_mixing import (
    LEGACY_MIX,
    TABLE_5_1_PWM_PERCENT,
    TABLE_5_1_THRUST_GRAMS,
    PwmCommand,
    crazyflie_mixing,
    crazyflie_mixing_inverse,
    fit_kappa,
    legacy_input_matrix,
    mixing_plus,
    mixing_plus_inverse,
    mixing_x,
    mixing_x_inverse,
    motor_forces,
    plus_to_x,
    pwm_command,
    pwm_to_wrench,
    wrench_from_motor_forces,
)
from quadsafe_ros.model.state import STATE_DIM, QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21, VehicleParams

__all__ = [
    "CRAZYFLIE_21",
    "HEADING_TOL",
    "LEGACY_MIX",
    "STATE_DIM",
    "TABLE_5_1_PWM_PERCENT",
    "TABLE_5_1_THRUST_GRAMS",
    "THRUST_TOL",
    "FlatStates",
    "FlatnessSingularity",
    "PwmCommand",
    "QuadState",
    "VehicleParams",
    "angular_acceleration",
    "crazyflie_mixing",
    "crazyflie_mixing_inverse",
    "dynamics",
    "dynamics_state",
    "fit_kappa",
    "flat_states",
    "legacy_input_matrix",
    "mixing_plus",
    "mixing_plus_inverse",
    "mixing_x",
    "mixing_x_inverse",
    "motor_forces",
    "plus_to_x",
    "pwm_command",
    "pwm_to_wrench",
    "rotation_rate",
    "wrench_from_motor_forces",
]
