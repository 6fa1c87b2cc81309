"""``quadsafe tune``: autotune the gains of a scenario for its loop (4.63 with a delay margin) and write GAINS.json.

    quadsafe tune SCENARIO.yaml --out GAINS.json [--method multistart|dual_annealing|simulated_annealing]
                  [--seed S] [--margin-factor 1.5] [--box loop|seed] [--objective auto|ideal|loop]

Minimises w1 L_p + w2 L_v + w3 L_f (the scenario's ``tuning`` section: gain box,
weights, method, seed) for the scenario's vehicle, a_max and initial set
parameters, subject to the delay margin of the scenario's loop (``loop:`` section) being
at least ``--margin-factor`` x ``loop.latency`` (:func:`quadsafe_ros.bounds.loop_tuning.tune_for_loop`).
Prints one line with the gains, the certified bounds and the delay margin, and writes the
gains file (:mod:`quadsafe_ros.files.gains_file`), which records the loop, the margin and the
factor. Gains whose margin is below the declared latency are never written; a loop no gains
in the box admit is refused naming ``loop.latency`` and the largest latency that would work.

``--box seed`` searches the scenario's box as the thesis does (every gain in
[gain_lower, gain_upper]); the default ``loop`` lowers kw's lower edge to 1e-4 N m s
(:meth:`quadsafe_ros.bounds.autotune.GainBox.for_loop` says why).
"""

from __future__ import annotations

import argparse
from dataclasses import replace


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from quadsafe_ros.bounds.autotune import METHODS
    from quadsafe_ros.bounds.loop_tuning import DEFAULT_MARGIN_FACTOR, OBJECTIVES

    parser.add_argument("scenario", help="scenario YAML file, or a shipped scenario name (seed_5m, lab)")
    parser.add_argument("--out", "-o", required=True, help="GAINS.json to write")
    parser.add_argument(
        "--method", choices=METHODS, default=None, help="optimiser (default: the scenario's tuning.method)"
    )
    parser.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's tuning.seed)")
    parser.add_argument(
        "--margin-factor",
        type=float,
        default=DEFAULT_MARGIN_FACTOR,
        help=f"required delay margin as a multiple of loop.latency, >= 1 (default {DEFAULT_MARGIN_FACTOR})",
    )
    parser.add_argument(
        "--box",
        choices=("loop", "seed"),
        default="loop",
        help="gain box: 'loop' (the scenario's, kw's lower edge at 1e-4) or 'seed' (the scenario's as it is)",
    )
    parser.add_argument(
        "--objective",
        choices=OBJECTIVES,
        # 'ideal' by default: the loop's Lyapunov bounds (docs/loop_bounds.md) do not yet admit the
        # lab's loop (100 Hz, 20 ms, onboard), so minimising them would refuse every gain in the box.
        default="ideal",
        help="bounds to minimise: 'ideal' (Theorem 4.3.1, default), 'loop' (the loop's), 'auto' (the loop's when available)",
    )


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.bounds.autotune import GainBox
    from quadsafe_ros.bounds.hover_loop import describe_loop
    from quadsafe_ros.bounds.loop_tuning import tune_for_loop
    from quadsafe_ros.errors import QuadsafeError
    from quadsafe_ros.files.gains_file import save_gains
    from quadsafe_ros.files.outputs import check_output_file
    from quadsafe_ros.files.scenario import load_scenario

    check_output_file(args.out, "--out")  # before tuning; save_gains writes atomically at the end
    scenario = load_scenario(args.scenario)
    tuning = scenario.tuning if args.seed is None else replace(scenario.tuning, seed=args.seed)
    box = GainBox.for_loop(tuning) if args.box == "loop" else GainBox.from_tuning(tuning)
    loop = scenario.loop
    result = tune_for_loop(
        scenario.vehicle,
        scenario.limits,
        scenario.initial_set,
        tuning,
        loop,
        method=args.method,
        margin_factor=args.margin_factor,
        box=box,
        objective=args.objective,
    )
    margin = result.delay_margin_s
    if margin is None or margin < loop.latency:  # tune_for_loop refuses these already: never write one
        raise QuadsafeError(f"loop.latency: {loop.latency:g} s is above the tuned gains' delay margin {margin} s")
    # the arming gate must have room in the initial set under the loop's noise (docs/loop_bounds.md G8, G9)
    from quadsafe_ros.bounds.robust_gate import require_gate_admissible

    require_gate_admissible(result.bounds, loop)
    path = save_gains(args.out, result)
    g, b = result.gains, result.bounds
    # the loop's proven bound beside the thesis's (docs/loop_bounds.md section 10), for a hover: the
    # plan's own motion limits are checked by quadsafe plan
    from quadsafe_ros.bounds.loop_measurements import MotionLimits
    from quadsafe_ros.bounds.loop_report import margin_for_loop

    loop_text = margin_for_loop(b, loop, MotionLimits.hover()).text() + " (hover motion)"
    print(
        f"tuned {scenario.name} with {result.method} (seed {result.seed}) in {result.wall_time_s:.3f} s: "
        f"kp={g.kp:.6g} kv={g.kv:.6g} kR={g.kR:.6g} kw={g.kw:.6g} gamma1={result.gamma1:.4f} "
        f"gamma2={result.gamma2:.4f}; L_p={b.L_p:.4f} m L_v={b.L_v:.4f} m/s L_f={b.L_f:.4g} N "
        f"V2_bar={b.V2_bar:.4g}; delay margin {margin:.4g} s >= {result.margin_factor:g} x loop.latency "
        f"{loop.latency:g} s ({describe_loop(loop)}; minimised the {result.objective_bounds} bounds); wrote {path}; "
        f"{loop_text}"
    )
    return 0
