"""``quadsafe demo``: the thesis's pipeline end to end on one scenario, no ROS needed.

    quadsafe demo [SCENARIO] --out DIR [--runs N] [--force]

Runs, in order, the commands a user would type, stopping at the first failure:

1. ``quadsafe tune``    gains minimising the certified bound L_p (4.63)     -> DIR/gains.json
2. ``quadsafe plan``    safe tube (Algorithm 1) and Bezier trajectory (LP)  -> DIR/plan.json, plan.png
3. ``quadsafe verify``  the independent re-check of every claim of the plan
4. ``quadsafe certify --ideal`` N closed-loop Monte Carlo runs (thesis 5.1.4) -> DIR/cert.json, certificate/
5. ``quadsafe sil``     the node suite as separate processes over DDS, flying the plan,
                        every topic recorded                                 -> DIR/bag/
6. ``quadsafe report``  the flight and error-vs-bound figures from the bag   -> DIR/report/

The default scenario is the seed's 5 m reach-avoid task (``seed_5m``). A failed step leaves
no output of its own (each command stages its outputs); those of the steps before it stay.
"""

from __future__ import annotations

import argparse
import shutil
import time
from collections.abc import Callable
from pathlib import Path

from quadsafe_ros.errors import ParameterError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario", nargs="?", default="seed_5m", help="scenario file or shipped name (default seed_5m)"
    )
    parser.add_argument("--out", "-o", required=True, help="output directory")
    parser.add_argument("--runs", type=int, default=20, help="Monte Carlo certificate runs (default 20, thesis 5.1.4)")
    parser.add_argument("--force", action="store_true", help="replace DIR if it exists")
    parser.add_argument("--no-sil", action="store_true", help="stop after the certificate (no DDS graph)")


def _missing_folders(folder: Path) -> list[Path]:
    """``folder`` and its ancestors that do not exist yet, innermost first."""
    missing = []
    p = folder
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.cli import main
    from quadsafe_ros.files.outputs import check_output_folder

    if args.runs < 1:
        raise ParameterError("--runs", f"must be >= 1, got {args.runs}")
    out = check_output_folder(args.out, "--out")
    if out.exists() and any(out.iterdir()):
        if not args.force:
            raise ParameterError("--out", f"{out} exists and is not empty (use --force to replace it)")
        shutil.rmtree(out)
    created = _missing_folders(out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        code = _steps(args, out, main)
    except BaseException:
        _remove_if_empty(created)
        raise
    if code != 0:
        # Each failed step leaves nothing; the steps that passed keep their (valid) outputs, and
        # what the flight recorded stays. A folder this run made and nothing filled goes.
        _remove_if_empty(created)
    return code


def _remove_if_empty(folders: list[Path]) -> None:
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            break


def _steps(args: argparse.Namespace, out: Path, main: Callable[[list[str]], int]) -> int:
    gains, plan = out / "gains.json", out / "plan.json"
    steps: list[tuple[str, list[str]]] = [
        ("tune the gains (4.63)", ["tune", args.scenario, "--out", str(gains)]),
        (
            "plan the safe tube and trajectory (Algorithms 1-2)",
            ["plan", args.scenario, "--gains", str(gains), "--out", str(plan), "--plot", str(out / "plan.png")],
        ),
        ("verify the plan independently", ["verify", str(plan), "-q"]),
        (
            # The thesis's certificate (its ideal, continuous loop), as the seed reports it. The loop as
            # flown (`quadsafe certify` without --ideal) is not yet covered by a proven bound: issue 11,
            # docs/loop_bounds.md.
            f"certify the bounds with {args.runs} closed-loop runs (the thesis's ideal loop)",
            [
                "certify",
                "--ideal",
                str(plan),
                "--gains",
                str(gains),
                "--runs",
                str(args.runs),
                "--out",
                str(out / "cert.json"),
                "--plot",
                str(out / "certificate"),
                "--plot-points",
                "200000",
            ],
        ),
    ]
    if not args.no_sil:
        steps += [
            (
                "fly it in software-in-the-loop (separate node processes over DDS)",
                ["sil", args.scenario, "--plan", str(plan), "--bag", str(out / "bag")],
            ),
            ("draw the report from the bag", ["report", str(out / "bag"), "--out", str(out / "report")]),
        ]
    t_start = time.monotonic()
    for k, (title, argv) in enumerate(steps, 1):
        print(f"\n== [{k}/{len(steps)}] {title}: quadsafe {' '.join(argv)}", flush=True)
        code = main(argv)
        if code != 0:
            print(f"\nquadsafe demo: step {k} ({argv[0]}) failed with exit status {code}")
            return code
    print(f"\nquadsafe demo: all {len(steps)} steps passed in {time.monotonic() - t_start:.1f} s; outputs in {out}/")
    return 0
