"""``quadsafe plan``: safe tube and Bezier trajectory for a scenario, written to PLAN.json.

    quadsafe plan SCENARIO.yaml [--gains GAINS.json] --out PLAN.json [--plot FILE.png]

Without ``--gains`` the gains are tuned first (4.63). The margin p_safe is the
certified L_p of the gains. Prints the tube and trajectory figures (boxes, T of
the growth rule and of the shorter-time search, timings). Exits 2 with the cause
when no safe tube exists (closest approach named) or no trajectory fits.
"""

from __future__ import annotations

import argparse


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


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.files.gains_file import load_gains
    from quadsafe_ros.files.plan_file import save_plan
    from quadsafe_ros.files.scenario import load_scenario
    from quadsafe_ros.planning.pipeline import plan_mission
    from quadsafe_ros.planning.verifier import verify_plan

    scenario = load_scenario(args.scenario)
    gains = load_gains(args.gains, scenario.vehicle) if args.gains else None
    if gains is None:
        print(f"tuning gains for {scenario.name} (no --gains given) ...", flush=True)
    plan = plan_mission(scenario, gains, time_search=not args.no_time_search)
    path = save_plan(args.out, plan)
    t = plan.timing
    bounds = plan.gains
    print(f"scenario   {scenario.name} ({scenario.source})")
    if gains is None:
        print(
            f"tuning     {t.get('tune_s', 0.0):.3f} s: L_p = {bounds['L_p']:.4f} m, L_v = {bounds['L_v']:.4f} m/s, "
            f"L_f = {bounds['L_f']:.4g} N"
        )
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
    print(f"wrote      {path}")
    if args.plot:
        from quadsafe_ros.plots.plan_plot import save_plan_plot

        print(f"plot       {save_plan_plot(args.plot, plan, scenario)}")
    if not args.no_verify:
        report = verify_plan(plan, scenario)
        if not report.ok:
            print(report)
            print("quadsafe plan: the written plan FAILS the independent check (see above)")
            return 1
        print(f"verified   {len(report.claims)} claims hold (quadsafe verify {path})")
    return 0
