"""``quadsafe verify``: re-check every claim of a plan against its scenario.

    quadsafe verify PLAN.json [--scenario SCENARIO.yaml]

Uses the scenario embedded in the plan unless ``--scenario`` is given (to check a
plan against the file as it is now). Prints each claim with PASS or FAIL; exits 1
when any claim fails, 0 when all hold.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", help="PLAN.json written by `quadsafe plan`")
    parser.add_argument(
        "--scenario", default=None, help="scenario YAML to check against (default: the one in the plan)"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="print only failed claims and the summary")


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.files.plan_file import load_plan
    from quadsafe_ros.files.scenario import load_scenario
    from quadsafe_ros.planning.verifier import verify_plan

    plan = load_plan(args.plan)
    scenario = load_scenario(args.scenario) if args.scenario else None
    report = verify_plan(plan, scenario)
    where = args.scenario or f"{plan.scenario_source} (embedded)"
    print(f"plan {args.plan} against scenario {where}")
    for claim in report.claims:
        if not (args.quiet and claim.ok):
            print(claim)
    n_fail = len(report.failed)
    print(f"{len(report.claims) - n_fail}/{len(report.claims)} claims hold" + (f", {n_fail} FAILED" if n_fail else ""))
    return 0 if report.ok else 1
