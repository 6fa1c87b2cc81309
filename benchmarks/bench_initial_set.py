"""Certified initial set benchmark: Figure 5.7's one-million-point classification and the 5.1.4 sampler.

    python -m benchmarks.bench_initial_set [--quick] [--points N] [--samples M]

With the tuned gains of the seed scenario (multistart, seed 0) it prints

1. the wall time of classifying ``--points`` (default 10^6) position errors
   e_p(0) ~ U(0.08 [-1,1]^3) with the other errors zero against (4.62), as in
   thesis Figure 5.7, the fraction found safe and the exact fraction (a ball of
   radius sqrt(2 V1_bar / kp) in the box), and the points per second;
2. the wall time of drawing ``--samples`` (default 1000) certified initial states
   with the sampler of thesis 5.1.4 along a hover at the seed's start, the
   number of candidates drawn and the acceptance rate.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np

from quadsafe_ros.bounds.autotune import autotune
from quadsafe_ros.bounds.initial_set import classify_position_errors, sample_certified_initial_states
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits, TuningParams
from quadsafe_ros.trajectories.reference import Hover


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_initial_set", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--quick", action="store_true", help="10^5 points, 200 samples")
    parser.add_argument("--points", type=int, default=None)
    parser.add_argument("--samples", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=5, help="timing repeats (the minimum and mean are printed)")
    args = parser.parse_args(argv)
    n_points = args.points if args.points is not None else (100_000 if args.quick else 1_000_000)
    n_samples = args.samples if args.samples is not None else (200 if args.quick else 1000)

    vehicle = VehicleParams()
    cert = InitialSetParams()
    bounds = autotune(vehicle, Limits(), cert, TuningParams(seed=0)).bounds
    print(
        f"bench_initial_set: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, numpy {np.__version__}, load average {os.getloadavg()[0]:.2f}"
    )
    print(f"tuned gains {bounds.gains}, V1_bar = {cert.V1_bar}")

    times = []
    safe = np.zeros(0, dtype=bool)
    for r in range(args.repeats):
        t0 = time.perf_counter()
        _, safe = classify_position_errors(bounds, np.random.default_rng(r), n=n_points)
        times.append(time.perf_counter() - t0)
    radius = math.sqrt(2 * cert.V1_bar / bounds.gains.kp)
    exact = (4 / 3 * math.pi * radius**3) / 0.16**3 if radius <= 0.08 else float("nan")
    print(
        f"Figure 5.7: {n_points} points classified in {min(times) * 1e3:.1f} ms (min), {np.mean(times) * 1e3:.1f} ms "
        f"(mean of {args.repeats}) = {n_points / min(times) / 1e6:.1f} M points/s (sampling included); "
        f"safe fraction {safe.mean():.5f} (exact {exact:.5f}, ball radius {radius:.4f} m)"
    )

    t0 = time.perf_counter()
    sample = sample_certified_initial_states(Hover([0.5, 0.5, 1.0]), bounds, n_samples, np.random.default_rng(0))
    wall = time.perf_counter() - t0
    print(
        f"5.1.4 sampler: {n_samples} certified initial states in {wall * 1e3:.1f} ms, "
        f"{sample.draws} candidates drawn (acceptance {sample.acceptance_rate:.4f}), "
        f"{sample.draws / wall / 1e3:.0f} k candidates/s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
