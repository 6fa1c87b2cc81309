"""Which bound covers the scenario's loop, side by side with the thesis's (``docs/loop_bounds.md`` section 10).

:func:`margin_for_loop` is the rule the planner and the CLIs share: the loop's proven bound L_p'
(the linear comparison, L25-L33) where the loop is admissible; the thesis's ideal-loop L_p where the
scenario declares the ideal loop (or none); and, where the loop is not admissible, the ideal L_p with
a statement that no proven bound covers the loop as flown. :class:`LoopMargin` says which, and
:meth:`LoopMargin.line` is the console line of ``quadsafe tune``, ``plan`` and ``certify``.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadsafe_ros.bounds.loop_bounds import LoopNotAdmissible, loop_bounds
from quadsafe_ros.bounds.loop_linear_fixed import LinearLoopBounds
from quadsafe_ros.bounds.loop_measurements import MotionLimits
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.parameters import LoopParams

__all__ = ["LoopMargin", "margin_for_loop", "IDEAL", "LOOP", "NOT_COVERED"]

IDEAL = "ideal"
"""The scenario declares the thesis's loop (or no loop): the ideal bound L_p of (4.58) is the proven one."""
LOOP = "loop"
"""The loop is admissible: its bound L_p' (L26) is the proven one."""
NOT_COVERED = "not covered"
"""The loop is not admissible: the ideal L_p is used, and no proven bound covers the loop as flown."""


@dataclass(frozen=True)
class LoopMargin:
    """The margin to inflate obstacles by, which bound it is (IDEAL, LOOP, NOT_COVERED), and the two bounds."""

    margin: float
    which: str
    ideal_L_p: float
    loop_bounds: LinearLoopBounds | None
    reason: str = ""

    def line(self) -> str:
        """One console line: L_p' beside the thesis's L_p, and the bound the margin is."""
        return "bounds     " + self.text()

    def text(self) -> str:
        """:meth:`line` without its column label."""
        ideal = f"ideal-loop L_p = {self.ideal_L_p:.4f} m (Theorem 4.3.1)"
        if self.which == IDEAL:
            return f"{ideal}; the scenario declares the ideal loop: margin = L_p"
        if self.which == LOOP:
            lb = self.loop_bounds
            assert lb is not None
            return (
                f"loop L_p' = {lb.L_p:.4f} m, L_v' = {lb.L_v:.4f} m/s, L_f' = {lb.L_f:.4g} N "
                f"(linear comparison, docs/loop_bounds.md section 10) beside the {ideal}: margin = L_p'"
            )
        return (
            f"{ideal}; the loop as flown is NOT covered by a proven bound ({self.reason}): "
            "margin = the ideal L_p, which holds for the ideal loop only"
        )


def margin_for_loop(bounds: UniformBounds, loop: LoopParams | None, motion: MotionLimits) -> LoopMargin:
    """The margin rule (module docstring) for the gains of ``bounds``, the scenario's ``loop`` and ``motion``."""
    if loop is None or loop == LoopParams.ideal():
        return LoopMargin(bounds.L_p, IDEAL, bounds.L_p, None)
    try:
        lb = loop_bounds(bounds, loop, motion=motion, structure="linear", explain=False)
    except LoopNotAdmissible as exc:
        return LoopMargin(bounds.L_p, NOT_COVERED, bounds.L_p, None, exc.reason or str(exc))
    assert isinstance(lb, LinearLoopBounds)
    return LoopMargin(lb.L_p, LOOP, bounds.L_p, lb)
