"""Which bound covers the scenario's loop, side by side with the thesis's (``docs/loop_bounds.md`` sections 10-11).

:func:`margin_for_loop` is the rule the planner and the CLIs share: the tightest of the loop's
*proven* bounds L_p' that admits the loop (the linear comparison, L25-L33; the lifted bound of section
11, L34-L42, where its remainder L38 is closed, a hover (L58-L66): elsewhere ``LiftedLoopBounds.proven`` is
False and it is shown beside the others, never taken); the thesis's ideal-loop L_p where the scenario declares the ideal
loop (or none); and, where no proven bound admits the loop, the ideal L_p with a statement that no
proven bound covers the loop as flown. :class:`LoopMargin` says which, and :meth:`LoopMargin.line` is
the console line of ``quadsafe tune``, ``plan`` and ``certify``.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadsafe_ros.bounds.loop_bounds import LoopNotAdmissible, loop_bounds
from quadsafe_ros.bounds.loop_lifted_bounds import LiftedLoopBounds
from quadsafe_ros.bounds.loop_linear_fixed import LinearLoopBounds
from quadsafe_ros.bounds.loop_measurements import MotionLimits
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.errors import ParameterError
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
    loop_bounds: LinearLoopBounds | LiftedLoopBounds | None
    reason: str = ""
    lifted: LiftedLoopBounds | None = None
    """The lifted bound (section 11) where it could be computed: shown beside the margin; the margin only if proven."""

    def line(self) -> str:
        """One console line: L_p' beside the thesis's L_p, and the bound the margin is."""
        return "bounds     " + self.text()

    def text(self) -> str:
        """:meth:`line` without its column label."""
        ideal = f"ideal-loop L_p = {self.ideal_L_p:.4f} m (Theorem 4.3.1)"
        lifted = ""
        if self.lifted is not None and self.lifted is not self.loop_bounds:
            lf = self.lifted
            lifted = (
                f"; lifted L_p' = {lf.L_p:.4f} m (section 11"
                + ("" if lf.proven else ": linearised loop, remainder not closed, not a proof")
                + ")"
            )
        if self.which == IDEAL:
            return f"{ideal}; the scenario declares the ideal loop: margin = L_p"
        if self.which == LOOP:
            lb = self.loop_bounds
            assert lb is not None
            where = "lifted loop, section 11" if lb.structure == "lifted" else "linear comparison, section 10"
            return (
                f"loop L_p' = {lb.L_p:.4f} m, L_v' = {lb.L_v:.4f} m/s, L_f' = {lb.L_f:.4g} N "
                f"({where} of docs/loop_bounds.md) beside the {ideal}: margin = L_p'{lifted}"
            )
        return (
            f"{ideal}; the loop as flown is NOT covered by a proven bound ({self.reason}): "
            f"margin = the ideal L_p, which holds for the ideal loop only{lifted}"
        )


def margin_for_loop(bounds: UniformBounds, loop: LoopParams | None, motion: MotionLimits) -> LoopMargin:
    """The margin rule (module docstring) for the gains of ``bounds``, the scenario's ``loop`` and ``motion``."""
    if loop is None or loop == LoopParams.ideal():
        return LoopMargin(bounds.L_p, IDEAL, bounds.L_p, None)
    lifted: LiftedLoopBounds | None = None
    try:
        lf = loop_bounds(bounds, loop, motion=motion, structure="lifted", explain=False)
        assert isinstance(lf, LiftedLoopBounds)
        lifted = lf
    except ParameterError:  # not a loop the lifted model describes (offboard, rates), or unstable
        lifted = None
    proven: list[LinearLoopBounds | LiftedLoopBounds] = [lifted] if lifted is not None and lifted.proven else []
    reason = ""
    try:
        lb = loop_bounds(bounds, loop, motion=motion, structure="linear", explain=False)
        assert isinstance(lb, LinearLoopBounds)
        proven.append(lb)
    except LoopNotAdmissible as exc:
        reason = exc.reason or str(exc)
    if not proven:
        return LoopMargin(bounds.L_p, NOT_COVERED, bounds.L_p, None, reason, lifted)
    best = min(proven, key=lambda b: b.L_p)
    return LoopMargin(best.L_p, LOOP, bounds.L_p, best, "", lifted)
