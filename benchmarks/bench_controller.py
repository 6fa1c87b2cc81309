"""Geometric controller step cost (issue 2, item 8): one state, and a batch of runs.

    python -m benchmarks.bench_controller [--quick] [--calls N] [--batch N] [--no-rotorpy]

Prints, for the controller (2.23) with exact omega_d, omega_d_dot (2.26)-(2.27)
(attitude="minimal", eq. 2.28, and attitude="yaw", eq. 2.45), on the thesis's
Crazyflie and a desired point with nonzero jerk and snap:

1. single state: median, p99 and min microseconds per call (target: median < 50 us);
2. a batch of ``--batch`` runs (default 1000) in one call: microseconds per call and per run;
3. the PWM conversion (pwm_command) per call for one state;
4. RotorPy's SE3Control.update for one state (its Crazyflie params) as the peer, and the
   ratio. Not like with like: RotorPy's controller takes omega_d = (0, 0, yaw_dot) and no
   omega_d_dot, works on dicts and returns motor speeds as well.

Timings are wall clock per call (time.perf_counter_ns around each call after a warm-up);
on a shared or loaded machine the median moves, the min much less: both are printed.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import geometric_controller
from quadsafe_ros.geometry.so3 import exp_so3, quaternion_from_rotation
from quadsafe_ros.model.motor_mixing import pwm_command
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.trajectories.flat_output import FlatOutput

SEED_GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)


def _desired(k: int = 1) -> FlatOutput:
    """A desired point with every derivative nonzero (so omega_d, omega_d_dot are exercised)."""
    row = lambda *x: np.tile(np.array(x, dtype=float), (k, 1))  # noqa: E731
    return FlatOutput(
        row(1.0, 2.0, 1.5),
        row(0.3, -0.2, 0.1),
        row(0.4, 0.2, -0.3),
        row(-0.5, 0.3, 0.2),
        row(0.2, -0.4, 0.1),
        np.full(k, 0.4),
        np.full(k, 0.1),
        np.full(k, -0.05),
    )


def _states(n: int, seed: int = 0) -> QuadState:
    rng = np.random.default_rng(seed)
    d = _desired()
    return QuadState.from_arrays(
        d.p + rng.uniform(-0.2, 0.2, (n, 3)),
        d.v + rng.uniform(-0.05, 0.05, (n, 3)),
        exp_so3(rng.uniform(-0.05, 0.05, (n, 3))),
        rng.uniform(-0.05, 0.05, (n, 3)),
    )


def _time_calls(fn: Callable[[], object], calls: int, warmup: int = 200) -> np.ndarray:
    """Microseconds of each of ``calls`` calls of fn (after ``warmup`` untimed calls)."""
    for _ in range(warmup):
        fn()
    out = np.empty(calls)
    clock = time.perf_counter_ns
    for i in range(calls):
        t0 = clock()
        fn()
        out[i] = clock() - t0
    return out * 1e-3


def _summary(us: np.ndarray) -> str:
    return f"median {np.median(us):7.1f} us   p99 {np.percentile(us, 99):7.1f} us   min {us.min():7.1f} us"


def _rotorpy_step() -> Callable[[], object] | None:
    try:
        importlib.import_module("rotorpy")
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.crazyflie_params import quad_params
    except Exception as exc:
        print(f"  RotorPy is not available ({type(exc).__name__}: {exc}); pip install rotorpy for the peer")
        return None
    ctrl = SE3Control(quad_params)
    s = _states(1)
    d = _desired()
    state: dict[str, Any] = {"x": s.p[0], "v": s.v[0], "q": quaternion_from_rotation(s.R[0]), "w": s.w[0]}
    flat = {
        "x": d.p[0],
        "x_dot": d.v[0],
        "x_ddot": d.a[0],
        "x_dddot": d.j[0],
        "x_ddddot": d.s[0],
        "yaw": float(d.psi[0]),
        "yaw_dot": float(d.psi_dot[0]),
    }
    return lambda: ctrl.update(0.0, state, flat)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_controller", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer calls")
    parser.add_argument("--calls", type=int, default=None, help="timed single-state calls (default 20000, quick 3000)")
    parser.add_argument("--batch", type=int, default=1000, help="runs in the batched call (default 1000)")
    parser.add_argument("--no-rotorpy", action="store_true", help="skip the RotorPy peer")
    args = parser.parse_args(argv)
    calls = args.calls or (3000 if args.quick else 20000)
    print(
        f"machine: {platform.machine()} {platform.processor() or ''} python {platform.python_version()} "
        f"numpy {np.__version__}; vehicle {CRAZYFLIE_21.name}; gains {SEED_GAINS.to_dict()}"
    )
    a, b = np.ones((1, 3)), np.ones((1, 3))
    overhead = float(np.median(_time_calls(lambda: a * b, calls)))
    print(f"numpy call overhead now (a * b on (1,3) arrays, timed the same way): {overhead:.2f} us")
    one, d1 = _states(1), _desired()
    batch = _states(args.batch, seed=1)
    print(f"\n(1) one state, {calls} calls")
    medians: dict[str, float] = {}
    for attitude in ("minimal", "yaw"):
        us = _time_calls(functools.partial(geometric_controller, one, d1, SEED_GAINS, CRAZYFLIE_21, attitude), calls)
        medians[attitude] = float(np.median(us))
        target = "meets" if medians[attitude] < 50.0 else "misses"
        print(
            f"  geometric_controller attitude={attitude:8s} {_summary(us)}   ({target} the 50 us target; "
            f"{medians[attitude] / overhead:.0f}x the call overhead)"
        )

    print(f"\n(2) a batch of {args.batch} runs in one call")
    reps = max(20, calls // 200)
    for attitude in ("minimal", "yaw"):
        us = _time_calls(
            functools.partial(geometric_controller, batch, d1, SEED_GAINS, CRAZYFLIE_21, attitude),
            reps,
            warmup=5,
        )
        med = float(np.median(us))
        print(
            f"  attitude={attitude:8s} {med:9.1f} us per call   {med / args.batch:6.3f} us per run   "
            f"({medians[attitude] * args.batch / med:5.1f}x the throughput of one-state calls)"
        )

    print("\n(3) PWM command (pwm_command: legacy input, mixing, clamping) for one state")
    out = geometric_controller(one, d1, SEED_GAINS, CRAZYFLIE_21)
    f0, tau0 = out.f[0], out.tau[0]
    print(f"  pwm_command {_summary(_time_calls(lambda: pwm_command(f0, tau0, CRAZYFLIE_21), calls))}")

    if not args.no_rotorpy:
        print("\n(4) peer: RotorPy SE3Control.update, one state")
        step = _rotorpy_step()
        if step is not None:
            us = _time_calls(step, calls)
            print(f"  rotorpy SE3Control {_summary(us)}")
            print(
                f"  ratio ours/RotorPy (median): minimal {medians['minimal'] / np.median(us):.2f}, "
                f"yaw {medians['yaw'] / np.median(us):.2f}  (below 1: ours is faster, while computing exact "
                "omega_d and omega_d_dot that RotorPy's controller omits)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
