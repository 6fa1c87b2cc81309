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
Plausibility of received poses (:mod:`~quadsafe_ros.control.measurement_plausibility`)
    MeasurementGate, PlausibilityParams, Plausible, Implausible, IMPLAUSIBLE_REASONS
                                stamps, frames, unit quaternions, jumps the dynamics cannot make
Weighing the monitor's VIOLATION claims (:mod:`~quadsafe_ros.control.violation_claims`)
    ViolationClaims, ClaimParams, ClaimVerdict   corroborated by own errors, or persistent
Supervision (:mod:`~quadsafe_ros.control.supervisor`)
    Supervisor, SupervisorParams, FlightMode     the arming gate of thesis 5.2 and the failsafes
    OperatorReply, FLYING, AIRBORNE              operator go / abort / emergency (issue 12)
The operator's abort (:mod:`~quadsafe_ros.control.abort`)
    AbortPlan, LANDING_SPEED, SMOOTHSTEP9_PEAK   hover, then straight down at a bounded speed
Liveness (:mod:`~quadsafe_ros.control.liveness`)
    SilenceWatch, wall_timeout, LIVENESS_RULES, LivenessRule, Reaction, Role, reaction,
    HEARTBEAT_RATE_HZ, HEARTBEAT_TIMEOUT_S       heartbeats and the wall-clock watchdog, per pair
The controller's status line (:mod:`~quadsafe_ros.control.flight_status`)
    status_detail, trajectory_complete
"""

from quadsafe_ros.control.abort import LANDING_SPEED, SMOOTHSTEP9_PEAK, AbortPlan
from quadsafe_ros.control.flight_status import status_detail, trajectory_complete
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
from quadsafe_ros.control.liveness import (
    HEARTBEAT_RATE_HZ,
    HEARTBEAT_TIMEOUT_S,
    LIVENESS_RULES,
    LivenessRule,
    Reaction,
    Role,
    SilenceWatch,
    reaction,
    wall_timeout,
)
from quadsafe_ros.control.measurement_plausibility import (
    IMPLAUSIBLE_REASONS,
    Implausible,
    MeasurementGate,
    PlausibilityParams,
    Plausible,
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
from quadsafe_ros.control.supervisor import AIRBORNE, FLYING, FlightMode, OperatorReply, Supervisor, SupervisorParams
from quadsafe_ros.control.tracking_errors import TrackingErrors, attitude_errors, rotation_errors, tracking_errors
from quadsafe_ros.control.velocity_estimator import (
    BatchVelocityEstimator,
    PoseSample,
    VelocityEstimate,
    VelocityEstimator,
    VelocityEstimatorParams,
)
from quadsafe_ros.control.violation_claims import ClaimParams, ClaimVerdict, ViolationClaims

__all__ = [
    "AIRBORNE",
    "FLYING",
    "HEARTBEAT_RATE_HZ",
    "HEARTBEAT_TIMEOUT_S",
    "LANDING_SPEED",
    "LIVENESS_RULES",
    "SMOOTHSTEP9_PEAK",
    "AbortPlan",
    "LivenessRule",
    "OperatorReply",
    "Reaction",
    "Role",
    "SilenceWatch",
    "reaction",
    "wall_timeout",
    "IMPLAUSIBLE_REASONS",
    "Implausible",
    "MeasurementGate",
    "Plausible",
    "PlausibilityParams",
    "ClaimParams",
    "ClaimVerdict",
    "ViolationClaims",
    "status_detail",
    "trajectory_complete",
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
