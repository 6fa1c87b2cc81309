"""Planning a fleet: every vehicle of a roster gets a certified plan, and the tubes keep apart.

Vehicle i tracks its desired trajectory within its margin m_i = p_safe,i >= L_p,i (Corollary 3,
(4.62)): its position stays in its tube's boxes inflated by m_i, since the trajectory lies in
the boxes (3.7), (3.11). Two vehicles can therefore never meet if every box B of vehicle i and
every box B' of vehicle j satisfy

    interior(B) /\\ (B' + (m_i + m_j + c) B_inf) = empty                      (fleet separation)

(``c`` the roster's ``clearance``), the same closed-box convention as (3.2) for obstacles.
:func:`plan_fleet` plans the vehicles in roster order, each with the single-vehicle pipeline
(:func:`~quadsafe_ros.planning.pipeline.plan_mission`) on its own scenario plus *reserved*
obstacles, which that pipeline inflates by m_i as it does every obstacle (3.2):

- every box of each earlier vehicle j's tube, inflated by m_j + c: the tube B' + (m_i + m_j + c);
- each later vehicle k's start, inflated by m_k + c, and its target shrunk by m_k (3.4) then
  inflated by m_k + c: an earlier tube never takes the place a later vehicle starts from or
  ends in (else the order alone would make the later one unplannable).

Each plan is then re-labelled with the vehicle's own scenario (the reserved boxes are not part
of the room) and must still pass the single-vehicle verifier against it: extra obstacles only
shrink the free space, so every claim of (3.7) and thesis 3.2 holds for the room too. The
fleet's separation itself is re-checked independently by
:func:`~quadsafe_ros.planning.fleet_verifier.verify_fleet`, and a fleet failing either check is
never returned.

The separation is **static** (time-independent): each vehicle's whole tube is kept clear of
every other's for the whole mission, so it holds whatever the timing (a vehicle late to arm,
hovering at its start or resting in its target while the others fly), at the price of
room: crossing paths are refused even if the vehicles would pass at different times. It
covers each vehicle while it is in its tube (holding its start, tracking, holding the final
point); a failsafe descent or an abort's landing leaves the tube and is not covered.

The margin is the certified L_p of each vehicle (as the planner node plans); the gains are
tuned once per distinct vehicle/limits/initial set (4.63), or taken from ``gains``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.files.plan_file import Plan
from quadsafe_ros.files.roster import Roster
from quadsafe_ros.files.scenario import Scenario
from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.planning.fleet_verifier import FleetReport, verify_fleet
from quadsafe_ros.planning.verifier import POSITION_TOL

if TYPE_CHECKING:
    from quadsafe_ros.bounds.uniform_bounds import UniformBounds
    from quadsafe_ros.files.gains_file import GainsFile

__all__ = ["FleetMember", "FleetPlan", "FleetPlanningError", "plan_fleet", "reserved_obstacles"]


class FleetPlanningError(QuadsafeError):
    """No fleet plan: names the vehicle that could not be planned, the vehicles in its way and what to relax."""

    def __init__(self, vehicle: str, others: Sequence[str], problem: str) -> None:
        self.vehicle = vehicle
        self.others = tuple(others)
        super().__init__(f"fleet: {vehicle}: {problem}")


@dataclass(frozen=True)
class FleetMember:
    """One planned vehicle: its name, its own scenario and its verified plan (embedding that scenario)."""

    name: str
    scenario: Scenario
    plan: Plan


@dataclass(frozen=True)
class FleetPlan:
    """The plans of a roster's vehicles, in roster order, pairwise separated (:func:`verify_fleet`)."""

    roster: Roster
    members: tuple[FleetMember, ...]
    report: FleetReport
    planning_s: float

    def member(self, name: str) -> FleetMember:
        for m in self.members:
            if m.name == name:
                return m
        raise QuadsafeError(f"fleet: no vehicle named {name!r} (the fleet has {', '.join(self.names)})")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.members)


def _tube_boxes(plan: Plan) -> list[Box]:
    lo, hi = plan.tube_bounds()
    return [Box(tuple(a), tuple(b)) for a, b in zip(lo, hi, strict=True)]  # type: ignore[arg-type]


def reserved_obstacles(
    earlier: Sequence[tuple[str, Plan]],
    later: Sequence[tuple[str, Scenario, float]],
    clearance: float,
) -> list[tuple[str, str, Box]]:
    """The boxes vehicle i must treat as obstacles (module docstring): (vehicle, what, box) each.

    ``earlier``: (name, plan) of the vehicles planned before; ``later``: (name, scenario, margin)
    of those planned after. The single-vehicle planner adds m_i when it inflates them (3.2).
    """
    out: list[tuple[str, str, Box]] = []
    for name, plan in earlier:
        grow = plan.margin + clearance
        out += [(name, f"tube box {k}", b.inflate(grow)) for k, b in enumerate(_tube_boxes(plan))]
    for name, sc, m in later:
        grow = m + clearance
        out.append((name, "start", Box(sc.start, sc.start).inflate(grow)))
        shrunk = sc.target.shrink(m)
        if shrunk is not None:
            out.append((name, "target", shrunk.inflate(grow)))
    return out


def _margins(roster: Roster, gains: GainsFile | UniformBounds | None) -> tuple[list[Any], list[float]]:
    """Per vehicle: what plan_mission is given (a tune result, the gains or the bounds) and its margin L_p."""
    from quadsafe_ros.planning.pipeline import bounds_for

    sources: list[Any] = []
    margins: list[float] = []
    tuned: dict[str, Any] = {}
    for v in roster.vehicles:
        sc = v.scenario
        if gains is None:
            from quadsafe_ros.bounds.autotune import autotune

            key = repr((sc.vehicle, sc.limits, sc.initial_set, sc.tuning))
            if key not in tuned:
                tuned[key] = autotune(sc.vehicle, sc.limits, sc.initial_set, sc.tuning)
            src: Any = tuned[key]
        else:
            src = gains
        bounds = bounds_for(sc, src)[0]  # also checks that the gains fit this vehicle's scenario
        sources.append(src)
        margins.append(float(bounds.L_p))
    return sources, margins


def _check_start_clear(name: str, sc: Scenario, margin: float, reserved: list[tuple[str, str, Box]]) -> None:
    p = sc.start_arr
    for owner, what, box in reserved:
        grown = box.inflate(margin)
        if bool(np.all((p > grown.lo) & (p < grown.hi))):
            raise FleetPlanningError(
                name,
                [owner],
                f"its start {np.round(p, 4).tolist()} is within the summed margins ({margin:.4g} m + {owner}'s, "
                f"+ clearance) of {owner}'s {what}: move the start, or give the vehicles regions: that keep them apart",
            )


def plan_fleet(
    roster: Roster,
    gains: GainsFile | UniformBounds | None = None,
    **options: Any,
) -> FleetPlan:
    """Plan every vehicle of ``roster`` with tubes separated by the summed margins (module docstring).

    ``gains`` (one GainsFile or UniformBounds for every vehicle) or None (tuned, 4.63);
    ``options`` go to :func:`~quadsafe_ros.planning.pipeline.plan_mission`. Raises
    :class:`FleetPlanningError` naming the vehicle, the vehicles in its way and what to relax,
    or the pipeline's own errors (a bad scenario) prefixed by the vehicle's scenario reference.
    """
    from quadsafe_ros.planning.pipeline import plan_mission
    from quadsafe_ros.planning.safe_tube import NoPathFound
    from quadsafe_ros.planning.verifier import verify_plan

    t0 = time.perf_counter()
    sources, margins = _margins(roster, gains)
    vehicles = roster.vehicles
    c = roster.clearance
    done: list[tuple[str, Plan]] = []
    members: list[FleetMember] = []
    for i, v in enumerate(vehicles):
        later = [(w.name, w.scenario, margins[k]) for k, w in enumerate(vehicles) if k > i]
        reserved = reserved_obstacles(done, later, c)
        _check_start_clear(v.name, v.scenario, margins[i], reserved)
        sc = v.scenario
        augmented = dataclasses.replace(sc, obstacles=sc.obstacles + tuple(b for _, _, b in reserved))
        others = sorted({owner for owner, _, _ in reserved})
        try:
            plan = plan_mission(augmented, sources[i], **options)
        except NoPathFound as exc:
            raise FleetPlanningError(
                v.name,
                others,
                f"no safe tube once {', '.join(others)} are kept clear by the summed margins "
                f"(m = {margins[i]:.4g} m + theirs + clearance {c:g} m) [{exc}]; relax: give the vehicles "
                "regions: (separate parts of the room), move starts or targets apart, lower the clearance, "
                "or reorder the roster",
            ) from None
        plan = dataclasses.replace(
            plan,
            scenario_source=sc.source,
            scenario=sc.to_dict(),
            scenario_sha256=None,
            planner={
                **plan.planner,
                "fleet": {
                    "roster": roster.source,
                    "vehicle": v.name,
                    "order": i,
                    "clearance": c,
                    "reserved_boxes": len(reserved),
                    "kept_clear_of": others,
                },
            },
        )
        report = verify_plan(plan, sc)
        if not report.ok:  # cannot happen unless the pipeline is broken: never hand out such a plan
            failed = "; ".join(str(cl) for cl in report.failed[:3])
            raise FleetPlanningError(v.name, [], f"its plan fails the single-vehicle verifier: {failed}")
        done.append((v.name, plan))
        members.append(FleetMember(name=v.name, scenario=sc, plan=plan))
    fleet_report = verify_fleet([(m.name, m.plan) for m in members], c)
    if not fleet_report.ok:  # the planner's obstacles did not keep them apart: never hand out such a fleet
        a, b = next(pair for pair, gap in fleet_report.gaps.items() if gap < fleet_report.needed[pair] - POSITION_TOL)
        raise FleetPlanningError(b, [a], f"the fleet fails the independent separation check: {fleet_report}")
    return FleetPlan(roster=roster, members=tuple(members), report=fleet_report, planning_s=time.perf_counter() - t0)
