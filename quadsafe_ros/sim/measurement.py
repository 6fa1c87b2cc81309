"""The motion-capture measurement model: what a mocap system reports of the true state.

At each pose instant the model reports the state of ``latency_s`` ago, rounded to whole
physics steps (the stamp is that measurement time), perturbed by

- position noise: p + n_p, n_p ~ N(0, position_noise_std^2 I3) [m];
- attitude noise: R exp(hat(n_R)), n_R ~ N(0, attitude_noise_std^2 I3) [rad], a rotation
  vector in the body frame;

and loses the whole frame with probability ``dropout_probability``, independently per
frame. During the first ``latency_s`` nothing is measured yet (a mocap stream starts late,
not stale).

Every draw comes from the one numpy Generator given, in a fixed order per frame (dropout,
then position, then attitude; a draw only for a nonzero setting), so a seed fixes the
stream. The model is fed the true states (:meth:`MocapMeasurementModel.record`) of one
vehicle at the physics steps where they are known; it keeps the few it needs for the
latency.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.values import Array, finite_number, integer

__all__ = ["MocapMeasurementModel", "MocapSample"]


@dataclass(frozen=True)
class MocapSample:
    """One pose the mocap reports: the measured position (3,) and attitude (3, 3).

    ``step`` is the physics step of the measured state and ``t`` = ``step`` dt its time,
    the stamp of the pose (``latency_s`` before the instant it is reported at).
    """

    step: int
    t: float
    p: Array
    R: Array


class MocapMeasurementModel:
    """Noisy, delayed, sometimes lost poses of one vehicle from its true states (module docstring).

    ``dt`` is the physics step (the latency is rounded to a whole number of them);
    ``steps_per_pose`` the physics steps per pose period, which sizes the history: the
    caller records the true state at every pose instant and at every instant
    ``latency_s`` before one, at most two states per pose period (the history holds
    just enough of those to reach ``latency_s`` back).
    """

    def __init__(
        self,
        dt: float,
        *,
        rng: np.random.Generator,
        position_noise_std: float = 0.0,
        attitude_noise_std: float = 0.0,
        latency_s: float = 0.0,
        dropout_probability: float = 0.0,
        steps_per_pose: int = 1,
    ) -> None:
        self.dt = finite_number("dt", dt, positive=True)
        if not isinstance(rng, np.random.Generator):
            raise ParameterError("rng", f"must be a numpy.random.Generator, got {type(rng).__name__}")
        self.rng = rng
        self.position_noise_std = finite_number("position_noise_std", position_noise_std, nonneg=True)
        self.attitude_noise_std = finite_number("attitude_noise_std", attitude_noise_std, nonneg=True)
        latency = finite_number("latency_s", latency_s, nonneg=True)
        self.dropout_probability = finite_number("dropout_probability", dropout_probability, nonneg=True)
        if self.dropout_probability >= 1.0:
            raise ParameterError("dropout_probability", f"must be < 1, got {self.dropout_probability}")
        per_pose = integer("steps_per_pose", steps_per_pose, minimum=1)
        self.latency_steps = round(latency / self.dt)
        """The latency in physics steps."""
        # (physics step index, state) at the recorded steps: enough for the latency.
        self._history: deque[tuple[int, QuadState]] = deque(maxlen=2 * (self.latency_steps // per_pose) + 4)
        self.last_dropped = False
        """Whether the last :meth:`measure` lost its frame (a dropout)."""

    def reset(self, state: QuadState, step: int = 0) -> None:
        """Forget every recorded state; ``state`` is the truth at physics step ``step``."""
        self._history.clear()
        self.record(step, state)

    def record(self, step: int, state: QuadState) -> None:
        """The true state at physics step ``step`` (steps recorded in increasing order)."""
        if state.n != 1:
            raise ParameterError("state", f"must hold one vehicle (N = 1), got N = {state.n}")
        self._history.append((step, state))

    @property
    def truth(self) -> QuadState:
        """The latest recorded true state."""
        if not self._history:
            raise ParameterError("state", "no true state recorded yet (call reset first)")
        return self._history[-1][1]

    def measure(self, step: int) -> MocapSample | None:
        """The pose reported at physics step ``step``: None when the frame is lost or nothing is measured yet.

        The measured state is the latest recorded one at or before ``step`` - latency (the
        oldest one kept if none is).
        """
        self.last_dropped = False
        if self.dropout_probability > 0.0 and self.rng.random() < self.dropout_probability:
            self.last_dropped = True
            return None
        want = step - self.latency_steps
        if want < 0:
            return None
        k_meas, measured = self._history[0]
        for k, state in self._history:
            if k <= want:
                k_meas, measured = k, state
        p = measured.p[0]
        R = measured.R[0]
        if self.position_noise_std > 0.0:
            p = p + self.rng.normal(0.0, self.position_noise_std, 3)
        if self.attitude_noise_std > 0.0:
            R = R @ exp_so3(self.rng.normal(0.0, self.attitude_noise_std, 3))
        return MocapSample(k_meas, k_meas * self.dt, p, R)
