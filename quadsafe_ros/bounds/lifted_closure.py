"""The closure of the hover remainder: a strict post-fixed point of the lifted tube (``docs/loop_bounds.md`` (L62)-(L66)).

The loop as flown is the lifted linear model plus the remainder (L43); each remainder term is bounded by
the tube quantities (L44)-(L56): the tilt S = ||b3_xy||, the rates W = ||w_xy||, the force feedback
FB_xy = ||fb_xy||, FB_z = |fb_z|, the twist PSI = |psi| and W_z = |w_z|. A tube X of these per tick
(a window of ``window`` periods, then one constant per quantity for all later ticks) is mapped to

    Phi(X) = X0 + (the lifted kernels' causal responses (L57.2, L57.1) to the remainders of X)      (L64)

X0 the linear tube of section 11 with the exact initial map (L58)-(L61); the remainders of X on a tick
interval use its sups there (L62), the late constants the window's echo and the kernels' tails (L63).
If (1 + eps) Phi(X) <= X componentwise, the true loop stays in X for all time (the induction over ticks
of (L65)), and the outputs e_p, e_v, kp e_p + kv e_v are bounded by their linear tubes plus the responses
to the remainders of X (L66). The iteration X_{k+1} = Phi(X_k) from X0 is increasing (every bound is
increasing in the tube); near its limit X* the check is made on (1 + 3 eps) X* (a little above).
It refuses (Inadmissible), naming the quantity, when the iterates leave the lemmas' domain (thrust
direction, tilt) or do not settle, or the check fails.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.bounds.lifted_initial import InitialMap, certified_set_radii, initial_map_bounds
from quadsafe_ros.bounds.lifted_linear_tube import free_maps, free_response, input_bounds, input_sums
from quadsafe_ros.bounds.lifted_remainder import (
    desired_twist,
    force_remainder_bound,
    gyro_cross_bound,
    noise_tilt_bound,
    rate_remainder_split,
    swing_product_twist_bound,
    torque_remainder_bound,
    twist_rate_remainder_bound,
    yaw_error_remainder,
    yaw_gains,
)
from quadsafe_ros.bounds.loop_envelopes import Inadmissible
from quadsafe_ros.bounds.loop_lifted import LIFT_MARGIN, LiftedGains
from quadsafe_ros.bounds.loop_measurements import MotionLimits
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.values import Array

__all__ = [
    "HoverClosure",
    "close_hover",
    "blocked_response",
    "late_response",
    "input_blocks",
    "TUBE_KEYS",
    "CLOSURE_EPS",
]

TUBE_KEYS = ("S", "W", "FBxy", "FBz", "PSI", "WZ")
"""The closure's tube quantities: tilt ||b3_xy||, rates ||w_xy||, force feedback ||fb_xy||, |fb_z|, twist |psi|, |w_z|."""
NAMES = {
    "S": "the tilt ||b3_xy||", "W": "the body rates ||w_xy||", "FBxy": "the horizontal force feedback ||fb_xy||",
    "FBz": "the vertical force feedback |fb_z|", "PSI": "the yaw |psi|", "WZ": "the yaw rate |w_z|",
}  # fmt: skip
CLOSURE_EPS = 1e-3
"""The strictness of the post-fixed point: (1 + eps) Phi(X) <= X (L65)."""
XY_REM = (("F_rem", "Fxy"), ("R_rem", "Rr"), ("T_rem", "Tt"))
NEAR_LAGS = 300
"""Lags (periods) of the exact slot-by-slot convolution (L64); farther ones by input blocks."""
BLOCKS = ((20, 1), (100, 5), (400, 20), (10**9, 50))
"""The input blocks of (L63), (L64): single periods up to period 20, then 5 up to 100, 20 up to 400, 50 beyond."""
ECHO_TICKS = 800
"""Ticks of the yaw window's end taken at the whole l1 gain beyond it (L63; the yaw loop decays by 0.976 per tick)."""


@dataclass(frozen=True, eq=False)
class HoverClosure:
    """The closed hover tube (L62)-(L66): ``tube[key]`` (n, N) per tick of the window and ``late[key]`` beyond it
    (TUBE_KEYS and the outputs "p", "v", "f"), the sups ``L_p``, ``L_v``, ``L_f`` (ticks and between, L66),
    ``ratio`` the largest (1 + eps) Phi(X)/X (<= 1), ``steps`` the iterations, ``initial`` the map (L58)-(L61)."""

    tube: dict[str, Array]
    late: dict[str, float]
    L_p: float
    L_v: float
    L_f: float
    isc: dict[str, float]
    ratio: float
    steps: int
    initial: InitialMap
    window: int
    linear: dict[str, float] = field(default_factory=dict)


def input_blocks(n: int) -> list[tuple[int, int]]:
    """The input periods [0, n) in blocks (L64): single periods over the initial transient, where the remainders are
    largest and change fastest, then longer ones (BLOCKS: (up to period, block length))."""
    edges, j = [0], 0
    for until, size in BLOCKS:
        while j < min(until, n):
            j = min(j + size, until, n)
            edges.append(j)
    return list(itertools.pairwise(edges))


def blocked_response(K: Array, R: Array, near: int = NEAR_LAGS) -> Array:
    """(L64) A bound of the response to the interval bounds R (n, N) through the per-lag kernel K (L57.2), per tick.

    Lags r <= ``near`` periods exactly as :func:`~quadsafe_ros.bounds.lifted_remainder.causal_response` (row 0 the
    output period's earlier phases); farther inputs by blocks b = [j0, j1) of periods (:func:`input_blocks`): their
    part at lags > near is at most max(R on b) (cum[k - j0] - cum[max(k - j1, near)]), cum the kernel's partial sums
    (the exact sum of K over those lags). So it is at least the slot-by-slot bound, and equal when n <= near + 1.
    """
    n, N = R.shape
    run = np.zeros_like(R)
    run[:, 1:] = np.maximum.accumulate(R, axis=1)[:, :-1]
    out = K[0][None, :] * run
    Rm = R.max(axis=1)
    L = min(near, n - 1)
    for p in range(N):
        out[1:, p] += np.convolve(K[1 : L + 1, p], Rm[: n - 1])[: n - 1]
    if n - 1 > near:
        cum = np.cumsum(K[: n + 1], axis=0)
        k = np.arange(n)
        for j0, j1 in input_blocks(n):
            hi = k - j0
            ok = hi > near
            if not np.any(ok):
                continue
            lo = np.maximum(k - j1, near)
            part = float(Rm[j0:j1].max()) * (cum[np.where(ok, hi, 0)] - cum[np.where(ok, lo, 0)])
            out += np.where(ok[:, None], np.maximum(part, 0.0), 0.0)
    return out


def late_response(K: Array, R: Array, RL: float) -> float:
    """(L63) The sup beyond the window of the response to R (window) then RL (every later interval).

    For an output at period k >= n (phase p): the later inputs (lags 0 .. k - n) at most RL cum[k - n], the
    window's (the echo, lags > k - n) by the input blocks b = [j0, j1) (:func:`input_blocks`) at most
    sum_b max(R on b) (cum[k - j0] - cum[k - j1]) (the exact kernel sums over the block's lags), for k < H;
    for k >= H, RL cum[-1] + max R (cum[-1] - cum[H - n]) (the window's lags exceed H - n).
    """
    cum = np.cumsum(K, axis=0)
    H, n = cum.shape[0] - 1, R.shape[0]
    Rm = R.max(axis=1)
    ks = np.arange(n, H)
    echo = np.zeros((ks.size, cum.shape[1]))
    for j0, j1 in input_blocks(n):
        echo += float(Rm[j0:j1].max()) * (cum[ks - j0] - cum[ks - j1])
    echo += RL * cum[ks - n]  # the later inputs, at lags 0 .. k - n
    beyond = RL * cum[-1] + float(Rm.max()) * (cum[-1] - cum[H - n])
    return max(float(echo.max()), float(beyond.max()))


class _Maps:
    """The pieces of Phi (L62)-(L64) for one loop: linear tubes, kernels, constants."""

    def __init__(self, ub: UniformBounds, loop: LoopParams, G: LiftedGains, window: int) -> None:
        veh = ub.vehicle
        self.G, self.n, self.N = G, window, G.timing.N
        self.delta = G.timing.delta
        self.g, self.m = float(veh.gravity), float(veh.mass)
        J = np.asarray(veh.J, dtype=float)
        self.Jxx, self.Jzz = float(J[0, 0]), float(J[2, 2])
        self.kR, self.kw = ub.gains.kR, ub.gains.kw
        self.eta_R, self.eta_g = loop.attitude_noise, loop.gyro_noise
        H = G.periods["x-pitch"]
        if not 2 <= window < H:
            raise ValueError(f"need 2 <= window < the horizon ({H} periods); got {window}")
        F, V, A, _, EWz = certified_set_radii(ub)
        self.init = initial_map_bounds(F, V, A, EWz, ub.gains.kp, ub.gains.kv, self.m, self.g)
        U = input_bounds(loop, MotionLimits.hover())
        sx = math.sqrt(ub.V1_bar)
        Mis = free_maps(ub)[1]
        lin: dict[str, Array] = {}
        self.v1: dict[str, Array] = {}
        for out, key in (("p", "p"), ("v", "v"), ("f", "f"), ("th", "S"), ("w", "W"), ("fb", "FBxy")):
            v1, att = free_response(G, ub, out)
            axes = ("x-pitch", "z") if out in ("p", "v", "f") else ("x-pitch",)
            Pxy, Pz, _ = input_sums(G, out, U, axes)
            fr = (
                np.abs(G.free["x-pitch"][out][..., 2]) * self.init.theta
                + np.abs(G.free["x-pitch"][out][..., 3]) * self.init.omega
            )
            fr = fr * (1.0 + LIFT_MARGIN)
            fr[-1] = np.maximum(fr[-1], G.free_tail["x-pitch"][out] * (self.init.theta + self.init.omega))
            lin[key] = sx * v1 + att + fr + np.sqrt(Pxy**2 + Pz**2)
            self.v1[key] = sx * v1
        fz = np.linalg.norm(G.free["z"]["fb"][..., :2] @ Mis, axis=-1) * (1.0 + LIFT_MARGIN)
        fz[-1] = max(float(np.max(fz[-1])), G.free_tail["z"]["fb"] * float(np.linalg.norm(Mis, 2)) * 2.0)
        lin["FBz"] = sx * fz + input_sums(G, "fb", U, ("z",))[1]
        self.x0 = {k: np.array(v[:window]) for k, v in lin.items()}
        self.x0_late = {k: float(np.max(v[window:])) for k, v in lin.items()}
        # the yaw loop (L57.1) from its initial state (L60, L61), with the yaw noise and the gyro's z error
        self.y = yaw_gains(self.kR, self.kw, self.Jzz, self.delta, ticks=window * self.N)
        z0 = np.array([self.init.psi, self.init.w_z])
        for key, o in (("PSI", "psi"), ("WZ", "wz")):
            noise = self.y.l1(o, "nu") * self.eta_R + self.y.l1(o, "n_g") * self.eta_g
            free = np.abs(self.y.free[o]) @ z0
            self.x0[key] = (free + noise).reshape(window, self.N)
            self.x0_late[key] = self.y.free_tail[o] * float(np.linalg.norm(z0)) + noise

    # ---------------------------------------------------------------- (L62) interval sups and remainders

    def remainders(self, X: dict[str, Array]) -> dict[str, Array]:
        """The remainder bounds per tick interval (L46, L47b, L52b with (L62)'s within-tick terms; L53-L55 yaw)."""
        g, m, d, kR, kw = self.g, self.m, self.delta, self.kR, self.kw
        S, W, FBxy, FBz, PSI, WZ = (np.asarray(X[k], dtype=float) for k in TUBE_KEYS)
        nb = noise_tilt_bound(self.eta_R)
        fb = np.hypot(FBxy, FBz)
        s_hat = S + nb
        _refuse(s_hat, 1.0, "S", "the tilt's estimate ||b3^_xy|| reaches 1 (90 deg)")
        b3hz = np.sqrt(1.0 - np.minimum(s_hat, 1.0) ** 2)
        _refuse(fb, g * b3hz, "FBxy", "the force feedback ||fb|| reaches g b3^_z (no positive thrust, L46, L50)")
        s_d = np.minimum(FBxy / (g - fb), 1.0)
        a, a_d = np.arcsin(S), np.arcsin(s_d)
        chi = swing_product_twist_bound(a_d, np.arcsin(np.minimum(s_hat, 1.0))) + swing_product_twist_bound(
            a, self.eta_R
        )
        psi_E = PSI + self.eta_R + desired_twist(s_d) + chi  # (L54), (L55)
        tau_z = kR * np.minimum(psi_E, 1.0) + kw * (WZ + self.eta_g)  # |e_R,z| <= min(|psi_E|, 1)
        WZi = WZ + d * tau_z / self.Jzz  # J_zz w_z' = tau_z, held (J_xx = J_yy)
        gy = gyro_cross_bound(self.Jxx, self.Jzz, WZ, W, self.eta_g)
        RT = torque_remainder_bound(kR, S, PSI, self.eta_R, FBxy, fb, g, gy)  # at the tick (L52, L52b)
        TAU = kR * (s_hat + FBxy / g) + kw * (W + math.sqrt(2.0) * self.eta_g) + RT  # the held pair torque
        ca = abs(self.Jzz - self.Jxx)
        den = 1.0 - 2.0 * d * ca * WZi / self.Jxx
        _refuse(1.0 - den, 1.0, "WZ", "the yaw rate's gyroscopic coupling within a tick does not contract")
        Wi = (W + d * TAU / self.Jxx) / den  # (L62): ||w_xy||' <= (||tau|| + 2 |c - a| |w_z| ||w_xy||)/J_xx
        Dw = (TAU + 2.0 * ca * WZi * Wi) / self.Jxx
        gyro_in = ca * d * (tau_z / self.Jzz * W + WZi * Dw)  # w_i x J w_i - w(t) x J w(t) within the tick
        Si = S + d * Wi  # ||b3'|| = ||w_xy||
        _refuse(Si + nb, 1.0, "S", "the tilt ||b3_xy|| reaches 1 within a tick (90 deg)")
        ai = np.arcsin(Si)
        PSIi = PSI + d * (WZi + np.tan(0.5 * ai) * Wi)  # (L53)
        Fxy, Fz = force_remainder_bound(Si, Si + nb, FBxy, FBz, g, m)
        Ty = kR * (desired_twist(s_d) + chi + yaw_error_remainder(a_d + a + PSI + self.eta_R, psi_E))
        return {
            "Fxy": np.asarray(Fxy), "Fz": np.asarray(Fz), "Rr": np.asarray(rate_remainder_split(ai, PSIi, Wi)),
            "Tt": np.asarray(RT + gyro_in), "Ty": np.asarray(Ty), "Ry": np.asarray(twist_rate_remainder_bound(ai, Wi)),
            "Si": Si, "Wi": Wi,
        }  # fmt: skip

    # ---------------------------------------------------------------- (L64) responses; (L63) window and tail

    def _yaw(self, o: str, sym: str, R: Array) -> Array:
        """The yaw loop's response per tick (L57.1, L64): lags 1 .. ECHO_TICKS exactly, the rest at max R times the
        kernel's sum beyond (and its tail)."""
        r = R.reshape(-1)
        k = self.y.kernel[o][sym]
        L = min(ECHO_TICKS, r.size)
        far = float(np.sum(k[L + 1 :])) + self.y.tail[o][sym]
        out = np.zeros(r.size)
        # tick t: sum over the earlier intervals m < t of k[t - m] r[m] (the input on [t_m, t_m+1) acts from t_m+1 on)
        out[1:] = np.convolve(k[1 : L + 1], r)[: r.size - 1]
        return (out + float(np.max(r)) * far).reshape(-1, self.N)

    def _late(self, K: Array, R: Array, RL: float) -> float:
        return late_response(K, R, RL)

    def _late_yaw(self, o: str, sym: str, R: Array, RL: float) -> float:
        """(L63) for the yaw loop (kernels per tick): the last ECHO_TICKS ticks of the window and the later inputs
        at the whole l1 gain, the rest of the window at the kernel's sum beyond ECHO_TICKS lags and its tail."""
        k = self.y.kernel[o][sym]
        r = R.reshape(-1)
        L = min(ECHO_TICKS, r.size)
        tail = float(np.sum(k[L + 1 :])) + self.y.tail[o][sym]
        # output tick t >= nN: the later inputs at lags 1 .. t - nN + 1, the window's last L ticks at lags
        # t - nN + 1 .. t - nN + L, the rest beyond L lags: max(RL, max r[-L:]) covers the first two (disjoint lags)
        return max(RL, float(np.max(r[-L:]))) * self.y.l1(o, sym) + float(np.max(r)) * tail

    def response(self, out: str, rem: dict[str, Array], late: dict[str, Array]) -> tuple[Array, float]:
        """(window (n, N), late) increments of ``out`` (a tube key or "p", "v", "f") by the remainders (L64)."""
        G = self.G
        if out in ("PSI", "WZ"):
            o = "psi" if out == "PSI" else "wz"
            win = self._yaw(o, "t_rem", rem["Ty"]) + self._yaw(o, "r_rem", rem["Ry"])
            lt = sum(self._late_yaw(o, s, rem[k], float(late[k])) for s, k in (("t_rem", "Ty"), ("r_rem", "Ry")))
            return win, lt
        if out == "FBz":
            K = G.lag["z"]["fb"]["F_rem"]
            return blocked_response(K, rem["Fz"]), self._late(K, rem["Fz"], float(late["Fz"]))
        name = {"S": "th", "W": "w", "FBxy": "fb"}.get(out, out)
        xy = sum(blocked_response(G.lag["x-pitch"][name][s], rem[k]) for s, k in XY_REM)
        xl = sum(self._late(G.lag["x-pitch"][name][s], rem[k], float(late[k])) for s, k in XY_REM)
        if out in ("p", "v", "f"):
            z = blocked_response(G.lag["z"][name]["F_rem"], rem["Fz"])
            zl = self._late(G.lag["z"][name]["F_rem"], rem["Fz"], float(late["Fz"]))
            return np.hypot(xy, z), math.hypot(float(xl), zl)
        return np.asarray(xy), float(xl)

    def phi(self, X: dict[str, Array], XL: dict[str, float]) -> tuple[dict[str, Array], dict[str, float], dict, dict]:
        rem = self.remainders(X)
        late = self.remainders({k: np.asarray(v) for k, v in XL.items()})
        new, new_l = {}, {}
        for k in TUBE_KEYS:
            win, lt = self.response(k, rem, late)
            new[k], new_l[k] = self.x0[k] + win, self.x0_late[k] + lt
        return new, new_l, rem, late


def _refuse(value: ArrayLike, limit: ArrayLike, key: str, what: str) -> None:
    bad = ~(np.asarray(value) < np.asarray(limit))
    if np.any(bad):
        raise Inadmissible(f"closure.{key}", f"the hover remainder's closure (L62-L65) refuses: {what}")


def close_hover(
    ub: UniformBounds, loop: LoopParams, G: LiftedGains, *, eps: float = CLOSURE_EPS, window: int = 800,
    max_steps: int = 60, tol: float = 1e-6,
) -> HoverClosure:  # fmt: skip
    """The closed hover tube (L62)-(L66) of the lifted loop ``G`` for the certified set of ``ub``; raises Inadmissible
    (``quantity`` "closure.<key>") naming the tube quantity that leaves the lemmas' domain, does not settle or
    does not contract."""
    mp = _Maps(ub, loop, G, window)
    X, XL = dict(mp.x0), dict(mp.x0_late)
    steps, change, worst = 0, math.inf, "S"
    while steps < max_steps and change > tol:
        try:
            new, new_l, _, _ = mp.phi(X, XL)
        except Inadmissible as exc:
            if steps == 0:
                raise
            raise Inadmissible(exc.quantity if worst == "S" else f"closure.{worst}", f"the hover remainder's closure "
                               f"(L65) refuses: {NAMES[worst]} does not contract (growing by {change:.1%} at step "
                               f"{steps}), and the iterates leave the lemmas' domain: {exc}") from None  # fmt: skip
        rel = {k: max(float(np.max(np.abs(new[k] - X[k]) / np.maximum(X[k], 1e-300))),
                      abs(new_l[k] - XL[k]) / max(XL[k], 1e-300)) for k in TUBE_KEYS}  # fmt: skip
        worst = max(rel, key=lambda k: rel[k])
        change = rel[worst]
        X, XL, steps = new, new_l, steps + 1
    if change > tol:
        raise Inadmissible(f"closure.{worst}", f"the hover remainder's closure (L65) refuses: {NAMES[worst]} does not "
                           f"settle ({steps} steps, still changing by {change:.2e} per step)")  # fmt: skip
    ratio, key = math.inf, worst
    for inflate in (3.0, 12.0, 48.0):
        Y = {k: v * (1.0 + inflate * eps) for k, v in X.items()}
        YL = {k: v * (1.0 + inflate * eps) for k, v in XL.items()}
        P, PL, rem, late = mp.phi(Y, YL)
        r = {k: max(float(np.max((1.0 + eps) * P[k] / Y[k])), (1.0 + eps) * PL[k] / YL[k]) for k in TUBE_KEYS}
        key = max(r, key=lambda k: r[k])
        ratio = r[key]
        if ratio <= 1.0:
            break
    if not ratio <= 1.0:
        raise Inadmissible(f"closure.{key}", f"the hover remainder's closure (L65) refuses: {NAMES[key]} does not "
                           f"contract ((1 + eps) Phi(X)/X = {ratio:.6f} > 1)")  # fmt: skip
    tube = {k: np.asarray(v) for k, v in Y.items()}
    late_v = {k: float(v) for k, v in YL.items()}
    for out in ("p", "v", "f"):
        win, lt = mp.response(out, rem, late)
        tube[out] = mp.x0[out] + win
        late_v[out] = mp.x0_late[out] + lt
    # (L66) between ticks: ||e_v'|| <= hypot(g S + ||r_F,xy||/m, |fb_z| + |r_F,z|/m) on the interval, ||e_p'|| = ||e_v||
    A = float(np.max(np.hypot(mp.g * rem["Si"] + rem["Fxy"] / mp.m, Y["FBz"] + rem["Fz"] / mp.m)))
    A = max(A, math.hypot(mp.g * float(late["Si"]) + float(late["Fxy"]) / mp.m, YL["FBz"] + float(late["Fz"]) / mp.m))
    d = mp.delta
    sup = {o: max(float(np.max(tube[o])), late_v[o]) for o in ("p", "v", "f")}
    V_tick = sup["v"] + 0.5 * d * A
    isc = {"p": 0.5 * d * V_tick, "v": 0.5 * d * A}
    L_f = sup["f"] + 0.5 * d * (ub.gains.kp * V_tick + ub.gains.kv * A)
    linear = {o: max(float(np.max(mp.x0[o])), mp.x0_late[o]) for o in ("p", "v", "f")}
    return HoverClosure(tube, late_v, sup["p"] + isc["p"], V_tick, L_f, isc, ratio, steps, mp.init, window, linear)
