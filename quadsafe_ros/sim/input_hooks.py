"""What the plant receives instead of the controller's command: input hooks.

An ``input_hook`` maps (t, f, tau) -> (f, tau) between controller and plant, in
:func:`~quadsafe_ros.sim.closed_loop.simulate` (each RK stage) and in
:class:`~quadsafe_ros.sim.rigid_body.RigidBodySim` (each held command). The one shipped
here is :func:`motor_saturation`: the PWM path of the Crazyflie (thesis 5.3.3), each motor
clamped to 0..pwm_max and rounded to its uint16 PWM value.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.motor_mixing import Frame, pwm_command, pwm_to_wrench
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.values import Array

__all__ = ["InputHook", "motor_saturation"]

InputHook = Callable[[float, Array, Array], tuple[ArrayLike, ArrayLike]]
"""(t, f (N,), tau (N,3)) -> (f, tau): what the plant receives instead of the controller's command."""


def _apply_hook(hook: InputHook | None, t: float, f: Array, tau: Array) -> tuple[Array, Array]:
    if hook is None:
        return f, tau
    n = f.shape[0]
    f2, tau2 = hook(t, f, tau)
    f_a = np.asarray(f2, dtype=float)
    tau_a = np.asarray(tau2, dtype=float)
    if f_a.shape != (n,) or tau_a.shape != (n, 3):
        raise ParameterError(
            "input_hook", f"must return f of shape {(n,)} and tau of shape {(n, 3)}, got {f_a.shape}, {tau_a.shape}"
        )
    return f_a, tau_a


def _saturate(
    f: ArrayLike, tau: ArrayLike, vehicle: VehicleParams, frame: Frame = "plus"
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """The wrench the Crazyflie's motors produce for the PWM command of (f, tau) (thesis 5.3.3).

    ``frame`` is the frame of tau: the thesis's "+" frame (the simulator's), or "x" (the
    Crazyflie's body frame, what the sim node receives).
    """
    cmd = pwm_command(f, tau, vehicle, frame=frame)
    f_out, tau_out = pwm_to_wrench(cmd.pwm, vehicle, frame=frame)
    return f_out, tau_out, cmd.saturated


def motor_saturation(vehicle: VehicleParams) -> InputHook:
    """An ``input_hook`` that passes (f, tau) through the PWM path: each motor clamped to 0..pwm_max.

    The plant then receives the wrench of the uint16 PWM command the vehicle would
    be sent (motor_mixing.pwm_command, then its inverse pwm_to_wrench), so
    saturation and PWM rounding act as on the Crazyflie.
    """

    def hook(t: float, f: Array, tau: Array) -> tuple[Array, Array]:
        f_out, tau_out, _ = _saturate(f, tau, vehicle)
        return f_out, tau_out

    return hook
