"""What the loop as flown measures, for N runs at once: errors inside the declared bounds.

:class:`~quadsafe_ros.parameters.LoopParams` declares *bounds* on the measurement errors
(``position_noise`` per axis, ``attitude_noise`` on the angle, ``gyro_noise`` per axis); the
sampled-loop simulator (:mod:`quadsafe_ros.sim.sampled_loop`) draws errors inside them:

- :class:`BoundedNoise`: a stream of 3-vectors per run, each inside a box (per-axis bound,
  position) or a ball (angle bound, a rotation vector), drawn ``uniform`` or as a
  ``truncated_normal`` (sigma = bound / 2, redrawn outside the bound). Every run has its own
  numpy Generator, and draws are made in blocks per run, so a run's errors do not depend on
  which other runs share its batch (chunking and worker splits do not change a run).

The gyro (:meth:`quadsafe_ros.sim.gyro.GyroModel.within_bound`: bias and noise each a
:class:`BoundedNoise` in half of ``gyro_noise``) and the velocity estimator
(:class:`~quadsafe_ros.control.velocity_estimator.BatchVelocityEstimator`) are the same
batched models the single-vehicle simulation uses with N = 1.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.values import Array, finite_number

__all__ = ["NOISE_DISTRIBUTIONS", "BoundedNoise", "run_generators"]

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
