"""Certificate of the loop as flown (issue 11): sampled-loop throughput, 1000 runs, worst ratios per loop.

    python -m benchmarks.bench_certify_loop [--quick] [--plan PLAN.json] [--runs N] [--workers K]

On the seed_5m mission (planned here with the tuned gains unless ``--plan`` is given; about
27 s of flight) it prints

1. the sampled loop's throughput, run-seconds of flight per wall second, for a batch of 250
   runs over 5 s, onboard (the firmware's Lee at 500 Hz) and offboard (2.23 at 100 Hz), in
   one process, next to the thesis's ideal loop (``simulate``, lie_rk4 at 5 ms);
2. the wall time of ``certify`` with ``--runs`` (default 1000, in chunks of 500) runs of the
   full mission flying the lab's loop (onboard, 100 Hz, 20 ms, 0.5 mm + 2 mrad, gyro rates)
   with ``--workers`` processes (default 0: one per CPU); ``--quick`` times one chunk of 250
   runs over a quarter of the flight and extrapolates (said so: the cost is per event, so a
   chunk costs nearly the same whatever its size);
3. the worst ratio observed / bound per check and the conservatism bound / worst of ||e_p||,
   over ``--table-runs`` runs of the full mission, for the ideal loop and for the lab's loop
   onboard and offboard, with gyro and mocap-estimated rates, at 20 ms and 10 ms. Every loop
   is checked against the thesis's ideal-loop bounds (L_p, L_v, L_f, norm_p L(V1(0), V2(0), t))
   unless ``quadsafe_ros.bounds.loop_bounds`` exists, in which case its bounds are used.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace
from typing import Any

import numpy as np

from quadsafe_ros.bounds.initial_set import sample_certified_initial_states
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.cli.certify import loop_bounds_for
from quadsafe_ros.crazyflie.onboard_firmware import firmware_lee_law
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.plan_file import load_plan
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.planning.pipeline import plan_mission
from quadsafe_ros.sim import simulate, simulate_loop
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory
from quadsafe_ros.validation.monte_carlo import Certificate, certify

LAB_LOOP = LoopParams()  # onboard, 100 Hz, 20 ms, 0.5 mm + 2 mrad, gyro rates 0.01 rad/s, firmware 500 Hz


def _loop_bounds_or_none(b: Any, loop: LoopParams, traj: Any) -> Any:
    """The loop's bounds where they cover the loop, else None (the ideal bounds are checked), as certify does."""
    try:
        return loop_bounds_for(b, loop, traj)
    except ParameterError:
        return None


def _certify(
    traj: DesiredTrajectory,
    b: UniformBounds,
    loop: LoopParams | None,
    runs: int,
    workers: int,
    *,
    chunk: int = 250,
    t_final: float | None = None,
) -> Certificate:
    law = firmware_lee_law(b) if loop is not None and loop.mode == "onboard" else None
    checked = None if loop is None else _loop_bounds_or_none(b, loop, traj)
    return certify(
        traj,
        b,
        runs=runs,
        seed=0,
        loop=loop,
        loop_bounds=checked,
        onboard_law=law,
        workers=workers,
        chunk=chunk,
        t_final=t_final,
        keep_series=0,
    )


def _throughput(traj: DesiredTrajectory, b: UniformBounds, n: int, seconds: float) -> None:
    x0 = sample_certified_initial_states(traj, b, n, np.random.default_rng(0)).states
    print(f"\n1. throughput, {n} runs x {seconds:g} s, one process (run-seconds of flight per wall second)")
    t0 = time.perf_counter()
    simulate(x0, traj, b.gains, b.vehicle, t_final=seconds)
    ideal = n * seconds / (time.perf_counter() - t0)
    print(f"   ideal loop (simulate, lie_rk4 5 ms, (2.23) at every stage) {ideal:8.0f}")
    for name, loop in (
        ("onboard, Lee at 500 Hz", LAB_LOOP),
        ("offboard, (2.23) at 100 Hz", replace(LAB_LOOP, mode="offboard", latency=0.01)),
    ):
        law = firmware_lee_law(b) if loop.mode == "onboard" else None
        t0 = time.perf_counter()
        r = simulate_loop(
            x0, traj, b.gains, b.vehicle, loop, rng=np.random.default_rng(1), t_final=seconds, onboard_law=law
        )
        wall = time.perf_counter() - t0
        print(
            f"   sampled loop, {name:28s} {n * seconds / wall:8.0f}   "
            f"({r.stats['events']} events, {r.stats['steps']} RK4 steps, {wall:.1f} s)"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_certify_loop", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument(
        "--quick", action="store_true", help="one chunk over a quarter flight (extrapolated), 5-run table"
    )
    parser.add_argument("--plan", default=None, help="PLAN.json (default: plan seed_5m now)")
    parser.add_argument("--runs", type=int, default=None, help="runs of the timed certificate (default 1000)")
    parser.add_argument("--workers", type=int, default=0, help="processes (0: one per CPU)")
    parser.add_argument("--table-runs", type=int, default=None, help="runs per row of the ratio table (default 20)")
    args = parser.parse_args(argv)
    runs = args.runs if args.runs is not None else 1000
    table_runs = args.table_runs if args.table_runs is not None else (5 if args.quick else 20)

    if args.plan is None:
        scenario = load_scenario("seed_5m")
        plan = plan_mission(scenario)
    else:
        plan = load_plan(args.plan)
        scenario = plan.load_scenario()
    b = plan.gains_file(scenario.vehicle).bounds
    traj = plan.trajectory
    print(
        f"bench_certify_loop: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, numpy {np.__version__}, load average {os.getloadavg()[0]:.2f}"
    )
    print(
        f"plan {scenario.name}: T = {plan.duration:.2f} s, gains {b.gains}, L_p {b.L_p:.4f} m, L_v {b.L_v:.4f} m/s; "
        f"loop bounds module: {'present' if _loop_bounds_or_none(b, LAB_LOOP, traj) is not None else 'absent or not admissible (ideal bounds checked)'}"
    )

    _throughput(traj, b, 250, 2.0 if args.quick else 5.0)

    # The sampled loop's cost is mostly per event (a firmware tick costs about the same for 100 runs
    # as for 250), so a batch is timed whole: --quick times one chunk over a quarter of the flight.
    chunk = 500
    if args.quick:
        chunk, t_run = 250, plan.duration / 4.0
        runs = chunk
    else:
        t_run = plan.duration
    print(f"\n2. certify, {runs} runs x {t_run:.2f} s, lab loop onboard, chunks of {chunk}, workers={args.workers}")
    t0 = time.perf_counter()
    cert = _certify(traj, b, LAB_LOOP, runs, args.workers, chunk=chunk, t_final=t_run)
    wall = time.perf_counter() - t0
    scale = (1000 / runs) * (plan.duration / t_run)
    note = (
        "measured"
        if scale == 1.0
        else f"extrapolated x{scale:g}: {1000 // runs} chunks of {runs} runs over the whole {plan.duration:.1f} s"
    )
    print(
        f"   {wall:.1f} s for {runs} runs ({runs * t_run / wall:.0f} run-s of flight per s); 1000 runs of the "
        f"{plan.duration:.1f} s mission: {wall * scale:.0f} s = {wall * scale / 60:.1f} min ({note})"
    )
    cons = cert.conservatism()
    print(
        f"   worst ratio e_p {cert.worst()['e_p']:.3f} (conservatism {cons['e_p']:.2f}), e_v {cert.worst()['e_v']:.3f}, "
        f"f {cert.worst()['f']:.3f}, p(t) {cert.worst()['p(t)']:.3f}; {'CERTIFIED' if cert.certified else 'NOT CERTIFIED'}"
    )

    print(f"\n3. worst observed/bound over {table_runs} runs x {plan.duration:.2f} s (> 1: the bound is broken)")
    rows: list[tuple[str, LoopParams | None]] = [
        ("ideal loop (thesis)", None),
        ("lab: onboard, gyro, 20 ms", LAB_LOOP),
        ("onboard, gyro, 10 ms", replace(LAB_LOOP, latency=0.01)),
        ("offboard, gyro, 20 ms", replace(LAB_LOOP, mode="offboard")),
        ("offboard, gyro, 10 ms", replace(LAB_LOOP, mode="offboard", latency=0.01)),
        ("offboard, mocap rates, 20 ms", replace(LAB_LOOP, mode="offboard", rate_source="mocap")),
        ("offboard, mocap rates, 5 ms", replace(LAB_LOOP, mode="offboard", rate_source="mocap", latency=0.005)),
    ]
    print(f"   {'loop':32s} {'e_p':>8s} {'e_v':>8s} {'f':>8s} {'L(t)':>8s}  {'L_p/worst':>9s}  wall")
    for name, loop in rows:
        t0 = time.perf_counter()
        c = _certify(traj, b, loop, table_runs, args.workers)
        w = c.worst()
        tv = w["V"] if loop is None else w["p(t)"]
        cells = " ".join(f"{w[k]:8.3g}" for k in ("e_p", "e_v", "f"))
        failed = f", {int(c.failed.sum())} runs failed" if c.failed.any() else ""
        print(
            f"   {name:32s} {cells} {tv:8.3g}  {c.conservatism()['e_p']:9.3g}  {time.perf_counter() - t0:.1f} s{failed}"
        )
    print("   (L(t): sqrt(V) <= L(V1(0), V2(0), t) (4.48) for the ideal loop, ||e_p|| <= norm_p L(...) for the others)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
