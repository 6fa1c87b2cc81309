"""Planning a fleet (issue 13 item 5): tubes apart by the summed margins, or a refusal naming the vehicles.

The separation check is tested on its own (against a brute-force reading of the definition),
then the planner: random pairs of starts and targets in the lab either get a fleet that passes
both the independent separation check and each vehicle's single-vehicle verifier, or a
FleetPlanningError naming the vehicle.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadsafe_ros.files import load_roster
from quadsafe_ros.files.roster import roster_from_mapping
from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.planning.fleet import FleetPlanningError, plan_fleet, reserved_obstacles
from quadsafe_ros.planning.fleet_verifier import pair_gaps, verify_fleet
from quadsafe_ros.planning.verifier import verify_plan

SHIPPED = Path(__file__).resolve().parent.parent / "quadsafe_ros" / "scenarios" / "rosters" / "lab_pair.yaml"


@pytest.fixture(scope="module")
def shipped_fleet():  # type: ignore[no-untyped-def]
    return plan_fleet(load_roster(SHIPPED))


def _brute_apart(a: Box, b: Box, need: float) -> bool:
    """Definition: a + need/2 B_inf and b + need/2 B_inf share no interior point (Box.intersects_interior);
    with need > 0 both are full boxes, also where a tube box is flat."""
    return not a.inflate(need / 2).intersects_interior(b.inflate(need / 2), tol=1e-9)


coords = st.floats(-2.0, 2.0, allow_nan=False)
sizes = st.floats(0.0, 1.0, allow_nan=False)


@st.composite
def boxes(draw: st.DrawFn) -> Box:
    c = np.array([draw(coords) for _ in range(3)])
    r = np.array([draw(sizes) for _ in range(3)])
    return Box.from_center_radius(c, r)


@settings(max_examples=200, deadline=None)
@given(st.lists(boxes(), min_size=1, max_size=4), st.lists(boxes(), min_size=1, max_size=4), st.floats(0.01, 0.5))
def test_pair_gaps_agree_with_the_definition(a: list[Box], b: list[Box], need: float) -> None:
    gaps = pair_gaps(
        np.array([x.lo for x in a]),
        np.array([x.hi for x in a]),
        np.array([x.lo for x in b]),
        np.array([x.hi for x in b]),
    )
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            if abs(gaps[i, j] - need) > 1e-6:  # away from the boundary, where rounding decides
                assert (gaps[i, j] >= need) == _brute_apart(x, y, need)


def test_shipped_pair_is_separated_and_each_plan_verifies(shipped_fleet) -> None:  # type: ignore[no-untyped-def]
    fleet = shipped_fleet
    assert fleet.names == ("cf1", "cf2")
    assert fleet.report.ok, str(fleet.report)
    (pair,) = fleet.report.gaps
    assert fleet.report.gaps[pair] >= fleet.report.needed[pair]
    need = sum(m.plan.margin for m in fleet.members) + fleet.roster.clearance
    assert fleet.report.needed[pair] == pytest.approx(need)
    a, b = fleet.members
    for m in fleet.members:
        rep = verify_plan(m.plan, m.scenario)  # the vehicle's own scenario, without the reserved boxes
        assert rep.ok, str(rep)
        assert m.plan.scenario_source == m.scenario.source and m.plan.planner["fleet"]["vehicle"] == m.name
        assert m.plan.scenario == m.scenario.to_dict()
    # every box of one tube against every box of the other, by the definition
    for x in _boxes(a.plan):
        for y in _boxes(b.plan):
            assert _brute_apart(x, y, need - 1e-9)


def _boxes(plan) -> list[Box]:  # type: ignore[no-untyped-def]
    lo, hi = plan.tube_bounds()
    return [Box(tuple(p), tuple(q)) for p, q in zip(lo, hi, strict=True)]


def test_a_tube_moved_into_the_other_fails_the_check(shipped_fleet) -> None:  # type: ignore[no-untyped-def]
    a, b = shipped_fleet.members
    gap = shipped_fleet.report.gaps[("cf1", "cf2")]
    need = shipped_fleet.report.needed[("cf1", "cf2")]
    # Push cf2's tube towards cf1's until the gap is 1 mm short of the summed margins.
    moved = dataclasses.replace(
        b.plan, tube_centers=b.plan.tube_centers - _towards(a.plan, b.plan) * (gap - need + 1e-3)
    )
    rep = verify_fleet([("cf1", a.plan), ("cf2", moved)], shipped_fleet.roster.clearance)
    assert not rep.ok and rep.failed[0].name == "separation cf1-cf2"
    assert "needed" in rep.failed[0].detail
    # and larger margins alone (the same tubes) fail too
    wide = dataclasses.replace(b.plan, margin=b.plan.margin + gap - need + 1e-3)
    assert not verify_fleet([("cf1", a.plan), ("cf2", wide)], shipped_fleet.roster.clearance).ok
    assert verify_fleet([("cf1", a.plan), ("cf2", b.plan)], shipped_fleet.roster.clearance).ok


def _towards(pa, pb) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The unit axis direction along which the closest boxes of pb are separated from pa's."""
    lo_a, hi_a = pa.tube_bounds()
    lo_b, hi_b = pb.tube_bounds()
    g = pair_gaps(lo_a, hi_a, lo_b, hi_b)
    i, j = np.unravel_index(int(np.argmin(g)), g.shape)
    axis_gaps = np.maximum(lo_a[i] - hi_b[j], lo_b[j] - hi_a[i])
    k = int(np.argmax(axis_gaps))
    d = np.zeros(3)
    d[k] = 1.0 if lo_b[j][k] >= hi_a[i][k] else -1.0
    return d


def _roster(starts: list[list[float]], targets: list[tuple[list[float], list[float]]], clearance: float = 0.0):  # type: ignore[no-untyped-def]
    return roster_from_mapping(
        {
            "scenario": "lab",
            "clearance": clearance,
            "vehicles": [
                {"name": f"cf{i + 1}", "uri": f"usb://{i}", "start": s, "target": {"lower": t[0], "upper": t[1]}}
                for i, (s, t) in enumerate(zip(starts, targets, strict=True))
            ],
        },
        "inline.yaml",
    )


def test_starts_too_close_are_refused_naming_both() -> None:
    roster = _roster(
        [[-0.6, -0.6, 1.0], [-0.6, -0.3, 1.0]],
        [([0.3, -0.85, 0.8], [0.85, -0.3, 1.4]), ([-0.85, 0.3, 0.8], [-0.3, 0.85, 1.4])],
    )
    with pytest.raises(FleetPlanningError) as info:
        plan_fleet(roster)
    assert info.value.vehicle == "cf1" and info.value.others == ("cf2",)
    msg = str(info.value)
    assert "cf2's start" in msg and "summed margins" in msg and "move the start" in msg


def test_crossing_paths_are_refused_with_what_to_relax() -> None:
    # cf1 corner to corner, cf2 across it: no static separation exists.
    roster = _roster(
        [[-0.6, -0.6, 1.0], [0.6, -0.6, 1.0]],
        [([0.3, 0.3, 0.8], [0.85, 0.85, 1.4]), ([-0.85, 0.3, 0.8], [-0.3, 0.85, 1.4])],
    )
    with pytest.raises(FleetPlanningError) as info:
        plan_fleet(roster)
    msg = str(info.value)
    assert info.value.vehicle == "cf2" and "cf1" in info.value.others
    assert "regions" in msg and "reorder" in msg


def test_reserved_obstacles_cover_earlier_tubes_and_later_starts_and_targets(shipped_fleet) -> None:  # type: ignore[no-untyped-def]
    a, b = shipped_fleet.members
    c = 0.05
    res = reserved_obstacles([("cf1", a.plan)], [("cf3", b.scenario, 0.2)], c)
    tubes = [r for r in res if r[0] == "cf1"]
    assert len(tubes) == a.plan.n_boxes
    lo, _ = a.plan.tube_bounds()
    assert np.allclose(tubes[0][2].lo, lo[0] - a.plan.margin - c)
    starts = [r for r in res if r[1] == "start"]
    assert starts[0][2].contains(b.scenario.start) and np.allclose(starts[0][2].radius, 0.25)
    (target,) = [r for r in res if r[1] == "target"]
    assert np.allclose(target[2].lo, np.asarray(b.scenario.target.lower) + 0.2 - 0.25)


sign = st.sampled_from([-1.0, 1.0])


def _mirror(p: list[float], sx: float, sy: float, swap: bool) -> list[float]:
    x, y, z = p[0] * sx, p[1] * sy, p[2]
    return [y, x, z] if swap else [x, y, z]


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.tuples(sign, sign, st.booleans()),
    st.floats(0.0, 0.5),
    st.floats(0.0, 0.5),
    st.tuples(st.floats(0.7, 1.2), st.floats(0.7, 1.2)),
    st.floats(0.0, 0.1),
)
def test_random_pairs_are_separated_or_refused(
    symmetry: tuple[float, float, bool], a: float, b: float, z: tuple[float, float], clearance: float
) -> None:
    """Two vehicles in lanes either side of the pillar, the lanes drawn closer by a and b (up to
    crossing each other's starts), in any mirror image of the room: the fleet is separated and
    every plan verified, or it is refused naming the vehicle."""
    sx, sy, swap = symmetry
    starts = [_mirror([-0.6, -0.6 + a, z[0]], sx, sy, swap), _mirror([0.6, 0.6 - b, z[1]], sx, sy, swap)]
    centres = [_mirror([0.55, -0.55 + a, 1.1], sx, sy, swap), _mirror([-0.55, 0.55 - b, 1.1], sx, sy, swap)]
    h = np.array([0.27, 0.27, 0.3])
    targets = [(list(np.asarray(c) - h), list(np.asarray(c) + h)) for c in centres]
    roster = _roster(starts, targets, clearance)
    try:
        fleet = plan_fleet(roster)
    except FleetPlanningError as exc:
        # lanes whose centres stay >= 0.9 m apart (twice the summed margins) must be planned
        assert a + b > 0.3, f"lanes {1.2 - a - b:.2f} m apart refused: {exc}"
        assert exc.vehicle in ("cf1", "cf2") and str(exc).startswith(f"fleet: {exc.vehicle}: ")
        assert set(exc.others) <= {"cf1", "cf2"} - {exc.vehicle}
        return
    assert fleet.report.ok
    need = fleet.members[0].plan.margin + fleet.members[1].plan.margin + clearance
    for x in _boxes(fleet.members[0].plan):
        for y in _boxes(fleet.members[1].plan):
            assert _brute_apart(x, y, need - 1e-9)
    for m in fleet.members:
        assert verify_plan(m.plan, m.scenario).ok
