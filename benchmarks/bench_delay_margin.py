"""Delay margin and tuning for the loop (issue 11): the margins of three gain sets, what a margin costs in L_p, and the CPU time.

    python -m benchmarks.bench_delay_margin [--quick] [--repeats N]

On the seed scenario (Crazyflie 2.1, a_max = [0.1, 0.1, 9.9], Psi_bar = 0.005, alpha_psi = 0.4,
V1_bar = 1e-4) at 100 Hz, it prints:

1. the delay margin (the largest pose-to-command latency with the lifted, sampled loop
   stable, bounds/delay_margin.py) of the seed's gains (thesis 5.1.2: kp = 0.05, kv = 0.03,
   kR = 0.005, kw = 0.001), of the previous tuned gains (the thesis's problem on the seed's box,
   multistart seed 0) and of the loop-tuned gains (``quadsafe tune``: margin >= 1.5 x 20 ms), for
   body rates from mocap (offboard), from a gyro (offboard), the exact state (offboard), and the
   onboard firmware loop (the default), with the L_p each achieves; issue 11 measured 2.2 ms
   (mocap), 29.9 ms (gyro), 14.3 ms (exact) for the tuned gains, and the seed's gains flying
   10 ms but not 20 ms with mocap rates;
2. what a margin costs: L_p minimised subject to margins of 5 and 10 ms (mocap rates) and
   20 and 30 ms (gyro rates), on the seed's box and on the loop box (kw's lower edge at 1e-4);
   issue 11: 0.2179 m, 0.2518 m (mocap, seed box), 0.2123 m (gyro, 20 ms: free);
3. the CPU time of one spectral radius, one delay margin and one tuning (mean over
   ``--repeats`` seeds), against the thesis's problem alone.

Times are CPU seconds of this process (OpenBLAS's worker threads count too: on a loaded
2-core machine they spin on these small matrices, and ``OPENBLAS_NUM_THREADS=1``, printed with
the figures when set, gives the steadier figures).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
import scipy

from quadsafe_ros.bounds.autotune import GainBox, autotune
from quadsafe_ros.bounds.delay_margin import delay_margin, spectral_radius
from quadsafe_ros.bounds.loop_tuning import tune_for_loop
from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams, TuningParams

SEED_GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)
SEED_GAMMAS = (0.5468, 0.6124)
ISSUE = {"mocap": 0.0022, "gyro": 0.0299, "exact": 0.0143}
LOOPS = {
    "mocap": (LoopParams(mode="offboard", rate_source="mocap"), "loop"),
    "gyro": (LoopParams(mode="offboard", rate_source="gyro"), "loop"),
    "exact": (LoopParams(mode="offboard"), "exact"),
    "onboard": (LoopParams(), "loop"),
}


def _cpu(f, repeats: int) -> tuple[float, object]:  # type: ignore[no-untyped-def]
    out = None
    c0 = time.process_time()
    for _ in range(repeats):
        out = f()
    return (time.process_time() - c0) / repeats, out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_delay_margin", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--quick", action="store_true", help="1 tuning repeat, fewer constrained figures")
    parser.add_argument(
        "--repeats", type=int, default=None, help="tuning runs per figure of part 3 (default 5; --quick 1)"
    )
    args = parser.parse_args(argv)
    repeats = args.repeats if args.repeats is not None else (1 if args.quick else 5)

    vehicle, limits, cert, tuning = VehicleParams(), Limits(), InitialSetParams(), TuningParams()
    print(
        f"bench_delay_margin: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, load average "
        f"{os.getloadavg()[0]:.2f}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}"
    )

    # 1. margins of three gain sets
    previous = autotune(vehicle, limits, cert, tuning)
    sets: dict[str, tuple[ControlGains, float]] = {
        "seed (thesis 5.1.2)": (SEED_GAINS, uniform_bounds(vehicle, SEED_GAINS, *SEED_GAMMAS, limits, cert).L_p),
        "previous tuned (ideal, seed box)": (previous.gains, previous.bounds.L_p),
    }
    for name in ("mocap", "gyro", "onboard"):
        loop = LOOPS[name][0]
        try:
            res = tune_for_loop(vehicle, limits, cert, tuning, loop)
            sets[f"loop-tuned for {name} (1.5 x 20 ms)"] = (res.gains, res.bounds.L_p)
        except Exception as exc:
            print(f"loop-tuned for {name}: refused: {exc}")
    print("\n1. delay margin (ms) at 100 Hz, 20 ms declared; issue 11's figures for the tuned gains in brackets")
    print(f"{'gains':<38}{'L_p m':>8}" + "".join(f"{k:>10}" for k in LOOPS) + "   kp, kv, kR, kw")
    for name, (g, lp) in sets.items():
        cells = "".join(
            f"{delay_margin(g, vehicle, loop, measurement=meas) * 1e3:>10.2f}"  # type: ignore[arg-type]
            for loop, meas in LOOPS.values()
        )
        print(f"{name:<38}{lp:>8.4f}{cells}   {g.kp:.4g}, {g.kv:.4g}, {g.kR:.4g}, {g.kw:.4g}")
    print(f"{'(issue 11, tuned gains)':<46}" + "".join(f"{ISSUE[k] * 1e3:>10.1f}" for k in ISSUE))

    # 2. what a margin costs
    print("\n2. L_p (m) minimised subject to a delay margin; issue 11 in brackets")
    cases = [("mocap", 0.005, 0.2179), ("mocap", 0.010, 0.2518), ("gyro", 0.020, 0.2123), ("gyro", 0.030, None)]
    if args.quick:
        cases = cases[1:3]
    for source, margin, issue in cases:
        loop = LoopParams(mode="offboard", rate_source=source, latency=margin)
        row = []
        for box in (GainBox.from_tuning(tuning), GainBox.for_loop(tuning)):
            c0 = time.process_time()
            res = tune_for_loop(vehicle, limits, cert, tuning, loop, margin_factor=1.0, box=box, objective="ideal")
            g = res.gains
            row.append(f"{res.bounds.L_p:.4f} (kR {g.kR:.4g}, kw {g.kw:.4g}, {time.process_time() - c0:.2f} s)")
        tag = f" [{issue}]" if issue else ""
        print(f"  {source:<5} margin >= {margin * 1e3:4.0f} ms{tag:<9}: seed box {row[0]};  loop box {row[1]}")

    # 3. CPU time
    print(f"\n3. CPU time (mean of {repeats} tuning runs, seeds 0..{repeats - 1})")
    g = previous.gains
    for name, (loop, meas) in LOOPS.items():
        t_rho, _ = _cpu(lambda loop=loop, meas=meas: spectral_radius(g, vehicle, loop, 0.02, measurement=meas), 50)
        t_dm, _ = _cpu(lambda loop=loop, meas=meas: delay_margin(g, vehicle, loop, measurement=meas), 10)
        print(f"  {name:<8} spectral radius at 20 ms {t_rho * 1e3:6.2f} ms, delay margin {t_dm * 1e3:6.2f} ms")
    ideal = [_cpu(lambda s=s: autotune(vehicle, limits, cert, TuningParams(seed=s)), 1)[0] for s in range(repeats)]
    print(f"  tuning, the thesis's problem (no margin):            {statistics.fmean(ideal):.3f} s")
    for name in ("onboard", "gyro", "mocap"):
        loop = LOOPS[name][0]
        times = []
        for s in range(repeats):
            t, _ = _cpu(lambda s=s, loop=loop: tune_for_loop(vehicle, limits, cert, TuningParams(seed=s), loop), 1)
            times.append(t)
        print(f"  tuning for the loop, {name:<8} (margin >= 30 ms):    {statistics.fmean(times):.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
