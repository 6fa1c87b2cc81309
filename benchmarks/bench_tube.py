"""Safe-tube benchmark: planning time and box count on the seed's scenario, against the seed.

    python -m benchmarks.bench_tube [--quick] [--seeds N] [--scenario NAME_OR_PATH]

For the margins p_safe = 0.2589 m (the seed's L_p) and 0.212 m (what a global optimiser of the
gains reaches, seed-facts.md), and for both readings of the safe box (``slab``, the default, and
``cube``, the inf-norm reading of S; see quadsafe_ros/planning/safe_tube.py), it runs the modified RRT
(Algorithm 1) with the scenario's planner settings over planner seeds 0..N-1 and prints:

- how many seeds found a tube within max_vertices;
- the median wall time of ``safe_tube`` (check_margin, RRT, shortest path) and its ratio to the
  seed's 0.06 s (MATLAB on an i7-12700, thesis 5.1.3), and the median CPU time of the process
  (less sensitive to a busy machine);
- the median number of boxes N+1 of (3.7) and of trajectory segments N, and the ratio of the
  boxes to the seed's 15 (the thesis counts 15 boxes and 15 Bezier segments);
- the median path length, the median of the smallest box radius of each tube (ClosestPoint puts
  new vertices on box faces, so vertices creep up to obstacles and some boxes are thin), the
  median RRT size and the figures of the default seed 0;
- the same with ``box_cost`` large (the path over the same tree with the fewest boxes).

Not like with like: one MATLAB run (rng "default") against a distribution over seeds here, on
a different machine; the box count of the seed is a single draw of a random algorithm.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace

import numpy as np
import scipy

from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.planning.safe_tube import NoPathFound, SafeTube, safe_tube, tube_invariants

SEED_TIME_S = 0.06  # thesis 5.1.3
SEED_BOXES = 15
MARGINS = (0.2589, 0.212)


def _run(name: str, margin: float, region: str, box_cost: float, seeds: int) -> dict[str, float]:
    scenario = load_scenario(name)
    times, cpu, boxes, vertices, lengths, widths = [], [], [], [], [], []
    default: SafeTube | None = None
    for seed in range(seeds):
        cfg = replace(scenario.planner, seed=seed)
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            tube = safe_tube(scenario, margin, cfg, region=region, box_cost=box_cost)  # type: ignore[arg-type]
        except NoPathFound:
            tube = None  # a failure costs its time too
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        if tube is None:
            continue
        problems = tube_invariants(tube, scenario)
        if problems:  # never expected: the benchmark refuses to report an unsafe tube
            raise AssertionError(f"seed {seed}: {problems[0]}")
        boxes.append(tube.n_boxes)
        vertices.append(tube.vertices_explored)
        lengths.append(float(np.linalg.norm(np.diff(tube.waypoints, axis=0), axis=1).sum()))
        widths.append(float(tube.radii.min()))
        if seed == 0:
            default = tube
    med_t = float(np.median(times))
    row = {
        "found": len(boxes),
        "time": med_t,
        "cpu": float(np.median(cpu)),
        "boxes": float(np.median(boxes)) if boxes else float("nan"),
        "min_boxes": float(min(boxes)) if boxes else float("nan"),
        "max_boxes": float(max(boxes)) if boxes else float("nan"),
        "vertices": float(np.median(vertices)) if vertices else float("nan"),
        "length": float(np.median(lengths)) if lengths else float("nan"),
        "width": float(np.median(widths)) if widths else float("nan"),
        "seed0_boxes": float(default.n_boxes) if default else float("nan"),
        "seed0_time": default.wall_time_s if default else float("nan"),
    }
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_tube", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 seeds instead of --seeds")
    parser.add_argument("--seeds", type=int, default=50, help="planner seeds 0..N-1 per case (default 50)")
    parser.add_argument("--scenario", default="seed_5m", help="scenario file or shipped name (default seed_5m)")
    args = parser.parse_args(argv)
    seeds = 10 if args.quick else args.seeds

    print("bench_tube: safe tube by the modified RRT (Algorithm 1) + shortest path")
    print(
        f"  machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; "
        f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}; "
        f"load average {os.getloadavg()[0]:.1f} (wall times inflate when it exceeds the CPU count)"
    )
    scenario = load_scenario(args.scenario)
    p = scenario.planner
    print(
        f"  scenario {scenario.name}: {len(scenario.obstacles)} obstacles; planner alpha={p.alpha}, "
        f"max_vertices={p.max_vertices}, c_sample={p.c_sample}; seeds 0..{seeds - 1}"
    )
    print(f"  seed (MATLAB, i7-12700): {SEED_BOXES} boxes in {SEED_TIME_S} s")
    safe_tube(scenario, MARGINS[0])  # warm-up (imports, caches)
    header = (
        f"  {'margin':>7} {'box':>5} {'path':>8} {'found':>7} {'wall ms':>8} {'x seed':>7} {'CPU ms':>7} "
        f"{'boxes med [min-max]':>20} {'segments':>8} {'x seed':>7} {'length m':>8} {'min r mm':>8} {'RRT size':>8} {'seed 0':>15}"
    )
    print(header)
    cases = [("slab", "shortest", 0.0), ("slab", "fewest", 1e6), ("cube", "shortest", 0.0)]
    for margin in MARGINS:
        for region, path, box_cost in cases:
            r = _run(args.scenario, margin, region, box_cost, seeds)
            boxes = f"{r['boxes']:.1f} [{r['min_boxes']:.0f}-{r['max_boxes']:.0f}]" if r["found"] else "-"
            seed0 = (
                f"{r['seed0_boxes']:.0f} b, {r['seed0_time'] * 1e3:.1f} ms"
                if np.isfinite(r["seed0_boxes"])
                else "no path"
            )
            print(
                f"  {margin:>7.4f} {region:>5} {path:>8} {r['found']:>3}/{seeds:<3} {r['time'] * 1e3:>8.2f} "
                f"{r['time'] / SEED_TIME_S:>7.2f} {r['cpu'] * 1e3:>7.2f} {boxes:>20} {r['boxes'] - 1:>8.1f} "
                f"{r['boxes'] / SEED_BOXES:>7.2f} {r['length']:>8.2f} {r['width'] * 1e3:>8.3f} {r['vertices']:>8.0f} {seed0:>15}"
            )
    print("  box: reading of the safe box R(y); path: shortest (box_cost 0, the default) or fewest boxes.")
    print("  x seed: ratio to the seed's figure (time / 0.06 s, boxes / 15); < 1 is better.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
