"""Velocity and body-rate estimation from a pose stream (motion capture).

Mocap gives pose only; the controller (2.23) needs v and omega. A raw finite
difference amplifies mocap noise by 1/dt (at 100 Hz, 1 mm noise becomes
0.14 m/s), so position goes through a constant-velocity Kalman filter per axis
and attitude through a low-pass of the rotation increments.

Latency: for a steady ramp the Kalman filter's velocity estimate is unbiased
(the constant-velocity model matches it). With the defaults (position noise
1 mm, white-acceleration density 0.5 m/s^2/sqrt(Hz)) at 100 Hz the velocity
estimate reaches 63 % of a velocity step after about 30 ms, and its noise is
about 0.035 m/s RMS against 0.14 m/s for a raw difference (both measured in
tests/test_velocity_estimator.py). The body-rate low-pass has time constant
``rate_time_constant`` (default 20 ms), i.e. a group delay of about that much
at low frequencies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import log_so3
from quadsafe_ros.values import Array

__all__ = ["PoseSample", "VelocityEstimate", "VelocityEstimator", "VelocityEstimatorParams"]


@dataclass(frozen=True)
class VelocityEstimatorParams:
    position_noise: float = 1e-3  # m, std of one mocap position sample
    accel_noise: float = 0.5  # m/s^2/sqrt(Hz): white-acceleration density of the motion model
    rate_time_constant: float = 0.02  # s, low-pass on body rates
    max_dt: float = 0.5  # s: a gap longer than this restarts the filter

    def __post_init__(self) -> None:
        for name in ("position_noise", "accel_noise", "rate_time_constant", "max_dt"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"velocity_estimator.{name}", f"must be a finite number > 0, got {v!r}")


@dataclass(frozen=True)
class PoseSample:
    t: float
    p: Array  # (3,)
    R: Array  # (3, 3)


@dataclass(frozen=True)
class VelocityEstimate:
    t: float
    p: Array
    v: Array
    R: Array
    w: Array  # body-frame angular velocity (the omega of 2.7)
    valid: bool  # False until two samples have been seen


class VelocityEstimator:
    """Constant-velocity Kalman filter on position, low-pass on body rates.

    Call :meth:`update` with each accepted pose sample (timestamps strictly
    increasing; the caller rejects out-of-order samples). The three axes share
    one 2x2 covariance (same model and noise per axis), so the update is cheap.
    """

    def __init__(self, config: VelocityEstimatorParams | None = None) -> None:
        self.config = config or VelocityEstimatorParams()
        self.reset()

    def reset(self) -> None:
        self._x: Array | None = None  # (2, 3): rows position, velocity
        self._P = np.zeros((2, 2))
        self._last: PoseSample | None = None
        self._w = np.zeros(3)
        self._count = 0

    def update(self, t: float, p: ArrayLike, R: ArrayLike) -> VelocityEstimate:
        pa = np.asarray(p, dtype=float).reshape(3)
        Ra = np.asarray(R, dtype=float).reshape(3, 3)
        cfg = self.config
        last = self._last
        if last is None or self._x is None or not (0.0 < t - last.t <= cfg.max_dt):
            if last is not None and t <= last.t:
                raise ParameterError("pose.stamp", f"not after the previous sample ({t} <= {last.t})")
            self._x = np.stack([pa, np.zeros(3)])
            r = cfg.position_noise**2
            self._P = np.array([[r, 0.0], [0.0, 1.0]])  # velocity unknown: 1 (m/s)^2
            self._w = np.zeros(3)
            self._last = PoseSample(t, pa, Ra)
            self._count = 1
            return VelocityEstimate(t, pa, np.zeros(3), Ra, np.zeros(3), valid=False)
        dt = t - last.t
        # Predict with the constant-velocity model and white acceleration noise.
        F = np.array([[1.0, dt], [0.0, 1.0]])
        q = cfg.accel_noise**2
        Q = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
        x = F @ self._x
        P = F @ self._P @ F.T + Q
        # Update with the position measurement (H = [1, 0]).
        s = P[0, 0] + cfg.position_noise**2
        k = P[:, 0] / s
        x = x + np.outer(k, pa - x[0])
        P = P - np.outer(k, P[0, :])
        self._x, self._P = x, 0.5 * (P + P.T)
        # Body rate: R_k = R_{k-1} exp(hat(w) dt)  =>  w = log(R_{k-1}^T R_k) / dt (2.7).
        w_raw = log_so3(last.R.T @ Ra) / dt
        a = 1.0 - math.exp(-dt / cfg.rate_time_constant)
        self._w = self._w + a * (w_raw - self._w) if self._count > 1 else w_raw
        self._last = PoseSample(t, pa, Ra)
        self._count += 1
        return VelocityEstimate(t, x[0].copy(), x[1].copy(), Ra, self._w.copy(), valid=True)
