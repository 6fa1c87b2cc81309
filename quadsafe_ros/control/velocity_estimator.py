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

One implementation of these equations: :class:`BatchVelocityEstimator` runs them for N
vehicles sampled at the same instants (the sampled-loop simulator's Monte Carlo runs), and
:class:`VelocityEstimator` is that filter for one vehicle (N = 1, the nodes and the onboard
firmware's model), with the pose stream's bookkeeping (first sample, gaps, order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import log_so3
from quadsafe_ros.values import Array, finite_number

__all__ = ["BatchVelocityEstimator", "PoseSample", "VelocityEstimate", "VelocityEstimator", "VelocityEstimatorParams"]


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


def _predict(P: Array, dt: float, q: float) -> tuple[Array, Array]:
    """(F, F P F^T + Q): the constant-velocity model over ``dt`` with white-acceleration density^2 ``q``."""
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    return F, F @ P @ F.T + Q


def _steady_covariance(params: VelocityEstimatorParams, period: float) -> Array:
    """The filter's covariance after an update, in steady state for poses every ``period`` s."""
    r = params.position_noise**2
    P = np.array([[r, 0.0], [0.0, 1.0]])
    for _ in range(100_000):
        _, Pp = _predict(P, period, params.accel_noise**2)
        k = Pp[:, 0] / (Pp[0, 0] + r)
        new = Pp - np.outer(k, Pp[0, :])
        new = 0.5 * (new + new.T)
        if np.allclose(new, P, rtol=1e-12, atol=0.0):
            return new
        P = new
    return P


class BatchVelocityEstimator:
    """The filter's equations (module docstring), for N runs sampled at the same instants.

    The runs share the sampling instants, so they share the 2x2 covariance and the gain:
    only the state is batched. :meth:`start` (warm: the filter has converged on a vehicle
    in this state, its covariance at the steady state of ``period``) or :meth:`start_cold`
    (the first sample: velocity 0 with variance 1 (m/s)^2, rates 0), then :meth:`update`
    with each pose (all runs at the same stamp). :meth:`predict` is the constant-velocity
    prediction to a later time; :attr:`x` (N, 2, 3) the (position, velocity) estimates,
    :attr:`w` (N, 3) the low-passed body rates, :attr:`R` (N, 3, 3) the last attitude.
    :class:`VelocityEstimator` is this filter for one vehicle (N = 1).
    """

    def __init__(self, params: VelocityEstimatorParams | None = None) -> None:
        self.params = params or VelocityEstimatorParams()
        if not isinstance(self.params, VelocityEstimatorParams):
            raise ParameterError("estimator", f"must be VelocityEstimatorParams, got {type(params).__name__}")
        self.x = np.zeros((0, 2, 3))
        self.P = np.zeros((2, 2))
        self.t = -math.inf
        self.R = np.zeros((0, 3, 3))
        self.w = np.zeros((0, 3))
        self._count = 0

    def start(self, t: float, p: ArrayLike, v: ArrayLike, R: ArrayLike, w: ArrayLike, *, period: float) -> None:
        """Warm start: estimates (p, v, w) and attitude R at ``t``, covariance in steady state."""
        self.x = np.stack([np.asarray(p, dtype=float), np.asarray(v, dtype=float)], axis=1).copy()
        self.P = _steady_covariance(self.params, finite_number("period", period, positive=True))
        self.t = float(t)
        self.R = np.array(R, dtype=float)
        self.w = np.array(w, dtype=float)
        self._count = 2

    def start_cold(self, t: float, p: ArrayLike, R: ArrayLike) -> None:
        """The first sample: position p (N, 3), velocity 0 with variance 1 (m/s)^2, rates 0 until the next pose."""
        pa = np.asarray(p, dtype=float)
        self.x = np.stack([pa, np.zeros_like(pa)], axis=1)
        self.P = np.array([[self.params.position_noise**2, 0.0], [0.0, 1.0]])  # velocity unknown: 1 (m/s)^2
        self.t = float(t)
        self.R = np.array(R, dtype=float)
        self.w = np.zeros_like(pa)
        self._count = 1

    def update(self, t: float, p: Array, R: Array | None = None) -> None:
        """Fuse the poses (p (N,3), R (N,3,3)) stamped ``t``; without R the rates are left alone."""
        dt = float(t) - self.t
        if not dt > 0.0:
            raise ParameterError("pose.stamp", f"not after the previous sample ({t} <= {self.t})")
        cfg = self.params
        # Predict with the constant-velocity model and white acceleration noise.
        F, P = _predict(self.P, dt, cfg.accel_noise**2)
        x = np.einsum("ij,njk->nik", F, self.x)
        # Update with the position measurement (H = [1, 0]).
        s = P[0, 0] + cfg.position_noise**2
        k = P[:, 0] / s
        x = x + k[None, :, None] * (p - x[:, 0, :])[:, None, :]
        P = P - np.outer(k, P[0, :])
        self.x, self.P = x, 0.5 * (P + P.T)
        if R is not None:
            # R_k = R_{k-1} exp(hat(w) dt)  =>  w = log(R_{k-1}^T R_k) / dt (2.7), then the low-pass
            w_raw = log_so3(np.swapaxes(self.R, -1, -2) @ R) / dt
            if self._count > 1:
                a = 1.0 - math.exp(-dt / cfg.rate_time_constant)
                self.w = self.w + a * (w_raw - self.w)
            else:
                self.w = w_raw
            self.R = R
        self.t = float(t)
        self._count += 1

    def predict(self, t: float) -> tuple[Array, Array]:
        """(p, v) predicted to ``t`` >= the last stamp with the constant-velocity model."""
        dt = float(t) - self.t
        v = self.x[:, 1, :]
        return self.x[:, 0, :] + dt * v, v


class VelocityEstimator:
    """Constant-velocity Kalman filter on position, low-pass on body rates, for one vehicle.

    Call :meth:`update` with each accepted pose sample (timestamps strictly increasing; the
    caller rejects out-of-order samples). The filter is :class:`BatchVelocityEstimator` with
    one run; this view adds the stream's bookkeeping: the first sample, and any after a gap
    longer than ``max_dt``, restarts the filter (:meth:`BatchVelocityEstimator.start_cold`).
    """

    def __init__(self, config: VelocityEstimatorParams | None = None) -> None:
        self.config = config or VelocityEstimatorParams()
        self.reset()

    def reset(self) -> None:
        self._filter = BatchVelocityEstimator(self.config)
        self._last_t: float | None = None

    def update(self, t: float, p: ArrayLike, R: ArrayLike) -> VelocityEstimate:
        pa = np.asarray(p, dtype=float).reshape(3)
        Ra = np.asarray(R, dtype=float).reshape(3, 3)
        last = self._last_t
        self._last_t = t
        if last is None or not (0.0 < t - last <= self.config.max_dt):
            if last is not None and t <= last:
                self._last_t = last
                raise ParameterError("pose.stamp", f"not after the previous sample ({t} <= {last})")
            self._filter.start_cold(t, pa[None], Ra[None])
            return VelocityEstimate(t, pa, np.zeros(3), Ra, np.zeros(3), valid=False)
        f = self._filter
        f.update(t, pa[None], Ra[None])
        return VelocityEstimate(t, f.x[0, 0].copy(), f.x[0, 1].copy(), Ra, f.w[0].copy(), valid=True)
