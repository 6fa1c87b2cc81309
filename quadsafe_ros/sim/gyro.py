"""The rate gyro of the simulated vehicle: what the IMU reports of the body rates omega (2.7).

At each read (the firmware's attitude-loop rate) the gyro reports

    omega_meas = omega + b + n,

- ``b`` (3,) the bias [rad/s]: constant (``bias``, given or drawn uniformly in
  [-``bias_bound``, ``bias_bound``] per axis), or a random walk of density
  ``bias_random_walk`` [rad/s/sqrt(s)] started there and kept inside
  [-``bias_bound``, ``bias_bound``] (clipped);
- ``n`` (3,) white noise, N(0, ``noise_std``^2) per axis and read, clipped to
  +-``noise_clip`` (so that the error has a hard bound, as LoopParams.gyro_noise says).

:meth:`GyroModel.from_error_bound` splits one per-axis error bound (LoopParams.gyro_noise)
into the two: |b| <= bound / 2 and |n| <= bound / 2 with noise_std = bound / 6 (the clip
at three standard deviations), so |omega_meas - omega| <= bound per axis, always.

Every draw comes from the one numpy Generator given, in a fixed order (the bias at
construction when drawn; per read the random-walk step, then the noise; a draw only for a
nonzero setting), so a seed fixes the stream.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.values import Array, finite_number

__all__ = ["GyroModel"]


class GyroModel:
    """Body rates + bias + white noise, from a seeded Generator (module docstring)."""

    def __init__(
        self,
        *,
        rng: np.random.Generator,
        noise_std: float = 0.0,
        noise_clip: float = math.inf,
        bias: ArrayLike | None = None,
        bias_bound: float = 0.0,
        bias_random_walk: float = 0.0,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ParameterError("rng", f"must be a numpy.random.Generator, got {type(rng).__name__}")
        self.rng = rng
        self.noise_std = finite_number("noise_std", noise_std, nonneg=True)
        clip = float(noise_clip) if isinstance(noise_clip, (int, float)) and not isinstance(noise_clip, bool) else None
        if clip is None or math.isnan(clip) or clip <= 0.0:
            raise ParameterError("noise_clip", f"must be > 0 (inf: no clip), got {noise_clip!r}")
        self.noise_clip = clip
        self.bias_bound = finite_number("bias_bound", bias_bound, nonneg=True)
        self.bias_random_walk = finite_number("bias_random_walk", bias_random_walk, nonneg=True)
        if self.bias_random_walk > 0.0 and self.bias_bound == 0.0:
            raise ParameterError("bias_random_walk", "needs bias_bound > 0 (the walk is kept inside it)")
        if bias is None:
            b = rng.uniform(-self.bias_bound, self.bias_bound, 3) if self.bias_bound > 0.0 else np.zeros(3)
        else:
            b = np.asarray(bias, dtype=float)
            if b.shape != (3,) or not np.all(np.isfinite(b)):
                raise ParameterError("bias", f"must be 3 finite values [rad/s], got {bias!r}")
            if self.bias_bound > 0.0 and np.any(np.abs(b) > self.bias_bound):
                raise ParameterError("bias", f"{b.tolist()} exceeds bias_bound {self.bias_bound}")
        self._bias: Array = b.astype(float)

    @classmethod
    def from_error_bound(cls, bound: float, *, rng: np.random.Generator, random_walk: float = 0.0) -> GyroModel:
        """A gyro whose error stays within ``bound`` [rad/s] per axis: half bias, half noise (module docstring)."""
        e = finite_number("gyro_noise", bound, nonneg=True)
        if e == 0.0:
            return cls(rng=rng)
        return cls(rng=rng, noise_std=e / 6.0, noise_clip=e / 2.0, bias_bound=e / 2.0, bias_random_walk=random_walk)

    @property
    def bias(self) -> Array:
        """The current bias b (3,) [rad/s] (a copy)."""
        return self._bias.copy()

    @property
    def error_bound(self) -> float:
        """A bound on |omega_meas - omega| per axis [rad/s] (inf when the noise is not clipped)."""
        noise = 0.0 if self.noise_std == 0.0 else self.noise_clip
        bias = self.bias_bound if self.bias_bound > 0.0 else float(np.abs(self._bias).max())
        return bias + noise

    def measure(self, omega: ArrayLike, dt: float) -> Array:
        """The reading of the body rates ``omega`` (3,) [rad/s]; ``dt`` [s] since the last read (the walk's step)."""
        w = np.asarray(omega, dtype=float).reshape(3)
        if self.bias_random_walk > 0.0:
            h = finite_number("dt", dt, positive=True)
            step = self.rng.normal(0.0, self.bias_random_walk * math.sqrt(h), 3)
            self._bias = np.clip(self._bias + step, -self.bias_bound, self.bias_bound)
        out = w + self._bias
        if self.noise_std > 0.0:
            out = out + np.clip(self.rng.normal(0.0, self.noise_std, 3), -self.noise_clip, self.noise_clip)
        return out
