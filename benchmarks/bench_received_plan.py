"""Cost of accepting a received trajectory (issue 12, finding 1): verification in the controller's callback.

    python -m benchmarks.bench_received_plan [--plan PLAN.json] [--repeats N]

The controller and the monitor re-run the verifier on every ``trajectory`` message
(:func:`~quadsafe_ros.validation.received_plan.accept_trajectory`). Prints, for the lab mission
(planned here unless ``--plan`` is given), median and max milliseconds of

1. ``accept_trajectory`` on the lab plan's own trajectory (what a real flight pays, once, while
   WAITING: a trajectory is accepted only before arming, so the pose loop never waits on it);
2. the same curve resampled to the most segments the lab's planner can produce
   (PlanLimits.for_scenario: planner.max_vertices - 1), the worst a message that passes the
   size check can cost;
3. a 20 000-segment message refused by the size check (``size_refusal``: before decoding).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np

from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.files.plan_file import Plan, load_plan
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.validation.received_plan import PlanLimits, accept_trajectory, size_refusal


def _time(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    fn()  # warm-up
    ms = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ms.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(ms), max(ms)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default=None, help="PLAN.json of the lab (default: planned here)")
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    scenario = load_scenario("lab")
    if args.plan:
        plan: Plan = load_plan(args.plan)
    else:
        from quadsafe_ros.planning.pipeline import plan_mission

        plan = plan_mission(scenario)
    bounds = plan.gains_file(scenario.vehicle).bounds
    curve = plan.trajectory
    limits = PlanLimits.for_scenario(scenario)
    print(f"{platform.node()}, Python {platform.python_version()}, numpy {np.__version__}")
    verdict = accept_trajectory(scenario, curve, bounds, FlightMode.WAITING, limits)
    med, worst = _time(lambda: accept_trajectory(scenario, curve, bounds, FlightMode.WAITING, limits), args.repeats)
    print(
        f"lab plan ({curve.segment_count} segments x {curve.control_points.shape[1]} points): "
        f"{'accepted' if verdict.ok else 'REFUSED'}, median {med:.2f} ms, max {worst:.2f} ms"
    )
    # The same curve split into the most segments the planner can produce (same shape, same claims).
    n = limits.max_segments
    per = max(1, n // curve.segment_count)
    pieces, durations = [], []
    for i in range(curve.segment_count):
        d = float(curve.durations[i]) / per
        for _ in range(per):
            pieces.append(curve.control_points[i])
            durations.append(d)
    big = PiecewiseBezier(np.asarray(pieces), durations, psi=curve.psi)
    med, worst = _time(lambda: accept_trajectory(scenario, big, bounds, FlightMode.WAITING, limits), 3)
    print(f"{big.segment_count} segments (cap {n}): median {med:.1f} ms, max {worst:.1f} ms (verdict computed in full)")
    med, worst = _time(lambda: size_refusal(20_000, 15, limits), args.repeats)
    print(f"20000 segments: refused by size_refusal in median {med * 1e3:.1f} us: {size_refusal(20_000, 15, limits)}")


if __name__ == "__main__":
    main()
