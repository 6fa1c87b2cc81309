"""``quadsafe tune``: autotune the gains of a scenario (4.63) and write GAINS.json.

    quadsafe tune SCENARIO.yaml --out GAINS.json [--method multistart|dual_annealing|simulated_annealing] [--seed S]

Minimises w1 L_p + w2 L_v + w3 L_f (the scenario's ``tuning`` section: gain box,
weights, method, seed) for the scenario's vehicle, a_max and initial set
parameters, prints one line with the gains and the certified bounds, and writes
the gains file (:mod:`quadsafe_ros.files.gains_file`).
"""

from __future__ import annotations

import argparse
from dataclasses import replace


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from quadsafe_ros.bounds.autotune import METHODS

    parser.add_argument("scenario", help="scenario YAML file, or a shipped scenario name (seed_5m, lab)")
    parser.add_argument("--out", "-o", required=True, help="GAINS.json to write")
    parser.add_argument(
        "--method", choices=METHODS, default=None, help="optimiser (default: the scenario's tuning.method)"
    )
    parser.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's tuning.seed)")


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.bounds.autotune import autotune
    from quadsafe_ros.files.gains_file import save_gains
    from quadsafe_ros.files.outputs import check_output_file
    from quadsafe_ros.files.scenario import load_scenario

    check_output_file(args.out, "--out")  # before tuning; save_gains writes atomically at the end
    scenario = load_scenario(args.scenario)
    tuning = scenario.tuning if args.seed is None else replace(scenario.tuning, seed=args.seed)
    result = autotune(scenario.vehicle, scenario.limits, scenario.initial_set, tuning, method=args.method)
    path = save_gains(args.out, result)
    g, b = result.gains, result.bounds
    print(
        f"tuned {scenario.name} with {result.method} (seed {result.seed}) in {result.wall_time_s:.3f} s: "
        f"kp={g.kp:.6g} kv={g.kv:.6g} kR={g.kR:.6g} kw={g.kw:.6g} gamma1={result.gamma1:.4f} "
        f"gamma2={result.gamma2:.4f}; L_p={b.L_p:.4f} m L_v={b.L_v:.4f} m/s L_f={b.L_f:.4g} N "
        f"V2_bar={b.V2_bar:.4g}; wrote {path}"
    )
    return 0
