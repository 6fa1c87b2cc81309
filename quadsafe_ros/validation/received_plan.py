"""Received plans: only a verified trajectory flies, and only before the flight (issue 12, finding 1).

A ``trajectory`` message can come from any participant on the domain. The controller and the
monitor therefore do not take its word: after the transport has rebuilt its curve and bounds
(the bounds recomputed from its gains for the node's vehicle, a_max and initial set), they
call :func:`accept_trajectory`, which

1. refuses it while a flight is under way (ARMED, TRACKING, VIOLATION, FAILSAFE: the hover
   point and the reference of a flight are those of the trajectory verified before it; a new
   one would move them, e.g. 1.5 m for the 20 000-segment probe of the issue);
2. refuses it by its size before any expensive check (:func:`size_refusal`): more segments than
   the scenario's planner can produce (a tube has at most ``planner.max_vertices`` boxes, one
   segment per box but the last) or than ``max_segments``, more control points per segment than
   MAX_CONTROL_POINTS, longer than MAX_DURATION_S. The verification below costs about 10 ms for
   the lab plan (5 segments) and 0.2 s at the lab's cap of 399 segments
   (benchmarks/bench_received_plan.py, a loaded 2-core machine), so the cap bounds it too. It
   runs in the node's callback, but only while WAITING (the mode check comes first): nothing is
   flying then, and during a flight a trajectory is refused at once;
3. re-runs the independent verifier on it against the node's own scenario
   (:func:`~quadsafe_ros.planning.verifier.verify_curve`, the claims ``quadsafe verify`` checks:
   start, tube in the shrunk domain and clear of the inflated obstacles, end in the shrunk target,
   C^4, the derivative bounds of thesis 3.2 and Corollary 3), never anything the message embeds.

The result is :class:`Accepted` (with the verifier's report) or :class:`Refused` (a reason that
names the failed claims). What this does not catch: a participant that publishes a *different
verified* plan before the flight starts (while WAITING) replaces the planner's; the vehicle then
flies that plan, inside its own verified tube (it still cannot leave a verified tube or hit an
obstacle of this scenario). Operator go (issue 12 item 2) and SROS2 permissions close that.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, TypeVar

import numpy as np

from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.scenario import Scenario
from quadsafe_ros.parameters import MAX_CONTROL_POINTS, MAX_DURATION_S
from quadsafe_ros.planning.verifier import VerificationReport, verify_curve
from quadsafe_ros.trajectories.bezier import PiecewiseBezier

__all__ = [
    "MAX_RECEIVED_SEGMENTS",
    "Accepted",
    "PlanLimits",
    "Refused",
    "accept_trajectory",
    "receive_trajectory",
    "size_refusal",
]

MAX_RECEIVED_SEGMENTS = 1000
"""Default cap on the segments of a received trajectory (a lab plan has about 10)."""

_BEFORE_FLIGHT = (FlightMode.WAITING, FlightMode.READY)  # READY: nothing armed, waiting for go


@dataclass(frozen=True)
class PlanLimits:
    """Size limits of a received trajectory: checked before anything costly.

    ``max_segments`` is the smaller of the configured cap and what the scenario's planner can
    produce (:meth:`for_scenario`).
    """

    max_segments: int = MAX_RECEIVED_SEGMENTS
    max_points_per_segment: int = MAX_CONTROL_POINTS
    max_duration_s: float = MAX_DURATION_S

    def __post_init__(self) -> None:
        for name in ("max_segments", "max_points_per_segment"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"plan_limits.{name}", f"must be an integer >= 1, got {v!r}")
        d = self.max_duration_s
        if not (isinstance(d, (int, float)) and math.isfinite(d) and d > 0):
            raise ParameterError("plan_limits.max_duration_s", f"must be a finite number > 0, got {d!r}")

    @classmethod
    def for_scenario(cls, scenario: Scenario, cap: int = MAX_RECEIVED_SEGMENTS) -> PlanLimits:
        """The scenario's planner makes at most max_vertices - 1 segments (one per tube box but the last)."""
        return cls(max_segments=max(1, min(int(cap), scenario.planner.max_vertices - 1)))


@dataclass(frozen=True)
class Accepted:
    """A received trajectory that passed every check; ``report`` is the verifier's."""

    report: VerificationReport
    seconds: float = 0.0  # wall time of the verification (what the callback that called it waited)

    ok = True


@dataclass(frozen=True)
class Refused:
    """A received trajectory that must not fly, and why (logged and reported in the status)."""

    reason: str

    ok = False


def size_refusal(num_segments: int, points_per_segment: int, limits: PlanLimits) -> Refused | None:
    """A refusal when the sizes alone rule the trajectory out (call before decoding it), else None."""
    if num_segments > limits.max_segments:
        return Refused(
            f"{num_segments} segments, more than the {limits.max_segments} this scenario's planner can produce "
            "(or the configured cap max_trajectory_segments): not verified"
        )
    if points_per_segment > limits.max_points_per_segment:
        return Refused(
            f"{points_per_segment} control points per segment, more than {limits.max_points_per_segment}: not verified"
        )
    return None


def accept_trajectory(
    scenario: Scenario,
    curve: PiecewiseBezier,
    bounds: UniformBounds,
    mode: FlightMode,
    limits: PlanLimits | None = None,
) -> Accepted | Refused:
    """Whether a received trajectory may be flown (module docstring): flight state, size, then the verifier.

    ``curve`` and ``bounds`` are the message's, decoded and with the bounds recomputed for
    ``scenario`` (transport.messages.trajectory_from_msg); ``mode`` is the flight's state now.
    """
    if mode not in _BEFORE_FLIGHT:
        return Refused(f"arrived while {FlightMode(mode).name}: the flight keeps the trajectory verified before it")
    lim = limits or PlanLimits.for_scenario(scenario)
    cp = np.asarray(curve.control_points, dtype=float)
    refusal = size_refusal(int(cp.shape[0]), int(cp.shape[1]), lim)
    if refusal is not None:
        return refusal
    if curve.duration > lim.max_duration_s:
        return Refused(f"lasts {curve.duration:g} s, more than {lim.max_duration_s:g} s: not verified")
    t0 = time.perf_counter()
    report = verify_curve(cp, curve.durations, scenario, bounds)
    seconds = time.perf_counter() - t0
    if not report.ok:
        failed = "; ".join(f"{c.name}: {c.detail}" for c in report.failed[:3])
        more = len(report.failed) - 3
        return Refused(
            f"fails verification against scenario {scenario.name} ({len(report.failed)} of {len(report.claims)} "
            f"claims): {failed}" + (f"; and {more} more" if more > 0 else "")
        )
    return Accepted(report, seconds)


class _Decoded(Protocol):
    @property
    def trajectory(self) -> PiecewiseBezier: ...
    @property
    def bounds(self) -> UniformBounds: ...


D = TypeVar("D", bound=_Decoded)


def receive_trajectory(
    num_segments: int,
    points_per_segment: int,
    decode: Callable[[], D],
    scenario: Scenario,
    mode: FlightMode,
    limits: PlanLimits,
) -> tuple[D | None, Accepted | Refused]:
    """A received message's fate: the size check, then ``decode`` (ParameterError: refused by name), then accept.

    ``decode`` is the transport's (trajectory_from_msg for the node's vehicle, a_max, initial set
    and frame); it is only called when the sizes pass. Returns the decoded command when accepted.
    """
    refusal = size_refusal(num_segments, points_per_segment, limits)
    if refusal is not None:
        return None, refusal
    try:
        cmd = decode()
    except ParameterError as exc:
        return None, Refused(str(exc))
    verdict = accept_trajectory(scenario, cmd.trajectory, cmd.bounds, mode, limits)
    return (cmd if isinstance(verdict, Accepted) else None), verdict
