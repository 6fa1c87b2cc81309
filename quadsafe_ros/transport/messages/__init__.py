"""Messages: the types from the ``.msg`` files, and every message <-> core conversion the nodes use.

Callers write ``from quadsafe_ros.transport import messages`` and then
``messages.pose_stamped_from_msg(...)``: the conventions (frames, units, what is refused)
live in one place, on any backend's message classes. Bad input raises
:class:`~quadsafe_ros.errors.ParameterError` naming the field; the transport logs it with
the topic and the node keeps running.

The map:

- ``common.py``: type names ``POSE``, ``ODOM``, ``PATH``, ``MARKER``, ``MARKER_ARRAY``,
  ``POINT``, ``VECTOR3``, ``CLOCK``, ``THRUST_TORQUE``, ``MOTOR_PWM``, ``SAFE_TUBE``,
  ``TRAJECTORY``, ``TRACKING_STATUS``; ``QUATERNION_TOL`` (from geometry.frames);
  ``MessageFactory`` what conversions need of a node; ``stamp_seconds`` Time -> s;
  ``ensure_message_type`` a third-party type from msg_defs/third_party
- ``poses.py``: ``PoseMeasurement``; ``pose_from_msg``, ``pose_stamped_from_msg``,
  ``pose_stamped_msg``; ``odometry_msg``, ``odometry_from_msg``
- ``commands.py``: ``thrust_torque_msg``, ``thrust_torque_from_msg``; ``motor_pwm_msg``,
  ``motor_pwm_from_msg``
- ``trajectory.py``: ``TrajectoryCommand`` a validated trajectory; ``BOUND_RTOL``;
  ``trajectory_msg``, ``trajectory_from_msg`` (bounds recomputed and compared); ``path_msg``
- ``tube.py``: ``safe_tube_msg``, ``safe_tube_from_msg``
- ``markers.py``: ``plan_markers_msg`` the plan for RViz/Foxglove
- ``status.py``: ``tracking_status_msg``
- ``clock.py``: ``clock_msg``
- ``types.py`` (not re-exported, import it as ``messages.types``): the message types
  generated from the ``.msg`` files (``idl_class``, ``typestore``, ``type_hash``,
  ``serialize``, ``to_dict``/``from_dict``...), for the DDS backend and the bags
"""

from quadsafe_ros.transport.messages.clock import clock_msg
from quadsafe_ros.transport.messages.commands import (
    motor_pwm_from_msg,
    motor_pwm_msg,
    thrust_torque_from_msg,
    thrust_torque_msg,
)
from quadsafe_ros.transport.messages.common import (
    CLOCK,
    MARKER,
    MARKER_ARRAY,
    MOTOR_PWM,
    ODOM,
    PATH,
    POINT,
    POSE,
    QUATERNION_TOL,
    SAFE_TUBE,
    THRUST_TORQUE,
    TRACKING_STATUS,
    TRAJECTORY,
    VECTOR3,
    MessageFactory,
    ensure_message_type,
    stamp_seconds,
)
from quadsafe_ros.transport.messages.markers import plan_markers_msg
from quadsafe_ros.transport.messages.poses import (
    PoseMeasurement,
    odometry_from_msg,
    odometry_msg,
    pose_from_msg,
    pose_stamped_from_msg,
    pose_stamped_msg,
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
    "BOUND_RTOL",
    "CLOCK",
    "MARKER",
    "MARKER_ARRAY",
    "MOTOR_PWM",
    "ODOM",
    "PATH",
    "POINT",
    "POSE",
    "QUATERNION_TOL",
    "SAFE_TUBE",
    "THRUST_TORQUE",
    "TRACKING_STATUS",
    "TRAJECTORY",
    "VECTOR3",
    "MessageFactory",
    "PoseMeasurement",
    "TrajectoryCommand",
    "clock_msg",
    "ensure_message_type",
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
    "thrust_torque_from_msg",
    "thrust_torque_msg",
    "tracking_status_msg",
    "trajectory_from_msg",
    "trajectory_msg",
]
