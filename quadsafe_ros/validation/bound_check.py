"""The live verdict on a flight: each sample's errors against the certified bounds (Corollaries 2-3, (4.48)).

A monitor (the ``monitor_node``, or anything that replays a flight) feeds every state sample
while tracking to :class:`BoundCheck` and gets a :class:`SampleVerdict`: which bounds the
sample breaks, by how much. The judgement lives here, not in the node, so that it is one
rule wherever a flight is judged and unit-tested without a graph:

- ``||e_p|| <= L_p`` and ``||e_v|| <= L_v`` (4.58)-(4.59), with an optional relative
  ``tolerance``: the uniform bounds the safe tube relies on (obstacles are inflated by L_p);
- ``||e_p|| <= norm_p L(V1(0), V2(0), t)`` (4.48) once V1(0), V2(0) are known: a sharper,
  time-varying statement. It holds for the loop the bounds were derived for; a sampled,
  delayed loop checked against the thesis's continuous-time bounds can exceed it by a few
  millimetres, so it breaks the verdict only with ``enforce_time_varying`` and otherwise is
  reported as an exceedance (with ``time_varying_slack`` absolute room).

:class:`InitialValues` finds V1(0), V2(0): the first sample at or after the tracking start,
from a short history kept for when the news that tracking started arrives after the sample.

The bounds are any object with ``L_p``, ``L_v`` and ``position_bound(x, y, t)``: the thesis's
:class:`~quadsafe_ros.bounds.uniform_bounds.UniformBounds` or a loop's bounds.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.values import Array, finite_number

__all__ = ["BoundsLike", "BoundCheck", "InitialValues", "SampleVerdict"]


class BoundsLike(Protocol):
    """What a bound check reads: the uniform bounds and the time-varying position bound."""

    @property
    def L_p(self) -> float: ...
    @property
    def L_v(self) -> float: ...
    def position_bound(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array: ...


@dataclass(frozen=True)
class SampleVerdict:
    """One sample judged: ``broken`` names each violated bound (empty: within the bounds)."""

    e_p: float
    e_v: float
    position_bound: float  # norm_p L(V1(0), V2(0), t), or L_p before V1(0), V2(0) are known
    broken: tuple[str, ...] = ()
    time_varying_exceeded: str | None = None  # the (4.48) exceedance when it is not enforced

    @property
    def ok(self) -> bool:
        return not self.broken


@dataclass
class BoundCheck:
    """Judges tracking samples against ``bounds``; counts samples, violations, exceedances and the worst ratio."""

    bounds: BoundsLike
    tolerance: float = 0.0
    time_varying_slack: float = 0.0
    enforce_time_varying: bool = False
    samples: int = 0
    violations: int = 0
    time_varying_exceedances: int = 0
    max_ratio: float = 0.0  # max over the checked samples of ||e_p|| / L_p
    hover_reached: bool = False  # check_hover: the hover has been within its bounds

    def __post_init__(self) -> None:
        self.tolerance = finite_number("violation_tolerance", self.tolerance, nonneg=True)
        self.time_varying_slack = finite_number("time_varying_slack", self.time_varying_slack, nonneg=True)

    def position_bound(self, t: float, initial: tuple[float, float] | None) -> float:
        """The position bound at trajectory time ``t``: norm_p L(V1(0), V2(0), t), or L_p without V1(0), V2(0)."""
        if initial is None:
            return float(self.bounds.L_p)
        return float(self.bounds.position_bound(initial[0], initial[1], t))

    def check(self, t: float, e_p: ArrayLike, e_v: ArrayLike, initial: tuple[float, float] | None) -> SampleVerdict:
        """Judge one tracking sample at trajectory time ``t`` with errors ``e_p``, ``e_v`` (3-vectors)."""
        b = self.bounds
        ep = float(np.linalg.norm(np.asarray(e_p, dtype=float)))
        ev = float(np.linalg.norm(np.asarray(e_v, dtype=float)))
        bound = self.position_bound(t, initial)
        self.samples += 1
        self.max_ratio = max(self.max_ratio, ep / b.L_p)
        slack = 1.0 + self.tolerance
        broken: list[str] = []
        if ep > b.L_p * slack:
            broken.append(f"||e_p|| = {ep:.4f} m > L_p = {b.L_p:.4f} m (4.58)")
        if ev > b.L_v * slack:
            broken.append(f"||e_v|| = {ev:.4f} m/s > L_v = {b.L_v:.4f} m/s (4.59)")
        exceeded = None
        if initial is not None and ep > bound * slack + self.time_varying_slack:
            text = f"||e_p|| = {ep:.4f} m > norm_p L(V1(0), V2(0), t) = {bound:.4f} m (4.48)"
            if self.enforce_time_varying:
                broken.append(text)
            else:
                exceeded = text
                self.time_varying_exceedances += 1
        if broken:
            self.violations += 1
        return SampleVerdict(ep, ev, bound, tuple(broken), exceeded)

    def check_hover(self, e_p: ArrayLike, e_v: ArrayLike) -> SampleVerdict:
        """Judge one sample of the hover at p_d(0) before tracking (ARMED): ||e_p|| <= L_p, ||e_v|| <= L_v.

        No theorem covers the hover (Theorem 4.3.1 starts at the arming instant), but the safe
        tube's first box is only L_p wide about p_d(0): once the hover has been within both bounds
        (on hardware the approach from the floor comes first), leaving them is a VIOLATION, as
        the controller's own Supervisor.on_hover judges it. Until then nothing is broken.
        """
        b = self.bounds
        ep = float(np.linalg.norm(np.asarray(e_p, dtype=float)))
        ev = float(np.linalg.norm(np.asarray(e_v, dtype=float)))
        slack = 1.0 + self.tolerance
        broken: list[str] = []
        if ep > b.L_p * slack:
            broken.append(f"hover: ||e_p|| = {ep:.4f} m > L_p = {b.L_p:.4f} m about p_d(0) (4.58)")
        if ev > b.L_v * slack:
            broken.append(f"hover: ||e_v|| = {ev:.4f} m/s > L_v = {b.L_v:.4f} m/s (4.59)")
        if not broken:
            self.hover_reached = True
        elif not self.hover_reached:
            broken = []
        if broken:
            self.violations += 1
        return SampleVerdict(ep, ev, b.L_p, tuple(broken), None)


@dataclass
class InitialValues:
    """V1(0), V2(0) of (4.48): the values of the first sample at or after the tracking start.

    Samples are recorded as they come (``record``); when the tracking start becomes known
    (``start``), the kept history answers at once, else the controller's own values (if it
    reported them at the start instant), else the next recorded sample.
    """

    history_s: float = 5.0
    value: tuple[float, float] | None = None
    _history: deque[tuple[float, float, float]] = field(default_factory=deque)
    _pending: bool = False
    _t0: float = 0.0

    def record(self, t: float, v1: float, v2: float) -> tuple[float, float] | None:
        """Keep (t, V1, V2); returns V1(0), V2(0) if this sample is the one that fixes them."""
        self._history.append((t, v1, v2))
        while self._history and self._history[0][0] < t - self.history_s:
            self._history.popleft()
        if self._pending and t >= self._t0 - 1e-6:
            self._pending = False
            self.value = (v1, v2)
            return self.value
        return None

    def start(self, t0: float, controller_values: tuple[float, float] | None = None) -> str:
        """Tracking started at ``t0``: fix V1(0), V2(0) now if possible; returns where they came from."""
        self._t0 = t0
        for t, v1, v2 in self._history:
            if t >= t0 - 1e-6:
                self.value = (v1, v2)
                return "own sample"
        if controller_values is not None:
            self.value = controller_values
            return "controller"
        self._pending = True
        return "pending"
