"""The hover remainder of the lifted loop, sized (docs/loop_bounds.md section 11b): a numerical exploration, not a bound.

    python -m benchmarks.bench_lifted_remainder [--periods 300] [--quick]

For the lab loop (onboard 500 Hz, 100 Hz, 20 ms, 0.5 mm + 2 mrad + 0.01 rad/s) and the tuned gains
(kp=0.05 kv=0.0198 kR=0.0333 kw=0.00103, seed_5m's initial set), it evaluates the remainder lemmas
(L46)-(L52) once on the *linearised* tube of section 11 (per tick; the yaw tube from the yaw loop
(L57.1): its free response from the initial set's yaw (L56) plus the yaw noise and gyro through its l1
gains), prints the remainders at t = 0 and 1 s, and pushes them through the lifted kernels per lag
(L57.2: the causal response) to print the first iterate's increments of e_p, the tilt and the rates.
This is one step of the fixed point (L57.5), not its closure: the tube values are taken at the ticks
(not the interval sups of L57.3), the initial map's remainder (L57.4) is left out, and nothing is
iterated. It tells which remainder terms a closure has to beat.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from quadsafe_ros.bounds import MotionLimits, uniform_bounds
from quadsafe_ros.bounds import lifted_remainder as lr
from quadsafe_ros.bounds.loop_lifted_bounds import _free, _free_maps, _inputs, input_bounds, lifted_loop_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams

GAINS = ControlGains(0.05, 0.01983472033257419, 0.03330209451269418, 0.0010276704202142226)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=300, help="hold periods evaluated (default 300: 3 s)")
    ap.add_argument("--quick", action="store_true", help="150 periods")
    args = ap.parse_args(argv)
    if args.quick:
        args.periods = min(args.periods, 150)
    veh = CRAZYFLIE_21
    ub = uniform_bounds(veh, GAINS, 0.5298, 0.6716, Limits(), InitialSetParams())
    loop = LoopParams()
    lb = lifted_loop_bounds(ub, loop, MotionLimits.hover())
    G = lb.gains
    U = input_bounds(loop, MotionLimits.hover())
    sx = math.sqrt(ub.V1_bar)
    n = args.periods
    g, m = veh.gravity, veh.mass
    J = np.asarray(veh.J, dtype=float)

    def tube(out: str, axes: tuple[str, ...] = ("x-pitch",)) -> np.ndarray:
        v1, att = _free(G, ub, out)
        Pxy, Pz, _ = _inputs(G, out, U, axes)
        return np.asarray((sx * v1 + att + np.sqrt(Pxy**2 + Pz**2))[:n])

    S, W, FBxy, P = tube("th"), tube("w"), tube("fb"), tube("p", ("x-pitch", "z"))
    _, Mis, ER0, EW0x, _ = _free_maps(ub)
    fz = np.linalg.norm(G.free["z"]["fb"][..., :2] @ Mis, axis=-1) * 1.01
    FBz = (sx * fz + _inputs(G, "fb", U, ("z",))[1])[:n]
    # the yaw tube (L57.1): initial yaw by (L56) from d(R(0), R_d(0)) <= arcsin(ER0) and R_d(0)'s tilt
    y = lr.yaw_gains(GAINS.kR, GAINS.kw, float(J[2, 2]), G.timing.delta, ticks=n * G.timing.N)
    s_d0 = float(FBxy[0].max()) / (g - float(np.hypot(FBxy[0].max(), FBz[0].max())))
    a0 = math.asin(ER0) + math.asin(min(s_d0, 1.0))
    psi0 = lr.twist_lipschitz_bound(a0, 2 * a0)
    wz0 = EW0x * math.sqrt(float(J[0, 0]) / float(J[2, 2]))
    noise = y.l1("psi", "nu") * loop.attitude_noise + y.l1("psi", "n_g") * loop.gyro_noise
    PSI = (np.abs(y.free["psi"]) @ [psi0, wz0] + noise).reshape(n, G.timing.N)
    WZ = (np.abs(y.free["wz"]) @ [psi0, wz0] + y.l1("wz", "nu") * loop.attitude_noise).reshape(n, G.timing.N)
    eta_R, eta_g = loop.attitude_noise, loop.gyro_noise
    Fxy, Fz, Rr, Tt = (np.zeros_like(S) for _ in range(4))
    for k in np.ndindex(S.shape):
        s, fxy, fz_ = float(S[k]), float(FBxy[k]), float(FBz[k])
        Fxy[k], Fz[k] = lr.force_remainder_bound(s, s + eta_R, fxy, fz_, g, m)
        Rr[k] = lr.rate_remainder_split(math.asin(min(s, 1.0)), float(PSI[k]), float(W[k]))  # (L47b)
        gy = lr.gyro_cross_bound(float(J[0, 0]), float(J[2, 2]), float(WZ[k]), float(W[k]), eta_g)
        Tt[k] = lr.torque_remainder_bound(GAINS.kR, s, float(PSI[k]), eta_R, fxy, math.hypot(fxy, fz_), g, gy)
    print("lifted hover remainder (section 11b; one evaluation on the linearised tube, NOT a bound)")
    print(f"  linearised tube: L_p' {lb.L_p:.4f} m; tilt sup {S.max():.4f} rad, rates sup {W.max():.3f} rad/s")
    print(f"  yaw tube (L57.1, L56): psi(0) <= {psi0:.4f} rad, |w_z(0)| <= {wz0:.3f} rad/s, yaw sup {PSI.max():.4f},")
    print(f"    after 1 s {PSI[100:].max():.2e} rad (yaw loop radius per tick {y.radius:.4f})")
    for label, i in (("t = 0", 0), ("t = 1 s", min(100, n - 1))):
        print(
            f"  remainders at {label}: ||r_F,xy|| {Fxy[i].max():.2e} N, |r_F,z| {Fz[i].max():.2e} N, "
            f"||r_R|| {Rr[i].max():.2e} rad/s, ||r_T|| {Tt[i].max():.2e} N m"
        )
    incr = {}
    for out in ("p", "th", "w"):
        xy = sum(
            lr.causal_response(G, "x-pitch", out, sym, R) for sym, R in (("F_rem", Fxy), ("R_rem", Rr), ("T_rem", Tt))
        )
        z = lr.causal_response(G, "z", "p", "F_rem", Fz) if out == "p" else 0.0 * xy
        incr[out] = np.sqrt(xy**2 + z**2)
    for out, base, unit in (("p", P, "m"), ("th", S, "rad"), ("w", W, "rad/s")):
        d = incr[out]
        print(
            f"  first iterate: {out} sup {base.max():.4f} -> {(base + d).max():.4f} {unit} "
            f"(increment sup {d.max():.4f} at t = {np.unravel_index(np.argmax(d), d.shape)[0] * 0.01:.2f} s, "
            f"largest ratio to the tube {float(np.max(d / base)):.2f})"
        )
    parts = {
        sym: float(lr.causal_response(G, ax, "p", key, R).max())
        for sym, ax, key, R in (
            ("torque", "x-pitch", "T_rem", Tt), ("vertical thrust", "z", "F_rem", Fz),
            ("rate", "x-pitch", "R_rem", Rr), ("horizontal thrust", "x-pitch", "F_rem", Fxy),
        )
    }  # fmt: skip
    print("  e_p's increment by term (not additive): " + ", ".join(f"{k} {v:.4f} m" for k, v in parts.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
