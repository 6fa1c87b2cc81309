"""``quadsafe verify``: re-check every claim of a plan against the scenario file it names.

    quadsafe verify PLAN.json [--scenario SCENARIO.yaml]

Checks against the scenario *file* the plan names (``scenario.source``), never only the copy the
plan embeds: a plan whose embedded copy differs from that file, whose copy does not match its
recorded sha256, or that names no file is refused (exit 2, naming the differing key) unless
``--scenario`` is given, and then that file wins
(:func:`~quadsafe_ros.files.plan_scenario.plan_scenario`). Prints each claim with PASS or FAIL;
exits 1 when any claim fails, 0 when all hold.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", help="PLAN.json written by `quadsafe plan`")
    parser.add_argument(
        "--scenario",
        default=None,
        help="scenario YAML to check against (default: the file the plan names; its embedded copy must equal it)",
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="print only failed claims and the summary")


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.files.plan_file import load_plan
    from quadsafe_ros.files.plan_scenario import plan_scenario
    from quadsafe_ros.planning.verifier import verify_plan

    plan = load_plan(args.plan)
    scenario, notes = plan_scenario(plan, args.scenario, args.plan)
    report = verify_plan(plan, scenario)
    where = args.scenario or f"{scenario.source} (the file the plan names)"
    print(f"plan {args.plan} against scenario {where}")
    for note in notes:
        print(f"note: {note}")
    for claim in report.claims:
        if not (args.quiet and claim.ok):
            print(claim)
    n_fail = len(report.failed)
    print(f"{len(report.claims) - n_fail}/{len(report.claims)} claims hold" + (f", {n_fail} FAILED" if n_fail else ""))
    return 0 if report.ok else 1
