"""Commands to the vehicle: quadsafe_msgs/ThrustTorque (f, tau), quadsafe_msgs/MotorPwm and
crazyflie_interfaces/FullState (Crazyswarm2's full-state setpoint, the onboard mode's command).

FullState carries a :class:`~quadsafe_ros.crazyflie.setpoint_packing.FullStateSetpoint`:
``pose`` the position and attitude (world frame, ENU), ``twist.linear`` the velocity
(world), ``twist.angular`` the body rates omega (body frame, rad/s: what the Crazyflie's
full-state packet calls roll/pitch/yaw rate), ``acc`` the acceleration (world, without
gravity). A setpoint the radio could not carry (crazyflie.setpoint_packing's int16 range)
is refused on the way in as on the way out.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.crazyflie.setpoint_packing import FullStateSetpoint
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport.messages.common import (
    FULL_STATE,
    MOTOR_PWM,
    THRUST_TORQUE,
    MessageFactory,
    check_frame,
    read_vec3,
    set_header,
    stamp_seconds,
    write_vec3,
)
from quadsafe_ros.values import Array

__all__ = [
    "full_state_from_msg",
    "full_state_msg",
    "motor_pwm_from_msg",
    "motor_pwm_msg",
    "thrust_torque_from_msg",
    "thrust_torque_msg",
]


def thrust_torque_msg(node: MessageFactory, t: float, f: float, tau: ArrayLike, frame_id: str) -> Any:
    """ThrustTorque stamped t: collective thrust f (N, >= 0) and body torque tau (N m, FLU body frame)."""
    msg = node.message(THRUST_TORQUE)()
    set_header(node, msg, t, frame_id)
    msg.thrust = float(f)
    write_vec3(msg.torque, tau)
    return msg


def thrust_torque_from_msg(msg: Any, where: str = "cmd_thrust_torque") -> tuple[float, float, Array]:
    """ThrustTorque -> (t, f, tau); a negative thrust is refused (the rotors cannot pull down)."""
    f = float(msg.thrust)
    if not f >= 0.0:
        raise ParameterError(f"{where}.thrust", f"must be >= 0 N, got {f}")
    return stamp_seconds(msg.header.stamp), f, read_vec3(msg.torque)


def motor_pwm_msg(node: MessageFactory, t: float, pwm: ArrayLike, saturated: bool, frame_id: str) -> Any:
    """MotorPwm stamped t; ``pwm`` must already be integers in 0..65535 (motor_mixing.pwm_command clamps)."""
    p = np.asarray(pwm)
    if p.shape != (4,) or np.any(p < 0) or np.any(p > 65535):
        raise ParameterError("pwm", f"must be 4 values in 0..65535, got {p.tolist()}")
    msg = node.message(MOTOR_PWM)()
    set_header(node, msg, t, frame_id)
    msg.pwm = [int(x) for x in p]
    msg.saturated = bool(saturated)
    return msg


def motor_pwm_from_msg(msg: Any) -> tuple[float, NDArray[np.uint16], bool]:
    """MotorPwm -> (t, pwm (4,) uint16, saturated)."""
    pwm = np.asarray(list(msg.pwm), dtype=np.int64)
    if pwm.shape != (4,) or np.any(pwm < 0) or np.any(pwm > 65535):
        raise ParameterError("cmd_pwm.pwm", f"must be 4 values in 0..65535, got {pwm.tolist()}")
    return stamp_seconds(msg.header.stamp), pwm.astype(np.uint16), bool(msg.saturated)


def full_state_msg(node: MessageFactory, t: float, sp: FullStateSetpoint, frame_id: str) -> Any:
    """crazyflie_interfaces/FullState stamped t from a setpoint (module docstring for the fields)."""
    msg = node.message(FULL_STATE)()
    set_header(node, msg, t, frame_id)
    write_vec3(msg.pose.position, sp.position)
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = (float(c) for c in sp.quaternion)
    write_vec3(msg.twist.linear, sp.velocity)
    write_vec3(msg.twist.angular, sp.body_rate)
    write_vec3(msg.acc, sp.acceleration)
    return msg


def full_state_from_msg(
    msg: Any, where: str = "cmd_full_state", expected_frame: str | None = None
) -> tuple[float, FullStateSetpoint]:
    """FullState -> (t, setpoint); a non-unit quaternion (beyond 1e-6 after float64 transport) or a
    value the radio cannot carry is refused naming the field."""
    check_frame(where, str(msg.header.frame_id), expected_frame)
    o = msg.pose.orientation
    q = np.array([o.x, o.y, o.z, o.w], dtype=float)
    n = float(np.linalg.norm(q))
    if not (np.all(np.isfinite(q)) and abs(n - 1.0) <= 1e-6):
        raise ParameterError(f"{where}.pose.orientation", f"is not a unit quaternion: {q.tolist()}")
    try:
        sp = FullStateSetpoint(
            position=_t3(read_vec3(msg.pose.position)),
            velocity=_t3(read_vec3(msg.twist.linear)),
            acceleration=_t3(read_vec3(msg.acc)),
            quaternion=(float(q[0] / n), float(q[1] / n), float(q[2] / n), float(q[3] / n)),
            body_rate=_t3(read_vec3(msg.twist.angular)),
        )
    except ParameterError as exc:
        raise type(exc)(exc.field.replace("setpoint", where, 1), exc.problem) from None
    return stamp_seconds(msg.header.stamp), sp


def _t3(a: Array) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))
