"""Commands to the vehicle: quadsafe_msgs/ThrustTorque (f, tau) and quadsafe_msgs/MotorPwm."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport.messages.common import (
    MOTOR_PWM,
    THRUST_TORQUE,
    MessageFactory,
    read_vec3,
    set_header,
    stamp_seconds,
    write_vec3,
)
from quadsafe_ros.values import Array

__all__ = ["motor_pwm_from_msg", "motor_pwm_msg", "thrust_torque_from_msg", "thrust_torque_msg"]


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
