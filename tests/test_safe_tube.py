"""Safe tube (thesis 3.1.2, Algorithm 1): every returned tube meets (3.7) exactly, reproducibly.

The figures (box counts, times against the seed) are printed by ``benchmarks/bench_tube.py``.
"""

from __future__ import annotations

import math
import pickle
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from quadsafe_ros.files.scenario import Scenario, ScenarioError, check_margin, load_scenario, scenario_from_mapping
from quadsafe_ros.parameters import PlannerParams
from quadsafe_ros.planning.safe_tube import (
    NoPathFound,
    SafeTube,
    _box_samples,
    _free_samples,
    _shortest_tube,
    closest_point,
    safe_radius,
    safe_tube,
    tube_invariants,
)

SEED_LP = 0.2589  # the seed's uniform bound L_p (thesis 5.1.2)
GOOD_LP = 0.212  # what a global optimiser reaches over the same gain box (seed-facts.md)


def _same(a: SafeTube, b: SafeTube) -> bool:
    return (
        np.array_equal(a.waypoints, b.waypoints)
        and np.array_equal(a.radii, b.radii)
        and a.vertices_explored == b.vertices_explored
    )


# ------------------------------------------------------------------------------- random fields

coord = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)
point = st.tuples(coord, coord, coord)


half = st.one_of(st.just(0.0), st.floats(min_value=0.0, max_value=0.3))  # zero-width walls and poles too


@st.composite
def fields(draw: Any) -> tuple[Scenario, float, PlannerParams, str]:
    """A random domain, obstacle field (some zero-width), start, target and margin."""
    size = np.array(draw(st.tuples(*[st.floats(min_value=1.0, max_value=6.0)] * 3)))
    lo = np.array(draw(st.tuples(*[st.floats(min_value=-5.0, max_value=5.0)] * 3)))

    def box(centre: tuple[float, ...], radius: tuple[float, ...]) -> dict[str, list[float]]:
        c, r = np.array(centre), np.array(radius)
        a = lo + size * np.clip(c - r, 0.0, 1.0)
        b = lo + size * np.clip(c + r, 0.0, 1.0)
        return {"lower": a.tolist(), "upper": b.tolist()}

    n_obs = draw(st.integers(min_value=0, max_value=8))
    obstacles = [box(draw(point), draw(st.tuples(half, half, half))) for _ in range(n_obs)]
    target_half = st.floats(min_value=0.08, max_value=0.2)
    target = box(draw(point), draw(st.tuples(target_half, target_half, target_half)))
    start = (lo + size * np.array(draw(point))).tolist()
    data = {
        "domain": {"lower": lo.tolist(), "upper": (lo + size).tolist()},
        "start": start,
        "target": target,
        "obstacles": obstacles,
    }
    try:
        scenario = scenario_from_mapping(data, "random-field")
    except ScenarioError:
        assume(False)  # the start fell inside an obstacle
    margin = draw(st.sampled_from([0.0, 0.01, 0.03])) * float(size.min())
    try:
        check_margin(scenario, margin)
    except ScenarioError:
        assume(False)
    config = PlannerParams(
        alpha=draw(st.sampled_from([0.5, 0.9, 0.99])),
        max_vertices=draw(st.sampled_from([2, 100, 300, 300])),
        c_sample=draw(st.sampled_from([0.5, 0.9, 1.0])),
        seed=draw(st.integers(min_value=0, max_value=2**32 - 1)),
    )
    region = draw(st.sampled_from(["slab", "cube"]))
    return scenario, margin, config, region


def _algorithm_1(scenario: Scenario, margin: float, cfg: PlannerParams, region: str) -> SafeTube | int:
    """Algorithm 1 as printed, one sample at a time, from the same sample stream as safe_tube;
    returns the tube over its tree, or the vertex count when the target is not reached."""
    dom, tgt = scenario.domain.shrink(margin), scenario.target.shrink(margin)
    assert dom is not None and tgt is not None
    olo, ohi = scenario.obstacle_bounds()
    olo, ohi = olo - margin, ohi + margin
    keep = np.all((olo < dom.hi) & (ohi > dom.lo), axis=1)
    olo, ohi = olo[keep], ohi[keep]
    rng = np.random.default_rng(cfg.seed)
    uniform, goal = _free_samples(rng, dom.lo, dom.hi, olo, ohi), _box_samples(rng, tgt.lo, tgt.hi)
    x = [scenario.start_arr]
    r = [safe_radius(x[0], dom.lo, dom.hi, olo, ohi, cfg.alpha, region)]  # type: ignore[arg-type]
    i = 1
    while not bool(tgt.contains(x[-1])) and i < cfg.max_vertices:
        xs = next(uniform) if i <= math.floor(cfg.c_sample * cfg.max_vertices) else next(goal)
        d, near = np.inf, -1
        for j in range(len(x)):  # lines 8-14, one vertex at a time
            dj = float(np.max(np.abs(xs - closest_point(xs, x[j] - r[j], x[j] + r[j]))))
            if dj < d:
                d, near = dj, j
        x.append(closest_point(xs, x[near] - r[near], x[near] + r[near]))
        r.append(safe_radius(x[-1], dom.lo, dom.hi, olo, ohi, cfg.alpha, region))  # type: ignore[arg-type]
        i += 1
    if not bool(tgt.contains(x[-1])):
        return i
    V, R = np.array(x), np.array(r)
    p, q = _shortest_tube(V, R, V - R, V + R, tgt.lo, tgt.hi, float(np.linalg.norm(dom.hi - dom.lo)), 0.0)
    return SafeTube(p, q, margin, i, 0.0)


@pytest.mark.parametrize(
    ("name", "margin", "region", "seed"),
    [
        ("seed_5m", SEED_LP, "slab", 0),
        ("seed_5m", GOOD_LP, "slab", 1),
        ("seed_5m", GOOD_LP, "cube", 0),
        ("lab", SEED_LP, "slab", 2),
    ],
)
def test_speculative_passes_reproduce_algorithm_1_exactly(name, margin, region, seed):
    """safe_tube batches the RRT for speed; the tree, and so the tube, are those of Algorithm 1."""
    scenario = load_scenario(name)
    _check_against_algorithm_1(scenario, margin, replace(scenario.planner, seed=seed), region)


def _check_against_algorithm_1(scenario: Scenario, margin: float, cfg: PlannerParams, region: str) -> None:
    expected = _algorithm_1(scenario, margin, cfg, region)
    if isinstance(expected, int):
        with pytest.raises(NoPathFound) as info:
            safe_tube(scenario, margin, cfg, region=region)  # type: ignore[arg-type]
        assert info.value.vertices_explored == expected
    else:
        assert _same(safe_tube(scenario, margin, cfg, region=region), expected)  # type: ignore[arg-type]


@given(fields())
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
def test_every_tube_meets_3_7_and_is_reproducible(field):
    scenario, margin, config, region = field
    try:
        tube = safe_tube(scenario, margin, config, region=region)
    except NoPathFound as exc:
        event("no path")
        # A failure is honest: the budget is used up and the closest approach is real.
        assert exc.vertices_explored == config.max_vertices
        target = scenario.target.shrink(margin)
        assert target is not None
        assert exc.closest_distance > 0
        assert exc.closest_distance == pytest.approx(float(target.distance_inf(exc.closest_vertex)))
        domain = scenario.domain.shrink(margin)
        assert domain is not None and bool(domain.contains(exc.closest_vertex))
        return
    event("tube")
    event(f"{tube.n_boxes - 1} segments" if tube.n_boxes < 4 else "4+ segments")
    assert tube_invariants(tube, scenario) == []
    assert tube.margin == margin and 1 <= tube.vertices_explored <= config.max_vertices
    assert tube.waypoints.shape == tube.radii.shape == (tube.n_boxes, 3) and tube.n_boxes >= 2
    assert _same(tube, safe_tube(scenario, margin, config, region=region))


@given(fields())
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
def test_speculative_passes_reproduce_algorithm_1_on_random_fields(field):
    scenario, margin, config, region = field
    _check_against_algorithm_1(scenario, margin, replace(config, max_vertices=min(config.max_vertices, 80)), region)


@given(
    y=point,
    obstacles=st.lists(st.tuples(point, point), max_size=6),
    alpha=st.floats(min_value=0.0, max_value=0.999),
)
@settings(max_examples=300, deadline=None)
def test_safe_box_is_centred_inside_the_domain_and_off_every_obstacle(y, obstacles, alpha):
    """R(y) of Algorithm 1 is y +- r, inside X~_o, meets no obstacle interior; cube <= slab."""
    yv = np.array(y)
    olo = np.array([np.minimum(a, b) for a, b in obstacles]).reshape(-1, 3)
    ohi = np.array([np.maximum(a, b) for a, b in obstacles]).reshape(-1, 3)
    assume(not np.any(np.all((yv > olo) & (yv < ohi), axis=1)))  # y is not inside an obstacle
    dlo, dhi = np.zeros(3), np.ones(3)
    slab = safe_radius(yv, dlo, dhi, olo, ohi, alpha, "slab")
    cube = safe_radius(yv, dlo, dhi, olo, ohi, alpha, "cube")
    for r in (slab, cube):
        lo, hi = yv - r, yv + r
        assert np.all(r >= 0) and np.all(lo >= dlo) and np.all(hi <= dhi)
        meets = np.all((lo < ohi) & (hi > olo) & (olo < ohi), axis=1)
        assert not meets.any()
    assert np.all(cube <= slab)
    # The cube is the inf-norm reading of S: min(r_H, alpha min_i d_i), up to rounding down.
    r_h = np.minimum(yv - dlo, dhi - yv)
    d = closest_point(yv, olo, ohi) - yv if olo.size else np.zeros((0, 3))
    literal = np.minimum(r_h, alpha * np.abs(d).max(axis=1).min()) if olo.size else r_h
    np.testing.assert_allclose(cube, literal, rtol=1e-12, atol=1e-300)


@given(
    y=point,
    obstacles=st.lists(st.tuples(point, point), min_size=1, max_size=4),
    scale=st.floats(min_value=-6, max_value=6),
    offset=st.floats(min_value=-1e4, max_value=1e4),
)
@settings(max_examples=300, deadline=None)
def test_safe_box_is_exact_at_any_scale(y, obstacles, scale, offset):
    """p - r and p + r obey the domain and every obstacle face in floating point, not just in exact
    arithmetic (naive radii break this for about 7% of random mixed-magnitude boxes)."""
    s = 10.0**scale
    yv = offset + s * np.array(y)
    olo = offset + s * np.array([np.minimum(a, b) for a, b in obstacles])
    ohi = offset + s * np.array([np.maximum(a, b) for a, b in obstacles])
    dlo, dhi = offset + np.zeros(3), offset + s * np.ones(3)
    assume(np.all((yv >= dlo) & (yv <= dhi)) and not np.any(np.all((yv > olo) & (yv < ohi), axis=1)))
    for region in ("slab", "cube"):
        r = safe_radius(yv, dlo, dhi, olo, ohi, 0.9, region)  # type: ignore[arg-type]
        lo, hi = yv - r, yv + r
        assert np.all(lo >= dlo) and np.all(hi <= dhi)
        assert not np.any(np.all((lo < ohi) & (hi > olo) & (olo < ohi), axis=1))


def test_radii_are_rounded_down_where_rounding_would_leave_the_domain():
    dlo, dhi, y = -0.01946653723366363, 4415.98993056852, 1562.6095001009135
    naive = min(y - dlo, dhi - y)
    assert y - naive < dlo or y + naive > dhi  # the float trap this guards against
    r = safe_radius([y] * 3, [dlo] * 3, [dhi] * 3, np.zeros((0, 3)), np.zeros((0, 3)), 0.9)
    assert np.all(y - r >= dlo) and np.all(y + r <= dhi)
    assert np.all(naive - r <= 4 * np.spacing(naive))  # only by an ulp or so


def test_safe_box_needs_a_free_point():
    with pytest.raises(ValueError, match="inside an obstacle"):
        safe_radius([0.5, 0.5, 0.5], np.zeros(3), np.ones(3), [[0.4, 0.4, 0.4]], [[0.6, 0.6, 0.6]], 0.9)
    with pytest.raises(ValueError, match="point of the domain"):
        safe_radius([1.5, 0.5, 0.5], np.zeros(3), np.ones(3), np.zeros((0, 3)), np.zeros((0, 3)), 0.9)
    # On an obstacle's face the box is flat across that face, and still off the interior.
    r = safe_radius([0.4, 0.5, 0.5], np.zeros(3), np.ones(3), [[0.4, 0.4, 0.4]], [[0.6, 0.6, 0.6]], 0.9)
    assert r[0] == 0.0 and r[1] > 0 and r[2] > 0


@given(x=st.tuples(*[st.floats(-10, 10)] * 3), a=point, b=point)
@settings(max_examples=200, deadline=None)
def test_closest_point_is_3_8(x, a, b):
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    xv = np.array(x)
    c, r = 0.5 * (lo + hi), 0.5 * (hi - lo)
    expected = np.where((xv >= lo) & (xv <= hi), xv, c + r * np.sign(xv - c))
    np.testing.assert_allclose(closest_point(xv, lo, hi), expected, rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------- shipped scenarios


@pytest.mark.parametrize("name", ["seed_5m", "lab"])
@pytest.mark.parametrize("margin", [SEED_LP, GOOD_LP])
def test_shipped_scenarios_give_a_tube(name, margin, capsys):
    scenario = load_scenario(name)
    tube = safe_tube(scenario, margin)
    assert tube_invariants(tube, scenario) == []
    assert _same(tube, safe_tube(scenario, margin))
    with capsys.disabled():
        print(
            f"\n{name} margin {margin}: {tube.n_boxes} boxes, {tube.vertices_explored} vertices, "
            f"{tube.wall_time_s * 1e3:.1f} ms"
        )


def test_seed_scenario_across_seeds():
    """Tubes for several seeds all meet (3.7); different seeds explore differently."""
    scenario = load_scenario("seed_5m")
    tubes = []
    for seed in range(6):
        try:
            tubes.append(safe_tube(scenario, SEED_LP, replace(scenario.planner, seed=seed)))
        except NoPathFound:
            continue
    assert len(tubes) >= 4
    assert all(tube_invariants(t, scenario) == [] for t in tubes)
    assert len({t.waypoints.tobytes() for t in tubes}) == len(tubes)


def _length(t: SafeTube) -> float:
    return float(np.linalg.norm(np.diff(t.waypoints, axis=0), axis=1).sum())


def test_box_cost_trades_path_length_for_fewer_boxes():
    """Same tree, two shortest paths: by length (box_cost 0) and by box count (box_cost huge)."""
    scenario = load_scenario("seed_5m")
    for seed in range(4):
        cfg = replace(scenario.planner, seed=seed)
        try:
            short = safe_tube(scenario, GOOD_LP, cfg)
        except NoPathFound:
            continue
        few = safe_tube(scenario, GOOD_LP, cfg, box_cost=1e6)
        assert tube_invariants(few, scenario) == []
        assert few.vertices_explored == short.vertices_explored
        assert few.n_boxes <= short.n_boxes
        assert _length(short) <= _length(few) + 1e-6
    with pytest.raises(ValueError, match="box_cost"):
        safe_tube(scenario, GOOD_LP, box_cost=-1.0)


def test_last_box_is_the_last_safe_box_cut_to_the_target():
    scenario = load_scenario("lab")
    tube = safe_tube(scenario, SEED_LP)
    target = scenario.target.shrink(SEED_LP)
    assert target is not None
    last, before = tube.boxes[-1], tube.boxes[-2]
    assert target.contains_box(last) and before.contains_box(last)
    # As large as the intersection allows (up to the rounding of p +- r).
    np.testing.assert_allclose(last.lo, np.maximum(before.lo, target.lo), atol=1e-12)
    np.testing.assert_allclose(last.hi, np.minimum(before.hi, target.hi), atol=1e-12)


def test_start_in_the_target_gives_one_segment():
    data = load_scenario("lab").to_dict()
    data["start"] = [0.5, 0.5, 1.2]
    scenario = scenario_from_mapping(data, "lab-at-goal")
    tube = safe_tube(scenario, 0.1)
    assert tube.n_boxes == 2 and tube.vertices_explored == 1
    assert tube_invariants(tube, scenario) == []


# ------------------------------------------------------------------------------- failures


def _walled(margin: float = 0.1) -> Scenario:
    """A full-height wall x in [2, 3] separates the start (x = 1) from the target (x >= 4)."""
    return scenario_from_mapping(
        {
            "domain": {"lower": [0, 0, 0], "upper": [6, 4, 3]},
            "start": [1, 2, 1.5],
            "target": {"lower": [4, 1, 1], "upper": [6, 3, 2]},
            "obstacles": [{"lower": [2, -1, -1], "upper": [3, 5, 4]}],
            "planner": {"max_vertices": 300},
        },
        "walled.yaml",
    )


def test_walled_off_target_raises_no_path_found_with_the_closest_approach():
    scenario = _walled()
    with pytest.raises(NoPathFound) as info:
        safe_tube(scenario, 0.1)
    exc = info.value
    assert exc.vertices_explored == 300
    # Every vertex stays left of the inflated wall (x <= 1.9); the shrunk target starts at x = 4.1.
    assert exc.closest_vertex[0] <= 1.9
    assert exc.closest_distance >= 4.1 - 1.9
    assert exc.closest_distance == pytest.approx(4.1 - exc.closest_vertex[0])
    message = str(exc)
    assert message.startswith("walled.yaml: no safe tube")
    assert f"closest approach {exc.closest_distance:.4g} m" in message and "300 vertices" in message
    again = pickle.loads(pickle.dumps(exc))
    assert str(again) == message


def test_target_inside_an_obstacle_is_unreachable():
    data = _walled().to_dict()
    data["obstacles"] = [{"lower": [3.5, 0.5, 0.5], "upper": [6, 3.5, 2.5]}]
    data["planner"]["max_vertices"] = 100
    scenario = scenario_from_mapping(data, "buried.yaml")
    with pytest.raises(NoPathFound) as info:
        safe_tube(scenario, 0.05)
    assert info.value.closest_distance > 0


def test_a_margin_that_does_not_fit_is_a_scenario_error():
    with pytest.raises(ScenarioError, match=r"target: empty once shrunk by the margin 0.6 m"):
        safe_tube(load_scenario("seed_5m"), 0.6)
    with pytest.raises(ValueError, match="region"):
        safe_tube(load_scenario("lab"), 0.1, region="ball")  # type: ignore[arg-type]


# ------------------------------------------------------------------------------- the checker


def test_tube_invariants_catch_every_violation():
    scenario = load_scenario("seed_5m")
    tube = safe_tube(scenario, SEED_LP)
    assert tube_invariants(tube, scenario) == []

    def broken(**change: Any) -> list[str]:
        t = SafeTube(tube.waypoints.copy(), tube.radii.copy(), tube.margin, 0, 0.0)
        for key, fn in change.items():
            fn(getattr(t, key))
        return tube_invariants(t, scenario)

    def bump_start(p: np.ndarray) -> None:
        p[0, 0] += 1e-12

    def grow_first(r: np.ndarray) -> None:
        r[0] *= 50.0

    def far_waypoint(p: np.ndarray) -> None:
        p[2] = p[1] + 10 * (np.abs(p[2] - p[1]) + 1.0)

    def out_of_target(p: np.ndarray) -> None:
        p[-1] -= 0.5

    assert any("p_0" in m for m in broken(waypoints=bump_start))
    assert any("shrunk domain" in m for m in broken(radii=grow_first))
    assert any("meets the interior of obstacles" in m for m in broken(radii=grow_first))
    assert any("is not in box 1" in m for m in broken(waypoints=far_waypoint))
    assert any("shrunk target" in m for m in broken(waypoints=out_of_target))
    bad_margin = SafeTube(tube.waypoints, tube.radii, 0.6, 0, 0.0)
    assert any("margin" in m for m in tube_invariants(bad_margin, scenario))
    # A tube built for a smaller margin is not safe for a larger one.
    small = safe_tube(scenario, 0.0)
    assert tube_invariants(SafeTube(small.waypoints, small.radii, SEED_LP, 0, 0.0), scenario) != []


def test_to_dict_round_trips_and_boxes_match():
    tube = safe_tube(load_scenario("lab"), SEED_LP)
    back = SafeTube.from_dict(tube.to_dict())
    assert _same(tube, back) and back.margin == tube.margin
    for box, lo, hi in zip(tube.boxes, tube.lower, tube.upper, strict=True):
        assert box.lower == tuple(lo) and box.upper == tuple(hi)
    with pytest.raises(ValueError, match=r"tube\.tube"):
        SafeTube.from_dict({"margin": 0.1, "tube": [{"center": [0, 0], "radius": [1, 1]}]})
