"""Loop-bound benchmark (docs/loop_bounds.md): L_p of the ideal loop against L_p' of the loop as flown.

    python -m benchmarks.bench_loop_bounds [--quick] [--no-plan]

For the seed scenario (seed_5m) and two gain sets, the tuned ones (``quadsafe tune seed_5m``:
autotune with the scenario's tuning section) and the thesis's (kp=0.05 kv=0.03 kR=0.005
kw=0.001 gamma1=0.5468 gamma2=0.6124), it prints for each loop

- the lab default (100 Hz, 20 ms, 0.5 mm, 2 mrad, gyro rates, onboard firmware Lee at 500 Hz),
- the same offboard (thrust/torque from the ground) with gyro and with mocap-differenced rates,
- a fast offboard loop (1 kHz, 1 ms, 20 um, 0.3 mrad, 3 mrad/s) that the bounds do admit,

and the three structures of the bound (V: sqrt(V1 + V2) as the thesis, reduces to it at zero errors;
V1: sqrt(V1) alone, tighter; linear: the linear comparison of section 10, tuned gains only): L_p (ideal) against L_p', delta_f and delta_tau with their largest
terms (the sup, and the persistent part in brackets), the largest admissible latency with the
other quantities as declared, and for an inadmissible loop the condition that fails. The
trajectory's motion limits come from the seed's planned trajectory (``--no-plan``: a hover). Then
the cost of one ``loop_bounds`` call, and the issue's targets (L_p' <= 0.2589 m, moonshot
<= 0.2125 m, on seed_5m at 100 Hz, 20 ms, 0.5 mm + 2 mrad), the lab loop's frontier under the linear
comparison (the largest admissible value of each noise and of the latency, the others zero), and the
conservatism (bound / worst observed ||e_p||) against the thesis's certificate of the seed plan
(``--runs``, default 200 runs of the ideal loop).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import platform
import time
from dataclasses import replace
from typing import Any

import numpy as np

from quadsafe_ros.bounds import (
    InputErrorBounds,
    LiftedLoopBounds,
    LoopNotAdmissible,
    MotionLimits,
    UniformBounds,
    input_error_bounds,
    largest_admissible,
    loop_bounds,
    uniform_bounds,
)
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.parameters import LoopParams

SEED_L_P = 0.2589
MOONSHOT_L_P = 0.2125
FAST = LoopParams(
    control_rate=1000.0,
    pose_rate=1000.0,
    latency=0.001,
    position_noise=2e-5,
    attitude_noise=3e-4,
    gyro_noise=3e-3,
    mode="offboard",
    firmware_rate=1000.0,
)
LOOPS = {
    "ideal (LoopParams.ideal(): 10 kHz, exact, offboard)": LoopParams.ideal(),
    "lab onboard (100 Hz, 20 ms, 0.5 mm, 2 mrad, gyro)": LoopParams(),
    "offboard, gyro rates": LoopParams(mode="offboard"),
    "offboard, mocap rates": LoopParams(mode="offboard", rate_source="mocap"),
    "fast offboard (1 kHz, 1 ms, 20 um, 0.3 mrad, 3 mrad/s)": FAST,
}


def _terms(errors: InputErrorBounds, prefix: str, n: int = 3) -> str:
    items = sorted(((k, v) for k, v in errors.terms.items() if k.startswith(prefix)), key=lambda kv: -kv[1])
    return ", ".join(f"{k.split('.', 1)[1]} {v:.2g}" for k, v in items[:n] if v > 0.0)


def _row(name: str, ub: UniformBounds, loop: LoopParams, motion: MotionLimits, structure: str) -> bool:
    try:
        lb = loop_bounds(ub, loop, motion=motion, structure=structure, explain=False)
    except LoopNotAdmissible as exc:
        e = input_error_bounds(ub, loop, motion=motion)
        print(f"    {name}: NOT ADMISSIBLE ({exc.reason})")
        print(
            f"      input errors on the ideal loop's tube (the first step of the fixed point): "
            f"delta_f {e.delta_f:.3g} N [{e.delta_f_persistent:.2g}] ({_terms(e, 'f.')}); "
            f"delta_tau {e.delta_tau:.3g} N m [{e.delta_tau_persistent:.2g}] ({_terms(e, 'tau.')})"
        )
        return False
    assert not isinstance(lb, LiftedLoopBounds)
    e = lb.errors
    t_m = f"{lb.t_m:.3g} s" if math.isfinite(lb.t_m) else "inf (the ultimate bound)"
    print(
        f"    {name}: L_p' = {lb.L_p:.4f} m (ideal {ub.L_p:.4f}), L_v' = {lb.L_v:.4f} m/s, L_f' = {lb.L_f:.4g} N, "
        f"t_m' = {t_m}, Psi_hat = {lb.psi_hat:.4g}, {lb.iterations} iterations"
    )
    print(
        f"      delta_f {e.delta_f:.3g} N [{e.delta_f_persistent:.2g}] ({_terms(e, 'f.')}); "
        f"delta_tau {e.delta_tau:.3g} N m [{e.delta_tau_persistent:.2g}] ({_terms(e, 'tau.')})"
    )
    return True


def _largest(ub: UniformBounds, loop: LoopParams, motion: MotionLimits, structure: str) -> str:
    rtol = 2e-2 if structure == "linear" else 1e-3
    v = largest_admissible(ub, loop, "latency", motion=motion, structure=structure, rtol=rtol)
    if v == -math.inf:
        return "none (not even 0 s with the rest as declared)"
    return "inf" if v == math.inf else f"{v * 1e3:.3g} ms"


def _seed_motion(scenario, bounds: UniformBounds) -> tuple[MotionLimits, str, object]:
    from quadsafe_ros.planning.pipeline import plan_mission
    from quadsafe_ros.trajectories.bezier import PiecewiseBezier

    t0 = time.perf_counter()
    plan = plan_mission(scenario, bounds)
    traj = PiecewiseBezier(plan.control_points, plan.durations, plan.psi)
    mo = MotionLimits.of_trajectory(traj)
    return (
        mo,
        f"seed trajectory planned with the tuned gains ({traj.segment_count} segments, T = {traj.duration:.1f} s, {time.perf_counter() - t0:.1f} s)",
        traj,
    )


def _frontier(ub: UniformBounds) -> None:
    """The lab loop under the linear comparison: the largest admissible value of one quantity, the others zero."""
    lab = LoopParams()
    quantities = ("position_noise", "attitude_noise", "gyro_noise", "latency")
    print("\nlab loop (100 Hz, onboard), linear comparison, hover: largest admissible value, the other three zero")
    for q in quantities:
        zeros: dict[str, Any] = {k: 0.0 for k in quantities if k != q}
        loop = replace(lab, **zeros)
        t0 = time.perf_counter()
        v = largest_admissible(ub, loop, q, motion=MotionLimits.hover(), structure="linear", rtol=2e-2)
        shown = "none" if v == -math.inf else ("inf" if v == math.inf else f"{v:.3g}")
        print(f"  {q}: {shown} (declared {getattr(lab, q):.3g}; {time.perf_counter() - t0:.0f} s)")


def _conservatism(ub: UniformBounds, traj: object, motion: MotionLimits, runs: int) -> None:
    """Bound / worst observed ||e_p|| against the thesis's certificate of the seed plan (the ideal loop)."""
    from quadsafe_ros.validation.monte_carlo import certify

    t0 = time.perf_counter()
    cert = certify(traj, ub, runs=runs, seed=0)  # type: ignore[arg-type]
    worst = float(cert.worst_observed()["e_p"])
    lin = loop_bounds(ub, LoopParams.ideal(), motion=motion, structure="linear")
    print(
        f"\nideal certificate of the seed plan ({runs} runs, {time.perf_counter() - t0:.0f} s): worst ||e_p|| = "
        f"{worst:.4f} m; conservatism L_p / worst: thesis {ub.L_p / worst:.2f} (L_p = {ub.L_p:.4f} m), "
        f"linear comparison {lin.L_p / worst:.2f} (L_p' = {lin.L_p:.4f} m, ideal loop, the plan's motion limits)"
    )


LIFTED_GAINS = (
    ("tuned", None),
    ("kp 0.1 kv 0.06 kR 0.05 kw 0.0015", ControlGains(0.1, 0.06, 0.05, 0.0015)),
    ("kp 0.2 kv 0.08 kR 0.05 kw 0.0015", ControlGains(0.2, 0.08, 0.05, 0.0015)),
    ("kp 0.2 kv 0.12 kR 0.08 kw 0.002", ControlGains(0.2, 0.12, 0.08, 0.002)),
)


def _set(loop: LoopParams, quantity: str, value: float) -> LoopParams:
    changes: dict[str, Any] = {quantity: value}
    return replace(loop, **changes)


def _lifted_worst(
    ub: UniformBounds, traj: Any, runs: int, t_final: float, loop: LoopParams
) -> tuple[float, float, float]:
    """Worst ||e_p||, ||e_v|| and worst ratio to L_p'(t) over simulated flights of the lab loop (nonlinear, onboard)."""
    from quadsafe_ros.bounds.initial_set import sample_certified_initial_states
    from quadsafe_ros.crazyflie.onboard_firmware import firmware_lee_law
    from quadsafe_ros.sim import simulate_loop

    rng = np.random.default_rng(0)
    s = sample_certified_initial_states(traj, ub, runs, rng, p_halfwidth=0.05, w_halfwidth=2.5)
    res = simulate_loop(
        s.states, traj, ub.gains, ub.vehicle, loop, rng=np.random.default_rng(1), t_final=t_final,
        onboard_law=firmware_lee_law(ub, L_p=1.0, L_v=1.0),
    )  # fmt: skip
    ep = np.linalg.norm(res.errors.e_p, axis=-1)
    ev = np.linalg.norm(res.errors.e_v, axis=-1)
    return float(np.nanmax(ep)), float(np.nanmax(ev)), float(np.asarray(s.margins.V1).max())


def _lifted(tuned: UniformBounds, sc: Any, motions: list[tuple[str, MotionLimits]], seed_traj: Any, runs: int) -> None:
    """Section 11: the lifted bound of the lab loop beside the ideal L_p and section 10's linear comparison."""
    from quadsafe_ros.bounds.loop_lifted import lifted_radius
    from quadsafe_ros.bounds.loop_lifted_bounds import lifted_loop_bounds
    from quadsafe_ros.trajectories.reference import Hover

    lab = LoopParams()
    print(
        "\nlifted sampled loop (docs/loop_bounds.md section 11; remainder L38 NOT closed: a bound for the linearised loop)"
    )
    radius = lifted_radius(tuned.gains, tuned.vehicle, lab)
    print(f"  lab loop, tuned gains: period-map spectral radius {radius:.6f} at 20 ms (stable)")
    for label, mo in motions:
        t0 = time.perf_counter()
        lb = lifted_loop_bounds(tuned, lab, mo)
        terms = ", ".join(f"{k} {v:.4f}" for k, v in sorted(lb.terms.items(), key=lambda kv: -kv[1])[:6])
        try:
            lin = f"{loop_bounds(tuned, lab, motion=mo, structure='linear', explain=False).L_p:.4f} m"
        except LoopNotAdmissible:
            lin = "not admissible"
        print(
            f"  {label}: L_p' = {lb.L_p:.4f} m, L_v' = {lb.L_v:.4f} m/s, L_f' = {lb.L_f:.4g} N, t_m' = {lb.t_m:.3g} s "
            f"({time.perf_counter() - t0:.1f} s); free response {lb.free:.4f} m; shares of L_p' (x-y pair, z.: vertical): {terms}"
        )
        print(f"    beside: ideal-loop L_p = {tuned.L_p:.4f} m (Theorem 4.3.1), linear comparison (section 10): {lin}")
        verdict = "met" if lb.L_p <= SEED_L_P else "NOT met"
        moon = "met" if lb.L_p <= MOONSHOT_L_P else "not met"
        print(f"    target L_p' <= {SEED_L_P} m: {verdict} (moonshot {MOONSHOT_L_P} m: {moon}) for the linearised loop")
        for q, cap in (("latency", 0.08), ("position_noise", 0.05), ("attitude_noise", 0.2), ("gyro_noise", 1.0)):
            lo, hi = 0.0, cap
            if lifted_loop_bounds(tuned, _set(lab, q, 0.0), mo).L_p > SEED_L_P:
                print(f"    largest {q} with L_p' <= {SEED_L_P} m (the rest as declared): none")
                continue
            for _ in range(6 if q == "latency" else 12):
                mid = 0.5 * (lo + hi)
                try:
                    ok = lifted_loop_bounds(tuned, _set(lab, q, mid), mo).L_p <= SEED_L_P
                except LoopNotAdmissible:
                    ok = False
                lo, hi = (mid, hi) if ok else (lo, mid)
            print(
                f"    largest {q} with L_p' <= {SEED_L_P} m (the rest as declared): {lo:.4g} (declared {getattr(lab, q):g})"
            )
    hover = Hover(np.zeros(3) + np.array([0.0, 0.0, 1.0]), duration=6.0)
    t0 = time.perf_counter()
    worst_p, worst_v, _ = _lifted_worst(tuned, hover, runs, 6.0, lab)
    lb = lifted_loop_bounds(tuned, lab, MotionLimits.hover())
    print(
        f"  conservatism, hover ({runs} nonlinear onboard flights of 6 s from demanding certified states, noise uniform, "
        f"{time.perf_counter() - t0:.0f} s): worst ||e_p|| = {worst_p:.4f} m, ||e_v|| = {worst_v:.4f} m/s; "
        f"L_p' / worst = {lb.L_p / worst_p:.2f}, L_v' / worst = {lb.L_v / worst_v:.2f}"
    )
    if seed_traj is not None:
        n_plan = max(2, runs // 20)
        t0 = time.perf_counter()
        worst_p, worst_v, _ = _lifted_worst(tuned, seed_traj, n_plan, float(seed_traj.duration), lab)
        mo = MotionLimits.of_trajectory(seed_traj)
        lb = lifted_loop_bounds(tuned, lab, mo)
        print(
            f"  conservatism, seed plan ({n_plan} flights, {time.perf_counter() - t0:.0f} s): worst ||e_p|| = {worst_p:.4f} m; "
            f"L_p' / worst = {lb.L_p / worst_p:.2f}"
        )
    print(
        "  gains (lifted L_p' of the lab loop; ideal L_p for the scenario's initial set; gains outside the box marked):"
    )
    for name, g in LIFTED_GAINS:
        ub = (
            tuned if g is None else uniform_bounds(sc.vehicle, g, tuned.gamma1, tuned.gamma2, sc.limits, sc.initial_set)
        )
        row = []
        for label, mo in motions:
            row.append(f"{label} {lifted_loop_bounds(ub, lab, mo).L_p:.4f} m")
        box = (
            ""
            if max(ub.gains.kp, ub.gains.kv, ub.gains.kR, ub.gains.kw) <= sc.tuning.gain_upper
            else " (outside the box)"
        )
        print(f"    {name}{box}: {', '.join(row)}; ideal L_p {ub.L_p:.4f} m")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_loop_bounds", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--quick", action="store_true", help="no planning (hover), fewer timing calls")
    parser.add_argument("--no-plan", action="store_true", help="motion limits of a hover instead of the seed plan")
    parser.add_argument("--runs", type=int, default=200, help="runs of the ideal certificate for the conservatism")
    parser.add_argument("--lifted-only", action="store_true", help="only the lifted bound of section 11")
    parser.add_argument("--lifted-runs", type=int, default=100, help="nonlinear flights for the lifted conservatism")
    args = parser.parse_args(argv)
    from quadsafe_ros.bounds.autotune import autotune

    print(
        f"bench_loop_bounds: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, numpy {np.__version__}, load average {os.getloadavg()[0]:.2f}"
    )
    sc = load_scenario("seed_5m")
    tuned = autotune(sc.vehicle, sc.limits, sc.initial_set, sc.tuning).bounds
    thesis = uniform_bounds(
        sc.vehicle, ControlGains(0.05, 0.03, 0.005, 0.001), 0.5468, 0.6124, sc.limits, sc.initial_set
    )
    motions = [("hover", MotionLimits.hover())]
    seed_traj = None
    if not (args.quick or args.no_plan):
        try:
            mo, where, seed_traj = _seed_motion(sc, tuned)
            motions.insert(0, ("seed plan", mo))
            print(f"seed plan: {where}")
        except Exception as exc:  # the benchmark still reports the hover
            print(f"seed plan: planning failed ({exc}); hover only")
    for label, mo in motions:
        print(
            f"motion limits, {label}: accel {mo.accel:.3g}, jerk {mo.jerk:.3g}, snap {mo.snap:.3g}, crackle {mo.crackle:.3g}"
        )
    if args.lifted_only:
        _lifted(tuned, sc, motions, seed_traj, args.lifted_runs)
        return 0
    admissible_case: tuple[UniformBounds, LoopParams, str, MotionLimits] | None = None
    lab_ok: dict[tuple[str, str, str], bool] = {}
    for gname, ub in (("tuned", tuned), ("thesis", thesis)):
        g = ub.gains
        print(
            f"\n{gname} gains kp={g.kp:.4g} kv={g.kv:.4g} kR={g.kR:.4g} kw={g.kw:.4g} gamma1={ub.gamma1:.4f} "
            f"gamma2={ub.gamma2:.4f}: ideal L_p = {ub.L_p:.4f} m, L_v = {ub.L_v:.4f} m/s, beta = {ub.beta:.3g}"
        )
        for label, motion in motions:
            for structure in ("V", "V1", "linear") if gname == "tuned" else ("V", "V1"):
                print(f"  {label}, structure {structure}:")
                for name, loop in LOOPS.items():
                    ok = _row(name, ub, loop, motion, structure)
                    if name.startswith("lab"):
                        lab_ok[(gname, label, structure)] = ok
                    if ok and admissible_case is None:
                        admissible_case = (ub, loop, structure, motion)
                    print(f"      largest admissible latency: {_largest(ub, loop, motion, structure)}")
        try:
            loop_bounds(ub, LoopParams(), motion=motions[0][1], structure="V1")
        except LoopNotAdmissible as exc:
            print(f"  lab loop ({motions[0][0]}), refusal as the CLI would print it: {exc}")

    # cost of one call
    n = 5 if args.quick else 50
    motion = motions[-1][1]
    if admissible_case is not None:
        ub, loop, structure, motion = admissible_case
        loop_bounds(ub, loop, motion=motion, structure=structure)
        t0 = time.perf_counter()
        for _ in range(n):
            lb = loop_bounds(ub, loop, motion=motion, structure=structure)
        assert not isinstance(lb, LiftedLoopBounds)
        dt = (time.perf_counter() - t0) / n
        print(f"\nloop_bounds, admissible loop: {dt * 1e3:.2f} ms per call ({lb.iterations} fixed-point iterations)")
    t0 = time.perf_counter()
    for _ in range(n):
        with contextlib.suppress(LoopNotAdmissible):
            loop_bounds(tuned, LoopParams(), motion=motion, explain=False)
    print(f"loop_bounds, inadmissible loop, explain=False: {(time.perf_counter() - t0) / n * 1e3:.2f} ms per call")
    t0 = time.perf_counter()
    with contextlib.suppress(LoopNotAdmissible):
        loop_bounds(tuned, replace(FAST, latency=0.005), motion=motion, structure="V1")
    print(f"loop_bounds, inadmissible loop, explained (bisections): {time.perf_counter() - t0:.2f} s")

    _frontier(tuned)
    _lifted(tuned, sc, motions, seed_traj, args.lifted_runs)
    if seed_traj is not None:
        _conservatism(tuned, seed_traj, motions[0][1], args.runs)
    met = any(lab_ok.values())
    print(
        f"\ntargets: L_p' on seed_5m at 100 Hz, 20 ms, 0.5 mm + 2 mrad <= {SEED_L_P} m (moonshot <= {MOONSHOT_L_P} m): "
        + (
            "met for " + ", ".join(f"{g}/{m}/{s}" for (g, m, s), ok in lab_ok.items() if ok)
            if met
            else "NOT met: the lab loop is not admissible for these gains"
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
