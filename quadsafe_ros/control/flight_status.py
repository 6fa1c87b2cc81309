"""The controller's status line: the supervisor's reason, the trajectory's completion and any notes.

The controller reports in ``controller_status.detail`` what an operator needs to read at a
glance; the judgement of what to say is here, not in the node (DEVELOPERS.md).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

__all__ = ["LogThrottle", "input_notes", "status_detail", "trajectory_complete"]


def trajectory_complete(trajectory_time: float | None, duration: float) -> bool:
    """True once trajectory time has reached the end T: the controller then holds p_d(T)."""
    return trajectory_time is not None and trajectory_time >= duration


def status_detail(reason: str, trajectory_time: float | None, duration: float | None, notes: Sequence[str] = ()) -> str:
    """The status detail: "trajectory complete ..." once it is, else the supervisor's ``reason``; then ``notes``.

    ``notes`` are short facts of the node's inputs (a refused trajectory, dropped samples,
    ignored claims), joined with " | " so that the mode's reason stays first.
    """
    if duration is not None and trajectory_complete(trajectory_time, duration):
        text = f"trajectory complete (T = {duration:.3f} s): holding the final point"
    else:
        text = reason
    extra = [n for n in notes if n]
    return " | ".join([text, *extra])


def input_notes(refusal: str, dropped: int, ignored: int) -> tuple[str, ...]:
    """The status notes about a node's inputs: the last refused trajectory, dropped samples, ignored claims."""
    return (
        f"refused a trajectory: {refusal}"[:300] if refusal else "",
        f"dropped {dropped} implausible poses" if dropped else "",
        f"ignored {ignored} unconfirmed VIOLATIONs" if ignored else "",
    )


@dataclass
class LogThrottle:
    """At most ``per_second`` log lines a second about dropped inputs: a flood must not flood the log."""

    per_second: int = 5
    _times: list[float] = field(default_factory=list)

    def due(self, now: float | None = None) -> bool:
        """Whether a line may be logged now (wall clock, time.monotonic, unless ``now`` is given)."""
        t = time.monotonic() if now is None else now
        self._times = [x for x in self._times if t - x < 1.0]
        if len(self._times) < self.per_second:
            self._times.append(t)
            return True
        return False
