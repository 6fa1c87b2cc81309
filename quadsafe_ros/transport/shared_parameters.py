"""Parameters that several nodes declare alike: one name, default, range and description each.

- The pose plausibility gate (:func:`declare_pose_gate`): the controller, the monitor and
  crazyflie_link judge incoming poses with one core model,
  :class:`~quadsafe_ros.control.measurement_plausibility.MeasurementGate` (issue 12: future stamps,
  out-of-order samples, jumps beyond the dynamics, malformed poses).
- The velocity estimator (:func:`declare_velocity_estimator`): the controller, the monitor and
  the mocap bridge estimate velocity and body rates from poses with
  :class:`~quadsafe_ros.control.velocity_estimator.VelocityEstimator`.

Declared once here, so that a params file sets them alike for every node and ``ros2 param
describe`` says the same thing everywhere.
"""

from __future__ import annotations

from quadsafe_ros.control.measurement_plausibility import MeasurementGate, PlausibilityParams
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.files.scenario import Scenario
from quadsafe_ros.transport.parameter_reader import ParameterReader

__all__ = ["MAX_IMPLAUSIBLE_DOC", "declare_pose_gate", "declare_velocity_estimator"]


MAX_IMPLAUSIBLE_DOC = "this many implausible poses in a row while flying: failsafe"
"""The description of ``max_implausible_poses``, which the nodes that act on a persistent run
(controller, link) declare themselves (the monitor only drops and counts)."""


def declare_pose_gate(
    param: ParameterReader, scenario: Scenario, quat_tol: float, *, max_consecutive: int | None = None
) -> MeasurementGate:
    """Declare the gate's parameters and build it for the scenario's vehicle and speed limits.

    ``max_consecutive``: the node's ``max_implausible_poses`` where it turns a run of
    implausible poses while flying into a failsafe (declared at the call site with
    :data:`MAX_IMPLAUSIBLE_DOC`, so that a params file lists it only for those nodes).
    """
    future_tol = param(
        "pose_future_tolerance_s", 0.03, "a pose stamped later than the clock + this is dropped [s]", minimum=0.0
    )
    jump_noise = param(
        "pose_position_noise_m", 0.01, "mocap noise allowed on top of the largest possible jump [m]", minimum=0.0
    )
    overrides: dict[str, float] = {} if max_consecutive is None else {"max_consecutive": max_consecutive}
    return MeasurementGate(
        PlausibilityParams.for_vehicle(
            scenario.vehicle,
            scenario.limits.v_max,
            future_tolerance_s=future_tol,
            position_noise=jump_noise,
            quaternion_tol=quat_tol,
            **overrides,
        )
    )


def declare_velocity_estimator(param: ParameterReader) -> VelocityEstimatorParams:
    """The estimator's tuning (its Kalman filter's noise model and the body-rate low-pass)."""
    return VelocityEstimatorParams(
        position_noise=param("estimator_position_noise", 1e-3, "mocap position noise std [m]", exclusive_minimum=0.0),
        accel_noise=param(
            "estimator_accel_noise", 0.5, "white-acceleration density [m/s^2/sqrt(Hz)]", exclusive_minimum=0.0
        ),
        rate_time_constant=param("estimator_rate_time_constant", 0.02, "body-rate low-pass [s]", exclusive_minimum=0.0),
    )
