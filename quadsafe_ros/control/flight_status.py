"""The controller's status line: the supervisor's reason, the trajectory's completion and any notes.

The controller reports in ``controller_status.detail`` what an operator needs to read at a
glance; the judgement of what to say is here, not in the node (DEVELOPERS.md).
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["status_detail", "trajectory_complete"]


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
