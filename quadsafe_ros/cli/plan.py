"""``quadsafe plan``: safe tube and Bezier trajectory for a scenario, written to PLAN.json.

    quadsafe plan SCENARIO.yaml [--gains GAINS.json] --out PLAN.json [--plot FILE.png]

Without ``--gains`` the gains are tuned first (4.63). The margin p_safe is the
certified L_p of the gains. Prints the tube and trajectory figures (boxes, T of
the growth rule and of the shorter-time search, timings). Exits 2 with the cause
when no safe tube exists (closest approach named) or no trajectory fits.

The plan is checked by the independent verifier *as it will be read back* (the JSON
document) before it is written: a plan that fails is not written (exit 1), and neither
is its figure. ``--out`` and ``--plot`` are checked before planning; nothing is left
behind by a run that fails. A long synthesis shows a progress bar on a terminal.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario YAML file, or a shipped scenario name (seed_5m, lab)")
    parser.add_argument("--gains", default=None, help="GAINS.json from `quadsafe tune` (default: tune now)")
    parser.add_argument("--out", "-o", required=True, help="PLAN.json to write")
    parser.add_argument("--plot", default=None, help="also draw the environment, tube and trajectory (.png/.pdf)")
    parser.add_argument(
        "--no-time-search",
        action="store_true",
        help="keep the thesis's growth rule T = T0 alpha_T^k (skip the shorter-time search)",
    )
    parser.add_argument("--no-verify", action="store_true", help="skip the independent check of the written plan")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _plan_for_loop(scenario: Any, gains: Any, plan: Any, **options: Any) -> tuple[Any, str]:
    """Inflate by the loop's proven L_p' where the scenario's loop is admissible (docs/loop_bounds.md section 10).

    The margin is max(L_p', L_p): safe for the loop as flown and for the ideal loop. L_p' depends on
    the plan's motion limits, so a plan whose L_p' exceeds its margin is re-planned with that margin
    (at most three times; a plan still short keeps the ideal margin and says so). Where the loop is
    not admissible, or is the ideal loop, the margin stays the ideal L_p; the line says which.
    """
    from quadsafe_ros.bounds.loop_measurements import MotionLimits
    from quadsafe_ros.bounds.loop_report import LOOP, margin_for_loop
    from quadsafe_ros.bounds.robust_gate import require_gate_admissible
    from quadsafe_ros.planning.pipeline import bounds_for, plan_mission

    bounds = bounds_for(scenario, gains)[0]
    if gains is None:  # (given gains were checked before planning)
        require_gate_admissible(bounds, scenario.loop)
    lm = margin_for_loop(bounds, scenario.loop, MotionLimits.of_trajectory(plan.trajectory))
    first = plan
    for _ in range(3):
        if lm.which != LOOP or lm.margin <= plan.margin:
            break
        plan = plan_mission(scenario, gains, margin=lm.margin, **options)
        lm = margin_for_loop(bounds, scenario.loop, MotionLimits.of_trajectory(plan.trajectory))
    if lm.which == LOOP and lm.margin > plan.margin:
        return first, lm.line() + f"; re-planning did not settle (L_p' = {lm.margin:.4f} m > {plan.margin:.4f} m)"
    return plan, lm.line()


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.bounds.robust_gate import require_gate_admissible
    from quadsafe_ros.errors import QuadsafeError
    from quadsafe_ros.files.gains_file import load_gains
    from quadsafe_ros.files.outputs import RunOutputs
    from quadsafe_ros.files.plan_file import Plan, save_plan
    from quadsafe_ros.files.scenario import load_scenario
    from quadsafe_ros.planning.pipeline import bounds_for, plan_mission
    from quadsafe_ros.planning.verifier import verify_plan

    with RunOutputs() as outputs:
        staged = outputs.file(args.out, "--out")
        staged_plot = outputs.file(args.plot, "--plot", figure=True) if args.plot else None
        scenario = load_scenario(args.scenario)
        gains = load_gains(args.gains, scenario.vehicle) if args.gains else None
        if gains is not None:
            try:
                given = bounds_for(scenario, gains)[0]  # tuned for this scenario's a_max and initial set?
            except QuadsafeError as exc:
                raise QuadsafeError(f"{args.gains}: {exc}") from None
            # the arming gate must have room in the initial set under the loop's noise (docs/loop_bounds.md G8)
            require_gate_admissible(given, scenario.loop)
        else:
            print(f"tuning gains for {scenario.name} (no --gains given) ...", flush=True)
        progress = not args.no_progress and sys.stderr.isatty()
        plan = plan_mission(scenario, gains, time_search=not args.no_time_search, progress=progress)
        plan, loop_line = _plan_for_loop(scenario, gains, plan, time_search=not args.no_time_search, progress=progress)
        path = Path(args.out)
        t = plan.timing
        bounds = plan.gains
        print(f"scenario   {scenario.name} ({scenario.source})")
        if gains is None:
            print(
                f"tuning     {t.get('tune_s', 0.0):.3f} s: L_p = {bounds['L_p']:.4f} m, L_v = {bounds['L_v']:.4f} m/s, "
                f"L_f = {bounds['L_f']:.4g} N"
            )
        print(loop_line)
        print(f"margin     p_safe = {plan.margin:.4f} m")
        print(
            f"tube       {plan.n_boxes} boxes, {t['tube_s']:.3f} s ({plan.planner.get('vertices_explored')} RRT vertices)"
        )
        print(
            f"trajectory {plan.n_segments} segments x {plan.control_points.shape[1]} control points, {t['trajectory_s']:.3f} s "
            f"(growth rule {t['trajectory_growth_s']:.3f} s, search {t['trajectory_search_s']:.3f} s)"
        )
        print(
            f"           T growth rule = {plan.T_growth:.2f} s"
            + (f", exact time scale = {plan.T_scale:.2f} s" if plan.T_scale else "")
            + (f", shorter search = {plan.T_search:.2f} s" if plan.T_search else "")
        )
        print(f"           T = {plan.duration:.2f} s ({plan.allocation})")
        cands = plan.planner.get("candidate_tubes") or []
        if len(cands) > 1:
            ranked = ", ".join("-" if c.get("T_ranked") is None else f"{c['T_ranked']:.1f}" for c in cands)
            skipped = sum("not_solved" in c for c in cands)
            print(
                f"tubes      {len(cands)} candidates, minimum time of each after one re-allocation (s): {ranked}; chosen "
                f"#{plan.planner.get('chosen_tube')} (RRT seed {plan.planner.get('rrt_seed')})"
                + (
                    f"; {skipped} not solved (stop-and-go time or ranking budget, PLAN.json says which)"
                    if skipped
                    else ""
                )
            )
        if plan.planner.get("time_budget"):
            print(f"note       {plan.planner['time_budget']}: this is the best plan found so far")
        if not args.no_verify:
            # What is checked is what a reader of the file will get: the document, read back.
            report = verify_plan(Plan.from_json(json.loads(json.dumps(plan.to_json()))), scenario)
            if not report.ok:
                print(report)
                print(f"quadsafe plan: the plan FAILS the independent check (see above): {path} not written")
                return 1
        save_plan(staged, plan)
        if staged_plot is not None:
            from quadsafe_ros.plots.plan_plot import save_plan_plot

            save_plan_plot(staged_plot, plan, scenario)
        outputs.commit()
    print(f"wrote      {path}")
    if args.plot:
        print(f"plot       {args.plot}")
    if not args.no_verify:
        print(f"verified   {len(report.claims)} claims hold (quadsafe verify {path})")
    return 0
