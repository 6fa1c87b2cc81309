"""Control (thesis chapter 2.3-2.4 and 5.2): gains, errors, the geometric controller, estimation, supervision.

Gains (:mod:`~quadsafe_ros.control.gains`)
    ControlGains                kp, kv, kR, kw of (2.23)
Tracking errors (:mod:`~quadsafe_ros.control.tracking_errors`)
    tracking_errors, TrackingErrors, attitude_errors, rotation_errors   (2.17)-(2.20), Psi (2.39)
The geometric controller on SO(3) (:mod:`~quadsafe_ros.control.geometric_controller`)
    geometric_controller, ControlOutput, desired_attitude               (2.21)-(2.27)
    ControllerSingularity, ATTITUDE_MODES, FORCE_TOL, SINGULAR_TOL
Estimation from motion capture (:mod:`~quadsafe_ros.control.velocity_estimator`)
    VelocityEstimator, VelocityEstimatorParams, PoseSample, VelocityEstimate
    BatchVelocityEstimator  the same filter for N runs sampled together (VelocityEstimator is N = 1)
Judging mocap poses (:mod:`~quadsafe_ros.control.pose_filter`)
    PoseFilter, PoseFilterParams, AcceptedPose, RejectedPose, select_body, REJECT_REASONS, UP_AXES
Supervision (:mod:`~quadsafe_ros.control.supervisor`)
    Supervisor, SupervisorParams, FlightMode     the arming gate of thesis 5.2 and the failsafes
"""

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import (
    ATTITUDE_MODES,
    FORCE_TOL,
    SINGULAR_TOL,
    ControllerSingularity,
    ControlOutput,
    desired_attitude,
    geometric_controller,
)
from quadsafe_ros.control.pose_filter import (
    REJECT_REASONS,
    UP_AXES,
    AcceptedPose,
    PoseFilter,
    PoseFilterParams,
    RejectedPose,
    select_body,
)
from quadsafe_ros.control.supervisor import FlightMode, Supervisor, SupervisorParams
from quadsafe_ros.control.tracking_errors import TrackingErrors, attitude_errors, rotation_errors, tracking_errors
from quadsafe_ros.control.velocity_estimator import (
    BatchVelocityEstimator,
    PoseSample,
    VelocityEstimate,
    VelocityEstimator,
    VelocityEstimatorParams,
)

__all__ = [
    "REJECT_REASONS",
    "UP_AXES",
    "AcceptedPose",
    "PoseFilter",
    "PoseFilterParams",
    "RejectedPose",
    "select_body",
    "ATTITUDE_MODES",
    "FORCE_TOL",
    "SINGULAR_TOL",
    "BatchVelocityEstimator",
    "ControlGains",
    "ControlOutput",
    "ControllerSingularity",
    "FlightMode",
    "PoseSample",
    "Supervisor",
    "SupervisorParams",
    "TrackingErrors",
    "VelocityEstimate",
    "VelocityEstimator",
    "VelocityEstimatorParams",
    "attitude_errors",
    "desired_attitude",
    "geometric_controller",
    "rotation_errors",
    "tracking_errors",
]
