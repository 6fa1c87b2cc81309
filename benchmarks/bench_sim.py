"""Simulator benchmark: SO(3) drift of each integrator and throughput, against RotorPy.

    python -m benchmarks.bench_sim [--quick] [--plan PLAN.json] [--runs N] [--no-rotorpy]

Prints, for the seed's 146.1 s flight (thesis 5.1.3; a smooth rest-to-rest
polynomial from [0.5,0.5,1] to [4.5,4.5,4.5] stands in for the planner's
trajectory unless --plan is given):

1. the orthogonality drift max ||R^T R - I||_F of "lie_rk4" and "rk45" over the flight;
2. simulated seconds per wall second for 1 run and for a batch of --runs runs
   (target: the 1000-run batch in less wall time than the 146 s flight);
3. the same for RotorPy (PyPI ``rotorpy``): its Crazyflie model (Multirotor with
   crazyflie_params) under its SE3Control at the same step, tracking the same
   trajectory. RotorPy integrates one vehicle at a time, so its figures are
   measured on a subset (--rotorpy-runs runs of --rotorpy-seconds s) and
   extrapolated linearly (its cost per step is constant); and the ratios.

Initial states are sampled as in thesis 5.1.4 (p_d(0) + U(0.2), v U(0.05),
exp(hat U(0.05)), w U(0.05)) without the (4.62) filter: throughput does not
depend on it. Gains: the seed's kp=0.05, kv=0.03, kR=0.005, kw=0.001, vehicle:
the thesis's Crazyflie (VehicleParams()).
"""

from __future__ import annotations

import argparse
import importlib
import os
import platform
import resource
import sys
import time
from typing import Any

import numpy as np
import scipy
import scipy.integrate  # simulate imports it on its first rk45 run: here, outside the timings

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.geometry.so3 import exp_so3, quaternion_from_rotation
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.sim import SimResult, simulate
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory, FlatOutput

SEED_GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)
SEED_DURATION = 146.1  # s, thesis 5.1.3 / seed-facts.md
START = (0.5, 0.5, 1.0)
GOAL = (4.5, 4.5, 4.5)


# --------------------------------------------------------------------------- inputs


def stand_in_trajectory(duration: float = SEED_DURATION) -> DesiredTrajectory:
    """A smooth rest-to-rest polynomial START -> GOAL over ``duration``, standing in for the plan."""
    from quadsafe_ros.trajectories.reference import Polynomial

    return Polynomial.rest_to_rest(START, GOAL, duration)


def plan_trajectory(path: str) -> DesiredTrajectory:
    """The trajectory of a saved plan (quadsafe_ros.files.plan_file.load_plan), for --plan."""
    try:
        plan_mod = importlib.import_module("quadsafe_ros.files.plan_file")
    except ImportError as exc:
        raise SystemExit(
            f"--plan needs quadsafe_ros.files.plan_file.load_plan, which is not available: {exc}"
        ) from None
    plan = plan_mod.load_plan(path)
    traj = getattr(plan, "trajectory", plan)
    if not isinstance(traj, DesiredTrajectory):
        raise SystemExit(f"--plan {path}: load_plan returned no DesiredTrajectory ({type(traj).__name__})")
    return traj


def sample_initial_states(trajectory: DesiredTrajectory, n: int, rng: np.random.Generator) -> QuadState:
    """Initial states around p_d(0) sampled as in thesis 5.1.4 (without the 4.62 filter)."""
    p_d0 = trajectory.flat_output(np.array([0.0])).p[0]
    return QuadState.from_arrays(
        p_d0 + rng.uniform(-0.2, 0.2, (n, 3)),
        rng.uniform(-0.05, 0.05, (n, 3)),
        exp_so3(rng.uniform(-0.05, 0.05, (n, 3))),
        rng.uniform(-0.05, 0.05, (n, 3)),
    )


# --------------------------------------------------------------------------- measurements


def result_bytes(r: SimResult) -> int:
    arrays = [r.t, r.p, r.v, r.R, r.w, r.f, r.tau, r.errors.e_p, r.errors.e_v, r.errors.e_R, r.errors.e_w]
    return int(sum(a.nbytes for a in arrays) + r.errors.Psi.nbytes)


def peak_rss_mb() -> float:
    # ru_maxrss is in kilobytes on Linux, bytes on macOS.
    scale = 1.0 if sys.platform == "darwin" else 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale / 1e6


def run_ours(
    label: str,
    x0: QuadState,
    trajectory: DesiredTrajectory,
    t_final: float,
    method: str,
    dt: float,
    workers: int = 1,
) -> dict[str, Any]:
    cpu0 = time.process_time()
    children0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    r = simulate(x0, trajectory, SEED_GAINS, VehicleParams(), t_final=t_final, method=method, dt=dt, workers=workers)
    children1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    # CPU seconds of this process and of its worker processes.
    cpu = (
        time.process_time()
        - cpu0
        + (children1.ru_utime - children0.ru_utime)
        + (children1.ru_stime - children0.ru_stime)
    )
    n = x0.n
    out = {
        "label": label,
        "runs": n,
        "t_final": t_final,
        "wall": r.wall_time,
        "cpu": cpu,
        "sim_per_wall": t_final / r.wall_time,
        "run_seconds_per_wall": n * t_final / r.wall_time,
        "drift": float(r.orthogonality_drift.max()),
        "max_ep": float(np.nanmax(r.max_position_error())),
        "failed": int(r.failed.sum()),
        "bytes": result_bytes(r),
        "rhs": r.stats.get("rhs_evaluations"),
        "final_p": r.p[-1],
    }
    print(
        f"  {label:<32s} runs={n:<5d} wall={r.wall_time:8.2f} s (cpu {cpu:8.2f} s)  sim s/wall s={out['sim_per_wall']:8.2f}"
        f"  run-s/wall s={out['run_seconds_per_wall']:9.1f}  max||R^T R-I||={out['drift']:.2e}"
        f"  max||e_p||={out['max_ep']:.3f} m  failed={out['failed']}  rhs evals={out['rhs']}",
        flush=True,
    )
    return out


class _RotorPyTrajectory:
    """Our flat output, tabulated on the step grid, in RotorPy's ``update(t) -> dict`` form.

    Tabulating it beforehand keeps the cost of evaluating our polynomial out of
    RotorPy's timed loop (its own trajectories are cheap to evaluate).
    """

    def __init__(self, trajectory: DesiredTrajectory, dt: float, n_steps: int) -> None:
        self.dt = dt
        fo: FlatOutput = trajectory.flat_output(np.arange(n_steps + 1) * dt)
        self.rows = [
            {
                "x": fo.p[k],
                "x_dot": fo.v[k],
                "x_ddot": fo.a[k],
                "x_dddot": fo.j[k],
                "x_ddddot": fo.s[k],
                "yaw": float(fo.psi[k]),
                "yaw_dot": float(fo.psi_dot[k]),
                "yaw_ddot": float(fo.psi_ddot[k]),
            }
            for k in range(n_steps + 1)
        ]

    def update(self, t: float) -> dict[str, Any]:
        return self.rows[min(round(t / self.dt), len(self.rows) - 1)]


def run_rotorpy(x0: QuadState, trajectory: DesiredTrajectory, seconds: float, dt: float) -> dict[str, Any] | None:
    """RotorPy's Crazyflie under SE3Control, one vehicle at a time, over ``seconds`` of the flight."""
    try:
        rotorpy = importlib.import_module("rotorpy")
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except Exception as exc:
        print(
            f"  RotorPy is not available ({type(exc).__name__}: {exc}); install it with .venv/bin/pip install rotorpy"
        )
        return None
    version = getattr(rotorpy, "__version__", None)
    if version is None:
        try:
            from importlib.metadata import version as _v

            version = _v("rotorpy")
        except Exception:
            version = "?"
    n_steps = round(seconds / dt)
    table = _RotorPyTrajectory(trajectory, dt, n_steps)
    hover_speed = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    walls: list[float] = []
    cpus: list[float] = []
    max_ep = 0.0
    for i in range(x0.n):
        # aero=False: no rotor drag, like our rigid-body model (2.5)-(2.8).
        vehicle = Multirotor(quad_params, aero=False)
        controller = SE3Control(quad_params)
        state = {
            "x": x0.p[i].copy(),
            "v": x0.v[i].copy(),
            "q": quaternion_from_rotation(x0.R[i]),
            "w": x0.w[i].copy(),
            "wind": np.zeros(3),
            "rotor_speeds": np.full(4, hover_speed),
        }
        t = 0.0
        cpu0 = time.process_time()
        t0 = time.perf_counter()
        # The core of rotorpy.simulate.simulate (without its sensor, estimator and logging models).
        for k in range(n_steps):
            flat = table.update(t)
            control = controller.update(t, state, flat)
            state = vehicle.step(state, control, dt)
            t = (k + 1) * dt
            max_ep = max(max_ep, float(np.linalg.norm(state["x"] - table.update(t)["x"])))
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - cpu0)
    per_step = float(np.mean(walls)) / n_steps
    per_step_cpu = float(np.mean(cpus)) / n_steps
    return {
        "version": version,
        "per_step": per_step,
        "per_step_cpu": per_step_cpu,
        "walls": walls,
        "seconds": seconds,
        "max_ep": max_ep,
    }


# --------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_sim", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="20 s flight, 100 runs, 3 s of RotorPy")
    parser.add_argument("--plan", metavar="PLAN.json", help="use this plan's trajectory instead of the stand-in")
    parser.add_argument("--runs", type=int, default=None, help="batch size (default 1000; --quick 100)")
    parser.add_argument("--duration", type=float, default=None, help="flight seconds (default: the trajectory's)")
    parser.add_argument("--dt", type=float, default=0.005, help="fixed step and control step, s (default 0.005)")
    parser.add_argument("--rotorpy-seconds", type=float, default=None, help="RotorPy seconds per run (default 10)")
    parser.add_argument("--rotorpy-runs", type=int, default=None, help="RotorPy runs measured (default 2)")
    parser.add_argument("--no-rotorpy", action="store_true", help="skip the RotorPy peer")
    parser.add_argument("--rk45-batch", action="store_true", help="also time rk45 on the batch (minutes)")
    parser.add_argument(
        "--workers", type=int, default=0, help="processes for the batch (default 0: one per CPU; see simulate)"
    )
    parser.add_argument("--seed", type=int, default=1, help="random seed of the initial states")
    args = parser.parse_args(argv)

    quick = args.quick
    n_runs = args.runs if args.runs is not None else (100 if quick else 1000)
    trajectory = plan_trajectory(args.plan) if args.plan else stand_in_trajectory()
    t_final = args.duration if args.duration is not None else (20.0 if quick else float(trajectory.duration))
    rp_seconds = args.rotorpy_seconds if args.rotorpy_seconds is not None else (3.0 if quick else 10.0)
    rp_runs = args.rotorpy_runs if args.rotorpy_runs is not None else (1 if quick else 2)
    dt = args.dt
    rng = np.random.default_rng(args.seed)
    x0 = sample_initial_states(trajectory, max(n_runs, rp_runs, 1), rng)

    print(
        f"bench_sim: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"load average {os.getloadavg()[0]:.2f} (other processes slow every figure alike)"
    )
    source = f"plan {args.plan}" if args.plan else f"stand-in polynomial {START} -> {GOAL}"
    print(
        f"trajectory: {source}, duration {trajectory.duration:.1f} s; simulated {t_final:.1f} s; dt {dt} s; "
        f"seed gains {SEED_GAINS.to_dict()}; vehicle m={VehicleParams().mass} kg"
    )

    print("\n(1, 2) ours: one run, then the batch")
    lie1 = run_ours("lie_rk4, 1 run", x0[0:1], trajectory, t_final, "lie_rk4", dt)
    rk1 = run_ours("rk45 (rtol 1e-6), 1 run", x0[0:1], trajectory, t_final, "rk45", dt)
    agree = float(np.linalg.norm(lie1["final_p"] - rk1["final_p"]))
    print(f"  lie_rk4 vs rk45 final position: {agree:.2e} m apart")
    workers = min(n_runs, args.workers or (os.cpu_count() or 1))
    if workers > 1:
        # The single-process batch over a tenth of the flight (cost per step is constant), for reference.
        part = max(dt, round(0.1 * t_final / dt) * dt)
        lieP = run_ours(f"lie_rk4, {n_runs} runs, 1 process", x0[0:n_runs], trajectory, part, "lie_rk4", dt)
        print(
            f"    1 process, extrapolated to {t_final:.1f} s: {lieP['wall'] * t_final / part:.0f} s wall "
            f"({lieP['cpu'] * t_final / part:.0f} s cpu)"
        )
    lieN = run_ours(
        f"lie_rk4, {n_runs} runs, {workers} proc", x0[0:n_runs], trajectory, t_final, "lie_rk4", dt, workers
    )
    print(f"    recorded result {lieN['bytes'] / 1e6:.0f} MB; peak RSS of this process {peak_rss_mb():.0f} MB")
    rkN = None
    if args.rk45_batch:
        rkN = run_ours(f"rk45, {n_runs} runs, {workers} proc", x0[0:n_runs], trajectory, t_final, "rk45", dt, workers)

    print("\n(1) orthogonality drift over the flight, max_t ||R^T R - I||_F")
    print(f"  lie_rk4 (RKMK4, dt {dt}):  {lie1['drift']:.2e}  (batch max {lieN['drift']:.2e})")
    print(f"  rk45 (solve_ivp, rtol 1e-6, atol 1e-9):  {rk1['drift']:.2e}")
    target = "met" if lieN["wall"] < t_final else "NOT met"
    print(
        f"\n    target: {n_runs} runs of {t_final:.1f} s in {lieN['wall']:.1f} s wall with {workers} process(es) "
        f"({t_final / lieN['wall']:.2f} x real time for all of them together): {target}"
    )

    print("\n(3) RotorPy peer (Crazyflie params, SE3Control, same trajectory and step)")
    rp = None if args.no_rotorpy else run_rotorpy(x0[0:rp_runs], trajectory, rp_seconds, dt)
    if rp is not None:
        steps_flight = round(t_final / dt)
        wall1 = rp["per_step"] * steps_flight
        wallN = wall1 * n_runs
        print(
            f"  rotorpy {rp['version']}: measured {rp_runs} run(s) x {rp['seconds']:.1f} s: "
            f"{rp['per_step'] * 1e3:.3f} ms per step ({', '.join(f'{w:.2f}' for w in rp['walls'])} s wall); "
            f"max||e_p|| {rp['max_ep']:.3f} m"
        )
        print(
            f"  extrapolated: 1 run of {t_final:.1f} s in {wall1:.1f} s wall "
            f"({t_final / wall1:.2f} sim s/wall s); {n_runs} runs in {wallN:.0f} s "
            f"({n_runs * t_final / wallN:.1f} run-s/wall s)"
        )
        cpu1 = rp["per_step_cpu"] * steps_flight
        print("\n  ratios ours / RotorPy (simulated seconds per second, wall and cpu; > 1 means we are faster)")
        rows = [("1 run,  lie_rk4", lie1, 1), ("1 run,  rk45", rk1, 1), (f"{n_runs} runs, lie_rk4", lieN, n_runs)]
        if rkN is not None:
            rows.append((f"{n_runs} runs, rk45", rkN, n_runs))
        for label, ours, runs in rows:
            print(f"    {label:<18s} wall {runs * wall1 / ours['wall']:8.2f}   cpu {runs * cpu1 / ours['cpu']:8.2f}")
        print(
            "  not like with like: RotorPy's Crazyflie has m = 0.030 kg, Ixx = 1.43e-5 (ours 0.033, 2.31e-5),"
            "\n  first-order motor lag (tau_m 0.072 s) with rotor speeds in a 20-dim state, a zero-order hold of"
            "\n  the command over each step integrated by solve_ivp RK45 per step, its own SE3Control gains and a"
            "\n  simplified omega_d = (0, 0, yaw_dot). Ours: the 18-dim rigid body (2.5)-(2.8), the controller"
            "\n  (2.23) with exact omega_d, omega_d_dot evaluated at every RK stage (4 per step for lie_rk4)."
            "\n  RotorPy's figure is its core step loop only (no IMU/mocap/estimator models, aero off) and its"
            "\n  1000-run figure is extrapolated from the measured subset."
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
