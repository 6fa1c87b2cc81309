"""The fixed point of the loop bounds and their result (``docs/loop_bounds.md``, L5-L14, L23).

One evaluation of the map (:func:`evaluate`) takes an assumed tube (bounds on the tracking errors
and on the input errors along the flight), computes what it implies for the input errors
(:func:`~quadsafe_ros.bounds.loop_errors.chain`, L17-L22), and from those the V2 envelope (L6),
the invariant level Psi_hat (L7-L8) and the translational bound (L10-L13). :func:`solve` iterates
(1 + eps) times the map upwards from the ideal loop's tube to a strict post-fixed point (L23), whose
bounds :class:`LoopBounds` reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.bounds.loop_closed_form import Attitude, L_closed, attitude_constants, rho_level, sup_L
from quadsafe_ros.bounds.loop_envelopes import (
    Env,
    ErrorEnvelopes,
    Inadmissible,
    InputErrorBounds,
    LyapunovNorms,
    lyapunov_norms,
)
from quadsafe_ros.bounds.loop_errors import LoopContext, Tube, c_dev, chain, errors_from_chain
from quadsafe_ros.bounds.loop_measurements import MotionLimits
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.values import Array

__all__ = ["LoopBounds", "Fixed", "solve", "result"]

_MAX_ITER = 400
_RTOL = 1e-9
_STRICT = 1e-6  # the fixed point is that of (1 + _STRICT) times the map (L23)
_MU_FLOOR = 0.05  # the slowest transient decay considered, as a fraction of beta (L6)
_REACH = (1.05, 1.3, 2.0, 5.0)  # how far past Aitken's limit the candidate post-fixed points go (L23)
_TIGHTEN = 4  # map steps down from an accepted candidate, each checked to stay a post-fixed point

# ---------------------------------------------------------------------------
# One step of the fixed point (L23)
# ---------------------------------------------------------------------------


class _State(NamedTuple):
    """An assumed tube (L23): L_u, Psi_hat, the sqrt(V2) envelope, |d_f|, ||d_tau||.

    The envelope is s_inf + (sigma_sup - s_inf) e^{-mu t}: its persistent part and its sup, both
    of which it grows with (unlike its transient amplitude, which shrinks as s_inf grows).
    """

    L_u: float
    psi_hat: float
    s_inf: float
    sigma_sup: float
    mu: float
    df: Env
    dtau: Env


class Fixed(NamedTuple):
    """Input errors given outright (:func:`loop_bounds_from_errors`): no chain."""

    df: Env
    dtau: Env
    eps_w: Env
    delta2: Env
    mu: float
    dtau_eq: Env | None = None  # given outright: then eps_w only enters the invariance (L8)


class _Step(NamedTuple):
    """Everything one evaluation of the map computes from an assumed tube ``st`` (L23)."""

    att: Attitude
    s_inf: float
    k_sigma: float
    q_sigma: float
    mu: float
    mu_rule: float | None
    a0p: float
    d_c: float
    d_q: float
    K: float
    Bp: float
    C: float
    t_m: float
    L_u: float
    T1: float
    psi_hat: float
    dtau_eq: Env
    eps_w: Env
    delta2: Env
    df_next: Env
    dtau_next: Env
    chain_out: dict[str, Any] | None


def evaluate(ub: UniformBounds, norms: LyapunovNorms, src: LoopContext | Fixed, st: _State, structure: str) -> _Step:
    att = attitude_constants(ub, norms, st.psi_hat)
    if structure == "V1":
        # (L10') sqrt(V1) alone: the decay rate of V1 is not capped by 2 beta
        att = att._replace(alpha_0=norms.lambda_W1)
    beta = att.beta
    b_tau = norms.b_tau
    sigma = Env(st.s_inf, st.sigma_sup)
    ER = sigma * norms.n_R
    # (L17)-(L22) what the assumed tube implies for the input errors and the mismatch terms
    chain_out = None
    if isinstance(src, Fixed):
        eps_w, delta2, df_next, dtau_next = src.eps_w, src.delta2, src.df, src.dtau
    else:
        tube = Tube(
            Vb=ub.norm_v * st.L_u,
            Fb=ub.norm_f * st.L_u,
            sigma=sigma,
            ER=ER,
            EW=sigma * norms.n_w,
            ER_cap=min(ER.s, math.sqrt(st.psi_hat * (2.0 - st.psi_hat))),
            C_dev=c_dev(st.psi_hat),
            df=st.df,
            dtau=st.dtau,
            nu=ub.beta,
            mu=st.mu,
        )
        chain_out = chain(src, tube)
        eps_w, delta2 = chain_out["eps_w"], chain_out["delta2"]
        df_next, dtau_next = chain_out["df"], chain_out["dtau"]
    # The input errors the assumed tube implies bound them as well as the assumed ones (both hold
    # under the assumption): the rest of the step uses the implied ones, which keeps the map from
    # alternating between tube and errors (L23).
    df, dtau = df_next, dtau_next
    # (L4) the equivalent torque error
    if isinstance(src, Fixed) and src.dtau_eq is not None:
        dtau_eq = src.dtau_eq
    else:
        dtau_eq = dtau + delta2 * norms.lam_max + eps_w * (norms.b_omega / b_tau)
    # (L6) sqrt(V2) <= s_inf + q_sigma e^{-mu t}
    s_inf = b_tau * dtau_eq.c / (2.0 * beta)
    A = math.sqrt(ub.V2_bar) - s_inf
    q_tau = 0.5 * b_tau * dtau_eq.q
    if q_tau <= 0.0:
        mu_rule = beta
        mu = min(beta, st.mu)
        k = 0.0
    else:
        # the slowest decay that keeps the forced part of sigma under the initial transient A
        mu_rule = beta - q_tau / A if A > 0.0 and q_tau / A <= (1.0 - _MU_FLOOR) * beta else _MU_FLOOR * beta
        mu_rule = min(mu_rule, beta * (1.0 - 1e-12))  # strictly below beta, also in floating point
        mu = min(st.mu, mu_rule)
        k = q_tau / (beta - mu)
    q_sigma = max(A, k, 0.0)
    # (L11) the small-gain condition
    a0p = att.alpha_0 - att.alpha_1 * s_inf
    if not a0p > 0.0:
        raise Inadmissible(
            "small gain",
            f"the persistent attitude error s_inf = {s_inf:.4g} (sqrt(V2) units) makes alpha_1 s_inf = "
            f"{att.alpha_1 * s_inf:.4g} >= alpha_0 = {att.alpha_0:.4g}",
        )
    # (L10)-(L13) the translational bound
    a_f = norms.n_c
    w = 1.0 if structure == "V" else 0.0  # the weight of V2 in the function bounded (L10, L10')
    d_c = math.hypot(a_f * df.c, w * b_tau * dtau_eq.c)
    d_q = math.hypot(a_f * df.q, w * b_tau * dtau_eq.q)
    K = att.alpha_1 * q_sigma / (2.0 * mu)
    Bp = 0.5 * (att.alpha_2 * q_sigma + d_q)
    C = (att.alpha_2 * s_inf + d_c) / a0p
    S = math.sqrt(ub.V1_bar + w * ub.V2_bar)
    if structure == "V" and k == 0.0 and d_c == 0.0 and d_q == 0.0 and s_inf == 0.0 and att.beta == ub.beta == mu:
        t_m, L_u = ub.t_m, ub.L_u  # the thesis's own figures (L15): the same formula, bit for bit
    else:
        t_m, L_u = sup_L(S, K, Bp, C, a0p, mu)
    if not math.isfinite(L_u):
        raise Inadmissible("bound", f"L_u' is not finite ({L_u})")
    # (L7)-(L8) invariance of Psi <= Psi_hat: the level set of Psi_bar (<= Psi_hat), which keeps
    # the map monotone in the assumed Psi_hat
    rho = rho_level(ub, norms.lam_min, ub.initial_set.psi_bar)
    if not s_inf * s_inf < rho:
        raise Inadmissible(
            "invariance",
            f"the persistent attitude error s_inf^2 = {s_inf**2:.4g} reaches the level rho = {rho:.4g} of "
            f"V2 that keeps Psi below Psi_bar = {ub.initial_set.psi_bar:.4g}",
        )
    gap = math.sqrt(rho) - s_inf
    T1 = 0.0 if q_sigma <= gap else math.log(q_sigma / gap) / mu
    ER_new = Env(s_inf, s_inf + q_sigma) * norms.n_R
    raw = dtau + delta2 * norms.lam_max
    inj = raw * raw / (4.0 * ub.gains.kw) + ER_new * eps_w * ub.gains.kR
    dE = inj.c * T1 + (inj.q * -math.expm1(-mu * T1) / mu if T1 > 0.0 else 0.0)
    psi_new = ub.initial_set.psi_bar + dE / ub.gains.kR
    if not psi_new < 1.0:
        raise Inadmissible("invariance", f"the attitude error can reach Psi = {psi_new:.4g} >= 1 (90 degrees)")
    return _Step(
        att, s_inf, k, q_sigma, mu, mu_rule if q_tau > 0.0 else None, a0p, d_c, d_q, K, Bp, C, t_m, L_u, T1,
        psi_new, dtau_eq, eps_w, delta2, df_next, dtau_next, chain_out,
    )  # fmt: skip


def _next_state(step: _Step, st: _State, psi_bar: float, eps: float = 0.0) -> _State:
    """The tube ``step`` implies, inflated by (1 + eps) (and its decay rate by (1 - eps)): (L23)."""
    f = 1.0 + eps
    mu = step.mu if step.mu_rule is None else min(st.mu, step.mu_rule * (1.0 - eps))
    return _State(
        step.L_u * f, psi_bar + (step.psi_hat - psi_bar) * f, step.s_inf * f, (step.s_inf + step.q_sigma) * f, mu,
        step.df_next.scaled(f), step.dtau_next.scaled(f),
    )  # fmt: skip


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= _RTOL * max(abs(a), abs(b), 1e-300)


def _scalars(st: _State, psi_bar: float) -> tuple[float, ...]:
    return (st.L_u, st.psi_hat - psi_bar, st.s_inf, st.sigma_sup, st.df.c, st.df.s, st.dtau.c, st.dtau.s)


def _converged(a: _State, b: _State, psi_bar: float) -> bool:
    return _close(a.mu, b.mu) and all(
        _close(x, y) for x, y in zip(_scalars(a, psi_bar), _scalars(b, psi_bar), strict=True)
    )


def _dominated(new: _State, bar: _State, psi_bar: float) -> bool:
    """new <= bar (and new.mu >= bar.mu): the assumed tube ``bar`` implies a smaller one (L23)."""
    tol = 1e-12
    return new.mu >= bar.mu * (1.0 - tol) and all(
        x <= y * (1.0 + tol) + 1e-300 for x, y in zip(_scalars(new, psi_bar), _scalars(bar, psi_bar), strict=True)
    )


def _as_vector(st: _State, psi_bar: float) -> list[float]:
    """The components of a tube, each oriented so that larger is more conservative (mu enters negated)."""
    return [*_scalars(st, psi_bar), -st.mu]


def _from_vector(v: list[float], psi_bar: float) -> _State:
    L_u, dpsi, s_inf, sigma_sup, dfc, dfs, dtc, dts, neg_mu = v
    return _State(L_u, psi_bar + dpsi, s_inf, sigma_sup, -neg_mu, Env(dfc, dfs), Env(dtc, dts))


def _extrapolations(history: list[list[float]]) -> list[list[float]]:
    """Candidate post-fixed points beyond the last iterate along its increment (L23).

    Near the least fixed point a monotone iteration approaches it along the Perron direction of
    the map's derivative, with ratio r: x* ~ x_n + d r / (1 - r) for the last increment d. The
    candidates go that far and beyond (factors _REACH); a component that shrinks is left
    where it is. They are only used once the map is checked to send them into themselves.
    """
    x0, x1, x2 = history[-3:]
    r = 0.0
    for a, b, c in zip(x0, x1, x2, strict=True):
        d1, d2 = b - a, c - b
        if d1 > 1e-300 and d2 > 0.0:
            r = max(r, d2 / d1)
    if not 0.0 < r < 0.999:
        return []
    d = [max(c - b, 0.0) for b, c in zip(x1, x2, strict=True)]
    reach = r / (1.0 - r)
    return [[c + k * reach * di for c, di in zip(x2, d, strict=True)] for k in _REACH]


def solve(ub: UniformBounds, src: LoopContext | Fixed, structure: str) -> tuple[_State, _Step, int]:
    """A strict post-fixed point of the map (L23) and the bounds it certifies.

    The iteration is that of (1 + eps) times the map, from the ideal loop's tube upwards
    (monotone); its limit X_eps satisfies map(X_eps) = X_eps / (1 + eps) < X_eps, which the
    first-exit argument of (L23) needs. Every fourth iterate, points beyond it along its last
    increment are tried (:func:`_extrapolations`): one is accepted as soon as (1 + eps) times the
    map sends it into itself, which makes it such a post-fixed point too (slightly above X_eps).
    The bounds reported are those the accepted tube implies, map(X); the count returned is the
    number of evaluations of the map.
    """
    norms = lyapunov_norms(ub)
    pb = ub.initial_set.psi_bar
    if isinstance(src, Fixed):
        st = _State(ub.L_u, pb, 0.0, math.sqrt(ub.V2_bar), min(ub.beta, src.mu), src.df, src.dtau)
    else:
        zero = Env(0.0)
        st = _State(ub.L_u, pb, 0.0, math.sqrt(ub.V2_bar), ub.beta, zero, zero)
    iterations = evaluations = 0
    history = [_as_vector(st, pb)]
    while True:
        iterations += 1
        new = _next_state(evaluate(ub, norms, src, st, structure), st, pb, _STRICT)
        done = _converged(st, new, pb)
        st = new
        if done:
            break
        history.append(_as_vector(st, pb))
        if len(history) >= 3 and iterations % 4 == 0:
            for guess in _extrapolations(history):
                bar = _from_vector(guess, pb)
                if not bar.mu >= _MU_FLOOR * ub.beta or not bar.psi_hat < 1.0:
                    break  # extrapolated past what the formulas take: keep iterating from below
                try:
                    # one map step from the guess: it pulls the guess onto the map's slow direction
                    evaluations += 2
                    bar = _next_state(evaluate(ub, norms, src, bar, structure), bar, pb, _STRICT)
                    step = evaluate(ub, norms, src, bar, structure)
                except Inadmissible:
                    break  # past the edge: keep iterating from below
                image = _next_state(step, bar, pb, _STRICT)
                if _dominated(image, bar, pb):
                    # from a post-fixed point the map steps down, staying one: take a few such steps
                    for _ in range(_TIGHTEN):
                        try:
                            evaluations += 1
                            down = evaluate(ub, norms, src, image, structure)
                        except Inadmissible:
                            break
                        image_down = _next_state(down, image, pb, _STRICT)
                        if not _dominated(image_down, image, pb):
                            break
                        bar, step, image = image, down, image_down
                    return bar, step, iterations + evaluations
        if iterations >= _MAX_ITER:
            raise Inadmissible("fixed point", f"the bounds did not settle in {_MAX_ITER} iterations (a gain near 1)")
    step = evaluate(ub, norms, src, st, structure)
    if not _dominated(_next_state(step, st, pb), st, pb):
        raise Inadmissible("fixed point", "the fixed point is not strict (the loop is on the edge of admissibility)")
    return st, step, iterations + evaluations


# ---------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LoopBounds:
    """The certified bounds of the loop as flown (L12)-(L14), beside the thesis's (``ideal``).

    ``L_p``, ``L_v``, ``L_f`` bound ||e_p||, ||e_v||, ||kp e_p + kv e_v|| for every initial state
    of the certified set (4.62) and every t >= 0 along a trajectory within ``motion``; ``t_m`` is
    where L'(V1_bar, V2_bar, .) peaks (inf when its sup is the limit L_inf). ``errors`` are the
    input-error bounds at the certified fixed point. The remaining fields are the constants of
    the closed form (L12): the attitude constants at ``psi_hat`` (L9), the rate ``mu`` and
    persistent part ``s_inf`` of sigma (L6), the decay rate ``alpha_0_eff`` (L11).
    """

    ideal: UniformBounds
    loop: LoopParams
    errors: InputErrorBounds
    L_p: float
    L_v: float
    L_f: float
    t_m: float
    L_u: float
    L_inf: float
    psi_hat: float
    beta: float
    alpha_0: float
    alpha_1: float
    alpha_2: float
    alpha_0_eff: float
    mu: float
    s_inf: float
    k_sigma: float
    d_persistent: float
    d_transient: float
    T1: float
    motion: MotionLimits
    iterations: int
    structure: str = "V"

    @property
    def _is_ideal(self) -> bool:
        return (
            self.structure == "V"
            and self.s_inf == 0.0
            and self.d_persistent == 0.0
            and self.d_transient == 0.0
            and self.k_sigma == 0.0
            and self.psi_hat == self.ideal.initial_set.psi_bar
            and self.mu == self.ideal.beta
        )

    def _q_sigma(self, y: ArrayLike) -> Array:
        sy = np.sqrt(np.maximum(np.asarray(y, dtype=float), 0.0))
        return np.maximum(np.maximum(sy - self.s_inf, self.k_sigma), 0.0)

    def sigma(self, y: ArrayLike, t: ArrayLike) -> Array:
        """sqrt(V2(t)) <= s_inf + q_sigma(y) e^{-mu t} (L6), for V2(0) <= y <= V2_bar."""
        return np.asarray(self.s_inf + self._q_sigma(y) * np.exp(-self.mu * np.asarray(t, dtype=float)), dtype=float)

    def L(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """L'(x, y, t) >= sqrt(V(t)) for V1(0) <= x <= V1_bar, V2(0) <= y <= V2_bar (L12). Broadcasts.

        At zero input errors it is the thesis's L of (4.49)-(4.51) (L15).
        """
        if self._is_ideal:
            return self.ideal.L(x, y, t)
        q = self._q_sigma(y)
        w = 1.0 if self.structure == "V" else 0.0
        S = np.sqrt(np.maximum(np.asarray(x, dtype=float) + w * np.asarray(y, dtype=float), 0.0))
        K = self.alpha_1 * q / (2.0 * self.mu)
        Bp = 0.5 * (self.alpha_2 * q + self.d_transient)
        C = (self.alpha_2 * self.s_inf + self.d_persistent) / self.alpha_0_eff
        return L_closed(S, K, Bp, C, self.alpha_0_eff, self.mu, t)

    def position_bound(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """||e_p(t)|| <= ||[I 0] M'_1^-1/2|| L'(x, y, t) (L14, the time-varying form of 4.58)."""
        return self.ideal.norm_p * self.L(x, y, t)

    def velocity_bound(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """||e_v(t)|| <= ||[0 I] M'_1^-1/2|| L'(x, y, t) (L14)."""
        return self.ideal.norm_v * self.L(x, y, t)

    def to_dict(self) -> dict[str, Any]:
        """The scalar figures, the loop, the input errors term by term and the ideal figures, JSON-ready."""
        from quadsafe_ros.parameters import to_dict as params_dict

        def num(v: float) -> float | str:
            return v if math.isfinite(v) else ("inf" if v > 0 else "-inf")

        return {
            "L_p": self.L_p,
            "L_v": self.L_v,
            "L_f": self.L_f,
            "L_u": self.L_u,
            "L_inf": self.L_inf,
            "t_m": num(self.t_m),
            "psi_hat": self.psi_hat,
            "beta": self.beta,
            "alpha_0": self.alpha_0,
            "alpha_1": self.alpha_1,
            "alpha_2": self.alpha_2,
            "alpha_0_eff": self.alpha_0_eff,
            "mu": self.mu,
            "s_inf": self.s_inf,
            "T1": self.T1,
            "iterations": self.iterations,
            "structure": self.structure,
            "errors": self.errors.to_dict(),
            "loop": params_dict(self.loop),
            "motion": self.motion.to_dict(),
            "ideal": self.ideal.to_dict(),
        }


def result(
    ub: UniformBounds, loop: LoopParams, motion: MotionLimits, st: _State, step: _Step, it: int, structure: str
) -> LoopBounds:
    if step.chain_out is not None:
        errors = errors_from_chain(step.chain_out, st.mu)
    else:
        env = ErrorEnvelopes(st.df, st.dtau, step.eps_w, step.delta2, step.dtau_eq, st.mu)
        errors = InputErrorBounds(
            delta_f=st.df.s,
            delta_tau=step.dtau_eq.s,
            terms={},
            delta_f_persistent=st.df.c,
            delta_tau_persistent=step.dtau_eq.c,
            decay_rate=st.mu,
            envelopes=env,
        )
    L_u = step.L_u
    return LoopBounds(
        ideal=ub,
        loop=loop,
        errors=errors,
        L_p=ub.norm_p * L_u,
        L_v=ub.norm_v * L_u,
        L_f=ub.norm_f * L_u,
        t_m=step.t_m,
        L_u=L_u,
        L_inf=math.exp(step.K) * step.C,
        psi_hat=st.psi_hat,
        beta=step.att.beta,
        alpha_0=step.att.alpha_0,
        alpha_1=step.att.alpha_1,
        alpha_2=step.att.alpha_2,
        alpha_0_eff=step.a0p,
        mu=step.mu,
        s_inf=step.s_inf,
        k_sigma=step.k_sigma,
        d_persistent=step.d_c,
        d_transient=step.d_q,
        T1=step.T1,
        motion=motion,
        iterations=it,
        structure=structure,
    )
