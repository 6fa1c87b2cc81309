"""The motion-capture measurement model: what a mocap system reports of the true state.

At each pose instant t the model reports the true state at t - ``latency_s`` exactly (the
stamp is that measurement time, not rounded to a physics step), perturbed by

- position noise: p + n_p [m];
- attitude noise: R exp(hat(n_R)) [rad], n_R a rotation vector in the body frame;

drawn as ``noise_distribution`` says:

- ``truncated_normal`` (the default) or ``uniform``: *inside the declared bounds* of the loop as
  flown (:class:`~quadsafe_ros.parameters.LoopParams`): |n_p,i| <= ``position_noise`` per axis,
  ||n_R|| <= ``attitude_noise`` (the angle), by the same draws as the sampled-loop certificate
  (:class:`~quadsafe_ros.sim.loop_measurement.BoundedNoise`: sigma = bound / 2, redrawn outside).
  The loop bounds (``docs/loop_bounds.md``) assume exactly this, so a simulated flight can be
  checked against them;
- ``gaussian``: n_p ~ N(0, position_noise^2 I3), n_R ~ N(0, attitude_noise^2 I3), unbounded: a
  robustness test *beyond* the declared bounds (about a third of the position components and
  most attitude draws fall outside them), under which the loop bounds promise nothing;

and loses the whole frame with probability ``dropout_probability``, independently per
frame. During the first ``latency_s`` nothing is measured yet (a mocap stream starts late,
not stale).

The model is fed the true states (:meth:`MocapMeasurementModel.record`) of one vehicle at
the times where they are known, in increasing order; it keeps the few it needs for the
latency. The state at t - latency is the one recorded at that instant when there is one
(the sim node records there: :meth:`MocapMeasurementModel.measurement_time`), else it is
interpolated between the recorded states around it: position by the cubic Hermite
polynomial of (p, v) at both ends, velocity by its derivative, attitude along the
geodesic R0 exp(s log(R0^T R1)), body rates linearly.

Every draw comes from the numpy Generator given, in a fixed order per frame (dropout, then
position, then attitude; a draw only for a nonzero setting), so a seed fixes the stream; the
bounded distributions draw position and attitude from two streams spawned from it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3, log_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.sim.loop_measurement import NOISE_DISTRIBUTIONS, BoundedNoise
from quadsafe_ros.values import Array, finite_number

__all__ = ["TIME_TOL", "MOCAP_NOISE_DISTRIBUTIONS", "MocapMeasurementModel", "MocapSample"]

MOCAP_NOISE_DISTRIBUTIONS = (*NOISE_DISTRIBUTIONS, "gaussian")
"""Bounded (the certificate's draws) first, then the unbounded Gaussian (module docstring)."""

TIME_TOL = 1e-9
"""s: two times closer than this are the same instant (sums of physics steps round)."""


@dataclass(frozen=True)
class MocapSample:
    """One pose the mocap reports: the measured position (3,) and attitude (3, 3).

    ``t`` is the time of the measured state, the stamp of the pose (``latency_s`` before
    the instant it is reported at, exactly).
    """

    t: float
    p: Array
    R: Array


class MocapMeasurementModel:
    """Noisy, delayed, sometimes lost poses of one vehicle from its true states (module docstring)."""

    def __init__(
        self,
        *,
        rng: np.random.Generator,
        position_noise: float = 0.0,
        attitude_noise: float = 0.0,
        noise_distribution: str = "truncated_normal",
        latency_s: float = 0.0,
        dropout_probability: float = 0.0,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ParameterError("rng", f"must be a numpy.random.Generator, got {type(rng).__name__}")
        if noise_distribution not in MOCAP_NOISE_DISTRIBUTIONS:
            raise ParameterError(
                "noise_distribution",
                f"must be one of {', '.join(MOCAP_NOISE_DISTRIBUTIONS)}, got {noise_distribution!r}",
            )
        self.rng = rng
        self.position_noise = finite_number("position_noise", position_noise, nonneg=True)
        """Per-axis bound (bounded distributions) or standard deviation (gaussian) [m]."""
        self.attitude_noise = finite_number("attitude_noise", attitude_noise, nonneg=True)
        """Angle bound (bounded distributions) or per-component standard deviation (gaussian) [rad]."""
        self.noise_distribution = noise_distribution
        self._bounded: tuple[BoundedNoise, BoundedNoise] | None = None
        if noise_distribution != "gaussian":
            gp, ga = rng.spawn(2)
            self._bounded = (
                BoundedNoise([gp], self.position_noise, shape="box", distribution=noise_distribution),
                BoundedNoise([ga], self.attitude_noise, shape="ball", distribution=noise_distribution),
            )
        self.latency_s = finite_number("latency_s", latency_s, nonneg=True)
        """The latency [s], exact."""
        self.dropout_probability = finite_number("dropout_probability", dropout_probability, nonneg=True)
        if self.dropout_probability >= 1.0:
            raise ParameterError("dropout_probability", f"must be < 1, got {self.dropout_probability}")
        # (time, state) recorded, increasing: from the latest at or before (now - latency) on.
        self._history: deque[tuple[float, QuadState]] = deque()
        self.last_dropped = False
        """Whether the last :meth:`measure` lost its frame (a dropout)."""

    def measurement_time(self, t: float) -> float:
        """The time of the state the pose reported at ``t`` measures: t - latency."""
        return t - self.latency_s

    def reset(self, state: QuadState, t: float = 0.0) -> None:
        """Forget every recorded state; ``state`` is the truth at time ``t``."""
        self._history.clear()
        self.record(t, state)

    def record(self, t: float, state: QuadState) -> None:
        """The true state at time ``t`` (times recorded in increasing order)."""
        if state.n != 1:
            raise ParameterError("state", f"must hold one vehicle (N = 1), got N = {state.n}")
        tf = finite_number("t", t)
        h = self._history
        if h and tf < h[-1][0] - TIME_TOL:
            raise ParameterError("t", f"{tf} is before the last recorded time {h[-1][0]}")
        if h and tf <= h[-1][0] + TIME_TOL:
            h[-1] = (h[-1][0], state)  # the same instant again: the latest word
        else:
            h.append((tf, state))
        keep_from = tf - self.latency_s + TIME_TOL
        while len(h) >= 2 and h[1][0] <= keep_from:
            h.popleft()

    @property
    def truth(self) -> QuadState:
        """The latest recorded true state."""
        if not self._history:
            raise ParameterError("state", "no true state recorded yet (call reset first)")
        return self._history[-1][1]

    def state_at(self, t: float) -> QuadState | None:
        """The true state at time ``t`` from the history (module docstring); None before the first record."""
        h = self._history
        if not h or t < h[0][0] - TIME_TOL:
            return None
        before = h[0]
        after: tuple[float, QuadState] | None = None
        for item in h:
            if item[0] <= t + TIME_TOL:
                before = item
            else:
                after = item
                break
        if abs(before[0] - t) <= TIME_TOL or after is None:
            return before[1]
        return _interpolate(before, after, t)

    def measure(self, t: float) -> MocapSample | None:
        """The pose reported at time ``t``: None when the frame is lost or nothing is measured yet."""
        self.last_dropped = False
        if self.dropout_probability > 0.0 and self.rng.random() < self.dropout_probability:
            self.last_dropped = True
            return None
        want = self.measurement_time(t)
        measured = self.state_at(want)
        if measured is None:
            return None
        p = measured.p[0]
        R = measured.R[0]
        if self._bounded is not None:
            p = p + self._bounded[0].draw()[0]
            R = R @ exp_so3(self._bounded[1].draw()[0])
            return MocapSample(want, p, R)
        if self.position_noise > 0.0:
            p = p + self.rng.normal(0.0, self.position_noise, 3)
        if self.attitude_noise > 0.0:
            R = R @ exp_so3(self.rng.normal(0.0, self.attitude_noise, 3))
        return MocapSample(want, p, R)


def _interpolate(a: tuple[float, QuadState], b: tuple[float, QuadState], t: float) -> QuadState:
    """The state at t between two recorded ones (module docstring)."""
    (t0, s0), (t1, s1) = a, b
    h = t1 - t0
    s = (t - t0) / h
    p0, p1, v0, v1 = s0.p[0], s1.p[0], s0.v[0], s1.v[0]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    p = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    v = (d00 * p0 + d01 * p1) / h + d10 * v0 + d11 * v1
    R0 = s0.R[0]
    R = R0 @ exp_so3(s * log_so3(R0.T @ s1.R[0]))
    w = (1.0 - s) * s0.w[0] + s * s1.w[0]
    return QuadState(p[None], v[None], R[None], w[None])
