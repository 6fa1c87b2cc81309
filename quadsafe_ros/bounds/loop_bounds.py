"""Uniform bounds for the loop as flown: Theorem 4.3.1 with bounded input errors (``docs/loop_bounds.md``).

The thesis's bounds (:mod:`quadsafe_ros.bounds.uniform_bounds`) hold for the ideal loop. The
sampled, delayed, noisy loop applies the command (2.23) of a measured, stale state; the
difference from (2.23) at the true state is a bounded input error d_f on the thrust and d_tau
on the torque (:mod:`quadsafe_ros.bounds.loop_errors`, L2). With them, the proof structure of
Theorem 4.3.1 gives:

- (L5)-(L6) d sqrt(V2)/dt <= -beta sqrt(V2) + b_tau delta_tau / 2, so sqrt(V2(t)) <=
  sigma(t) = s_inf + q_sigma e^{-mu t}, s_inf = b_tau delta_tau_inf / (2 beta);
- (L7)-(L9) the invariance Psi(t) <= Psi_hat that (4.46) needs: the energy argument of the
  initial set (4.35)-(4.36) until sigma enters the level set {V2 < rho(Psi_hat)}, the level set
  after, with Psi_hat = Psi_bar + (energy injected) / kR and s_inf < sqrt(rho) (admissibility);
- (L10)-(L11) dV/dt <= -alpha_0 V + alpha_1 sigma V + alpha_2 sigma sqrt(V) + d(t) sqrt(V):
  the persistent part of sigma lowers the decay rate to alpha_0' = alpha_0 - alpha_1 s_inf,
  which must stay > 0 (the small-gain condition);
- (L12)-(L14) the closed form L'(x, y, t) >= sqrt(V(t)), its sup L_u' at t_m', and
  L_p' = ||[I 0] M'_1^-1/2|| L_u', L_v', L_f' as (4.58)-(4.60);
- (L23) the input errors depend on the tube the bounds certify: the least fixed point,
  found by monotone iteration and checked to be strict.

At zero input errors every formula is the thesis's (L15): :attr:`LoopBounds.L` is then
:func:`~quadsafe_ros.bounds.reference.bound_L` and L_p' = L_p.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from quadsafe_ros.bounds.loop_envelopes import Env, Inadmissible, InputErrorBounds, lyapunov_norms
from quadsafe_ros.bounds.loop_errors import loop_context
from quadsafe_ros.bounds.loop_fixed_point import Fixed, LoopBounds, result, solve
from quadsafe_ros.bounds.loop_lifted_bounds import LiftedLoopBounds, lifted_loop_bounds
from quadsafe_ros.bounds.loop_linear import linear_kernels
from quadsafe_ros.bounds.loop_linear_fixed import MU_FRACTIONS, LinearLoopBounds, linear_result, solve_linear
from quadsafe_ros.bounds.loop_measurements import MotionLimits
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.parameters import LoopParams

__all__ = [
    "LoopBounds",
    "LinearLoopBounds",
    "LiftedLoopBounds",
    "LoopNotAdmissible",
    "loop_bounds",
    "loop_bounds_from_errors",
    "largest_admissible",
    "ADMISSIBLE_QUANTITIES",
    "STRUCTURES",
]

STRUCTURES = ("V", "V1", "linear", "lifted")
"""The comparison behind the bounds: sqrt(V) = sqrt(V1 + V2) as in the thesis (reduces to it exactly), sqrt(V1)
alone (L10'), the linear comparison of the error dynamics (L25-L33, section 10), or the lifted sampled loop
(L34-L42, section 11: hold, latency, estimator and firmware inside the linear dynamics; proven for a hover,
whose remainder L38 is closed (L58-L66), and a bound for the linearised loop only along a moving reference)."""
RATE_QUANTITIES = ("control_rate", "pose_rate", "firmware_rate")
ADMISSIBLE_QUANTITIES = ("latency", "position_noise", "attitude_noise", "gyro_noise", *RATE_QUANTITIES)
_UNITS = {
    "latency": "s",
    "position_noise": "m",
    "attitude_noise": "rad",
    "gyro_noise": "rad/s",
    "control_rate": "Hz",
    "pose_rate": "Hz",
    "firmware_rate": "Hz",
}


class LoopNotAdmissible(ParameterError):  # noqa: N818 (name fixed by the API contract)
    """The loop bounds cannot cover this loop with these gains; the message names the limiting quantity.

    ``quantity`` is the LoopParams field that limits (or the condition that fails), ``largest``
    the largest admissible value of it with everything else as declared (the smallest, for a
    rate; None when no single quantity restores admissibility), ``reason`` the failing condition.
    """

    def __init__(self, field: str, problem: str, *, largest: float | None = None, reason: str = "") -> None:
        super().__init__(field, problem)
        self.quantity = field.removeprefix("loop.")
        self.largest = largest
        self.reason = reason


# ---------------------------------------------------------------------------
# Public entry points
# ---------------------------------------------------------------------------


def _check_inputs(bounds: Any, loop: Any, motion: Any, structure: str) -> None:
    if structure not in STRUCTURES:
        raise ParameterError("structure", f"must be one of {', '.join(STRUCTURES)}, got {structure!r}")
    if not isinstance(bounds, UniformBounds):
        raise ParameterError("bounds", f"must be UniformBounds, got {type(bounds).__name__}")
    if not isinstance(loop, LoopParams):
        raise ParameterError("loop", f"must be LoopParams, got {type(loop).__name__}")
    if not isinstance(motion, MotionLimits):
        raise ParameterError("motion", f"must be MotionLimits, got {type(motion).__name__}")


def _try(
    bounds: UniformBounds, loop: LoopParams, motion: MotionLimits, estimator: VelocityEstimatorParams, structure: str
) -> LoopBounds | LinearLoopBounds | LiftedLoopBounds:
    if structure == "lifted":
        return lifted_loop_bounds(bounds, loop, motion, estimator)
    ctx = loop_context(bounds, loop, motion, estimator)
    if structure == "linear":
        return _try_linear(bounds, loop, motion, ctx)
    st, step, it = solve(bounds, ctx, structure)
    return result(bounds, loop, motion, st, step, it, structure)


def _try_linear(bounds: UniformBounds, loop: LoopParams, motion: MotionLimits, ctx: Any) -> LinearLoopBounds:
    """The linear comparison (L32) at each decay rate of MU_FRACTIONS: the least L_p' (each is proven)."""
    decay = linear_kernels(bounds).decay_att
    best: LinearLoopBounds | None = None
    failure: Inadmissible | None = None
    for fr in MU_FRACTIONS:
        try:
            st, step, it = solve_linear(bounds, ctx, fr * decay)
        except Inadmissible as exc:
            failure = failure or exc
            continue
        out = linear_result(bounds, loop, motion, fr * decay, st, step, it)
        if best is None or out.L_p < best.L_p:
            best = out
    if best is None:
        assert failure is not None
        raise failure
    return best


def loop_bounds(
    bounds: UniformBounds,
    loop: LoopParams,
    *,
    motion: MotionLimits,
    estimator: VelocityEstimatorParams | None = None,
    structure: str = "V",
    explain: bool = True,
) -> LoopBounds | LinearLoopBounds | LiftedLoopBounds:
    """The loop's bounds L_p', L_v', L_f', L'(t) for the gains of ``bounds`` (the fixed point L23).

    ``motion`` bounds the trajectory's derivatives (:class:`MotionLimits`: from the trajectory,
    or declared and then imposed on it); ``estimator`` is the velocity estimator's tuning
    (default: the controller's). Raises :class:`LoopNotAdmissible` when the loop cannot be
    covered; with ``explain`` (default) its message names the loop quantity that limits and the
    largest value of it that would work (a bisection, L24: a few hundred evaluations), without
    it the message names the failing condition only (cheap, for optimisers).
    """
    _check_inputs(bounds, loop, motion, structure)
    est = estimator or VelocityEstimatorParams()
    try:
        return _try(bounds, loop, motion, est, structure)
    except Inadmissible as exc:
        if not explain:
            raise LoopNotAdmissible(f"loop ({exc.quantity})", str(exc), reason=str(exc)) from None
        raise _explain(bounds, loop, motion, est, structure, exc) from None


def loop_bounds_from_errors(
    bounds: UniformBounds,
    errors: InputErrorBounds,
    loop: LoopParams | None = None,
    *,
    motion: MotionLimits | None = None,
    structure: str = "V",
) -> LoopBounds:
    """The bounds (L5)-(L14) for given input-error bounds (no fixed point over the tube).

    With ``errors`` all zero this is exactly the thesis's Theorem 4.3.1 (L15). Errors built
    without envelopes are taken as constant (persistent = sup) unless ``delta_*_persistent``
    and ``decay_rate`` say otherwise; the raw torque error is then bounded by delta_tau and
    the rate mismatch by delta_tau b_tau / b_omega (their share of L4).
    """
    if not isinstance(errors, InputErrorBounds):
        raise ParameterError("errors", f"must be InputErrorBounds, got {type(errors).__name__}")
    lp = loop or LoopParams.ideal()
    mo = motion or MotionLimits.hover()
    _check_inputs(bounds, lp, mo, structure)
    if structure in ("linear", "lifted"):
        raise ParameterError(
            "structure", f"the {structure} structure derives its own input bounds (loop_bounds); use V or V1"
        )
    norms = lyapunov_norms(bounds)
    if errors.envelopes is not None:
        e = errors.envelopes
        fixed = Fixed(df=e.df, dtau=e.dtau, eps_w=e.eps_w, delta2=e.delta2, mu=e.mu)
    else:
        # without envelopes: constant errors, all of delta_tau counted both as torque and as rate mismatch
        pf = errors.delta_f if errors.delta_f_persistent is None else errors.delta_f_persistent
        pt = errors.delta_tau if errors.delta_tau_persistent is None else errors.delta_tau_persistent
        if errors.decay_rate is None:
            pf, pt = errors.delta_f, errors.delta_tau
        tau = Env(pt, errors.delta_tau)
        mu = bounds.beta if errors.decay_rate is None else min(errors.decay_rate, bounds.beta)
        fixed = Fixed(
            df=Env(pf, errors.delta_f),
            dtau=tau,
            eps_w=tau.scaled(norms.b_tau / norms.b_omega),
            delta2=Env(0.0),
            mu=mu,
            dtau_eq=tau,
        )
    try:
        st, step, it = solve(bounds, fixed, structure)
    except Inadmissible as exc:
        raise LoopNotAdmissible(f"errors ({exc.quantity})", str(exc), reason=str(exc)) from None
    out = result(bounds, lp, mo, st, step, it, structure)
    return replace(out, errors=errors)  # type: ignore[no-any-return]


def _admissible(
    bounds: UniformBounds, loop: LoopParams, motion: MotionLimits, est: VelocityEstimatorParams, structure: str
) -> bool:
    try:
        _try(bounds, loop, motion, est, structure)
    except Inadmissible:
        return False
    return True


def _with(loop: LoopParams, quantity: str, value: float) -> LoopParams | None:
    """``loop`` with one quantity changed (a rate raised with it where LoopParams requires); None if invalid."""
    changes: dict[str, Any] = {quantity: value}
    if quantity == "control_rate" and loop.mode == "onboard" and value > loop.firmware_rate:
        changes["firmware_rate"] = value
    if quantity == "control_rate" and loop.mode == "offboard" and loop.pose_rate > value:
        changes["pose_rate"] = value
    try:
        return replace(loop, **changes)
    except ParameterError:
        return None


def largest_admissible(
    bounds: UniformBounds,
    loop: LoopParams,
    quantity: str,
    *,
    motion: MotionLimits,
    estimator: VelocityEstimatorParams | None = None,
    structure: str = "V",
    rtol: float = 1e-3,
) -> float:
    """The largest value of one loop quantity the bounds admit, the others as in ``loop`` (L24).

    ``quantity`` is one of :data:`ADMISSIBLE_QUANTITIES`. For a rate (control_rate, pose_rate,
    firmware_rate) it is the *smallest* admissible rate. Found by bisection to relative
    tolerance ``rtol`` (admissibility is monotone in each quantity, L23). Returns inf when
    every value up to 1e6 times the current one (or 10 s / 1 m / 1 rad / 100 rad/s) is admissible,
    and -inf (inf for a rate) when no value is.
    """
    _check_inputs(bounds, loop, motion, structure)
    if quantity not in ADMISSIBLE_QUANTITIES:
        raise ParameterError("quantity", f"must be one of {', '.join(ADMISSIBLE_QUANTITIES)}, got {quantity!r}")
    est = estimator or VelocityEstimatorParams()

    def ok(v: float) -> bool:
        lp = _with(loop, quantity, v)
        return lp is not None and _admissible(bounds, lp, motion, est, structure)

    current = float(getattr(loop, quantity))
    if quantity in RATE_QUANTITIES:
        return _bisect_rate(ok, current, rtol)
    caps = {"latency": 10.0, "position_noise": 1.0, "attitude_noise": 1.0, "gyro_noise": 100.0}
    return _bisect_upper(ok, current, caps[quantity], rtol)


def _bisect_upper(ok: Any, current: float, cap: float, rtol: float) -> float:
    """sup {v >= 0: ok(v)} for ok monotone decreasing in v."""
    if ok(current):
        lo = current
        hi = max(current, cap * 1e-6) * 2.0
        while ok(hi):
            lo = hi
            if hi >= cap:
                return math.inf
            hi = min(hi * 4.0, cap)
    else:
        if not ok(0.0):
            return -math.inf
        lo, hi = 0.0, current
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo


def _bisect_rate(ok: Any, current: float, rtol: float) -> float:
    """inf {r > 0: ok(r)} for ok monotone increasing in the rate r."""
    if ok(current):
        hi = current
        lo = current / 2.0
        while ok(lo):
            hi = lo
            if lo < 1e-3:
                return 0.0
            lo /= 4.0
    else:
        lo, hi = current, current * 2.0
        while not ok(hi):
            lo = hi
            if hi > current * 1e6:
                return math.inf
            hi *= 4.0
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _explain(
    bounds: UniformBounds,
    loop: LoopParams,
    motion: MotionLimits,
    est: VelocityEstimatorParams,
    structure: str,
    exc: Inadmissible,
) -> LoopNotAdmissible:
    """Find the loop quantity whose change alone restores admissibility with the least relative change (L24)."""
    candidates = ["latency", "position_noise", "attitude_noise", "control_rate", "pose_rate"]
    if loop.mode == "onboard":
        candidates.append("firmware_rate")
    if loop.mode == "onboard" or loop.rate_source == "gyro":
        candidates.append("gyro_noise")
    best: tuple[float, str, float] | None = None
    for q in candidates:
        cur = float(getattr(loop, q))
        try:
            rtol = 2e-2 if structure == "linear" else 1e-3  # the linear comparison costs ~1 s an evaluation
            lim = largest_admissible(bounds, loop, q, motion=motion, estimator=est, structure=structure, rtol=rtol)
        except ParameterError:
            continue
        if q in RATE_QUANTITIES:
            if not math.isfinite(lim):
                continue
            ratio = lim / cur
        else:
            if lim == -math.inf or cur <= 0.0:
                continue
            ratio = cur / max(lim, 1e-300)
        if best is None or ratio < best[0]:
            best = (ratio, q, lim)
    g = bounds.gains
    gains = f"kp={g.kp:.4g} kv={g.kv:.4g} kR={g.kR:.4g} kw={g.kw:.4g}"
    if best is None:
        return LoopNotAdmissible(
            f"loop ({exc.quantity})",
            f"no single loop quantity makes the loop admissible for these gains ({gains}): {exc}",
            reason=str(exc),
        )
    _, q, lim = best
    unit = _UNITS[q]
    cur = float(getattr(loop, q))
    if q in RATE_QUANTITIES:
        problem = f"{cur:.4g} {unit} is below the smallest admissible {lim:.4g} {unit} for these gains ({gains}); {exc}"
    else:
        problem = f"{cur:.4g} {unit} exceeds the largest admissible {lim:.4g} {unit} for these gains ({gains}); {exc}"
    return LoopNotAdmissible(f"loop.{q}", problem, largest=lim, reason=str(exc))
