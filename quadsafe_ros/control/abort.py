"""The operator's abort as a desired trajectory: hover where the vehicle was, then land straight down.

:class:`AbortPlan` is a C^4 :class:`~quadsafe_ros.trajectories.flat_output.DesiredTrajectory`
(issue 12, "operator control"): it holds ``start`` at rest for ``hover_s``, then descends
straight down to ``floor_z`` along the degree-9 rest-to-rest curve
(:meth:`~quadsafe_ros.trajectories.reference.Polynomial.rest_to_rest`) over at least
``descent_s``, longer if needed for a peak speed of at most ``max_speed`` (the peak of
the smoothstep's derivative is 315/128 times the mean), exactly the onboard failsafe's
landing. The offboard controller tracks it with (2.23); the onboard one streams it as
full-state setpoints. Past its duration it holds the floor point at rest (done).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.trajectories.reference import Polynomial
from quadsafe_ros.values import finite_number, vec3

__all__ = ["LANDING_SPEED", "LAND_IN_PLACE_M", "SMOOTHSTEP9_PEAK", "AbortPlan"]

LANDING_SPEED = 0.5
"""m/s: the default peak descent speed."""
SMOOTHSTEP9_PEAK = 315.0 / 128.0
"""max S'(x) of the degree-9 smoothstep of Polynomial.rest_to_rest (at x = 1/2)."""

LAND_IN_PLACE_M = 1e-6
"""m: a start this close above the floor lands in place (no descent curve)."""


class AbortPlan:
    """Hover at ``start`` for ``hover_s``, then straight down to ``floor_z`` at <= ``max_speed``."""

    def __init__(
        self,
        start: ArrayLike,
        yaw: float,
        floor_z: float,
        *,
        hover_s: float,
        descent_s: float,
        max_speed: float = LANDING_SPEED,
    ) -> None:
        self.start = np.array(vec3("abort.start", np.asarray(start, dtype=float).reshape(-1)), dtype=float)
        self.yaw = finite_number("abort.yaw", yaw)
        self.floor_z = finite_number("abort.floor_z", floor_z)
        self.hover_s = finite_number("abort.hover_s", hover_s, nonneg=True)
        d = finite_number("abort.descent_s", descent_s, nonneg=True)
        v = finite_number("abort.max_speed", max_speed, positive=True)
        end = self.start.copy()
        end[2] = min(self.floor_z, float(self.start[2]))
        self.end = end
        h = float(self.start[2] - end[2])
        self.descent_duration = max(d, SMOOTHSTEP9_PEAK * h / v)
        # Already on (or below) the floor, to a micrometre: it lands in place.
        self._curve = (
            Polynomial.rest_to_rest(self.start, end, self.descent_duration, self.yaw, self.yaw)
            if h > LAND_IN_PLACE_M
            else None
        )

    @property
    def duration(self) -> float:
        return self.hover_s + self.descent_duration

    def done(self, t: float) -> bool:
        """True once the landing is complete at time ``t`` since the abort began."""
        return t >= self.duration

    def flat_output(self, t: ArrayLike) -> FlatOutput:
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = FlatOutput.constant(self.start, self.yaw, k=ts.size)
        if self._curve is None:
            return out
        k = ts >= self.hover_s
        if np.any(k):
            tau = np.clip(ts[k] - self.hover_s, 0.0, self.descent_duration)
            desc = self._curve.flat_output(tau)
            for name in ("p", "v", "a", "j", "s"):
                getattr(out, name)[k] = getattr(desc, name)
            out.psi[k] = desc.psi
            out.psi_dot[k] = desc.psi_dot
            out.psi_ddot[k] = desc.psi_ddot
            # The polynomial's round-off (1e-14 m) must not put the point below the floor.
            out.p[:, 2] = np.maximum(out.p[:, 2], self.end[2])
        return out
