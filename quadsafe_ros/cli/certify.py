"""``quadsafe certify``: Monte Carlo certificate of the tracking bounds along a plan (thesis 5.1.4-5.1.5).

    quadsafe certify PLAN.json [--gains GAINS.json] --runs N --seed S --out CERT.json
                     [--ideal] [--method lie_rk4|rk45] [--workers K] [--plot DIR]

Samples N certified initial states (4.62) around the plan's start and simulates them
along the plan's trajectory. The scenario is the file the plan names, as for ``quadsafe verify``
(its embedded copy must equal it), or ``--scenario FILE``.

By default the runs fly **the loop as flown**: the ``loop:`` section of the scenario the plan
embeds (:class:`~quadsafe_ros.parameters.LoopParams`; zero-order hold at the control rate,
the latency exact in time, mocap and gyro errors within their bounds, the estimator, and in
``onboard`` mode the firmware's Lee controller at its own rate:
:func:`~quadsafe_ros.sim.sampled_loop.simulate_loop`), and every sample is checked against
||e_p|| <= L_p, ||e_v|| <= L_v, ||kp e_p + kv e_v|| <= L_f and ||e_p(t)|| <=
position_bound(V1(0), V2(0), t): the loop's bounds (``quadsafe_ros.bounds.loop_bounds``) where
they exist, else the thesis's (norm_p L(V1(0), V2(0), t) for the last).

``--ideal`` certifies the thesis's loop instead (continuous time, exact state), with the five
checks of 5.1.4-5.1.5 (adding V2(t) <= V2(0) e^(-2 beta t) and sqrt(V(t)) <= L(V1(0), V2(0), t)).
Both check the assumptions (4.34) and Corollary 3 along the trajectory
(:mod:`quadsafe_ros.validation.monte_carlo`). Prints one line (the verdict, the worst ratio
observed / bound and the conservatism bound / worst observed per check) and writes
CERT.json, which records the loop; ``--plot DIR`` also writes figures like the thesis's
5.4, 5.7 and 5.8.

Exit status: 0 certified, 1 not certified (a violation, a failed run, a NaN, a
broken assumption), 2 bad input (including a loop the bounds cannot cover).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from quadsafe_ros.bounds.uniform_bounds import UniformBounds
    from quadsafe_ros.files.outputs import RunOutputs
    from quadsafe_ros.parameters import LoopParams
    from quadsafe_ros.validation.loop_checks import LoopBoundsLike

LOOP_BOUNDS_MODULE = "quadsafe_ros.bounds.loop_bounds"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", help="PLAN.json from `quadsafe plan`")
    parser.add_argument("--gains", default=None, help="GAINS.json (default: the gains embedded in the plan)")
    parser.add_argument(
        "--scenario",
        default=None,
        help="scenario YAML (default: the file the plan names; its embedded copy must equal it, as for verify)",
    )
    parser.add_argument("--runs", type=int, default=20, help="closed-loop runs (default 20, as thesis 5.1.4)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the initial-state sampler (default 0)")
    parser.add_argument("--out", "-o", required=True, help="CERT.json to write")
    parser.add_argument(
        "--ideal",
        action="store_true",
        help="certify the thesis's ideal loop (continuous time, exact state) instead of the scenario's loop",
    )
    parser.add_argument("--method", choices=("lie_rk4", "rk45"), default="lie_rk4", help="integrator (default lie_rk4)")
    parser.add_argument(
        "--dt", type=float, default=0.005, help="lie_rk4 step (the longest sub-step), s (default 0.005)"
    )
    parser.add_argument(
        "--noise",
        choices=("uniform", "truncated_normal"),
        default="uniform",
        help="how the loop's measurement errors are drawn within their bounds (default uniform)",
    )
    parser.add_argument("--pwm", action="store_true", help="offboard: pass each command through the motors' PWM path")
    parser.add_argument("--workers", type=int, default=1, help="processes per chunk (0: one per CPU; default 1)")
    parser.add_argument("--record-dt", type=float, default=None, help="check interval, s (default 0.05)")
    parser.add_argument("--chunk", type=int, default=250, help="runs simulated together (memory; default 250)")
    parser.add_argument(
        "--t-final", type=float, default=None, help="stop after this many seconds (default: the plan's T)"
    )
    parser.add_argument("--plot", default=None, metavar="DIR", help="write figures 5.4, 5.7, 5.8 as PNG into DIR")
    parser.add_argument("--plot-points", type=int, default=1_000_000, help="points of figure 5.7 (default 10^6)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def loop_bounds_for(bounds: UniformBounds, loop: LoopParams, trajectory: Any) -> LoopBoundsLike | None:
    """The loop's bounds from ``quadsafe_ros.bounds.loop_bounds`` where that module exists, else None.

    Imported by name so that ``certify`` picks them up as soon as they are part of the package;
    a loop they cannot cover raises their LoopNotAdmissible (exit status 2).
    """
    try:
        module = importlib.import_module(LOOP_BOUNDS_MODULE)
    except ModuleNotFoundError as exc:
        if exc.name != LOOP_BOUNDS_MODULE:
            raise
        return None
    motion = module.MotionLimits.of_trajectory(trajectory)  # the plan's own |p_d''| .. |p_d^(5)|
    # the linear comparison (docs/loop_bounds.md section 10): the tightest proven structure
    result: LoopBoundsLike = module.loop_bounds(bounds, loop, motion=motion, structure="linear")
    return result


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.files.outputs import RunOutputs

    # Outputs are checked before the (long) certificate, staged, and renamed into place only
    # once the certificate and its figures are complete: a failed run leaves neither.
    with RunOutputs() as outputs:
        staged = outputs.file(args.out, "--out")
        staged_plots = outputs.folder(args.plot, "--plot", figures=True) if args.plot else None
        return _run(args, outputs, staged, staged_plots)


def _run(args: argparse.Namespace, outputs: RunOutputs, staged: Path, staged_plots: Path | None) -> int:
    from quadsafe_ros.crazyflie.onboard_firmware import firmware_lee_law
    from quadsafe_ros.errors import ParameterError, QuadsafeError
    from quadsafe_ros.files.atomic import write_json_atomic
    from quadsafe_ros.files.gains_file import load_gains
    from quadsafe_ros.files.plan_file import load_plan
    from quadsafe_ros.files.plan_scenario import plan_scenario
    from quadsafe_ros.validation.monte_carlo import certify

    plan = load_plan(args.plan)
    scenario, notes = plan_scenario(plan, args.scenario, args.plan)
    for note in notes:
        print(f"quadsafe certify: note: {note}", file=sys.stderr)
    vehicle = scenario.vehicle
    planned = plan.gains_file(vehicle)
    gains_file = planned if args.gains is None else load_gains(args.gains, vehicle)
    b, pb = gains_file.bounds, planned.bounds
    # The plan's obstacles were inflated by the L_p of its gains (3.1)-(3.4) and its derivative
    # bounds use their L_v, L_f: a certificate for other gains would certify a different mission.
    if (
        (b.gains, b.gamma1, b.gamma2) != (pb.gains, pb.gamma1, pb.gamma2)
        or b.a_max != pb.a_max
        or b.initial_set != pb.initial_set
    ):
        raise QuadsafeError(
            f"{args.gains}: these gains (L_p = {b.L_p:.4f} m) are not the gains {args.plan} was planned for "
            f"(L_p = {pb.L_p:.4f} m, margin {plan.margin:.4f} m); re-plan with `quadsafe plan --gains {args.gains}`"
        )
    if b.L_p > plan.margin * (1 + 1e-9):
        raise QuadsafeError(
            f"{args.plan}: margin {plan.margin:.4f} m is smaller than the certified L_p = {b.L_p:.4f} m"
        )
    loop = None if args.ideal else scenario.loop
    checked = None
    if loop is not None:
        # the arming gate must have room in the initial set under the loop's noise (docs/loop_bounds.md G8, G9)
        from quadsafe_ros.bounds.robust_gate import require_gate_admissible

        require_gate_admissible(b, loop)
        try:
            checked = loop_bounds_for(b, loop, plan.trajectory)
        except ParameterError as exc:  # LoopNotAdmissible: no proven bound covers this loop yet
            print(
                f"quadsafe certify: the loop's bounds do not cover this loop ({exc}); "
                "its samples are checked against the thesis's bounds",
                file=sys.stderr,
            )
    if checked is not None and float(checked.L_p) > plan.margin * (1 + 1e-9):
        raise QuadsafeError(
            f"{args.plan}: margin {plan.margin:.4f} m is smaller than the loop's L_p = {float(checked.L_p):.4f} m; "
            "re-plan for the loop (`quadsafe plan`) or certify the thesis's loop with --ideal"
        )
    law = None
    if loop is not None and loop.mode == "onboard":
        L_p = b.L_p if checked is None else float(checked.L_p)
        L_v = b.L_v if checked is None else float(checked.L_v)
        law = firmware_lee_law(b, L_p=L_p, L_v=L_v)

    cert = certify(
        plan.trajectory,
        b,
        runs=args.runs,
        seed=args.seed,
        method=args.method,
        dt=args.dt,
        record_dt=args.record_dt,
        chunk=args.chunk,
        t_final=args.t_final,
        progress=not args.no_progress and sys.stderr.isatty(),
        loop=loop,
        loop_bounds=checked,
        onboard_law=law,
        noise=args.noise,
        pwm=args.pwm,
        workers=args.workers,
    )
    doc = cert.to_dict()
    doc["plan"] = str(args.plan)
    doc["gains_file"] = None if args.gains is None else str(args.gains)
    doc["margin"] = plan.margin
    write_json_atomic(staged, doc, indent=1)
    names: list[str] = []
    if staged_plots is not None:
        from quadsafe_ros.plots.certificate_plots import save_certificate_plots

        paths = save_certificate_plots(staged_plots, cert, n_points=args.plot_points, seed=args.seed)
        names = [str(Path(args.plot) / p.name) for p in paths]
    outputs.commit()
    print(f"{cert.summary()}; wrote {args.out}")
    if names:
        print("plots: " + ", ".join(names))
    return 0 if cert.certified else 1
