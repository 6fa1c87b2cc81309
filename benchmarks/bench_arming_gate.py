"""Time to arm, and the true state at arming, for the robust gate (docs/loop_bounds.md section 12) and the estimate gate.

The lab hover is flown by the sampled loop (onboard firmware Lee at 500 Hz, 100 Hz, 20 ms, the tuned
gains), from a start a little off the hover point; the gate hears the truth plus mocap errors within
the declared bounds at 100 Hz (or, ``--noise-model gaussian``, Gaussians whose standard deviation is the
bound, as ``sim_node`` draws them with ``noise_distribution:=gaussian``; its default stays inside the bounds: the case the issue measured). For each noise level and seed it prints when each gate has held for
arm_hold_s = 0.5 s, whether the true state was in (4.62) there, and the share of poses where the
gate held while the true state was outside (4.62).

    python -m benchmarks.bench_arming_gate [--quick] [--seeds N] [--duration S]
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace

import numpy as np

from quadsafe_ros.bounds.initial_set import WEBOTS_GATE, certified_initial
from quadsafe_ros.bounds.robust_gate import RobustArmingGate, gate_room, largest_gate_noise
from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import geometric_controller
from quadsafe_ros.control.tracking_errors import TrackingErrors
from quadsafe_ros.control.velocity_estimator import VelocityEstimator
from quadsafe_ros.crazyflie.onboard_firmware import firmware_lee_law
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams
from quadsafe_ros.sim import simulate_loop
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.trajectories.reference import Hover

TUNED = uniform_bounds(
    CRAZYFLIE_21, ControlGains(0.05, 0.0197, 0.0333, 0.001027), 0.5294, 0.6715, Limits().a_max, InitialSetParams()
)
P0 = np.array([0.0, 0.0, 1.0])
HOLD_POSES = 50  # arm_hold_s = 0.5 s at 100 Hz


def _ball(rng: np.random.Generator, r: float, n: int) -> np.ndarray:
    x = rng.normal(size=(n, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return np.asarray(x * r * rng.uniform(size=(n, 1)) ** (1.0 / 3.0))


def _armed(held: np.ndarray) -> int | None:
    run = 0
    for k, h in enumerate(held):
        run = run + 1 if h else 0
        if run > HOLD_POSES:
            return k
    return None


def fly(noise: float, seed: int, duration: float, model: str = "bounded") -> dict[str, object]:
    loop = replace(LoopParams(), position_noise=noise)
    rng = np.random.default_rng(seed)
    x0 = QuadState(
        P0 + rng.uniform(-0.01, 0.01, (1, 3)),
        np.zeros((1, 3)),
        exp_so3(rng.uniform(-0.01, 0.01, (1, 3))),
        np.zeros((1, 3)),
    )
    r = simulate_loop(
        x0, Hover(P0, duration=duration), TUNED.gains, CRAZYFLIE_21, loop, rng=np.random.default_rng(seed + 1000),
        t_final=duration, record_dt=0.01, onboard_law=firmware_lee_law(TUNED),
    )  # fmt: skip
    n = r.t.size
    if model == "bounded":  # within the declared bounds (H3), as the sampled-loop simulator draws them
        p_meas = r.p[:, 0] + rng.uniform(-noise, noise, (n, 3))
        R_meas = r.R[:, 0] @ exp_so3(_ball(rng, loop.attitude_noise, n))
    else:  # as sim_node draws them with noise_distribution:=gaussian (std = the declared bound)
        p_meas = r.p[:, 0] + rng.normal(0.0, noise, (n, 3))
        R_meas = r.R[:, 0] @ exp_so3(rng.normal(0.0, loop.attitude_noise, (n, 3)))
    hover = FlatOutput.constant(P0, 0.0)
    robust, est = RobustArmingGate(loop, thresholds=WEBOTS_GATE), VelocityEstimator()
    held_r = np.zeros(n, dtype=bool)
    held_o = np.zeros(n, dtype=bool)
    for k in range(n):
        robust.observe(r.t[k], p_meas[k], R_meas[k])
        held_r[k] = robust.check(hover, TUNED)
        e = est.update(r.t[k], p_meas[k], R_meas[k])
        out = geometric_controller(
            QuadState(e.p[None], e.v[None], e.R[None], e.w[None]), hover, TUNED.gains, CRAZYFLIE_21
        )
        held_o[k] = WEBOTS_GATE.holds(out.errors, TUNED, valid=e.valid, t=r.t[k], start_time=0.0)
    truth = TrackingErrors(*(getattr(r.errors, f)[:, 0] for f in ("e_p", "e_v", "e_R", "e_w", "Psi")))
    inside = certified_initial(truth, TUNED)
    res: dict[str, object] = {}
    for name, held in (("robust", held_r), ("estimate", held_o)):
        k = _armed(held)
        res[name] = (
            None if k is None else float(r.t[k]),
            None if k is None else bool(inside[k]),
            float(np.mean(held & ~inside)),
        )
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 seeds")
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--duration", type=float, default=6.0, help="hover length [s]")
    ap.add_argument(
        "--noise-model", choices=("bounded", "gaussian", "both"), default="both",
        help="mocap errors within the bounds, or Gaussians with the bound as std (sim_node with noise_distribution:=gaussian)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    seeds = 2 if args.quick else args.seeds
    lab = LoopParams()
    room = gate_room(TUNED, lab)
    print(
        f"lab loop, tuned gains: gate room shares V1 {room.V1:.2f}, Psi {room.psi:.2f}, e_w {room.ew:.2f} "
        f"(<= {1 - room.room:.2f} admissible); largest position_noise "
        f"{largest_gate_noise(TUNED, lab, 'position_noise') * 1e3:.3f} mm, attitude_noise "
        f"{largest_gate_noise(TUNED, lab, 'attitude_noise') * 1e3:.2f} mrad"
    )
    t0 = time.perf_counter()
    models = ("bounded", "gaussian") if args.noise_model == "both" else (args.noise_model,)
    for model, noise in ((m, x) for m in models for x in (0.0005, 0.001)):
        rows = [fly(noise, s, args.duration, model) for s in range(seeds)]
        for name in ("robust", "estimate"):
            times = [row[name][0] for row in rows]  # type: ignore[index]
            ok = [row[name][1] for row in rows]  # type: ignore[index]
            bad = max(row[name][2] for row in rows)  # type: ignore[index]
            armed = [t for t in times if t is not None]
            med = float(np.median(armed)) if armed else math.nan
            print(
                f"{model} noise {noise * 1e3:.1f} mm + 2 mrad, {name:8s} gate: armed in {len(armed)}/{seeds} runs, "
                f"time to arm median {med:.2f} s (max {max(armed) if armed else math.nan:.2f} s), true state in (4.62) "
                f"at arming {sum(bool(o) for o in ok)}/{len(armed)}, poses held with the truth outside {bad:.1%} (worst run)"
            )
    print(
        f"({seeds} seeds x {2 * len(models)} noise cases, {args.duration:g} s hovers, {time.perf_counter() - t0:.1f} s wall)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
