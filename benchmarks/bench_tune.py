"""Gain-tuning benchmark (4.63): time and result of each method against the seed and a plain peer.

    python -m benchmarks.bench_tune [--quick] [--repeats N] [--peer-repeats M]

On the seed scenario (Crazyflie 2.1, gains in [0.001, 0.05], a_max = [0.1, 0.1, 9.9],
Psi_bar = 0.005, alpha_psi = 0.4, V1_bar = 1e-4; thesis 5.1.1-5.1.2) it prints, for
each of quadsafe's methods (multistart, dual_annealing, simulated_annealing), the
mean wall and CPU time over ``--repeats`` runs with seeds 0..N-1 and the best and
worst tuned L_p, and for the peer, plain ``scipy.optimize.dual_annealing`` on the
straightforward objective (the reference ``uniform_bounds``: explicit 6x6
matrices, numpy.linalg, one point per call) in the same run. Then the ratios, on
mean CPU time (this process's own work; on a shared machine wall time also
counts the other processes):

- against the seed's 0.8934 s (MATLAB simulannealbnd, mean of 100 runs, on an
  Intel i7-12700: another machine, and a wall time, so that ratio is indicative only), and
- against the peer (same machine, same run: the fair comparison).

The seed's own published L_p is 0.2589 m (its rounded gains give 0.333 m with
the formulas of seed-facts.md). The last lines give the tuned gains and, for
comparison, the older bound of Theorem 4.2.1 (4.14) at those gains.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
import scipy
from scipy.optimize import dual_annealing

from quadsafe_ros.bounds import theorem_421_bound
from quadsafe_ros.bounds.autotune import GAMMA_EPS, METHODS, autotune, straightforward_objective
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits, TuningParams

SEED_TIME_S = 0.8934  # thesis 5.1.2, i7-12700
SEED_L_P = 0.2589


def _peer(vehicle: VehicleParams, limits: Limits, cert: InitialSetParams, seed: int) -> tuple[float, float, float, int]:
    """Plain dual_annealing on the straightforward objective: (wall s, CPU s, L_p, evaluations)."""
    f = straightforward_objective(vehicle, limits, cert, (1.0, 0.0, 0.0))
    bounds = [(0.001, 0.05)] * 4 + [(GAMMA_EPS, 1.0 - GAMMA_EPS)] * 2
    t0, c0 = time.perf_counter(), time.process_time()
    res = dual_annealing(f, bounds, seed=np.random.default_rng(seed))
    return time.perf_counter() - t0, time.process_time() - c0, float(res.fun), int(res.nfev)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_tune", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 repeats per method, 1 for the peer")
    parser.add_argument("--repeats", type=int, default=None, help="runs per quadsafe method (default 20; --quick 3)")
    parser.add_argument("--peer-repeats", type=int, default=None, help="runs of the peer (default 3; --quick 1)")
    args = parser.parse_args(argv)
    repeats = args.repeats if args.repeats is not None else (3 if args.quick else 20)
    peer_repeats = args.peer_repeats if args.peer_repeats is not None else (1 if args.quick else 3)

    vehicle = VehicleParams()
    limits = Limits()
    cert = InitialSetParams()
    print(
        f"bench_tune: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    print("seed scenario: gains in [0.001, 0.05], weights (1, 0, 0) (minimise L_p)")
    print(f"seed (MATLAB simulannealbnd, i7-12700, mean of 100): {SEED_TIME_S:.4f} s, L_p = {SEED_L_P} m")

    peer = [_peer(vehicle, limits, cert, s) for s in range(peer_repeats)]
    peer_wall = statistics.fmean(p[0] for p in peer)
    peer_cpu = statistics.fmean(p[1] for p in peer)
    print(
        f"peer  scipy dual_annealing, straightforward objective: {peer_wall:.3f} s wall, {peer_cpu:.3f} s CPU "
        f"(mean of {peer_repeats}), L_p {min(p[2] for p in peer):.5f}..{max(p[2] for p in peer):.5f} m, "
        f"{statistics.fmean(p[3] for p in peer):.0f} evaluations"
    )

    print(
        f"{'method':<21}{'wall s':>8}{'CPU s':>8}{'min CPU':>9}{'L_p best':>10}{'L_p worst':>10}{'evals':>7}"
        f"{'seed/ours':>11}{'peer/ours':>11}"
    )
    for method in METHODS:
        walls: list[float] = []
        cpus: list[float] = []
        lps: list[float] = []
        evals: list[int] = []
        for s in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            res = autotune(vehicle, limits, cert, TuningParams(seed=s), method=method)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            lps.append(res.bounds.L_p)
            evals.append(res.evaluations)
        cpu = statistics.fmean(cpus)
        print(
            f"{method:<21}{statistics.fmean(walls):>8.3f}{cpu:>8.3f}{min(cpus):>9.3f}{min(lps):>10.5f}{max(lps):>10.5f}"
            f"{statistics.fmean(evals):>7.0f}{SEED_TIME_S / cpu:>10.1f}x{peer_cpu / cpu:>10.1f}x"
        )
        if max(lps) > SEED_L_P:
            print(f"  WARNING: {method} returned L_p {max(lps):.4f} m > the seed's {SEED_L_P} m for some seed")

    best = autotune(vehicle, limits, cert, TuningParams(seed=0))
    g, b = best.gains, best.bounds
    print(
        f"tuned (multistart, seed 0): kp={g.kp:.6g} kv={g.kv:.6g} kR={g.kR:.6g} kw={g.kw:.6g} "
        f"gamma1={best.gamma1:.4f} gamma2={best.gamma2:.4f}: L_p={b.L_p:.5f} m "
        f"L_v={b.L_v:.5f} m/s L_f={b.L_f:.5f} N V2_bar={b.V2_bar:.4e}"
    )
    old = theorem_421_bound(
        vehicle,
        g,
        b.c1,
        b.c2,
        V0=b.V1_bar + b.V2_bar,
        B=vehicle.mass * float(np.linalg.norm(limits.a_max_arr)),
        psi_bar=cert.psi_bar,
    )
    print(
        f"older bound of Theorem 4.2.1 (4.14) at these gains, V(0) = V1_bar + V2_bar: {old.e_p_max:.4f} m "
        f"(conditions {'hold' if old.conditions_hold else 'fail: ' + '; '.join(old.failed)})"
    )
    print(
        "ratios on mean CPU time (> 1: quadsafe is faster); seed/ours compares another machine's wall time"
        " (indicative only), peer/ours the same machine and run"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
