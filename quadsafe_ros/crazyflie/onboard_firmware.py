"""The Crazyflie's onboard loop of the hardware default mode (crazyflie_link ``mode: onboard``), as a model.

What the firmware does with what the link sends (crazyflie_link/link.py), each firmware
tick (``rate``, the firmware's 500 Hz attitude loop):

- the full-state setpoint: the latest one received over the radio, held (zero-order
  hold), as the firmware decodes it (int16 mm, mm/s, mm/s^2, mrad/s and the 32-bit
  compressed quaternion: ``decode_full_state(encode_full_state(sp))``,
  :mod:`~quadsafe_ros.crazyflie.setpoint_packing`);
- the state estimate (below), with the body rates read from the gyro
  (:class:`~quadsafe_ros.sim.gyro.GyroModel`);
- the Lee controller ``controller_lee.c`` with the ``ctrlLee`` values the link writes
  (:func:`~quadsafe_ros.crazyflie.firmware_gains.lee_firmware_gains` of the certified
  gains), computed by :func:`~quadsafe_ros.crazyflie.firmware_gains.lee_firmware_control`
  (the firmware builds R_des and omega_des itself: yaw from the setpoint's quaternion,
  the yaw rate from its body rate z, no roll/pitch feed-forward);

and the thrust and torque it computes act until the next tick.

The estimate: a simple model of the firmware's extended Kalman filter fed with extpose
(the mocap pose the link forwards on arrival, ``latency`` after it was measured):

- position and velocity: the ground's constant-velocity Kalman filter
  (:class:`~quadsafe_ros.control.velocity_estimator.VelocityEstimator`, the one
  controller_node runs on the same poses) updated with each pose as it arrives, its
  estimate taken as current (the firmware does not know the latency either) and
  propagated with its velocity until the next pose: p = p_kf + v_kf (t - t_arrival);
- attitude: the pose's attitude on arrival, then propagated with the gyro each tick,
  R <- R exp(hat(omega_gyro) dt) (the reading of the previous tick held over the tick);
- body rates: the gyro's reading of this tick.

So the attitude and position the Lee law sees lag the truth by the pose latency, and the
gyro's error enters both the rate feedback and the attitude between poses. Left out:
the accelerometer, the Kalman's weighting of extpose against the IMU (here the pose is
trusted fully on arrival), the gyro's low-pass filter, float32 arithmetic.

:func:`firmware_lee_law` is the same Lee law as the sampled-loop simulator's ``onboard_law``
(:func:`quadsafe_ros.sim.sampled_loop.simulate_loop`, which the certificate runs): the
``ctrlLee`` values of a certified trajectory are made in one place,
:func:`~quadsafe_ros.crazyflie.firmware_gains.lee_firmware_gains` of the certified gains with
its clamps checked against the certified L_p, L_v, as crazyflie_link writes them and as the
SIL's firmware (sim_node) is configured.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.control.velocity_estimator import VelocityEstimator, VelocityEstimatorParams
from quadsafe_ros.crazyflie.firmware_gains import (
    LeeFirmwareGains,
    LeeFirmwareOutput,
    lee_firmware_control,
    lee_firmware_gains,
)
from quadsafe_ros.crazyflie.setpoint_packing import FullStateSetpoint, decode_full_state, encode_full_state
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import euler_zyx_from_rotation, exp_so3, rotation_from_quaternion
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.sim.gyro import GyroModel
from quadsafe_ros.sim.sampled_loop import OnboardLaw
from quadsafe_ros.values import Array, finite_number

__all__ = ["OnboardFirmware", "firmware_lee_law"]


def firmware_lee_law(bounds: UniformBounds, *, L_p: float | None = None, L_v: float | None = None) -> OnboardLaw:
    """The firmware's Lee controller for these certified gains, as the sampled loop's onboard law.

    ``ctrlLee`` gains from :func:`~quadsafe_ros.crazyflie.firmware_gains.lee_firmware_gains`
    (refused if its error clamps could act inside L_p, L_v: the bounds' own unless others,
    e.g. the loop's, are given), evaluated by
    :func:`~quadsafe_ros.crazyflie.firmware_gains.lee_firmware_control` on the firmware's
    estimate and the full-state setpoint in force (position, velocity, acceleration, the
    yaw of its attitude and its yaw rate; no jerk, so no other rate feed-forward).
    """
    if not isinstance(bounds, UniformBounds):
        raise ParameterError("bounds", f"must be UniformBounds, got {type(bounds).__name__}")
    fw = lee_firmware_gains(
        bounds.gains,
        bounds.vehicle,
        L_p=bounds.L_p if L_p is None else L_p,
        L_v=bounds.L_v if L_v is None else L_v,
    )

    def law(estimate: Any, setpoint: Any) -> tuple[Any, Any]:
        out = lee_firmware_control(
            estimate, fw, setpoint.position, setpoint.velocity, setpoint.acceleration, setpoint.yaw, setpoint.yaw_rate
        )
        return out.thrust, out.torque

    return law


class OnboardFirmware:
    """Setpoints and extposes in, thrust and torque out at each firmware tick (module docstring).

    ``radio`` False skips the packing (the setpoint arrives exactly, for checks).
    """

    def __init__(
        self,
        gains: LeeFirmwareGains,
        gyro: GyroModel,
        *,
        rate: float = 500.0,
        estimator: VelocityEstimatorParams | None = None,
        radio: bool = True,
    ) -> None:
        if not isinstance(gains, LeeFirmwareGains):
            raise ParameterError("gains", f"must be LeeFirmwareGains, got {type(gains).__name__}")
        if not isinstance(gyro, GyroModel):
            raise ParameterError("gyro", f"must be a GyroModel, got {type(gyro).__name__}")
        self.gains = gains
        self.gyro = gyro
        self.rate = finite_number("firmware_rate", rate, positive=True)
        self.period = 1.0 / self.rate
        self.radio = bool(radio)
        self._estimator = VelocityEstimator(estimator)
        self.setpoint: FullStateSetpoint | None = None
        """The setpoint held, as the firmware decoded it; None before the first."""
        self._yaw_d = 0.0
        self.last_output: LeeFirmwareOutput | None = None
        """What the Lee law computed at the last tick (None before the first command)."""
        self.last_estimate: QuadState | None = None
        """The state the Lee law used at the last tick."""
        self.counts = {"setpoints": 0, "poses": 0, "ticks": 0}
        self.reset()

    def reset(self) -> None:
        """Forget the estimate (the setpoint and the gains stay): as after ``kalman.resetEstimation``."""
        self._estimator.reset()
        self._p_kf: Array | None = None
        self._v_kf = np.zeros(3)
        self._t_pose = -math.inf
        self._R: Array | None = None
        self._t_R = -math.inf
        self._w_prev: Array | None = None

    # ------------------------------------------------------------------ inputs

    def receive_setpoint(self, sp: FullStateSetpoint) -> FullStateSetpoint:
        """A full-state setpoint over the radio; returns what the firmware decoded (held from now on)."""
        if not isinstance(sp, FullStateSetpoint):
            raise ParameterError("setpoint", f"must be a FullStateSetpoint, got {type(sp).__name__}")
        got = decode_full_state(encode_full_state(sp)) if self.radio else sp
        self.setpoint = got
        R = rotation_from_quaternion(np.asarray(got.quaternion), normalise=True)
        self._yaw_d = float(euler_zyx_from_rotation(R)[2])
        self.counts["setpoints"] += 1
        return got

    def receive_pose(self, t: float, t_measured: float, p: ArrayLike, R: ArrayLike) -> None:
        """An extpose arriving at time ``t``: the pose measured at ``t_measured`` (<= t)."""
        if t_measured > t + 1e-9:
            raise ParameterError("extpose.t_measured", f"{t_measured} is after its arrival {t}")
        est = self._estimator.update(t_measured, p, R)
        self._p_kf, self._v_kf, self._t_pose = est.p.copy(), est.v.copy(), float(t)
        self._R, self._t_R = np.asarray(R, dtype=float).reshape(3, 3).copy(), float(t)
        self.counts["poses"] += 1

    # ------------------------------------------------------------------ the tick

    def estimate(self, t: float, omega_gyro: ArrayLike) -> QuadState | None:
        """The onboard estimate at time ``t`` with this tick's gyro reading; None before the first pose."""
        if self._p_kf is None or self._R is None:
            return None
        w = np.asarray(omega_gyro, dtype=float).reshape(3)
        if t > self._t_R:
            held = w if self._w_prev is None else self._w_prev
            self._R = self._R @ exp_so3(held * (t - self._t_R))
            self._t_R = t
        p = self._p_kf + self._v_kf * (t - self._t_pose)
        return QuadState(p[None], self._v_kf[None].copy(), self._R[None].copy(), w[None])

    def tick(self, t: float, omega: ArrayLike) -> tuple[float, Array] | None:
        """One firmware tick at time ``t`` with the true body rates ``omega``: (thrust [N], torque (3,) [N m]).

        None while there is nothing to fly with (no setpoint or no pose yet): the motors stay off.
        """
        w_gyro = self.gyro.measure(omega, self.period)
        state = self.estimate(t, w_gyro)
        self._w_prev = w_gyro
        self.counts["ticks"] += 1
        sp = self.setpoint
        if state is None or sp is None:
            self.last_output = None
            return None
        self.last_estimate = state
        out = lee_firmware_control(
            state, self.gains, sp.position, sp.velocity, sp.acceleration, self._yaw_d, sp.body_rate[2]
        )
        self.last_output = out
        return float(out.thrust[0]), out.torque[0].copy()
