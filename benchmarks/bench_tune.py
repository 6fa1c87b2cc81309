"""Gain-tuning benchmark (4.63): time and result of each method against the seed and a plain peer.

    python -m benchmarks.bench_tune [--quick] [--repeats N] [--peer-repeats M]

On the seed scenario (Crazyflie 2.1, gains in [0.001, 0.05], a_max = [0.1, 0.1, 9.9],
Psi_bar = 0.005, alpha_psi = 0.4, V1_bar = 1e-4; thesis 5.1.1-5.1.2) it prints, for
each of quadsafe's methods (multistart, dual_annealing, simulated_annealing), the
mean wall time over ``--repeats`` runs with seeds 0..N-1 and the worst and best
tuned L_p, and for the peer, plain ``scipy.optimize.dual_annealing`` on the
straightforward objective (the reference ``uniform_bounds``: explicit 6x6
matrices, numpy.linalg, one point per call) in the same run. Then the ratios:

- against the seed's 0.8934 s (MATLAB simulannealbnd, mean of 100 runs, on an
  Intel i7-12700: a different machine, so that ratio is indicative only), and
- against the peer (same machine, same run: the fair comparison).

The seed's own published L_p is 0.2589 m (its rounded gains give 0.333 m with
the formulas of seed-facts.md).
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

from quadsafe_ros.autotune import GAMMA_EPS, METHODS, autotune, straightforward_objective
from quadsafe_ros.config import CertificateParams, Limits, TuningConfig
from quadsafe_ros.uniform_bounds import theorem_421_bound
from quadsafe_ros.vehicle import VehicleParams

SEED_TIME_S = 0.8934  # thesis 5.1.2, i7-12700
SEED_L_P = 0.2589


def _peer(
    vehicle: VehicleParams, a_max: tuple[float, ...], cert: CertificateParams, seed: int
) -> tuple[float, float, int]:
    """Plain dual_annealing on the straightforward objective: (wall s, L_p, evaluations)."""
    f = straightforward_objective(vehicle, a_max, cert, (1.0, 0.0, 0.0))
    bounds = [(0.001, 0.05)] * 4 + [(GAMMA_EPS, 1.0 - GAMMA_EPS)] * 2
    t0 = time.perf_counter()
    res = dual_annealing(f, bounds, seed=np.random.default_rng(seed))
    return time.perf_counter() - t0, float(res.fun), int(res.nfev)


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
    cert = CertificateParams()
    print(
        f"bench_tune: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    print("seed scenario: gains in [0.001, 0.05], weights (1, 0, 0) (minimise L_p)")
    print(f"seed (MATLAB simulannealbnd, i7-12700, mean of 100): {SEED_TIME_S:.4f} s, L_p = {SEED_L_P} m")

    peer_times: list[float] = []
    peer_lp: list[float] = []
    peer_nfev: list[int] = []
    for s in range(peer_repeats):
        t, lp, nfev = _peer(vehicle, limits.a_max, cert, s)
        peer_times.append(t)
        peer_lp.append(lp)
        peer_nfev.append(nfev)
    peer_mean = statistics.fmean(peer_times)
    print(
        f"peer  scipy dual_annealing, straightforward objective: mean {peer_mean:.3f} s over {peer_repeats}, "
        f"L_p {min(peer_lp):.5f}..{max(peer_lp):.5f} m, {statistics.fmean(peer_nfev):.0f} evaluations"
    )

    print(f"{'method':<22}{'mean s':>9}{'min s':>9}{'L_p best':>11}{'L_p worst':>11}{'evals':>9}"
          f"{'seed/ours':>11}{'peer/ours':>11}")  # fmt: skip
    for method in METHODS:
        times: list[float] = []
        lps: list[float] = []
        evals: list[int] = []
        for s in range(repeats):
            t0 = time.perf_counter()
            res = autotune(vehicle, limits, cert, TuningConfig(seed=s), method=method)
            times.append(time.perf_counter() - t0)
            lps.append(res.bounds.L_p)
            evals.append(res.evaluations)
        mean = statistics.fmean(times)
        print(
            f"{method:<22}{mean:>9.3f}{min(times):>9.3f}{min(lps):>11.5f}{max(lps):>11.5f}{statistics.fmean(evals):>9.0f}"
            f"{SEED_TIME_S / mean:>10.1f}x{peer_mean / mean:>10.1f}x"
        )
        if max(lps) > SEED_L_P:
            print(f"  WARNING: {method} returned L_p {max(lps):.4f} m > the seed's {SEED_L_P} m for some seed")
    best = autotune(vehicle, limits, cert, TuningConfig(seed=0))
    g = best.gains
    print(
        f"tuned (multistart, seed 0): kp={g.kp:.6g} kv={g.kv:.6g} kR={g.kR:.6g} kw={g.kw:.6g} "
        f"gamma1={best.gamma1:.4f} gamma2={best.gamma2:.4f}: L_p={best.bounds.L_p:.5f} m "
        f"L_v={best.bounds.L_v:.5f} m/s L_f={best.bounds.L_f:.5f} N V2_bar={best.bounds.V2_bar:.4e}"
    )
    b = best.bounds
    old = theorem_421_bound(
        vehicle, g, b.c1, b.c2, V0=b.V1_bar + b.V2_bar, B=vehicle.mass * float(np.linalg.norm(limits.a_max_arr)),
        psi_bar=cert.psi_bar,
    )  # fmt: skip
    print(
        f"older bound of Theorem 4.2.1 (4.14) at these gains, V(0) = V1_bar + V2_bar: {old.e_p_max:.4f} m "
        f"(conditions {'hold' if old.conditions_hold else 'fail: ' + '; '.join(old.failed)})"
    )
    print("ratios > 1 mean quadsafe is faster; seed/ours compares different machines (indicative only)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
