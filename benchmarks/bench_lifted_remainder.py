"""The hover remainder of the lifted loop, sized (docs/loop_bounds.md section 11b): a numerical exploration, not a bound.

    python -m benchmarks.bench_lifted_remainder [--periods 300] [--quick]

For the lab loop (onboard 500 Hz, 100 Hz, 20 ms, 0.5 mm + 2 mrad + 0.01 rad/s) and the tuned gains
(kp=0.05 kv=0.0198 kR=0.0333 kw=0.00103, seed_5m's initial set), it evaluates the remainder lemmas
(L46)-(L52) once on the *linearised* tube of section 11 (per tick; the yaw tube from the yaw loop
(L57.1): its free response from the initial set's yaw (L56) plus the yaw noise and gyro through its l1
gains), prints the remainders at t = 0 and 1 s, and pushes them through the lifted kernels per lag
(L57.2: the causal response) to print the first iterate's increments of e_p, the tilt and the rates.
Then it iterates that map (``--iterate``): not the closure (that is ``bounds.lifted_closure``, L58-L66): the tube values are taken at the
ticks (not the interval sups of L57.3), the initial map's remainder (L57.4) and the window's echo are
left out, and there is no strict check. It tells which remainder terms a closure has to beat, and
whether the map settles.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from quadsafe_ros.bounds import MotionLimits, uniform_bounds
from quadsafe_ros.bounds import lifted_remainder as lr
from quadsafe_ros.bounds.lifted_linear_tube import free_maps as _free_maps
from quadsafe_ros.bounds.lifted_linear_tube import free_response as _free
from quadsafe_ros.bounds.lifted_linear_tube import input_bounds
from quadsafe_ros.bounds.lifted_linear_tube import input_sums as _inputs
from quadsafe_ros.bounds.loop_lifted_bounds import lifted_loop_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams

GAINS = ControlGains(0.05, 0.01983472033257419, 0.03330209451269418, 0.0010276704202142226)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=300, help="hold periods evaluated (default 300: 3 s)")
    ap.add_argument("--quick", action="store_true", help="150 periods")
    ap.add_argument("--iterate", type=int, default=30, help="fixed-point steps to explore (0: none)")
    ap.add_argument("--latency", type=float, default=None, help="the loop's latency (s; default the lab's 0.02)")
    ap.add_argument("--psi-bar", type=float, default=None, help="the initial set's Psi_bar (default the scenario's)")
    args = ap.parse_args(argv)
    if args.quick:
        args.periods = min(args.periods, 150)
    veh = CRAZYFLIE_21
    iset = InitialSetParams() if args.psi_bar is None else InitialSetParams(psi_bar=args.psi_bar)
    ub = uniform_bounds(veh, GAINS, 0.5298, 0.6716, Limits(), iset)
    loop = LoopParams() if args.latency is None else LoopParams(latency=args.latency)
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

    def remainders(S, W, FBxy, FBz, PSI, WZ):  # type: ignore[no-untyped-def]
        """(L46), (L47b), (L52b) per tick; the yaw's torque (kR x (L49b), (L54), (L55)) and rate (L53) remainders."""
        out = [np.zeros_like(S) for _ in range(6)]
        for k in np.ndindex(S.shape):
            s, fxy, fz_, psi, w = float(S[k]), float(FBxy[k]), float(FBz[k]), float(PSI[k]), float(W[k])
            if not (s < 1.0 and math.hypot(fxy, fz_) < g):
                raise ArithmeticError("the tube left the lemmas' domain (tilt >= 90 deg or ||fb|| >= g)")
            out[0][k], out[1][k] = lr.force_remainder_bound(s, s + eta_R, fxy, fz_, g, m)
            a = math.asin(s)
            out[2][k] = lr.rate_remainder_split(a, psi, w)  # (L47b)
            gy = lr.gyro_cross_bound(float(J[0, 0]), float(J[2, 2]), float(WZ[k]), w, eta_g)
            out[3][k] = lr.torque_remainder_bound(GAINS.kR, s, psi, eta_R, fxy, math.hypot(fxy, fz_), g, gy)
            s_d = fxy / (g - math.hypot(fxy, fz_))
            a_d, a_h = math.asin(min(s_d, 1.0)), math.asin(min(s + eta_R, 1.0))
            chi = lr.swing_product_twist_bound(a_d, a_h) + lr.swing_product_twist_bound(a, eta_R)
            psi_E = psi + eta_R + lr.desired_twist(s_d) + chi
            out[4][k] = GAINS.kR * (lr.desired_twist(s_d) + chi + lr.yaw_error_remainder(a_d + a + psi + eta_R, psi_E))
            out[5][k] = lr.twist_rate_remainder_bound(a, w)  # (L53)
        return out

    Fxy, Fz, Rr, Tt, _, _ = remainders(S, W, FBxy, FBz, PSI, WZ)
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
    if args.iterate:
        _iterate(args.iterate, G, y, remainders, (S, W, FBxy, FBz, PSI, WZ, P))
    return 0


def _iterate(count, G, y, remainders, tube0):  # type: ignore[no-untyped-def]
    """The fixed-point map X -> linear tube + responses to the remainders of X, iterated from the linear tube
    (L57.5's iteration without its interval sups (L57.3), initial map (L57.4) or strict check): does it settle?"""
    S0, W0, FX0, FZ0, PS0, WZ0, P0 = tube0
    N = G.timing.N

    def yaw(out: str, R: np.ndarray, sym: str) -> np.ndarray:
        r = R.reshape(-1)
        K = y.kernel[out][sym][: r.size + 1]
        out = np.zeros(r.size)
        out[1:] = np.convolve(K[1:], r)[: r.size - 1]  # the input on interval m acts from tick m + 1 on
        return out.reshape(-1, N)

    X = (S0, W0, FX0, FZ0, PS0, WZ0)
    print(f"  fixed-point iteration (not a proof; {count} steps at most):")
    for it in range(1, count + 1):
        try:
            Fxy, Fz, Rr, Tt, Ty, Ry = remainders(*X)
        except ArithmeticError as exc:
            print(f"    step {it}: stopped: {exc}")
            return
        cr = lr.causal_response
        rem = (("F_rem", Fxy), ("R_rem", Rr), ("T_rem", Tt))

        def xy(out: str, rem: tuple[tuple[str, np.ndarray], ...] = rem) -> np.ndarray:
            return np.asarray(sum(lr.causal_response(G, "x-pitch", out, k, R) for k, R in rem))

        new = (
            S0 + xy("th"), W0 + xy("w"), FX0 + xy("fb"), FZ0 + cr(G, "z", "fb", "F_rem", Fz),
            PS0 + yaw("psi", Ty, "t_rem") + yaw("psi", Ry, "r_rem"), WZ0 + yaw("wz", Ty, "t_rem") + yaw("wz", Ry, "r_rem"),
        )  # fmt: skip
        change = max(float(np.max(np.abs(a - b) / np.maximum(b, 1e-12))) for a, b in zip(new, X, strict=True))
        X = new
        p = P0 + np.hypot(xy("p"), cr(G, "z", "p", "F_rem", Fz))
        print(
            f"    step {it}: e_p sup {p.max():.4f} m, tilt {X[0].max():.4f} rad, rates {X[1].max():.3f} rad/s, "
            f"yaw {X[4].max():.4f} rad; largest relative change {change:.2e}"
        )
        if change < 1e-6:
            return


if __name__ == "__main__":
    raise SystemExit(main())
