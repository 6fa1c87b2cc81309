"""Whether the controller acts on a VIOLATION read from ``tracking_status`` (issue 12, finding 4).

Any participant on the domain can publish ``tracking_status``; one forged VIOLATION grounded the
vehicle within 5 ms. The monitor's claim is therefore weighed against what the controller knows
itself: it computes the same errors e_p, e_v (2.17)-(2.18) at every pose and knows the bounds
L_p, L_v (4.58)-(4.59) of the trajectory it flies. :class:`ViolationClaims` accepts a claim when

- **corroborated**: the controller's own errors at a pose stamped within ``window_s`` of the
  claim's stamp reach ``corroboration_ratio`` of a bound (max(||e_p|| / L_p, ||e_v|| / L_v) >=
  ratio; below 1 to allow for the monitor's own state source: ground truth in the SIL, the same
  mocap stream on hardware, each with its latency and noise); or
- **persistent**: VIOLATION claims keep coming, with increasing stamps within ``max_claim_age_s``
  of the clock, for at
  least ``persist_s`` and ``persist_count`` messages, with no non-violation status in between
  (the real monitor publishes one per sample while the errors are within the bounds).

Anything else is ignored and counted (``counts["unconfirmed"]``).

What a hostile participant can and cannot do with ``tracking_status``: it cannot ground the
vehicle with one message or a short burst (a single forged VIOLATION is ignored unless the
vehicle really is near a bound); it cannot make the controller miss a real violation (a real
one is corroborated by the controller's own errors and acts at once; if the controller's own
estimate disagreed, the monitor's persistent stream still acts within ``persist_s``); it cannot
make the vehicle leave the tube through this topic (the worst it obtains is the failsafe, a
landing). It *can* ground the vehicle by outshouting the real monitor: a stream of forged
VIOLATIONs for ``persist_s`` while the real monitor stays silent, or interleaved faster than the
real monitor's OK samples. SROS2 permissions on ``tracking_status`` are what rule that out.
Pure: no transport, no clock of its own.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadsafe_ros.control.tracking_errors import TrackingErrors
from quadsafe_ros.errors import ParameterError

__all__ = ["ClaimParams", "ClaimVerdict", "ViolationClaims"]


@dataclass(frozen=True)
class ClaimParams:
    """How a VIOLATION claim is weighed (module docstring)."""

    window_s: float = 0.1  # s: own errors this close to the claim's stamp
    corroboration_ratio: float = 0.9  # own max(e_p / L_p, e_v / L_v) at least this
    persist_s: float = 0.3  # s of uninterrupted claims
    persist_count: int = 5  # and at least this many
    max_claim_age_s: float = 1.0  # s: a claim stamped farther from the clock counts for nothing

    def __post_init__(self) -> None:
        for name in ("window_s", "persist_s", "max_claim_age_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ParameterError(f"violation_claims.{name}", f"must be a finite number >= 0, got {v!r}")
        r = self.corroboration_ratio
        if not (isinstance(r, (int, float)) and 0.0 < r <= 1.0):
            raise ParameterError("violation_claims.corroboration_ratio", f"must be in (0, 1], got {r!r}")
        n = self.persist_count
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError("violation_claims.persist_count", f"must be an integer >= 1, got {n!r}")


@dataclass(frozen=True)
class ClaimVerdict:
    """``accepted``: act on the claim (the supervisor's on_violation); ``why`` says on what grounds."""

    accepted: bool
    why: str


@dataclass
class ViolationClaims:
    """The controller's own recent errors and the current run of VIOLATION claims."""

    params: ClaimParams = field(default_factory=ClaimParams)
    counts: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(("claims", "corroborated", "persistent", "unconfirmed"), 0)
    )
    _own: deque[tuple[float, float]] = field(default_factory=deque)  # (stamp, max ratio)
    _run_first: float | None = None
    _run_last: float | None = None
    _run_count: int = 0

    def record(self, t: float, e_p: float, e_v: float, L_p: float, L_v: float) -> None:
        """The controller's own ||e_p||, ||e_v|| at the pose stamped t, and the bounds it flies under."""
        ratio = max(e_p / L_p, e_v / L_v) if L_p > 0 and L_v > 0 else math.inf
        if not math.isfinite(ratio):
            ratio = math.inf  # a NaN error is as bad as it gets
        own = self._own
        if own and t <= own[-1][0]:
            return
        own.append((t, ratio))
        horizon = max(self.params.window_s, self.params.max_claim_age_s) * 2.0
        while own and own[0][0] < t - horizon:
            own.popleft()

    def record_errors(self, t: float, errors: TrackingErrors, bounds: Any) -> None:
        """:meth:`record` from the controller's errors (first sample) and its bounds (``L_p``, ``L_v``)."""
        ep = float(np.linalg.norm(errors.e_p[0]))
        ev = float(np.linalg.norm(errors.e_v[0]))
        self.record(t, ep, ev, float(bounds.L_p), float(bounds.L_v))

    def on_status(self, stamp: float) -> None:
        """A non-violation status from the monitor: the run of claims is interrupted."""
        self._run_first = self._run_last = None
        self._run_count = 0

    def on_claim(self, now: float, stamp: float) -> ClaimVerdict:
        """Weigh a VIOLATION stamped ``stamp`` read at the clock ``now`` (module docstring)."""
        p = self.params
        self.counts["claims"] += 1
        near = [r for t, r in self._own if abs(t - stamp) <= p.window_s]  # False for a NaN stamp
        worst = max(near, default=0.0)
        if worst >= p.corroboration_ratio:
            self.counts["corroborated"] += 1
            return ClaimVerdict(True, f"corroborated by the controller's own errors ({worst:.2f} of a bound)")
        if not (math.isfinite(stamp) and abs(stamp - now) <= p.max_claim_age_s):
            self.counts["unconfirmed"] += 1
            return ClaimVerdict(False, f"not corroborated and stamped {stamp - now:+.3f} s from the clock")
        if self._run_last is None or stamp > self._run_last:
            if self._run_first is None:
                self._run_first = stamp
            self._run_last = stamp
            self._run_count += 1
        assert self._run_first is not None and self._run_last is not None
        span = self._run_last - self._run_first
        if self._run_count >= p.persist_count and span >= p.persist_s:
            self.counts["persistent"] += 1
            return ClaimVerdict(True, f"persistent: {self._run_count} claims over {span:.3f} s")
        self.counts["unconfirmed"] += 1
        own = f"own errors at most {worst:.2f} of a bound" if near else "no own errors near its stamp"
        return ClaimVerdict(False, f"not corroborated ({own}; {self._run_count} claims over {span:.3f} s so far)")
