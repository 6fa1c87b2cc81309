"""Tuning for the loop as flown (issue 11, beyond the thesis): (4.63) subject to a delay margin.

    min  w1 L_p + w2 L_v + w3 L_f   over the gain box, gamma1, gamma2 in (0, 1)
    s.t. delay_margin(kp, kv, kR, kw; loop) >= margin_factor x loop.latency

The delay margin is the lifted linearisation's (:mod:`quadsafe_ros.bounds.delay_margin`):
the largest pose-to-command latency for which the sampled loop (zero-order hold at the
control rate, the rate source and the estimator of ``loop``) is stable. With the default
factor 1.5 the gains keep a third of the declared latency in reserve.

**The objective is pluggable** (:data:`~quadsafe_ros.bounds.autotune.GainsObjective`):
``"ideal"`` is Theorem 4.3.1's closed form (batched); ``"loop"`` is the loop's bounds
L_p', L_v', L_f' of :func:`quadsafe_ros.bounds.loop_bounds.loop_bounds` (one candidate at a
time, a candidate it refuses with ``LoopNotAdmissible`` counts as infeasible); ``"auto"``
(the default) takes ``"loop"`` when that module is installed and ``"ideal"`` until then.

**The search.** (1) The thesis's problem over the box with the scenario's optimiser
(:func:`~quadsafe_ros.bounds.autotune.search`, batched closed form): where its solution has
the margin already (gyro rates, the onboard loop) the constraint costs nothing and, with the
ideal objective, that is the answer. (2) Otherwise, and always with the loop's objective,
SLSQP (:func:`scipy.optimize.minimize`) on the objective with the constraint
1 - rho(required) >= 1e-4 (rho: the lifted loop's spectral radius at the required latency,
its gradient by forward differences on the four gains) from that solution and from the best
few feasible points of a random batch (screened best objective first). Every candidate
answer is verified by the margin scan itself (a radius below 1 at the required latency
alone does not exclude an unstable window below it); the best verified one wins, and the
starts stop once one reaches the unconstrained optimum's value (the margin was free) or two
agree on the minimum (the multistart's evidence, as in :func:`~quadsafe_ros.bounds.autotune.multistart`).
With the loop's objective a final point the loop's bounds refuse raises their own error. (3) When
no point of the batch is feasible, the largest margin in the box is sought (the batch's
margins, then Nelder-Mead from the best): if even that is short,
:class:`NoAdmissibleGainsError` names ``loop.latency`` and the largest latency that would work.
"""

from __future__ import annotations

import importlib.util
import math
import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize

from quadsafe_ros.bounds.autotune import (
    PENALTY,
    GainBox,
    TuneResult,
    TuningObjective,
    check_method,
    search,
)
from quadsafe_ros.bounds.delay_margin import delay_margin, spectral_radius
from quadsafe_ros.bounds.hover_loop import describe_loop
from quadsafe_ros.bounds.uniform_bounds import UniformBounds, uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams, TuningParams
from quadsafe_ros.values import Array, finite_number

__all__ = [
    "DEFAULT_MARGIN_FACTOR",
    "OBJECTIVES",
    "LoopObjective",
    "MarginConstraint",
    "NoAdmissibleGainsError",
    "loop_bounds_available",
    "resolve_objective",
    "tune_for_loop",
]

DEFAULT_MARGIN_FACTOR = 1.5
"""Issue 11: the delay margin of the tuned gains is at least 1.5 x the declared latency."""

OBJECTIVES = ("auto", "ideal", "loop")

RHO_MARGIN = 1e-4
"""The constraint asks rho <= 1 - RHO_MARGIN at the required latency: strictly inside, so the verified margin is met."""

AGREE_TOL = 1e-5
"""Log objective: two local searches ending within this of each other found the same minimum."""

FREE_TOL = 1e-6
"""Log objective: a constrained answer within this of the unconstrained optimum is the optimum (the margin was free)."""

LOOP_BOUNDS_MODULE = "quadsafe_ros.bounds.loop_bounds"


class NoAdmissibleGainsError(QuadsafeError):
    """No gains in the box have the delay margin the loop needs.

    ``required`` (s) is the margin asked for, ``best_margin`` (s) the largest found in the
    box (at ``best_gains``), ``latency_limit`` (s) the largest ``loop.latency`` that would work
    with the same margin factor.
    """

    def __init__(
        self,
        message: str,
        *,
        required: float,
        best_margin: float,
        best_gains: ControlGains | None,
        latency_limit: float,
    ) -> None:
        super().__init__(message)
        self.required = required
        self.best_margin = best_margin
        self.best_gains = best_gains
        self.latency_limit = latency_limit


def loop_bounds_available() -> bool:
    """True when the loop's bounds (:mod:`quadsafe_ros.bounds.loop_bounds`) are installed."""
    return importlib.util.find_spec(LOOP_BOUNDS_MODULE) is not None


def resolve_objective(objective: str) -> str:
    """``"auto"`` -> ``"loop"`` if the loop's bounds exist, else ``"ideal"``; the others as they are."""
    if objective not in OBJECTIVES:
        raise ParameterError("tuning.objective", f"must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    if objective == "auto":
        return "loop" if loop_bounds_available() else "ideal"
    if objective == "loop" and not loop_bounds_available():
        raise ParameterError("tuning.objective", f"'loop' needs {LOOP_BOUNDS_MODULE}, which is not installed")
    return objective


class LoopObjective:
    """log(w1 L_p' + w2 L_v' + w3 L_f') of the loop's bounds, one candidate at a time (a :data:`GainsObjective`).

    ``loop_bounds(bounds: UniformBounds, loop: LoopParams)`` (with attributes L_p, L_v, L_f)
    raising ``LoopNotAdmissible`` for a loop the bounds cannot cover: such a candidate, like
    one whose ideal bounds are not finite, is +inf.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        a_max: ArrayLike | Limits,
        cert: InitialSetParams,
        weights: tuple[float, float, float],
        loop: LoopParams,
    ) -> None:
        module = importlib.import_module(LOOP_BOUNDS_MODULE)
        self._loop_bounds = module.loop_bounds
        self._hover = module.MotionLimits.hover()
        self._refused: type[Exception] = getattr(module, "LoopNotAdmissible", QuadsafeError)
        self.vehicle, self.a_max, self.cert, self.loop = vehicle, a_max, cert, loop
        self.weights = weights

    def value(self, bounds: UniformBounds) -> float:
        """w1 L_p' + w2 L_v' + w3 L_f' for one candidate's ideal bounds (raises what ``loop_bounds`` raises)."""
        # Tuning comes before the plan, so the trajectory's motion limits are not known yet: the
        # objective is the loop's bounds for a hover at the start (the least any plan needs);
        # `quadsafe certify` checks the plan's own limits.
        lb = self._loop_bounds(bounds, self.loop, motion=self._hover, explain=False)
        w1, w2, w3 = self.weights
        return float(w1 * lb.L_p + w2 * lb.L_v + w3 * lb.L_f)

    def __call__(self, x: Array) -> Array:
        out = np.full(x.shape[0], np.inf)
        for i, row in enumerate(x):
            try:
                ub = uniform_bounds(
                    self.vehicle, ControlGains(*(float(v) for v in row[:4])), float(row[4]), float(row[5]),
                    self.a_max, self.cert,
                )  # fmt: skip
                v = self.value(ub)
            except (ParameterError, self._refused):
                continue
            if v > 0.0 and math.isfinite(v):
                out[i] = math.log(v)
        return out


class MarginConstraint:
    """The delay-margin constraint on normalised coordinates (those of ``obj``)."""

    def __init__(
        self,
        obj: TuningObjective,
        vehicle: VehicleParams,
        loop: LoopParams,
        required: float,
        estimator: VelocityEstimatorParams | None = None,
    ) -> None:
        self.obj, self.vehicle, self.loop, self.required, self.estimator = obj, vehicle, loop, required, estimator
        self.evaluations = 0
        self._last: tuple[bytes, float] | None = None  # SLSQP asks for the value and then the gradient at one point

    def gains(self, u: ArrayLike) -> ControlGains:
        x = self.obj.decode(np.asarray(u, dtype=float))
        return ControlGains(float(x[0]), float(x[1]), float(x[2]), float(x[3]))

    def value(self, u: ArrayLike) -> float:
        """1 - RHO_MARGIN - rho(required): >= 0 where the loop is (strictly) stable at the required latency."""
        ua = np.asarray(u, dtype=float)
        key = ua[:4].tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        self.evaluations += 1
        rho = spectral_radius(self.gains(ua), self.vehicle, self.loop, self.required, estimator=self.estimator)
        self._last = (key, 1.0 - RHO_MARGIN - rho)
        return self._last[1]

    def jac(self, u: ArrayLike, h: float = 1e-6) -> Array:
        """Gradient of :meth:`value` by forward differences on the four gains (the gammas do not enter)."""
        u0 = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        f0 = self.value(u0)
        g = np.zeros_like(u0)
        for i in range(4):
            step = h if u0[i] + h <= 1.0 else -h
            ui = u0.copy()
            ui[i] += step
            g[i] = (self.value(ui) - f0) / step
        return g

    def margin(self, u: ArrayLike, cap: float | None = None) -> float:
        """The delay margin at ``u``'s gains, the scan stopped at ``cap`` (default: the required margin)."""
        top = self.required if cap is None else cap
        return delay_margin(self.gains(u), self.vehicle, self.loop, estimator=self.estimator, max_latency=top)

    def feasible(self, u: ArrayLike) -> bool:
        """The margin scan reaches the required latency (with no latency declared: stable without it)."""
        if self.required <= 0.0:
            return self.value(u) >= 0.0
        return self.margin(u) >= self.required


def _slsqp(obj: TuningObjective, con: MarginConstraint, u0: Array, maxiter: int = 100) -> Array:
    res = minimize(
        obj.value_and_grad,
        np.clip(u0, 0.0, 1.0),
        jac=True,
        method="SLSQP",
        bounds=[(0.0, 1.0)] * u0.size,
        constraints=[{"type": "ineq", "fun": con.value, "jac": con.jac}],
        options={"maxiter": maxiter, "ftol": 1e-10},
    )
    return np.clip(np.asarray(res.x, dtype=float), 0.0, 1.0)


def _feasible_starts(
    obj: TuningObjective, con: MarginConstraint, rng: np.random.Generator, gammas: Array, n_screen: int, n_starts: int
) -> tuple[list[Array], Array]:
    """Up to ``n_starts`` points of a random batch meeting the constraint, best objective first; and the batch."""
    u = rng.random((n_screen, 6))
    u[:, 4:] = gammas  # the margin does not depend on the gammas: screen the gains at good ones
    f = obj.batch(u)
    starts: list[Array] = []
    for i in np.argsort(f, kind="stable"):
        if not f[i] < PENALTY:
            break
        if con.value(u[i]) >= 0.0 and all(np.max(np.abs(u[i] - s)) > 0.05 for s in starts):
            starts.append(u[i])
            if len(starts) == n_starts:
                break
    return starts, u


def _largest_margin(con: MarginConstraint, batch: Array, cap: float) -> tuple[float, Array]:
    """The largest delay margin (scan capped at ``cap``) over the batch's gains, refined by Nelder-Mead from the best."""
    sample = batch[: min(len(batch), 96)]
    margins = np.array([con.margin(u, cap) for u in sample])
    order = np.argsort(-margins, kind="stable")
    best_m, best_u = float(margins[order[0]]), sample[order[0]].copy()
    if best_m >= cap:
        return best_m, best_u
    for i in order[:2]:
        if margins[i] <= 0.0:
            break
        g = sample[i][4:]

        def negative(v: Array, g: Array = g) -> float:
            return -con.margin(np.concatenate([np.clip(v, 0.0, 1.0), g]), cap)

        res = minimize(
            negative, sample[i][:4], method="Nelder-Mead", options={"maxfev": 80, "xatol": 1e-3, "fatol": 1e-5}
        )
        m = -float(res.fun)
        if m > best_m:
            best_m, best_u = m, np.concatenate([np.clip(res.x, 0.0, 1.0), g])
        if best_m >= cap:
            break
    return best_m, best_u


def tune_for_loop(
    vehicle: VehicleParams,
    a_max: ArrayLike | Limits,
    cert: InitialSetParams,
    tuning: TuningParams,
    loop: LoopParams,
    *,
    method: str | None = None,
    margin_factor: float = DEFAULT_MARGIN_FACTOR,
    box: GainBox | None = None,
    objective: str = "ideal",
    estimator: VelocityEstimatorParams | None = None,
    n_screen: int = 512,
    n_starts: int = 3,
    **options: Any,
) -> TuneResult:
    """Minimise the objective subject to delay_margin >= ``margin_factor`` x ``loop.latency`` (see the module docstring).

    ``box`` defaults to :meth:`GainBox.for_loop` (the scenario's box, kw's lower edge at
    1e-4); pass :meth:`GainBox.from_tuning` for the seed's. ``options`` go to the first
    stage's optimiser. Raises :class:`ParameterError` for a bad ``margin_factor``, method or
    objective, and :class:`NoAdmissibleGainsError` when no gains in the box have the margin.
    """
    factor = finite_number("margin_factor", margin_factor)
    if factor < 1.0:
        raise ParameterError("margin_factor", f"must be >= 1 (a margin below the latency is refused), got {factor}")
    if n_screen < 1 or n_starts < 1:
        raise ParameterError("tuning.loop", f"n_screen and n_starts must be >= 1, got {n_screen}, {n_starts}")
    name = check_method(tuning, method)
    kind = resolve_objective(objective)
    the_box = GainBox.for_loop(tuning) if box is None else box
    required = factor * loop.latency
    rng = np.random.default_rng(tuning.seed)
    t0 = time.perf_counter()

    ideal = TuningObjective(vehicle, a_max, cert, tuning, box=the_box)
    u1, f1 = search(ideal, name, rng, **options)
    if not f1 < PENALTY:
        raise QuadsafeError(f"tuning: no gains in {the_box.describe()} give finite bounds for this vehicle")
    loop_obj = LoopObjective(vehicle, a_max, cert, ideal.weights, loop) if kind == "loop" else None  # type: ignore[arg-type]
    obj = ideal if loop_obj is None else TuningObjective(vehicle, a_max, cert, tuning, box=the_box, objective=loop_obj)
    con = MarginConstraint(ideal, vehicle, loop, required, estimator)

    if kind == "ideal" and con.feasible(u1):
        best_u = u1
    else:
        starts, batch = _feasible_starts(ideal, con, rng, u1[4:], n_screen, n_starts)
        if not starts:
            cap = required if required > 0.0 else 1e-3
            best_m, best_mu = _largest_margin(con, batch, cap)
            if best_m < cap or not con.feasible(best_mu):
                raise _not_admissible(con, loop, factor, the_box, best_m, best_mu)
            starts = [best_mu]
        best_u, best_f = None, math.inf
        agree = 0
        for s in [u1, *starts]:
            u = _slsqp(obj, con, s)
            if con.feasible(u):
                f = obj.scalar(u)
                # independent starts ending at one value: the multistart's stopping evidence (autotune.multistart)
                agree = agree + 1 if abs(f - best_f) <= AGREE_TOL else (1 if f < best_f else agree)
                if f < best_f:
                    best_u, best_f = u, f
            elif s is not u1 and con.feasible(s):  # the start itself is feasible: it is an answer too
                f = obj.scalar(s)
                if f < best_f:
                    best_u, best_f = s, f
            if kind == "ideal" and best_f <= f1 + FREE_TOL:
                break  # the unconstrained optimum's value, with the margin: no other start can do better
            if agree >= 2:
                break
        if best_u is None:
            raise _not_admissible(con, loop, factor, the_box, 0.0, None)
    wall = time.perf_counter() - t0

    x = ideal.decode(best_u)
    gains = ControlGains(float(x[0]), float(x[1]), float(x[2]), float(x[3]))
    bounds = uniform_bounds(vehicle, gains, float(x[4]), float(x[5]), a_max, cert)
    margin = delay_margin(gains, vehicle, loop, estimator=estimator)
    if margin < loop.latency or margin < required:  # the search verified it; this is the record's own check
        raise QuadsafeError(
            f"loop.latency: the tuned gains' delay margin {margin:.4g} s is below {factor:g} x loop.latency "
            f"= {required:.4g} s; refusing them"
        )
    w1, w2, w3 = ideal.weights
    value = w1 * bounds.L_p + w2 * bounds.L_v + w3 * bounds.L_f if loop_obj is None else loop_obj.value(bounds)
    return TuneResult(
        gains=gains,
        gamma1=float(x[4]),
        gamma2=float(x[5]),
        bounds=bounds,
        method=name,
        seed=tuning.seed,
        wall_time_s=wall,
        evaluations=ideal.evaluations + (obj.evaluations if obj is not ideal else 0) + con.evaluations,
        objective=value,
        weights=(w1, w2, w3),
        loop=loop,
        delay_margin_s=margin,
        margin_factor=factor,
        box=the_box,
        objective_bounds=kind,
    )


def _not_admissible(
    con: MarginConstraint, loop: LoopParams, factor: float, box: GainBox, best: float, u: Array | None
) -> NoAdmissibleGainsError:
    gains = con.gains(u) if u is not None else None
    at = f" (kp={gains.kp:.4g}, kv={gains.kv:.4g}, kR={gains.kR:.4g}, kw={gains.kw:.4g})" if gains is not None else ""
    if best <= 0.0:
        msg = (
            f"loop.control_rate: no gains in the box ({box.describe()}) keep this loop ({describe_loop(loop)}) "
            f"stable even without latency"
        )
        limit = 0.0
    else:
        limit = best / factor
        msg = (
            f"loop.latency: {loop.latency:g} s needs a delay margin of {con.required:.4g} s ({factor:g} x the latency), "
            f"more than any gains in the box ({box.describe()}) reach for this loop ({describe_loop(loop)}): the "
            f"largest delay margin found is {best:.4g} s{at}, so loop.latency <= {limit:.4g} s would work "
            f"(or gyro rates, a faster control_rate, or a smaller margin factor)"
        )
    return NoAdmissibleGainsError(msg, required=con.required, best_margin=best, best_gains=gains, latency_limit=limit)
