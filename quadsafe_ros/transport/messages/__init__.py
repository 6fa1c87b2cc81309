"""Messages: the types from the ``.msg`` files, and every message <-> core conversion the nodes use.

Callers write ``from quadsafe_ros.transport import messages`` and then
``messages.pose_stamped_from_msg(...)``: the conventions (frames, units, what is refused)
live in one place, on any backend's message classes. Bad input raises
:class:`~quadsafe_ros.errors.ParameterError` naming the field; the transport logs it with
the topic and the node keeps running.

The map: every public name, by module (all re-exported here except ``types``).

common.py:
    POSE, ODOM, PATH                 geometry_msgs/PoseStamped, nav_msgs/Odometry, nav_msgs/Path
    POINT, VECTOR3                   geometry_msgs/Point, geometry_msgs/Vector3
    MARKER, MARKER_ARRAY             visualization_msgs/Marker, MarkerArray
    CLOCK                            rosgraph_msgs/Clock
    TF                               tf2_msgs/TFMessage (/tf)
    THRUST_TORQUE, MOTOR_PWM         quadsafe_msgs/ThrustTorque, MotorPwm
    FULL_STATE                       crazyflie_interfaces/FullState (Crazyswarm2, third party)
    SAFE_TUBE, TRAJECTORY            quadsafe_msgs/SafeTube, BezierTrajectory
    TRACKING_STATUS                  quadsafe_msgs/TrackingStatus
    QUATERNION_TOL                   | ||q|| - 1 | refused above this (geometry.frames)
    MessageFactory                   what conversions need of a node
    stamp_seconds                    builtin_interfaces/Time -> s
    ensure_message_type              a third-party type from msg_defs/third_party
poses.py:
    PoseMeasurement                  t, p, R, frame_id of a PoseStamped
    pose_from_msg                    geometry_msgs/Pose -> (p, R)
    pose_stamped_from_msg            PoseStamped -> PoseMeasurement
    pose_stamped_msg                 (t, p, R) -> PoseStamped
    odometry_msg                     QuadState -> Odometry (twist in the body frame)
    odometry_from_msg                Odometry -> (t, QuadState)
    transform_msg                    (t, p, R) -> TFMessage world -> body
commands.py:
    thrust_torque_msg                (t, f, tau) -> ThrustTorque
    thrust_torque_from_msg           ThrustTorque -> (t, f, tau)
    motor_pwm_msg                    (t, pwm, saturated) -> MotorPwm
    motor_pwm_from_msg               MotorPwm -> (t, pwm, saturated)
    full_state_msg                   (t, FullStateSetpoint) -> FullState
    full_state_from_msg              FullState -> (t, FullStateSetpoint)
trajectory.py:
    TrajectoryCommand                a validated trajectory, its bounds and start time
    BOUND_RTOL                       agreement required of carried and recomputed bounds
    trajectory_msg                   PiecewiseBezier + bounds -> BezierTrajectory
    trajectory_from_msg              BezierTrajectory -> TrajectoryCommand (bounds recomputed)
    path_msg                         the trajectory sampled as nav_msgs/Path
tube.py:
    safe_tube_msg                    boxes -> SafeTube
    safe_tube_from_msg               SafeTube -> (centers, half_sizes, margin)
markers.py:
    plan_markers_msg                 the plan as a MarkerArray for RViz/Foxglove
    status_text_marker_msg           the monitor's verdict as a text Marker by the vehicle
status.py:
    tracking_status_msg              TrackingStatus of errors, Lyapunov values, bounds
operator.py:
    OPERATOR_COMMAND, HEARTBEAT      quadsafe_msgs/OperatorCommand, Heartbeat
    OPERATOR_COMMANDS                "go" / "abort" / "emergency" -> the message's constants
    OperatorRequest                  command, nonce, sender of an OperatorCommand
    operator_command_msg             (t, command, nonce, sender) -> OperatorCommand
    operator_command_from_msg        OperatorCommand -> OperatorRequest (unknown command refused)
    heartbeat_msg                    (t, role, node, state, sequence) -> Heartbeat
crazyswarm2.py:
    STATUS, NAMED_POSE_ARRAY         crazyflie_interfaces/Status, motion_capture_tracking's NamedPoseArray
    ARM_SRV, LAND_SRV, TAKEOFF_SRV, NOTIFY_SETPOINTS_STOP_SRV, EMPTY_SRV   the server's service types
    status_msg, named_pose_array_msg                 what the server / motion_capture_tracking publish
    named_pose_measurement           one body of a NamedPoseArray -> PoseMeasurement (position only refused)
    fill_arm_request, fill_land_request, fill_notify_request, duration_seconds
clock.py:
    clock_msg                        rosgraph_msgs/Clock of sim time
types.py (import it as ``messages.types``), the types generated from the ``.msg`` files:
    idl_class, typestore, type_hash, serialize, to_dict, from_dict, normalize_type_name, ...
    service_type_names, normalize_service_type, idl_service_wire_class: the .srv types
    (msg_defs/third_party/<pkg>/srv) as request/response message types
"""

from quadsafe_ros.transport.messages.clock import clock_msg
from quadsafe_ros.transport.messages.commands import (
    full_state_from_msg,
    full_state_msg,
    motor_pwm_from_msg,
    motor_pwm_msg,
    thrust_torque_from_msg,
    thrust_torque_msg,
)
from quadsafe_ros.transport.messages.common import (
    CLOCK,
    FULL_STATE,
    MARKER,
    MARKER_ARRAY,
    MOTOR_PWM,
    ODOM,
    PATH,
    POINT,
    POSE,
    QUATERNION_TOL,
    SAFE_TUBE,
    TF,
    THRUST_TORQUE,
    TRACKING_STATUS,
    TRAJECTORY,
    VECTOR3,
    MessageFactory,
    ensure_message_type,
    stamp_seconds,
)
from quadsafe_ros.transport.messages.crazyswarm2 import (
    ARM_SRV,
    EMPTY_SRV,
    LAND_SRV,
    NAMED_POSE_ARRAY,
    NOTIFY_SETPOINTS_STOP_SRV,
    STATUS,
    TAKEOFF_SRV,
    duration_seconds,
    fill_arm_request,
    fill_land_request,
    fill_notify_request,
    named_pose_array_msg,
    named_pose_measurement,
    status_msg,
)
from quadsafe_ros.transport.messages.markers import plan_markers_msg, status_text_marker_msg
from quadsafe_ros.transport.messages.operator import (
    HEARTBEAT,
    OPERATOR_COMMAND,
    OPERATOR_COMMANDS,
    OperatorRequest,
    heartbeat_msg,
    operator_command_from_msg,
    operator_command_msg,
)
from quadsafe_ros.transport.messages.poses import (
    PoseMeasurement,
    odometry_from_msg,
    odometry_msg,
    pose_from_msg,
    pose_stamped_from_msg,
    pose_stamped_msg,
    transform_msg,
)
from quadsafe_ros.transport.messages.status import tracking_status_msg
from quadsafe_ros.transport.messages.trajectory import (
    BOUND_RTOL,
    TrajectoryCommand,
    path_msg,
    trajectory_from_msg,
    trajectory_msg,
)
from quadsafe_ros.transport.messages.tube import safe_tube_from_msg, safe_tube_msg

__all__ = [
    "ARM_SRV",
    "EMPTY_SRV",
    "LAND_SRV",
    "NAMED_POSE_ARRAY",
    "NOTIFY_SETPOINTS_STOP_SRV",
    "STATUS",
    "TAKEOFF_SRV",
    "duration_seconds",
    "fill_arm_request",
    "fill_land_request",
    "fill_notify_request",
    "named_pose_array_msg",
    "named_pose_measurement",
    "status_msg",
    "BOUND_RTOL",
    "CLOCK",
    "FULL_STATE",
    "HEARTBEAT",
    "OPERATOR_COMMAND",
    "OPERATOR_COMMANDS",
    "OperatorRequest",
    "heartbeat_msg",
    "operator_command_from_msg",
    "operator_command_msg",
    "MARKER",
    "MARKER_ARRAY",
    "MOTOR_PWM",
    "ODOM",
    "PATH",
    "POINT",
    "POSE",
    "QUATERNION_TOL",
    "SAFE_TUBE",
    "TF",
    "THRUST_TORQUE",
    "TRACKING_STATUS",
    "TRAJECTORY",
    "VECTOR3",
    "MessageFactory",
    "PoseMeasurement",
    "TrajectoryCommand",
    "clock_msg",
    "ensure_message_type",
    "full_state_from_msg",
    "full_state_msg",
    "motor_pwm_from_msg",
    "motor_pwm_msg",
    "odometry_from_msg",
    "odometry_msg",
    "path_msg",
    "plan_markers_msg",
    "pose_from_msg",
    "pose_stamped_from_msg",
    "pose_stamped_msg",
    "safe_tube_from_msg",
    "safe_tube_msg",
    "stamp_seconds",
    "status_text_marker_msg",
    "thrust_torque_from_msg",
    "thrust_torque_msg",
    "tracking_status_msg",
    "transform_msg",
    "trajectory_from_msg",
    "trajectory_msg",
]
