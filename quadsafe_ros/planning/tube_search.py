"""A short trajectory whatever the RRT's luck: several safe tubes, ranked, the best one fitted.

The time of the trajectory depends on the tube far more than on the time search: one draw of
Algorithm 1 on seed_5m gives T = 24 s, another 134 s. :func:`plan_trajectory` therefore

1. grows ``planner.tubes`` independent trees by Algorithm 1 (seeds derived from
   ``planner.seed`` by :func:`candidate_seed`; the first is ``planner.seed`` itself), each
   grown on after it reaches the target to (1 + ``planner.tree_extend``) times its size, and
   takes the shortest path over each (:func:`~quadsafe_ros.planning.safe_tube.grow_tree`,
   :func:`~quadsafe_ros.planning.safe_tube.tree_tube`): every box is still made by
   Algorithm 1's rule, so (3.7) holds for each candidate exactly as for the thesis's tube;
2. orders them by the stop-and-go time of their polyline (no LP,
   :func:`~quadsafe_ros.planning.motion_limits.stop_and_go_times`) and leaves out those more than
   PROXY_SLACK behind the best on it (too coarse to rank them: rank correlation 0.65 with the final
   T on seed_5m, negative on the lab scenario; but over planner seeds 0-9 on both, no tube that far
   behind was the best after the time search); then
   ranks the others by the exact minimum total time of a curve through them after one usage
   re-allocation of the thesis's allocation q ~ length (two SOCPs per axis,
   :func:`~quadsafe_ros.planning.time_search.exact_time_scale`; RANKING_ROUNDS): a cheap proxy
   (path length, box sizes, a bound from v_max and a_max) ranks these tubes poorly (rank
   correlation about 0.4 with the final T on seed_5m), because thin boxes and zig-zags between
   axes, which the time feels, are invisible to it, and so does the thesis's allocation alone;
3. continues the time search (usage re-allocation) on the best-ranked tube, and on the next
   ones when it fails.

The compiled cvxpy problems are shared by every tube of the same shape (segments, control
points), so ranking costs solves, not compilations, where shapes repeat. Deterministic: the
same scenario and seed give the same plan. ``planner.time_budget_s`` stops the comparison (and
the re-allocation) once spent and returns the best plan found so far, saying so (the first
tube and its exact time scale are always computed, so there is one). When no
candidate finds a tube, :class:`NoSafeTube` says what to relax.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from quadsafe_ros.files.scenario import Scenario
from quadsafe_ros.planning.bezier_lp import DerivativeBounds, TrajectoryInfeasibleError
from quadsafe_ros.planning.motion_limits import stop_and_go_times
from quadsafe_ros.planning.safe_tube import NoPathFound, SafeTube, grow_tree, tree_tube
from quadsafe_ros.planning.time_search import TrajectoryResult, exact_time_scale, synthesize_trajectory
from quadsafe_ros.planning.tube_diagnosis import NoSafeTube, diagnose_no_tube

__all__ = ["NoSafeTube", "PlanSearch", "candidate_seed", "plan_trajectory"]


PROXY_SLACK = 0.2
"""Candidate tubes whose stop-and-go time (:func:`~quadsafe_ros.planning.motion_limits.stop_and_go_times`,
no LP) exceeds the best one's by more than this fraction are not solved: on seed_5m and the lab
scenario (planner seeds 0-9, four tubes each) none of them was the best after the time search, and
leaving them out saves a quarter of the ranking's solves on seed_5m."""

RANKING_SEGMENTS = 24
"""Candidate tubes after the first (in stop-and-go order) are solved while their segments add up to
at most this many: the ranking's CPU grows with the segments solved. Small tubes (the lab scenario:
4-7 segments) are all compared, large ones (seed_5m: 12-24) two at a time, which over planner seeds
0-9 still found the tube the full comparison finds."""

RANKING_ROUNDS = 1
"""Usage re-allocation rounds done on every candidate before ranking: the thesis's allocation alone
ranks tubes poorly (one whose exact time scale is the worst of four can end the shortest)."""


def candidate_seed(seed: int, index: int) -> int:
    """The RRT seed of candidate ``index`` of planner seed ``seed`` (candidate 0 uses ``seed``)."""
    if index == 0:
        return int(seed)
    return int(np.random.SeedSequence([abs(int(seed)), int(seed < 0), int(index)]).generate_state(1)[0])


@dataclass
class PlanSearch:
    """The chosen tube and trajectory, and what the comparison saw.

    ``candidates`` has one entry per tube tried: its RRT ``seed``, ``boxes``, ``vertices``,
    ``T_proxy`` (the stop-and-go time, when tubes were compared; ``not_solved`` says why a tube was
    left out of the exact ranking), ``T_scale`` (the exact time scale of
    the thesis's allocation; None when not solved) and ``T_ranked`` (after
    RANKING_ROUNDS re-allocations, what the ranking compares; None when no tube, no curve, or
    cut off as unable to win), in the order tried; ``chosen`` is the index of the one fitted. ``budget_note`` is set when the time budget cut the search short.
    """

    tube: SafeTube
    result: TrajectoryResult
    candidates: list[dict[str, Any]] = field(default_factory=list)
    chosen: int = 0
    budget_note: str | None = None
    tube_s: float = 0.0
    rank_s: float = 0.0
    trajectory_s: float = 0.0
    solves: int = 0
    compiles: int = 0
    compile_cpu_s: float = 0.0
    solve_cpu_s: float = 0.0


def _ranking_skips(order: list[int], proxies: list[float], segments: list[int]) -> dict[int, str]:
    """Why each tube left out of the exact ranking is (PROXY_SLACK, RANKING_SEGMENTS), in stop-and-go ``order``."""
    best = min(proxies)
    skips: dict[int, str] = {}
    solved, extra = 0, 0  # tubes to solve, and their segments after the first
    for k in order:
        if proxies[k] > (1.0 + PROXY_SLACK) * best:
            skips[k] = f"stop-and-go time more than {PROXY_SLACK:.0%} above the best"
        elif solved and extra + segments[k] > RANKING_SEGMENTS:
            skips[k] = f"ranking budget of {RANKING_SEGMENTS} segments beyond the first tube spent"
        else:
            extra += segments[k] if solved else 0
            solved += 1
    return skips


def _past(deadline: float | None) -> bool:
    return deadline is not None and time.perf_counter() > deadline


def plan_trajectory(
    scenario: Scenario,
    margin: float,
    bounds: DerivativeBounds,
    *,
    time_search: bool = True,
    **synthesis_options: Any,
) -> PlanSearch:
    """Candidate tubes, ranked by their exact minimum time, and the time search on the best (module docstring).

    Without ``time_search`` (the thesis's growth rule) only the first tube is built, as the thesis
    does. Raises :class:`NoSafeTube` (a :class:`~quadsafe_ros.planning.safe_tube.NoPathFound`)
    naming what to relax when no candidate reaches the target, and
    :class:`~quadsafe_ros.planning.bezier_lp.TrajectoryInfeasibleError` when no candidate tube
    hosts a curve.
    """
    cfg = scenario.planner
    t_start = time.perf_counter()
    deadline = None if cfg.time_budget_s is None else t_start + cfg.time_budget_s
    count = cfg.tubes if time_search else 1
    extend = cfg.tree_extend if time_search else 0.0
    tubes: list[tuple[int, SafeTube]] = []
    candidates: list[dict[str, Any]] = []
    failures: list[NoPathFound] = []
    budget_note: str | None = None
    for j in range(count):
        if j > 0 and _past(deadline) and tubes:
            budget_note = f"time budget of {cfg.time_budget_s:g} s spent after {j} of {count} candidate tubes"
            break
        seed = candidate_seed(cfg.seed, j)
        try:
            # The first tree always completes (bounded by max_vertices): a budget returns the best
            # plan found so far, so there must be one.
            tree = grow_tree(
                scenario, margin, replace(cfg, seed=seed), extend=extend, deadline=deadline if j > 0 else None
            )
        except NoPathFound as exc:
            failures.append(exc)
            candidates.append(
                {"seed": seed, "boxes": None, "vertices": exc.vertices_explored, "T_scale": None, "T_ranked": None}
            )
            continue
        tube = tree_tube(tree)
        tubes.append((len(candidates), tube))
        candidates.append(
            {"seed": seed, "boxes": tube.n_boxes, "vertices": tube.vertices_explored, "T_scale": None, "T_ranked": None}
        )
    tube_s = time.perf_counter() - t_start
    if not tubes:
        raise diagnose_no_tube(scenario, margin, failures, budget=cfg.time_budget_s if _past(deadline) else None)

    t_rank = time.perf_counter()
    opts = dict(synthesis_options)
    cfg_t = scenario.trajectory
    ranked: list[tuple[float, int, SafeTube, Any]] = []
    if time_search and len(tubes) > 1:
        # The stop-and-go time of each tube's polyline (no LP) orders the exact evaluations and
        # leaves out the tubes far behind the best; the exact ranking below decides.
        per_axis = [stop_and_go_times(tube.waypoints, bounds) for _, tube in tubes]
        proxies = [float(t.max(axis=1).sum()) for t in per_axis]
        for (idx, _), proxy in zip(tubes, proxies, strict=True):
            candidates[idx]["T_proxy"] = proxy
        order = sorted(range(len(tubes)), key=lambda k: (proxies[k], tubes[k][0]))
        best_T: float | None = None
        slow_axis: int | None = None
        pruned: list[tuple[float, int, SafeTube, Any]] = []
        skips = _ranking_skips(order, proxies, [tube.waypoints.shape[0] - 1 for _, tube in tubes])
        # One compiled shape for every tube ranked (the others padded to the most segments, exactly
        # their own problems: axis_problems): a cold plan compiles once.
        shape = max(tubes[k][1].waypoints.shape[0] - 1 for k in order if k not in skips)
        for rank, k in enumerate(order):
            idx, tube = tubes[k]
            skip = skips.get(k)
            if skip is not None:
                # Not solved; still tried (last) should every ranked tube fail to host a curve.
                candidates[idx]["not_solved"] = skip
                pruned.append((np.inf, idx, tube, None))
                continue
            if rank > 0 and _past(deadline):
                budget_note = budget_note or f"time budget of {cfg.time_budget_s:g} s spent while ranking tubes"
                break
            prepared = exact_time_scale(
                tube,
                bounds,
                cfg_t,
                final_rest_order=opts.get("final_rest_order", 3),
                solver=opts.get("solver"),
                rounds=RANKING_ROUNDS,
                cutoff=best_T,  # an axis slower than the best so far: this round cannot win
                # The axis that bound the last tube (else the polyline's slowest): a cutoff stops soonest.
                first_axis=slow_axis if slow_axis is not None else int(np.argmax(per_axis[k].sum(axis=0))),
                shape_segments=shape,
            )
            slow_axis = prepared.lp.slowest_axis
            T = prepared.T
            if T is not None:
                best_T = T if best_T is None else min(best_T, T)
            candidates[idx]["T_scale"] = None if prepared.exact is None else prepared.exact.T
            candidates[idx]["T_ranked"] = T
            ranked.append((np.inf if T is None else T, idx, tube, prepared))
        ranked.sort(key=lambda item: (item[0], item[1]))
        ranked += pruned
    else:
        idx, tube = tubes[0]
        ranked.append((np.inf, idx, tube, None))
    rank_s = time.perf_counter() - t_rank

    t_traj = time.perf_counter()
    errors: list[str] = []
    # Solver figures of every LP built (the ranked ones included): (solves, compiles, compile s, solve s).
    others = [prep.lp for _, _, _, prep in ranked if prep is not None]
    for _, idx, tube, prepared in ranked:
        try:
            res = synthesize_trajectory(
                tube, bounds, cfg_t, time_search=time_search, deadline=deadline, prepared=prepared, **opts
            )
        except TrajectoryInfeasibleError as exc:
            errors.append(f"candidate {idx} (seed {candidates[idx]['seed']}): {exc}")
            if _past(deadline):
                break
            continue
        if any("time budget" in stage for stage, _ in res.search_log):
            budget_note = budget_note or f"time budget of {cfg.time_budget_s:g} s spent during the time search"
        lps = {id(lp): lp for lp in others}
        extra = [lp for key, lp in lps.items() if prepared is None or key != id(prepared.lp)]
        return PlanSearch(
            tube=tube,
            result=res,
            solves=res.lp_solves + sum(lp.solves for lp in extra),
            compiles=res.compiles + sum(lp.compiles for lp in extra),
            compile_cpu_s=res.compile_cpu_s + sum(lp.compile_cpu_s for lp in extra),
            solve_cpu_s=res.solve_cpu_s + sum(lp.solve_cpu_s for lp in extra),
            candidates=candidates,
            chosen=idx,
            budget_note=budget_note,
            tube_s=tube_s,
            rank_s=rank_s,
            trajectory_s=time.perf_counter() - t_traj,
        )
    if len(errors) == 1:
        raise TrajectoryInfeasibleError(errors[0].split(": ", 1)[1])
    raise TrajectoryInfeasibleError("no candidate tube hosts a trajectory: " + "; ".join(errors))
