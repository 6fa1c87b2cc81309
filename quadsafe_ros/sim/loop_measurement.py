"""What the loop as flown measures, for N runs at once: bounded mocap and gyro errors, and the estimator.

:class:`~quadsafe_ros.parameters.LoopParams` declares *bounds* on the measurement errors
(``position_noise`` per axis, ``attitude_noise`` on the angle, ``gyro_noise`` per axis); the
sampled-loop simulator (:mod:`quadsafe_ros.sim.sampled_loop`) draws errors inside them:

- :class:`BoundedNoise`: a stream of 3-vectors per run, each inside a box (per-axis bound,
  position) or a ball (angle bound, a rotation vector), drawn ``uniform`` or as a
  ``truncated_normal`` (sigma = bound / 2, redrawn outside the bound). Every run has its own
  numpy Generator, and draws are made in blocks per run, so a run's errors do not depend on
  which other runs share its batch (chunking and worker splits do not change a run).
- :class:`BatchGyroModel`: body rate = true rate + bias + noise, the bias fixed per run and drawn
  in half the bound, the noise per reading in the other half: every reading is within
  ``gyro_noise`` per axis of the truth.
- :class:`BatchVelocityEstimator`: :class:`~quadsafe_ros.control.velocity_estimator.VelocityEstimator`
  (constant-velocity Kalman filter per axis, low-pass of the differenced attitudes for the
  body rates) for N runs at once. The runs share the sampling instants, so they share the
  2x2 covariance and the gain: only the state is batched. The equations are the scalar
  estimator's (checked against it in tests/test_sampled_loop.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import log_so3
from quadsafe_ros.values import Array, finite_number

__all__ = ["NOISE_DISTRIBUTIONS", "BatchVelocityEstimator", "BoundedNoise", "BatchGyroModel", "run_generators"]

NOISE_DISTRIBUTIONS = ("uniform", "truncated_normal")
NOISE_SHAPES = ("box", "ball")
_SIGMA = 0.5  # truncated_normal: sigma in units of the bound (the bound sits at 2 sigma)
_BLOCK = 256  # draws per run and refill


def run_generators(rng: np.random.Generator | Sequence[np.random.Generator], n: int) -> list[np.random.Generator]:
    """One Generator per run: ``rng.spawn(n)`` for a single Generator, or the ``n`` given ones."""
    if isinstance(rng, np.random.Generator):
        return list(rng.spawn(n))
    gens = list(rng)
    if len(gens) != n or not all(isinstance(g, np.random.Generator) for g in gens):
        raise ParameterError("rng", f"must be a numpy Generator or {n} of them (one per run), got {len(gens)} items")
    return gens


def _unit_draws(rng: np.random.Generator, count: int, shape: str, distribution: str) -> Array:
    """``count`` 3-vectors inside the unit box [-1, 1]^3 or the unit ball."""
    if distribution == "uniform":
        if shape == "box":
            return rng.uniform(-1.0, 1.0, (count, 3))
        d = rng.normal(size=(count, 3))
        n = np.linalg.norm(d, axis=1, keepdims=True)
        d = d / np.where(n > 0.0, n, 1.0)
        return d * rng.uniform(0.0, 1.0, (count, 1)) ** (1.0 / 3.0)  # type: ignore[no-any-return]
    out = rng.normal(0.0, _SIGMA, (count, 3))
    while True:  # redraw what falls outside (about 13 % of rows for the ball, 5 % per axis for the box)
        bad = np.linalg.norm(out, axis=1) > 1.0 if shape == "ball" else np.any(np.abs(out) > 1.0, axis=1)
        k = int(np.count_nonzero(bad))
        if not k:
            return out
        out[bad] = rng.normal(0.0, _SIGMA, (k, 3))


class BoundedNoise:
    """Bounded 3-vector errors for N runs, one Generator per run (module docstring).

    ``shape`` "box": every component within ``bound``; "ball": the norm within ``bound``.
    A zero bound draws nothing and returns zeros.
    """

    def __init__(
        self,
        rngs: Sequence[np.random.Generator],
        bound: float,
        *,
        shape: str = "box",
        distribution: str = "uniform",
        block: int = _BLOCK,
    ) -> None:
        if shape not in NOISE_SHAPES:
            raise ParameterError("shape", f"must be one of {', '.join(NOISE_SHAPES)}, got {shape!r}")
        if distribution not in NOISE_DISTRIBUTIONS:
            raise ParameterError("noise", f"must be one of {', '.join(NOISE_DISTRIBUTIONS)}, got {distribution!r}")
        self.bound = finite_number("bound", bound, nonneg=True)
        self.rngs = list(rngs)
        self.shape = shape
        self.distribution = distribution
        self.block = int(block)
        self._buf = np.zeros((0, len(self.rngs), 3))
        self._k = 0

    @property
    def n(self) -> int:
        return len(self.rngs)

    def draw(self) -> Array:
        """(N, 3): the next error of every run."""
        if self.bound == 0.0:
            return np.zeros((self.n, 3))
        if self._k >= self._buf.shape[0]:
            self._buf = self.bound * np.stack(
                [_unit_draws(g, self.block, self.shape, self.distribution) for g in self.rngs], axis=1
            )
            self._k = 0
        out = self._buf[self._k]
        self._k += 1
        return out  # type: ignore[no-any-return]


class BatchGyroModel:
    """Gyro readings w + b + n: bias b fixed per run, noise n per reading, each within half of ``bound`` per axis."""

    def __init__(
        self,
        bias_rngs: Sequence[np.random.Generator],
        noise_rngs: Sequence[np.random.Generator],
        bound: float,
        *,
        distribution: str = "uniform",
    ) -> None:
        half = 0.5 * finite_number("loop.gyro_noise", bound, nonneg=True)
        self.bias = BoundedNoise(bias_rngs, half, distribution=distribution, block=1).draw().copy()
        self.noise = BoundedNoise(noise_rngs, half, distribution=distribution)

    def read(self, w: Array) -> Array:
        """(N, 3) measured body rates for the true ``w`` (N, 3)."""
        return w + self.bias + self.noise.draw()  # type: ignore[no-any-return]


def _predict(P: Array, dt: float, q: float) -> tuple[Array, Array]:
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
    """The velocity estimator of :mod:`quadsafe_ros.control.velocity_estimator` for N runs sampled together.

    :meth:`start` (warm: the filter has converged on a vehicle in this state, its covariance
    at the steady state of ``period``) or :meth:`start_cold` (exactly as
    ``VelocityEstimator.update`` treats its first sample), then :meth:`update` with each
    pose (all runs at the same stamp). :meth:`predict` is the constant-velocity prediction
    to a later time, :attr:`w` the low-passed body rates, :attr:`R` the last attitude.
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
        """The first sample as ``VelocityEstimator.update`` takes it: velocity 0 with variance 1 (m/s)^2."""
        pa = np.asarray(p, dtype=float)
        self.x = np.stack([pa, np.zeros_like(pa)], axis=1)
        self.P = np.array([[self.params.position_noise**2, 0.0], [0.0, 1.0]])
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
        F, P = _predict(self.P, dt, cfg.accel_noise**2)
        x = np.einsum("ij,njk->nik", F, self.x)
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
