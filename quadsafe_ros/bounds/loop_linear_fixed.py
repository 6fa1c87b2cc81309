"""The loop bounds by the linear comparison: the fixed point and its result (``docs/loop_bounds.md`` section 10).

One evaluation of the map (:func:`evaluate`) takes an assumed tube (sups of ||e_v||, ||kp e_p +
kv e_v||, envelopes of ||e_R||, ||e_w||, |d_f|, ||d_tau|| and the level Psi_hat), bounds the input
errors along it (the chain L17-L22 of :mod:`quadsafe_ros.bounds.loop_errors`), then the attitude
errors by the convolutions of (L29) and the translational errors by those of (L26)-(L27).
:func:`solve` iterates (1 + eps) times the map from the ideal loop's free responses upwards to a
strict post-fixed point (L23, L32), whose bounds :class:`LinearLoopBounds` reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.bounds.loop_envelopes import Env, Inadmissible, InputErrorBounds
from quadsafe_ros.bounds.loop_errors import LoopContext, Tube, c_dev, chain, errors_from_chain
from quadsafe_ros.bounds.loop_linear import QUAD_MARGIN, LinearKernels, env_curve, fit_env, linear_kernels
from quadsafe_ros.bounds.loop_measurements import MotionLimits
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.values import Array

__all__ = ["LinearLoopBounds", "solve_linear", "MU_FRACTIONS"]

_STRICT = 1e-3  # the fixed point is that of (1 + _STRICT) times the map (L32)
_RTOL = 1e-7
_MAX_ITER = 200
MU_FRACTIONS = (0.35, 0.6)
"""The envelopes' decay rate mu is tried at these fractions of the slowest attitude mode's rate (L31)."""


class _LState(NamedTuple):
    """An assumed tube (L32): sups Vb >= ||e_v||, Fb >= ||kp e_p + kv e_v||; envelopes of ||e_R||, ||e_w||, |d_f|, ||d_tau||."""

    Vb: float
    Fb: float
    ER: Env
    EW: Env
    psi_hat: float
    df: Env
    dtau: Env
    E1: Env
    F1: Env

    def scalars(self) -> tuple[float, ...]:
        return (
            self.Vb, self.Fb, self.ER.c, self.ER.s, self.EW.c, self.EW.s, self.psi_hat,
            self.df.c, self.df.s, self.dtau.c, self.dtau.s, self.E1.c, self.E1.s, self.F1.c, self.F1.s,
        )  # fmt: skip


class _LStep(NamedTuple):
    state: _LState
    chain_out: dict[str, Any]
    curves: dict[str, Array]
    tails: dict[str, float]
    L_p: float
    L_v: float
    L_f: float
    t_m: float


def _psi_of(er_sup: float) -> float:
    """Psi <= 1 - sqrt(1 - ||e_R||^2) while the attitude error stays below 90 degrees (L30)."""
    if not er_sup < 1.0:
        raise Inadmissible("invariance", f"the attitude error bound ||e_R|| <= {er_sup:.4g} reaches 1 (90 degrees)")
    return 1.0 - math.sqrt(1.0 - er_sup * er_sup)


def _hypot_env(a: Env, b: Env) -> Env:
    """sqrt(a(t)^2 + b(t)^2) <= hypot(a_c, b_c) + hypot(a_q, b_q) e^{-mu t} (Minkowski)."""
    c = math.hypot(a.c, b.c)
    return Env(c, c + math.hypot(a.q, b.q))


def evaluate(ub: UniformBounds, ctx: LoopContext, K: LinearKernels, mu: float, st: _LState) -> _LStep:
    """One step of the map (L32): the tube that ``st`` implies."""
    t = K.t
    cd = c_dev(st.psi_hat)
    tube = Tube(
        Vb=st.Vb, Fb=st.Fb, sigma=None, ER=st.ER, EW=st.EW, ER_cap=min(st.ER.s, 0.999999), C_dev=cd,
        df=st.df, dtau=st.dtau, nu=mu, mu=mu, E1=st.E1, F1=st.F1,
    )  # fmt: skip
    out = chain(ctx, tube)
    df: Env = out["df"]
    dtau: Env = out["dtau"]
    # (L28) the attitude's inputs: the torque d = d_tau + J Delta_2 and the rate r = (C - I) e_w + C Delta_1
    D = dtau + out["delta2"] * ctx.lam_max
    Rr = st.EW * cd + out["eps_w"]
    # (L29) e_R, e_w: the free response of the certified set plus the forced responses
    ER_forced = K.env_conv("Rd", D, mu) + K.env_conv("Rr", Rr, mu)
    EW_forced = K.env_conv("Wd", D, mu) + K.env_conv("Wr", Rr, mu)
    free_R = K.g_R * (1.0 + QUAD_MARGIN)
    free_W = K.g_W * (1.0 + QUAD_MARGIN)
    ER_tail = K.free_tail["R"] + K.conv_tail("Rd", D, mu) + K.conv_tail("Rr", Rr, mu)
    EW_tail = K.free_tail["W"] + K.conv_tail("Wd", D, mu) + K.conv_tail("Wr", Rr, mu)
    ER_env = fit_env(free_R + ER_forced, ER_tail, mu, t)
    EW_env = fit_env(free_W + EW_forced, EW_tail, mu, t)
    psi_hat = max(_psi_of(ER_env.s), ub.initial_set.alpha_psi * ub.initial_set.psi_bar)
    # (L26)-(L27) the translation: ||w|| <= F_hi ||e_R|| + |d_f| in quadrature (Delta_f is orthogonal to b3)
    # (L27b) only the tilt part of e_R turns the thrust: sin angle(b3, b3d) <= ||e_R,xy|| / cos(theta/2)
    cos_t = math.sqrt(1.0 - min(ER_env.s, 1.0) ** 2)
    F_hi = (ctx.m * ctx.G_hi + st.Fb) / math.sqrt(0.5 * (1.0 + cos_t))
    ERt_forced = K.env_conv("Rd_t", D, mu) + K.env_conv("Rr_t", Rr, mu)
    ERt_tail = K.conv_tail("Rd_t", D, mu) + K.conv_tail("Rr_t", Rr, mu)
    ERf_env = fit_env(ERt_forced, ERt_tail, mu, t)
    W_rest = np.hypot(F_hi * ERt_forced, env_curve(df, mu, t))
    W_rest_env = _hypot_env(ERf_env.scaled(F_hi), df)
    W_free = F_hi * K.g_Rt * (1.0 + QUAD_MARGIN)
    W_free_env = fit_env(W_free, F_hi * K.free_tail["R_t"], mu, t)
    sx = math.sqrt(ub.V1_bar)
    curves: dict[str, Array] = {}
    tails: dict[str, float] = {}
    sups: dict[str, float] = {}
    argmax_p = 0.0
    W_all = W_free + W_rest
    forced_all = K.conv_many(("p", "v", "f", "a", "F"), W_all)
    for name, a in (("p", K.a_p), ("v", K.a_v), ("f", K.a_f)):
        forced = forced_all[name]
        curves[f"free_{name}"] = a * (1.0 + QUAD_MARGIN)
        curves[f"forced_{name}"] = forced
        tails[name] = K.conv_tail(name, W_free_env, mu) + K.conv_tail(name, W_rest_env, mu)
        tails[f"free_{name}"] = K.free_tail[name]
        # the sup of the piecewise bound of LinearLoopBounds._bound (the larger grid neighbour, L33)
        fr_ = curves[f"free_{name}"]
        total = sx * np.maximum(fr_, np.append(fr_[1:], fr_[-1])) + np.maximum(
            forced, np.append(forced[1:], forced[-1])
        )
        k = int(np.argmax(total))
        sups[name] = max(float(total[k]), sx * tails[f"free_{name}"] + tails[name])
        if name == "p":
            argmax_p = float(t[k]) if sups[name] == float(total[k]) else math.inf
    # (L26b) ||e_v_dot|| and ||d/dt (kp e_p + kv e_v)||: convolution plus the feedthrough of w
    derived = {}
    for name in ("a", "F"):
        total = sx * K.free[name] * (1.0 + QUAD_MARGIN) + forced_all[name] + K.feed[name] * W_all
        tail = (
            sx * K.free_tail[name] + K.conv_tail(name, W_free_env, mu) + K.conv_tail(name, W_rest_env, mu)
            + K.feed[name] * (W_free_env.c + W_rest_env.c + (W_free_env.q + W_rest_env.q) * math.exp(-mu * K.T))
        )  # fmt: skip
        # the translational transient decays far slower than mu: taken as persistent (its sup)
        derived[name] = Env(max(float(np.max(total)), tail))
    if not all(math.isfinite(v) for v in sups.values()):
        raise Inadmissible("bound", "the translational bound is not finite")
    new = _LState(sups["v"], sups["f"], ER_env, EW_env, psi_hat, df, dtau, derived["a"], derived["F"])
    return _LStep(new, out, curves, tails, sups["p"], sups["v"], sups["f"], argmax_p)


def _inflate(st: _LState, f: float) -> _LState:
    a = st.psi_hat
    return _LState(
        st.Vb * f, st.Fb * f, st.ER.scaled(f), st.EW.scaled(f), a * f, st.df.scaled(f), st.dtau.scaled(f),
        st.E1.scaled(f), st.F1.scaled(f),
    )  # fmt: skip


def _dominated(new: _LState, bar: _LState) -> bool:
    return all(x <= y * (1.0 + 1e-12) + 1e-300 for x, y in zip(new.scalars(), bar.scalars(), strict=True))


def _start(ub: UniformBounds, K: LinearKernels, mu: float) -> _LState:
    """The tube of the ideal loop's free responses (no input errors): the iteration starts below the fixed point."""
    z = Env(0.0)
    ER = fit_env(K.g_R, K.free_tail["R"], mu, K.t)
    EW = fit_env(K.g_W, K.free_tail["W"], mu, K.t)
    return _LState(0.0, 0.0, ER, EW, _psi_of(ER.s), z, z, z, z)


def solve_linear(ub: UniformBounds, ctx: LoopContext, mu: float) -> tuple[_LState, _LStep, int]:
    """A strict post-fixed point X of the map at decay rate ``mu`` and the step from it (L32).

    Iterates X_{n+1} = (1 + eps) map(X_n) upwards from :func:`_start`; at convergence
    map(X) = X / (1 + eps), checked componentwise: then the first-exit argument of (L23) applies
    and the bounds map(X) hold for all t >= 0.
    """
    K = linear_kernels(ub)
    if not 0.0 < mu < K.decay_att:
        raise Inadmissible("decay", f"mu = {mu:.4g} must lie in (0, {K.decay_att:.4g})")
    c = replace(ctx, kalman_weighted=ctx.kalman.accel_weighted(mu), nu_rate=mu)
    st = _start(ub, K, mu)
    it = 0
    steps: list[float] = []
    while it < _MAX_ITER:
        it += 1
        step = evaluate(ub, c, K, mu, st)
        new = _inflate(step.state, 1.0 + _STRICT)
        steps.append(new.Vb - st.Vb)
        if it > 20 and steps[-2] > 0.0 and steps[-1] >= 0.98 * steps[-2]:
            raise Inadmissible("small gain", "the loop gain from the tube to the input errors it implies is >= 1")
        done = all(
            abs(x - y) <= _RTOL * max(abs(x), abs(y), 1e-300) for x, y in zip(new.scalars(), st.scalars(), strict=True)
        )
        st = new
        if done:
            break
        if it == _MAX_ITER:
            raise Inadmissible(
                "fixed point", f"the bounds did not settle in {_MAX_ITER} iterations (a loop gain near 1)"
            )
    step = evaluate(ub, c, K, mu, st)
    if not _dominated(step.state, st):
        raise Inadmissible("fixed point", "the fixed point is not strict (the loop is on the edge of admissibility)")
    return st, step, it + 1


@dataclass(frozen=True, eq=False)
class LinearLoopBounds:
    """The loop's bounds by the linear comparison (L26)-(L33), beside the thesis's (``ideal``).

    ``L_p``, ``L_v``, ``L_f`` bound ||e_p||, ||e_v||, ||kp e_p + kv e_v|| for every start in the
    certified set (4.62) and every t >= 0 along a trajectory within ``motion``; ``t_m`` is where the
    position bound peaks. ``ER``, ``EW`` are the certified envelopes of ||e_R||, ||e_w|| at decay
    rate ``mu``, ``psi_hat`` the level Psi stays below (L30), ``errors`` the input errors.
    :meth:`position_bound` is the time-varying bound L_p'(V1(0), t) (L26).
    """

    ideal: UniformBounds
    loop: LoopParams
    errors: InputErrorBounds
    L_p: float
    L_v: float
    L_f: float
    t_m: float
    psi_hat: float
    mu: float
    ER: Env
    EW: Env
    motion: MotionLimits
    iterations: int
    structure: str = "linear"
    _t: Array = field(default_factory=lambda: np.zeros(1), repr=False)
    _curves: dict[str, Array] = field(default_factory=dict, repr=False)
    _tails: dict[str, float] = field(default_factory=dict, repr=False)

    @property
    def L_inf(self) -> float:
        """The ultimate bound on ||e_p||: its sup over t beyond the grid (L33)."""
        return self._tails["p"]

    def _bound(self, name: str, x: ArrayLike, t: ArrayLike) -> Array:
        xa = np.sqrt(np.maximum(np.asarray(x, dtype=float), 0.0))
        ta = np.asarray(t, dtype=float)
        grid = self._t
        dt = float(grid[1] - grid[0])
        free, forced = self._curves[f"free_{name}"], self._curves[f"forced_{name}"]
        # the larger of the two grid neighbours (L33); beyond the grid the tail bound
        i = np.clip(np.floor(ta / dt).astype(np.int64), 0, grid.size - 1)
        j = np.minimum(i + 1, grid.size - 1)
        inside = xa * np.maximum(free[i], free[j]) + np.maximum(forced[i], forced[j])
        tail = xa * self._tails[f"free_{name}"] + self._tails[name]
        return np.asarray(np.where(ta <= grid[-1], inside, np.maximum(inside, tail)), dtype=float)

    def position_bound(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """||e_p(t)|| <= sqrt(V1(0)) a_p(t) + (|h_p| * W)(t) (L26) for V1(0) = x <= V1_bar. Broadcasts.

        ``y`` (V2(0)) is accepted for the interface: the attitude part is that of the whole
        certified set (L29a), which the arming gate guarantees.
        """
        np.asarray(y, dtype=float)
        return self._bound("p", x, t)

    def velocity_bound(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """||e_v(t)|| <= sqrt(V1(0)) a_v(t) + (|h_v| * W)(t) (L26)."""
        return self._bound("v", x, t)

    def to_dict(self) -> dict[str, Any]:
        """The scalar figures, the loop, the input errors term by term and the ideal figures, JSON-ready."""
        from quadsafe_ros.parameters import to_dict as params_dict

        return {
            "L_p": self.L_p,
            "L_v": self.L_v,
            "L_f": self.L_f,
            "L_inf": self.L_inf,
            "t_m": self.t_m if math.isfinite(self.t_m) else "inf",
            "psi_hat": self.psi_hat,
            "mu": self.mu,
            "e_R": {"persistent": self.ER.c, "sup": self.ER.s},
            "e_w": {"persistent": self.EW.c, "sup": self.EW.s},
            "iterations": self.iterations,
            "structure": self.structure,
            "errors": self.errors.to_dict(),
            "loop": params_dict(self.loop),
            "motion": self.motion.to_dict(),
            "ideal": self.ideal.to_dict(),
        }


def linear_result(
    ub: UniformBounds, loop: LoopParams, motion: MotionLimits, mu: float, st: _LState, step: _LStep, it: int
) -> LinearLoopBounds:
    K = linear_kernels(ub)
    return LinearLoopBounds(
        ideal=ub,
        loop=loop,
        errors=errors_from_chain(step.chain_out, mu),
        L_p=step.L_p,
        L_v=step.L_v,
        L_f=step.L_f,
        t_m=step.t_m,
        psi_hat=step.state.psi_hat,
        mu=mu,
        ER=step.state.ER,
        EW=step.state.EW,
        motion=motion,
        iterations=it,
        _t=K.t,
        _curves=step.curves,
        _tails=step.tails,
    )
