"""The rate gyro: what the IMU reports of the body rates omega (2.7), for N runs at once.

At each read the gyro of run i reports

    omega_meas = omega + b + n,

- ``b`` (3,) the bias [rad/s]: constant, or a random walk of density ``bias_random_walk``
  [rad/s/sqrt(s)] kept inside [-``bias_bound``, ``bias_bound``] per axis (clipped);
- ``n`` (3,) the noise of this read.

One model, two ways to draw b and n (both keep |b| <= bound / 2 and |n| <= bound / 2 per axis
for a per-axis error bound ``bound``, LoopParams.gyro_noise, so |omega_meas - omega| <= bound):

- :meth:`GyroModel.from_error_bound` (and the keyword constructor): a model of a real gyro,
  as the single-vehicle simulation flies it (sim_node, the onboard firmware's model; N = 1).
  The bias is drawn uniformly in [-``bias_bound``, ``bias_bound``] (or given), and may walk;
  the noise is white, N(0, ``noise_std``^2) per axis and read, clipped to +-``noise_clip``.
  ``from_error_bound`` takes noise_std = bound / 6 (the clip at three standard deviations).
  Draws come from each run's one Generator in a fixed order (the bias at construction when
  drawn; per read the random-walk step, then the noise; a draw only for a nonzero setting),
  so a seed fixes the stream.
- :meth:`GyroModel.within_bound`: errors sampled inside the bound, as the sampled-loop
  certificate draws them (:mod:`quadsafe_ros.sim.loop_measurement`): the bias fixed per run
  and the noise per read, each a :class:`~quadsafe_ros.sim.loop_measurement.BoundedNoise`
  in half the bound (``uniform`` or ``truncated_normal``), from separate bias and noise
  Generators per run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.sim.loop_measurement import BoundedNoise
from quadsafe_ros.values import Array, finite_number

__all__ = ["GyroModel"]


def _generators(rng: np.random.Generator | Sequence[np.random.Generator]) -> list[np.random.Generator]:
    gens = [rng] if isinstance(rng, np.random.Generator) else list(rng) if isinstance(rng, Sequence) else [rng]
    if not gens or not all(isinstance(g, np.random.Generator) for g in gens):
        bad = next((g for g in gens if not isinstance(g, np.random.Generator)), None)
        raise ParameterError("rng", f"must be a numpy.random.Generator or one per run, got {type(bad).__name__}")
    return gens


class _ClippedNormal:
    """White noise N(0, std^2) per axis, clipped to +-clip: (N, 3) per draw, each run from its Generator."""

    def __init__(self, rngs: list[np.random.Generator], std: float, clip: float) -> None:
        self.rngs, self.std, self.clip = rngs, std, clip

    def draw(self) -> Array:
        return np.stack([np.clip(g.normal(0.0, self.std, 3), -self.clip, self.clip) for g in self.rngs])


class GyroModel:
    """Body rates + bias + noise for N runs (module docstring); N = 1 for one vehicle.

    The keyword constructor is the real gyro's model: ``rng`` one Generator (one run) or one
    per run; ``bias`` (3,) or (N, 3), or None to draw it in +-``bias_bound``.
    """

    def __init__(
        self,
        *,
        rng: np.random.Generator | Sequence[np.random.Generator],
        noise_std: float = 0.0,
        noise_clip: float = math.inf,
        bias: ArrayLike | None = None,
        bias_bound: float = 0.0,
        bias_random_walk: float = 0.0,
    ) -> None:
        gens = _generators(rng)
        std = finite_number("noise_std", noise_std, nonneg=True)
        clip = float(noise_clip) if isinstance(noise_clip, (int, float)) and not isinstance(noise_clip, bool) else None
        if clip is None or math.isnan(clip) or clip <= 0.0:
            raise ParameterError("noise_clip", f"must be > 0 (inf: no clip), got {noise_clip!r}")
        self.bias_bound = finite_number("bias_bound", bias_bound, nonneg=True)
        self.bias_random_walk = finite_number("bias_random_walk", bias_random_walk, nonneg=True)
        if self.bias_random_walk > 0.0 and self.bias_bound == 0.0:
            raise ParameterError("bias_random_walk", "needs bias_bound > 0 (the walk is kept inside it)")
        n = len(gens)
        if bias is None:
            bb = self.bias_bound
            b = np.stack([g.uniform(-bb, bb, 3) for g in gens]) if bb > 0.0 else np.zeros((n, 3))
        else:
            b = np.asarray(bias, dtype=float)
            if b.shape not in ((3,), (n, 3)) or not np.all(np.isfinite(b)):
                raise ParameterError("bias", f"must be 3 finite values [rad/s] (or {n} rows of them), got {bias!r}")
            if self.bias_bound > 0.0 and np.any(np.abs(b) > self.bias_bound):
                raise ParameterError("bias", f"{b.tolist()} exceeds bias_bound {self.bias_bound}")
            b = np.broadcast_to(b, (n, 3))
        self._bias: Array = b.astype(float)
        self._walk_rngs = gens
        self._noise: _ClippedNormal | BoundedNoise | None = _ClippedNormal(gens, std, clip) if std > 0.0 else None
        self._noise_bound = clip if std > 0.0 else 0.0

    @classmethod
    def from_error_bound(
        cls,
        bound: float,
        *,
        rng: np.random.Generator | Sequence[np.random.Generator],
        random_walk: float = 0.0,
    ) -> GyroModel:
        """A real gyro whose error stays within ``bound`` [rad/s] per axis: half bias, half noise (module docstring)."""
        e = finite_number("gyro_noise", bound, nonneg=True)
        if e == 0.0:
            return cls(rng=rng)
        return cls(rng=rng, noise_std=e / 6.0, noise_clip=e / 2.0, bias_bound=e / 2.0, bias_random_walk=random_walk)

    @classmethod
    def within_bound(
        cls,
        bias_rngs: Sequence[np.random.Generator],
        noise_rngs: Sequence[np.random.Generator],
        bound: float,
        *,
        distribution: str = "uniform",
    ) -> GyroModel:
        """Errors sampled inside ``bound`` (loop.gyro_noise) per axis: the bias fixed per run, the noise per read,
        each a :class:`BoundedNoise` box in half of it (module docstring)."""
        half = 0.5 * finite_number("loop.gyro_noise", bound, nonneg=True)
        bias = BoundedNoise(bias_rngs, half, distribution=distribution, block=1).draw().copy()
        gyro = cls(rng=_generators(noise_rngs))
        gyro._bias, gyro.bias_bound = bias, half
        gyro._noise, gyro._noise_bound = BoundedNoise(noise_rngs, half, distribution=distribution), half
        return gyro

    @property
    def n(self) -> int:
        """The number of runs N."""
        return int(self._bias.shape[0])

    @property
    def bias(self) -> Array:
        """The current bias b (N, 3) [rad/s] (a copy)."""
        return self._bias.copy()

    @property
    def error_bound(self) -> float:
        """A bound on |omega_meas - omega| per axis [rad/s] (inf when the noise is not clipped)."""
        bias = self.bias_bound if self.bias_bound > 0.0 else float(np.abs(self._bias).max(initial=0.0))
        return bias + self._noise_bound

    def measure(self, omega: ArrayLike, dt: float | None = None) -> Array:
        """The readings of the body rates ``omega`` [rad/s]: (N, 3), or (3,) for one run given (3,).

        ``dt`` [s] since the last read: the random walk's step (needed only with a walk).
        """
        w = np.asarray(omega, dtype=float)
        single = w.shape == (3,) and self.n == 1
        if not single and w.shape != (self.n, 3):
            raise ParameterError("omega", f"must be ({self.n}, 3) body rates [rad/s], got shape {w.shape}")
        if self.bias_random_walk > 0.0:
            h = finite_number("dt", dt, positive=True)
            s = self.bias_random_walk * math.sqrt(h)
            step = np.stack([g.normal(0.0, s, 3) for g in self._walk_rngs])
            self._bias = np.clip(self._bias + step, -self.bias_bound, self.bias_bound)
        out = w.reshape(self.n, 3) + self._bias
        if self._noise is not None:
            out = out + self._noise.draw()
        return out[0] if single else out  # type: ignore[no-any-return]
