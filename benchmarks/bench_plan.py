"""Planning benchmark: safe tube and Bezier trajectory on the seed's scenario, against the seed.

    python -m benchmarks.bench_plan [--quick] [--seeds N] [--scenario NAME_OR_PATH] [--margin M]

The gains are tuned once (the scenario's tuning section, 4.63; not timed here, see
bench_tune). Then for planner seeds 0..N-1 it runs the pipeline of
``quadsafe_ros.planning.pipeline`` step by step and prints, per step, the median wall time
(and process CPU time, less sensitive to a busy machine) with its ratio to the seed:

- tube (Algorithm 1 + shortest path): boxes and time, against 15 boxes / 0.06 s;
- trajectory, Algorithm 2's growth rule T = T0 alpha_T^k alone (``time_search=False``: LP
  build and compilation, growth loop, effort LP at the final T): time and T, against
  0.27 s / T = 146.1 s;
- the shorter-time search (exact time scale by SOCP, usage re-allocation, single-segment
  shortening, final effort LP): its extra time and T, against 146.1 s;
- the independent check ``verify_plan`` on every plan (all claims must hold, else the
  benchmark fails: a short T that breaks a constraint is not a result).

Margins: the tuned L_p (the pipeline's p_safe), and the seed's L_p = 0.2589 m (with the
same tuned gains; a larger margin is always allowed) for a like-for-like tube.
Not like with like: the seed's figures are one MATLAB run (thesis 5.1.3, i7-12700) with
its own RRT draw; ours are medians over planner seeds on this machine. Ratios < 1 mean
faster or shorter than the seed.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace

import cvxpy as cp
import numpy as np

from quadsafe_ros.bounds.autotune import autotune
from quadsafe_ros.files.plan_file import Plan
from quadsafe_ros.files.scenario import check_margin, load_scenario
from quadsafe_ros.planning import derivative_bounds, synthesize_trajectory
from quadsafe_ros.planning.pipeline import bounds_for
from quadsafe_ros.planning.safe_tube import NoPathFound, safe_tube
from quadsafe_ros.planning.verifier import verify_plan

SEED_TUBE_S = 0.06  # thesis 5.1.3
SEED_BOXES = 15
SEED_TRAJ_S = 0.27
SEED_T = 146.1
SEED_L_P = 0.2589


def _plan_once(scenario, bounds, gains_doc, margin: float, seed: int) -> dict[str, float] | None:
    sc = replace(scenario, planner=replace(scenario.planner, seed=seed))
    check_margin(sc, margin)
    db = derivative_bounds(sc.limits, bounds.L_v, bounds.L_f, sc.vehicle.mass, sc.vehicle.gravity)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        tube = safe_tube(sc, margin)
    except NoPathFound:
        return None
    tube_s, tube_cpu = time.perf_counter() - t0, time.process_time() - c0
    # Algorithm 2 alone (what the seed's 0.27 s measures), then the full synthesis with the search.
    t0, c0 = time.perf_counter(), time.process_time()
    synthesize_trajectory(tube, db, sc.trajectory, time_search=False)
    alg2_s, alg2_cpu = time.perf_counter() - t0, time.process_time() - c0
    c0 = time.process_time()
    res = synthesize_trajectory(tube, db, sc.trajectory)
    traj_cpu = time.process_time() - c0
    traj = res.trajectory
    plan = Plan(
        scenario_source=sc.source,
        scenario=sc.to_dict(),
        margin=margin,
        tube_centers=tube.waypoints,
        tube_radii=tube.radii,
        control_points=traj.control_points,
        durations=traj.durations,
        gains=gains_doc,
        final_rest_order=res.final_rest_order,
    )
    t0 = time.perf_counter()
    report = verify_plan(plan, sc)
    verify_s = time.perf_counter() - t0
    if not report.ok:
        raise AssertionError(f"seed {seed}: the plan fails the independent check:\n{report}")
    growth = Plan(
        **{
            **plan.__dict__,
            "control_points": res.growth_trajectory.control_points,
            "durations": res.growth_trajectory.durations,
        }
    )
    if not verify_plan(growth, sc).ok:
        raise AssertionError(f"seed {seed}: the growth-rule trajectory fails the independent check")
    return {
        "seed": float(seed),
        "boxes": float(tube.n_boxes),
        "tube_s": tube_s,
        "tube_cpu": tube_cpu,
        "alg2_s": alg2_s,
        "alg2_cpu": alg2_cpu,
        "growth_s": res.time_growth_s,
        "search_s": res.time_search_s,
        "traj_cpu": traj_cpu,
        "T_growth": res.T_growth,
        "T_scale": res.T_scale if res.T_scale is not None else float("nan"),
        "T_search": res.T_search if res.T_search is not None else float("nan"),
        "steps": float(res.growth_steps),
        "solves": float(res.lp_solves),
        "claims": float(len(report.claims)),
        "verify_s": verify_s,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_plan", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 planner seeds, tuned margin only")
    ap.add_argument("--seeds", type=int, default=None, help="planner seeds 0..N-1 (default 5, quick 2)")
    ap.add_argument("--scenario", default="seed_5m")
    ap.add_argument("--margin", type=float, default=None, help="only this margin (>= the tuned L_p)")
    args = ap.parse_args(argv)
    seeds = args.seeds or (2 if args.quick else 5)
    scenario = load_scenario(args.scenario)
    print(f"bench_plan: {scenario.name} ({scenario.source})")
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; "
        f"Python {platform.python_version()}, numpy {np.__version__}, cvxpy {cp.__version__}"
    )
    t0 = time.perf_counter()
    tuned = autotune(scenario.vehicle, scenario.limits, scenario.initial_set, scenario.tuning)
    bounds, gains_doc, _ = bounds_for(scenario, tuned)
    print(
        f"gains tuned in {time.perf_counter() - t0:.2f} s: L_p = {bounds.L_p:.4f} m, L_v = {bounds.L_v:.4f} m/s, "
        f"L_f = {bounds.L_f:.4g} N"
    )
    margins = (
        [args.margin] if args.margin else ([bounds.L_p] if args.quick else [bounds.L_p, max(SEED_L_P, bounds.L_p)])
    )
    # Warm the imports and cvxpy's canonicalisation code paths once (not the problems: every
    # run below builds and compiles its own LPs, as a user's first `quadsafe plan` does).
    _plan_once(scenario, bounds, gains_doc, margins[0], 0)
    for margin in margins:
        rows = [r for s in range(seeds) if (r := _plan_once(scenario, bounds, gains_doc, margin, s)) is not None]
        print(f"\nmargin p_safe = {margin:.4f} m: {len(rows)}/{seeds} planner seeds found a tube")
        if not rows:
            continue

        def med(key: str, rows=rows) -> float:
            return float(np.median([r[key] for r in rows]))

        def ratio(x: float, ref: float) -> str:
            return f"{x / ref:.2f}x seed"

        print(
            f"  tube        {med('boxes'):5.0f} boxes (seed {SEED_BOXES})  {med('tube_s'):.4f} s wall "
            f"({ratio(med('tube_s'), SEED_TUBE_S)}), {med('tube_cpu'):.4f} s CPU"
        )
        print(
            f"  growth rule T = {med('T_growth'):7.2f} s ({ratio(med('T_growth'), SEED_T)}, k = {med('steps'):.0f})  "
            f"Algorithm 2 alone {med('alg2_s'):.3f} s wall ({ratio(med('alg2_s'), SEED_TRAJ_S)}), "
            f"{med('alg2_cpu'):.3f} s CPU ({ratio(med('alg2_cpu'), SEED_TRAJ_S)})"
        )
        print(f"  exact scale T = {med('T_scale'):7.2f} s ({ratio(med('T_scale'), SEED_T)})")
        print(
            f"  search      T = {med('T_search'):7.2f} s ({ratio(med('T_search'), SEED_T)})  "
            f"+{med('search_s'):.3f} s wall; growth + search {med('growth_s') + med('search_s'):.3f} s "
            f"({ratio(med('growth_s') + med('search_s'), SEED_TRAJ_S)}), {med('traj_cpu'):.3f} s CPU, "
            f"{med('solves'):.0f} solves"
        )
        print(
            f"  verify_plan {med('claims'):.0f} claims hold on every plan (growth and search), {med('verify_s'):.3f} s"
        )
        for r in rows[:5]:
            print(
                f"    seed {r['seed']:.0f}: {r['boxes']:.0f} boxes {r['tube_s']:.3f} s | T {r['T_growth']:.1f} -> {r['T_scale']:.1f} "
                f"-> {r['T_search']:.1f} s | {r['growth_s']:.3f} + {r['search_s']:.3f} s"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
