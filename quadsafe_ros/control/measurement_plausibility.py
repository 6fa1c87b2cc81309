"""What a pose or odometry sample may plausibly say, given the clock and the vehicle's dynamics.

The controller and the monitor take their state from ``pose``/``odom`` messages that any
participant (or a faulty mocap, a clock that jumps) may publish. One bad sample must not
ground the vehicle, and it must not poison the samples after it (issue 12, findings 3-4:
one future-stamped pose made every later real pose "out of order" and counted as fresh
forever). :class:`MeasurementGate` judges each sample against :class:`PlausibilityParams`;
a sample is **implausible** when

- ``future``: its stamp is later than the node's clock ``now`` + ``future_tolerance_s``;
- ``out_of_order``: its stamp is not after the last accepted one's;
- ``malformed``: the decoding refused it (wrong frame_id, a quaternion not unit within
  ``quaternion_tol``: zero, norm 2, NaN; the transport names the field): :meth:`MeasurementGate.reject`;
- ``position_jump``: since the last accepted sample (dt = t - t_last) it moved farther than the
  dynamics allow: ||p - p_last|| > speed_max dt + accel_max dt^2 / 2 + position_noise;
- ``attitude_jump``: it turned farther than angle(R_last^T R) > rate_max dt + attitude_noise;
- ``speed``: (odometry) ||v|| > speed_max + velocity_noise.

An implausible sample is dropped and counted (``counts``) and does not move the reference
(the last accepted sample), so a later real sample is judged against a real one. Only a
persistent fault acts: ``max_consecutive`` implausible samples in a row make the verdict
``persistent``; while flying that is a failsafe (:attr:`Implausible.failsafe`), before the flight
the gate re-anchors on the next sample (a first sample that was itself wrong must not block
the real stream forever). A stream of only implausible samples is also caught by the
supervisor's ``pose_timeout_s``: it is fed the accepted samples only.

The supervisor's freshness uses :meth:`MeasurementGate.known_at`: the accepted sample's stamp,
but no later than the clock when it arrived, so that a stamp within the future tolerance never
makes the age negative (and a negative age, i.e. a clock that went back, is never fresh:
Supervisor.tick).

Defaults are physical: speed_max twice the scenario's |v_max| (the tube allows v_max - L_v plus
L_v of tracking error), accel_max the vehicle's full thrust plus gravity (f_max / m + g, any
direction), rate_max 35 rad/s (the Crazyflie's 2000 deg/s gyro range), noise of 1 cm / 0.05 rad
/ 0.1 m/s (mocap is 0.5 mm / 2 mrad). Pure: no transport, no logging, no wall clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.frames import QUATERNION_TOL
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.values import Array

__all__ = [
    "IMPLAUSIBLE_REASONS",
    "Implausible",
    "MeasurementGate",
    "Plausible",
    "PlausibilityParams",
]

IMPLAUSIBLE_REASONS = ("future", "out_of_order", "malformed", "position_jump", "attitude_jump", "speed")
GYRO_RANGE_RAD_S = math.radians(2000.0)
"""The Crazyflie's gyro range (BMI088 at 2000 deg/s): no body rate beyond it is measured."""


@dataclass(frozen=True)
class PlausibilityParams:
    """Limits of a plausible sample stream (module docstring); all plain numbers."""

    speed_max: float = 2.0  # m/s
    accel_max: float = 2.0 * 9.81 + 9.81  # m/s^2
    rate_max: float = GYRO_RANGE_RAD_S  # rad/s
    position_noise: float = 0.01  # m
    attitude_noise: float = 0.05  # rad
    velocity_noise: float = 0.1  # m/s
    future_tolerance_s: float = 0.03  # s
    quaternion_tol: float = QUATERNION_TOL
    max_consecutive: int = 10

    def __post_init__(self) -> None:
        for name in ("speed_max", "accel_max", "rate_max", "quaternion_tol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 and not math.isnan(v)):
                raise ParameterError(f"plausibility.{name}", f"must be a number > 0, got {v!r}")
        for name in ("position_noise", "attitude_noise", "velocity_noise", "future_tolerance_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
                raise ParameterError(f"plausibility.{name}", f"must be a finite number >= 0, got {v!r}")
        n = self.max_consecutive
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError("plausibility.max_consecutive", f"must be an integer >= 1, got {n!r}")

    @classmethod
    def for_vehicle(cls, vehicle: VehicleParams, v_max: ArrayLike, **overrides: float) -> PlausibilityParams:
        """Physical defaults for ``vehicle`` under the scenario's ``v_max`` (module docstring), then ``overrides``."""
        v = float(np.linalg.norm(np.asarray(v_max, dtype=float)))
        base = cls(
            speed_max=2.0 * v,
            accel_max=float(vehicle.thrust_max) / vehicle.mass + vehicle.gravity,
        )
        return replace(base, **overrides)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Plausible:
    """An accepted sample; ``reanchored`` when it restarted the stream after a persistent fault."""

    reanchored: bool = False
    ok = True


@dataclass(frozen=True)
class Implausible:
    """A dropped sample: ``reason`` one of IMPLAUSIBLE_REASONS, ``detail`` for the log.

    ``persistent``: ``max_consecutive`` in a row; ``failsafe``: persistent while flying.
    """

    reason: str
    detail: str
    consecutive: int
    persistent: bool
    failsafe: bool
    ok = False


def _angle(Ra: Array, Rb: Array) -> float:
    """Rotation angle of Ra^T Rb (rad), in [0, pi]."""
    c = (float(np.trace(Ra.T @ Rb)) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


@dataclass
class MeasurementGate:
    """Judges a stream of samples (module docstring); ``counts`` per reason and ``accepted``."""

    params: PlausibilityParams = field(default_factory=PlausibilityParams)
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(("accepted", *IMPLAUSIBLE_REASONS), 0))
    consecutive: int = 0
    last_t: float | None = None
    last_known_at: float | None = None
    _last_p: Array | None = None
    _last_R: Array | None = None
    _reanchor: bool = False

    @property
    def implausible(self) -> int:
        """Samples dropped so far (all reasons)."""
        return sum(self.counts[r] for r in IMPLAUSIBLE_REASONS)

    def known_at(self) -> float | None:
        """When the last accepted sample was known on the node's clock: min(its stamp, the clock at arrival)."""
        return self.last_known_at

    def reject(self, reason: str, detail: str, *, flying: bool) -> Implausible:
        """Count a sample refused before it could be judged (``malformed``: the decoding named the field)."""
        return self._drop(reason, detail, flying)

    def assess(
        self, now: float, t: float, p: ArrayLike, R: ArrayLike, v: ArrayLike | None = None, *, flying: bool
    ) -> Plausible | Implausible:
        """Judge a decoded sample stamped ``t`` (s) at the node's clock ``now``: position p, attitude R, velocity v."""
        cfg = self.params
        pa, Ra = np.asarray(p, dtype=float).reshape(3), np.asarray(R, dtype=float).reshape(3, 3)
        if not (math.isfinite(t) and np.all(np.isfinite(pa)) and np.all(np.isfinite(Ra))):
            return self._drop("malformed", f"non-finite sample stamped {t}", flying)
        if math.isfinite(now) and t > now + cfg.future_tolerance_s:
            return self._drop(
                "future",
                f"stamped {t - now:.3f} s after the clock ({t:.6f} s > {now:.6f} s + {cfg.future_tolerance_s:g} s)",
                flying,
            )
        if v is not None:
            speed = float(np.linalg.norm(np.asarray(v, dtype=float)))
            if not speed <= cfg.speed_max + cfg.velocity_noise:  # NaN too
                return self._drop("speed", f"||v|| = {speed:.3g} m/s > {cfg.speed_max:g} m/s", flying)
        reanchored = False
        if self._reanchor or self.last_t is None:
            reanchored = self._reanchor
        else:
            dt = t - self.last_t
            if dt <= 0.0:
                return self._drop("out_of_order", f"stamp {t:.6f} s is not after {self.last_t:.6f} s", flying)
            assert self._last_p is not None and self._last_R is not None
            jump = float(np.linalg.norm(pa - self._last_p))
            allowed = cfg.speed_max * dt + 0.5 * cfg.accel_max * dt * dt + cfg.position_noise
            if jump > allowed:
                return self._drop(
                    "position_jump",
                    f"moved {jump:.3f} m in {dt * 1e3:.1f} ms, more than the dynamics allow ({allowed:.3f} m)",
                    flying,
                )
            turn = _angle(self._last_R, Ra)
            allowed_turn = cfg.rate_max * dt + cfg.attitude_noise
            if turn > allowed_turn:
                return self._drop(
                    "attitude_jump",
                    f"turned {turn:.3f} rad in {dt * 1e3:.1f} ms, more than the body rates allow ({allowed_turn:.3f} rad)",
                    flying,
                )
        self.counts["accepted"] += 1
        self.consecutive = 0
        self._reanchor = False
        self.last_t = t
        self.last_known_at = min(t, now) if math.isfinite(now) else t
        self._last_p, self._last_R = pa.copy(), Ra.copy()
        return Plausible(reanchored)

    def _drop(self, reason: str, detail: str, flying: bool) -> Implausible:
        self.counts[reason] += 1
        self.consecutive += 1
        persistent = self.consecutive >= self.params.max_consecutive
        if persistent and not flying:
            self._reanchor = True  # before the flight: the next decodable sample starts the stream afresh
        return Implausible(reason, detail, self.consecutive, persistent, persistent and flying)
