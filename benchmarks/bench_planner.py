"""Planner benchmark (issue 14): T and planning CPU time over planner seeds, against the seed and two peers.

    python -m benchmarks.bench_planner [--quick] [--seeds N] [--scenario NAME ...] [--exhaustive K]

The gains are tuned once per scenario (not timed here, see bench_tune). Then for planner seeds
0..N-1 (default 10) on seed_5m and the shipped lab scenario it runs, in the same process:

- **planner** (``plan_mission`` as shipped: ``planner.tubes`` candidate tubes ordered by their
  stop-and-go time (no LP), the promising ones ranked by the exact minimum time of a curve through
  them, the time search on the best; "tubes solved" counts those ranked exactly), *cold*: the per-process
  cache of compiled cvxpy problems emptied before each plan, as a user's first ``quadsafe plan``;
  then *warm*: the same plan again (what a planner node re-planning pays);
- **before**: this branch's former planner, one RRT tube and the former search (exact time scale,
  6 usage re-allocation rounds, a single-segment shortening pass, the effort LP; cold);
- **reference**: a straightforward planner, one RRT tube and Algorithm 2's growth loop with one
  scipy HiGHS LP per axis (benchmarks/_reference_planner.py);
- **exhaustive**: the best T of the planner's time search over K independent RRT seeds per
  scenario (``--exhaustive``, default 24), the moonshot's yardstick.

Per planner and scenario it prints the median and worst T, the median and worst planning CPU time
(time.process_time of tube + ranking + trajectory + search; tuning excluded), LP/SOCP solves per
plan, CPU per solve and per compilation (cvxpy), and the ratios to the seed (T = 146.1 s; tube +
trajectory 0.06 + 0.27 s, MATLAB on an i7-12700, one draw) and to the reference. Every plan of
every planner is checked by the independent verifier (``verify_plan``); a failing plan is counted
and reported, never hidden. CPU times inflate on a loaded machine: the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace
from typing import Any

import cvxpy as cp
import numpy as np
import scipy

from benchmarks._reference_planner import reference_plan
from quadsafe_ros.bounds.autotune import autotune
from quadsafe_ros.files.plan_file import Plan
from quadsafe_ros.files.scenario import Scenario, load_scenario
from quadsafe_ros.planning import derivative_bounds, synthesize_trajectory
from quadsafe_ros.planning.axis_problems import clear_shape_cache
from quadsafe_ros.planning.pipeline import bounds_for, plan_mission
from quadsafe_ros.planning.safe_tube import NoPathFound, safe_tube
from quadsafe_ros.planning.tube_search import candidate_seed
from quadsafe_ros.planning.verifier import verify_plan

SEED_T = 146.1  # thesis 5.1.3
SEED_PLAN_S = 0.06 + 0.27  # tube + trajectory
TARGETS = "targets (seed_5m): median T <= 30 s, worst <= 45 s, median CPU <= 0.15 s, worst <= 0.5 s"


def _plan_doc(sc: Scenario, margin: float, gains: dict[str, Any], tube: Any, cps: np.ndarray, d: np.ndarray) -> Plan:
    return Plan(
        scenario_source=sc.source,
        scenario=sc.to_dict(),
        margin=margin,
        tube_centers=tube.waypoints,
        tube_radii=tube.radii,
        control_points=cps,
        durations=d,
        gains=gains,
    )


def _run_planner(sc: Scenario, bounds: Any, warm: bool) -> dict[str, float]:
    if not warm:
        clear_shape_cache()
    c0 = time.process_time()
    plan = plan_mission(sc, bounds)
    cpu = time.process_time() - c0
    t = plan.timing
    return {
        "T": plan.duration,
        "cpu": cpu,
        "solves": float(plan.planner["lp_solves"]),
        "solve_cpu": t["lp_solve_cpu_s"],
        "compile_cpu": t["lp_compile_cpu_s"],
        "compiles": float(plan.planner.get("lp_compiles", 0)),
        "ok": float(verify_plan(plan, sc).ok),
        "tubes_solved": float(sum(c.get("T_scale") is not None for c in plan.planner["candidate_tubes"])),
    }


def _run_before(sc: Scenario, margin: float, db: Any, gains: dict[str, Any]) -> dict[str, float] | None:
    clear_shape_cache()
    c0 = time.process_time()
    try:
        tube = safe_tube(sc, margin)
    except NoPathFound:
        return None
    res = synthesize_trajectory(tube, db, sc.trajectory, reallocation_rounds=6, shrink_passes=1)
    cpu = time.process_time() - c0
    tr = res.trajectory
    ok = verify_plan(_plan_doc(sc, margin, gains, tube, tr.control_points, tr.durations), sc).ok
    n = max(res.lp_solves - res.compiles, 1)
    return {
        "T": tr.duration,
        "cpu": cpu,
        "solves": float(res.lp_solves),
        "solve_cpu": res.solve_cpu_s,
        "compile_cpu": res.compile_cpu_s,
        "compiles": float(res.compiles),
        "per_solve": res.solve_cpu_s / n,
        "ok": float(ok),
    }


def _run_reference(sc: Scenario, margin: float, db: Any, gains: dict[str, Any]) -> dict[str, float] | None:
    c0 = time.process_time()
    try:
        tube = safe_tube(sc, margin)
    except NoPathFound:
        return None
    ref = reference_plan(tube, db, sc.trajectory.control_points, sc.trajectory.T0, sc.trajectory.alpha_T)
    cpu = time.process_time() - c0
    if ref is None:
        return {"T": float("nan"), "cpu": cpu, "solves": float("nan"), "ok": 0.0}
    ok = verify_plan(_plan_doc(sc, margin, gains, tube, ref.control_points, ref.durations), sc).ok
    return {"T": ref.T, "cpu": cpu, "solves": float(ref.solves), "per_solve": cpu / ref.solves, "ok": float(ok)}


def _exhaustive(sc: Scenario, margin: float, db: Any, count: int) -> float:
    best = float("inf")
    for j in range(count):
        cfg = replace(sc.planner, seed=candidate_seed(10_000, j))
        try:
            tube = safe_tube(sc, margin, cfg)
        except NoPathFound:
            continue
        res = synthesize_trajectory(tube, db, sc.trajectory)
        best = min(best, res.trajectory.duration)
    return best


def _row(name: str, rows: list[dict[str, float]], ref: list[dict[str, float]] | None) -> str:
    T = np.array([r["T"] for r in rows])
    cpu = np.array([r["cpu"] for r in rows])
    solves = np.array([r["solves"] for r in rows])
    ok = int(sum(r["ok"] for r in rows))
    per = [r["solve_cpu"] / max(r["solves"] - r.get("compiles", 0.0), 1.0) for r in rows if "solve_cpu" in r]
    if not per:
        per = [r["per_solve"] for r in rows if "per_solve" in r]
    comp = [r["compile_cpu"] / r["compiles"] for r in rows if r.get("compiles")]
    line = (
        f"  {name:<14} T med {np.nanmedian(T):6.1f} worst {np.nanmax(T):6.1f} s ({np.nanmedian(T) / SEED_T:.2f}x seed) | "
        f"CPU med {np.median(cpu):.3f} worst {np.max(cpu):.3f} s ({np.median(cpu) / SEED_PLAN_S:.2f}x seed) | "
        f"solves {np.nanmedian(solves):4.0f} | per solve {1e3 * np.median(per):5.1f} ms"
        + (f", per compile {1e3 * np.median(comp):5.1f} ms" if comp else "")
        + f" | verified {ok}/{len(rows)}"
    )
    if any("tubes_solved" in r for r in rows):
        line += f" | tubes solved {np.mean([r['tubes_solved'] for r in rows]):.1f}"
    if ref:
        rT = np.nanmedian([r["T"] for r in ref])
        rc = np.median([r["cpu"] for r in ref])
        line += f" | vs reference: T {np.nanmedian(T) / rT:.2f}x, CPU {np.median(cpu) / rc:.2f}x"
    return line


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_planner", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 planner seeds, seed_5m only, exhaustive over 6")
    ap.add_argument("--seeds", type=int, default=None, help="planner seeds 0..N-1 (default 10)")
    ap.add_argument("--scenario", nargs="+", default=None, help="scenarios (default seed_5m lab)")
    ap.add_argument("--exhaustive", type=int, default=None, help="RRT seeds of the exhaustive best (default 24)")
    args = ap.parse_args(argv)
    seeds = args.seeds or (3 if args.quick else 10)
    names = args.scenario or (["seed_5m"] if args.quick else ["seed_5m", "lab"])
    exhaustive = args.exhaustive if args.exhaustive is not None else (6 if args.quick else 24)
    print("bench_planner: candidate tubes ranked by exact minimum time, time search in few solves (issue 14)")
    print(
        f"  machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; "
        f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, cvxpy {cp.__version__} "
        f"(solvers {', '.join(cp.installed_solvers())})"
    )
    print(f"  {TARGETS}")
    for name in names:
        scenario = load_scenario(name)
        tuned = autotune(scenario.vehicle, scenario.limits, scenario.initial_set, scenario.tuning)
        bounds, gains, _ = bounds_for(scenario, tuned)
        margin = bounds.L_p
        db = derivative_bounds(scenario.limits, bounds.L_v, bounds.L_f, scenario.vehicle.mass, scenario.vehicle.gravity)
        p = scenario.planner
        print(
            f"\n{scenario.name}: L_p = {margin:.4f} m; planner tubes = {p.tubes}, tree_extend = {p.tree_extend}; "
            f"planner seeds 0..{seeds - 1}"
        )
        _run_planner(scenario, bounds, warm=True)  # imports and cvxpy's code paths, once
        cold, warm, before, ref = [], [], [], []
        for s in range(seeds):
            sc = replace(scenario, planner=replace(scenario.planner, seed=s))
            try:
                cold.append(_run_planner(sc, bounds, warm=False))
                warm.append(_run_planner(sc, bounds, warm=True))
            except NoPathFound:
                pass
            b = _run_before(sc, margin, db, gains)
            if b is not None:
                before.append(b)
            r = _run_reference(sc, margin, db, gains)
            if r is not None:
                ref.append(r)
        best = _exhaustive(scenario, margin, db, exhaustive)
        print(_row("planner (cold)", cold, ref))
        print(_row("planner (warm)", warm, ref))
        print(_row("before", before, ref))
        print(_row("reference", ref, None))
        within = [r for r in cold if r["T"] <= 1.1 * best]
        fast = [r for r in within if r["cpu"] < 0.1]
        print(
            f"  exhaustive best over {exhaustive} RRT seeds: T = {best:.1f} s; planner (cold) within 10 %: "
            f"{len(within)}/{len(cold)}, and in < 0.1 s CPU: {len(fast)}/{len(cold)}"
        )
        print("  per seed (cold): " + ", ".join(f"{r['T']:.1f} s/{r['cpu']:.2f} s" for r in cold))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
