"""Gain autotuning (thesis 4.4): minimise the uniform bounds over the gain box (4.63).

    min  w1 L_p + w2 L_v + w3 L_f    over kp, kv, kR, kw in [k_lo, k_hi], gamma1, gamma2 in (0, 1)

(the thesis minimises L_p alone, i.e. weights (1, 0, 0); seed-facts). The
bounds are evaluated by :func:`~quadsafe_ros.bounds.closed_form.closed_form_bounds`,
vectorised over candidates, and the winner is recomputed by the reference
:func:`~quadsafe_ros.bounds.uniform_bounds.uniform_bounds`.

Three optimisers, all seeded by ``TuningParams.seed`` through a numpy Generator
(the same seed gives the same gains):

- ``"multistart"`` (default): a batch of random candidates evaluated at once,
  then L-BFGS-B from the best few, with gradients by central differences that are
  themselves one batched evaluation.
- ``"dual_annealing"``: :func:`scipy.optimize.dual_annealing` on the same
  objective, with the batched gradient for its local searches.
- ``"simulated_annealing"``: Algorithm 3 of the thesis (the seed used MATLAB's
  simulannealbnd from kp = kv = kR = kw = 0.05, gamma1 = gamma2 = 0.5).

The search runs in normalised coordinates u in [0, 1]^6: gains log-uniformly
over [k_lo, k_hi] (the box spans decades, and the bounds depend on ratios of
gains), gammas linearly over [eps, 1 - eps]. The objective is the logarithm of
(4.63), which is scale-free (SA's temperature is a relative change) and finite
where the bounds themselves overflow.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import dual_annealing, minimize

from quadsafe_ros.bounds.closed_form import BoundProblem, closed_form_bounds
from quadsafe_ros.bounds.uniform_bounds import UniformBounds, uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams, TuningParams
from quadsafe_ros.values import Array, finite_number

__all__ = [
    "GAIN_NAMES",
    "KW_LOOP_LOWER",
    "METHODS",
    "GainBox",
    "GainsObjective",
    "TuneResult",
    "TuningObjective",
    "autotune",
    "multistart",
    "dual_annealing_search",
    "simulated_annealing",
    "straightforward_objective",
]

METHODS = ("multistart", "dual_annealing", "simulated_annealing")

# gamma in [GAMMA_EPS, 1 - GAMMA_EPS]: (4.41)-(4.42) are strict, and at gamma = 1
# W'_1 or W'_2 is singular.
GAMMA_EPS = 1e-6
# log-objective given to the optimisers for candidates outside the domain: finite,
# so line searches and acceptance tests keep working, and larger than any real value.
PENALTY = 1e3


GAIN_NAMES = ("kp", "kv", "kR", "kw")

KW_LOOP_LOWER = 1e-4
"""N m s: kw's lower edge when tuning for the loop (:meth:`GainBox.for_loop`)."""


@dataclass(frozen=True)
class GainBox:
    """The gain box of (4.63), per gain: kp in [lower[0], upper[0]] (N/m), kv (N s/m), kR (N m), kw (N m s).

    The thesis (5.1.2) and the scenario's ``tuning`` section give one interval for every
    gain (:meth:`from_tuning`, the seed's [0.001, 0.05]: the thesis's figures come from it).
    :meth:`for_loop` reshapes it for the loop as flown.
    """

    lower: tuple[float, float, float, float]
    upper: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        lo, hi = tuple(self.lower), tuple(self.upper)
        if len(lo) != 4 or len(hi) != 4:
            raise ParameterError("tuning.gain_box", f"needs 4 lower and 4 upper edges, got {lo!r}, {hi!r}")
        los = tuple(
            finite_number(f"tuning.gain_box.{n}", v, positive=True) for n, v in zip(GAIN_NAMES, lo, strict=True)
        )
        his = tuple(
            finite_number(f"tuning.gain_box.{n}", v, positive=True) for n, v in zip(GAIN_NAMES, hi, strict=True)
        )
        for n, a, b in zip(GAIN_NAMES, los, his, strict=True):
            if not b > a:
                raise ParameterError(f"tuning.gain_box.{n}", f"upper edge {b} must be > the lower edge {a}")
        object.__setattr__(self, "lower", los)
        object.__setattr__(self, "upper", his)

    @classmethod
    def uniform(cls, lower: float, upper: float) -> GainBox:
        return cls((lower,) * 4, (upper,) * 4)

    @classmethod
    def from_tuning(cls, tuning: TuningParams) -> GainBox:
        """Every gain in [tuning.gain_lower, tuning.gain_upper] (thesis 5.1.2; the seed's box by default)."""
        return cls.uniform(tuning.gain_lower, tuning.gain_upper)

    @classmethod
    def for_loop(cls, tuning: TuningParams) -> GainBox:
        """The scenario's box with kw's lower edge lowered to ``KW_LOOP_LOWER`` = 1e-4 N m s (if it is above).

        Why. In every solution of the delay-constrained problem (issue 11) kw sits on the
        seed's lower edge 0.001: where the body rates come from differenced, low-passed mocap
        poses (a 20 ms filter on poses already ``latency`` old), rate feedback adds lag, and
        the way to keep the delay margin is to soften kR *and* kw together, which the edge
        cut off (mocap rates, margin >= 10 ms: L_p = 0.2502 m on the seed's box, 0.2299 m
        with this one). The edge was standing in for attitude damping, and damping against
        the delay is what the margin constraint now measures directly, so the box no longer
        needs to guess it. The floor keeps a physical sense for a Crazyflie: with
        J_xx = 2.31e-5 kg m^2, kw = 1e-4 still damps the attitude loop at zeta =
        kw / (2 sqrt(kR J)) = 0.33 at the box's softest kR = 0.001; below it the loop is
        underdamped for every kR of the box. The other edges stay the scenario's
        (kw's upper edge is far past what a 100 Hz hold allows, kw h / J < 2, but the margin
        constraint excludes that region by itself).
        """
        box = cls.from_tuning(tuning)
        lo = list(box.lower)
        lo[3] = min(lo[3], KW_LOOP_LOWER)
        return cls((lo[0], lo[1], lo[2], lo[3]), box.upper)

    @property
    def lower_arr(self) -> Array:
        return np.asarray(self.lower, dtype=float)

    @property
    def upper_arr(self) -> Array:
        return np.asarray(self.upper, dtype=float)

    def to_dict(self) -> dict[str, list[float]]:
        return {n: [a, b] for n, a, b in zip(GAIN_NAMES, self.lower, self.upper, strict=True)}

    @classmethod
    def from_dict(cls, doc: Any, where: str = "gain_box") -> GainBox:
        if not isinstance(doc, dict) or set(doc) != set(GAIN_NAMES):
            raise ParameterError(where, f"must map each of {', '.join(GAIN_NAMES)} to [lower, upper], got {doc!r}")
        edges = []
        for n in GAIN_NAMES:
            v = doc[n]
            if not isinstance(v, list | tuple) or len(v) != 2:
                raise ParameterError(f"{where}.{n}", f"must be [lower, upper], got {v!r}")
            edges.append((finite_number(f"{where}.{n}", v[0]), finite_number(f"{where}.{n}", v[1])))
        try:
            return cls(tuple(e[0] for e in edges), tuple(e[1] for e in edges))  # type: ignore[arg-type]
        except ParameterError as exc:
            raise ParameterError(exc.field.replace("tuning.gain_box", where), exc.problem) from None

    def describe(self) -> str:
        if len(set(self.lower)) == 1 and len(set(self.upper)) == 1:
            return f"[{self.lower[0]:g}, {self.upper[0]:g}]"
        return ", ".join(f"{n} in [{a:g}, {b:g}]" for n, a, b in zip(GAIN_NAMES, self.lower, self.upper, strict=True))


GainsObjective = Callable[[Array], Array]
"""(K, 6) physical candidates (kp, kv, kR, kw, gamma1, gamma2) -> (K,) log of the value to minimise, +inf where invalid."""


@dataclass(frozen=True)
class TuneResult:
    """The tuned gains and their certified bounds."""

    gains: ControlGains
    gamma1: float
    gamma2: float
    bounds: UniformBounds
    method: str
    seed: int
    wall_time_s: float
    evaluations: int
    objective: float  # w1 L_p + w2 L_v + w3 L_f at the optimum (of the ideal or the loop's bounds)
    weights: tuple[float, float, float]
    # Tuning for the loop as flown (bounds/loop_tuning.py: tune_for_loop); None for the thesis's problem alone.
    loop: LoopParams | None = None
    delay_margin_s: float | None = None  # the lifted loop's delay margin at these gains (bounds/delay_margin.py)
    margin_factor: float | None = None  # the margin required, as a multiple of loop.latency
    box: GainBox | None = None  # the gain box searched (None: [tuning.gain_lower, tuning.gain_upper] for every gain)
    objective_bounds: str = "ideal"  # whose bounds the objective was: "ideal" (Theorem 4.3.1) or "loop"


class TuningObjective:
    """The objective of (4.63) on normalised coordinates, batched; counts evaluations.

    ``objective`` (default: the closed form of Theorem 4.3.1's w1 L_p + w2 L_v + w3 L_f,
    batched) is any :data:`GainsObjective`: the tuner only needs its values on batches of
    physical candidates (the loop's bounds plug in here, :mod:`quadsafe_ros.bounds.loop_tuning`).
    ``box`` (default :meth:`GainBox.from_tuning`) is the gain box searched.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        a_max: ArrayLike | Limits,
        cert: InitialSetParams,
        tuning: TuningParams,
        *,
        box: GainBox | None = None,
        objective: GainsObjective | None = None,
    ) -> None:
        self.problem = BoundProblem.from_inputs(vehicle, a_max, cert)
        self.box = GainBox.from_tuning(tuning) if box is None else box
        self.lo = self.box.lower_arr
        self.hi = self.box.upper_arr
        self.weights = tuple(float(w) for w in tuning.weights)
        self.objective = self._ideal if objective is None else objective
        self.evaluations = 0
        self._log_ratio = np.log(self.hi / self.lo)

    def _ideal(self, x: Array) -> Array:
        cf = closed_form_bounds(self.problem, x[:, 0], x[:, 1], x[:, 2], x[:, 3], x[:, 4], x[:, 5])
        return np.asarray(cf.log_objective(self.weights), dtype=float)

    def decode(self, u: ArrayLike, *, extend_gains: bool = False) -> Array:
        """(..., 6) normalised -> (..., 6) physical (kp, kv, kR, kw, gamma1, gamma2).

        Normalised values are clipped to [0, 1], except the gains' with
        ``extend_gains``: the bounds are smooth functions of any positive gains, so
        finite-difference stencils may reach just past the box's faces (where the
        optimum often lies) and still measure the derivatives there. gamma stays clipped.
        """
        ua = np.asarray(u, dtype=float)
        out = np.empty_like(ua)
        ug = ua[..., :4] if extend_gains else np.clip(ua[..., :4], 0.0, 1.0)
        out[..., :4] = self.lo * np.exp(self._log_ratio * ug)
        out[..., 4:] = GAMMA_EPS + (1.0 - 2.0 * GAMMA_EPS) * np.clip(ua[..., 4:], 0.0, 1.0)
        return out

    def encode(self, x: ArrayLike) -> Array:
        """Inverse of :meth:`decode` (physical -> normalised, clipped to the box)."""
        xa = np.asarray(x, dtype=float)
        out = np.empty_like(xa)
        out[..., :4] = np.log(np.clip(xa[..., :4], self.lo, self.hi) / self.lo) / self._log_ratio
        out[..., 4:] = (np.clip(xa[..., 4:], GAMMA_EPS, 1.0 - GAMMA_EPS) - GAMMA_EPS) / (1.0 - 2.0 * GAMMA_EPS)
        return np.clip(out, 0.0, 1.0)

    def batch(self, u: ArrayLike, *, extend_gains: bool = False) -> Array:
        """log objective of every row of ``u`` (K, 6); PENALTY where invalid."""
        x = self.decode(np.atleast_2d(u), extend_gains=extend_gains)
        self.evaluations += x.shape[0]
        f = self.objective(x)
        return np.where(np.isfinite(f), np.minimum(f, PENALTY), PENALTY)

    def scalar(self, u: ArrayLike) -> float:
        return float(self.batch(np.asarray(u, dtype=float)[None, :])[0])

    def value_and_grad(self, u: ArrayLike, h: float = 1e-7) -> tuple[float, Array]:
        """f(u) and its gradient by central differences, as one batched evaluation of 13 points.

        At a face of the box the difference is one-sided (the step is clipped to [0, 1]).
        """
        u0 = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        n = u0.size
        eye = np.eye(n) * h
        up = np.clip(u0 + eye, 0.0, 1.0)
        dn = np.clip(u0 - eye, 0.0, 1.0)
        f = self.batch(np.vstack([u0[None, :], up, dn]))
        width = np.diagonal(up - dn)
        g = np.where(width > 0, (f[1 : n + 1] - f[n + 1 :]) / np.where(width > 0, width, 1.0), 0.0)
        return float(f[0]), g

    def value_grad_hessian(self, u: ArrayLike, h: float = 1e-4) -> tuple[float, Array, Array]:
        """f, gradient and Hessian at ``u`` by central differences: one batched evaluation of 1 + 2n + 2n(n-1) points.

        g_i = (f(+i) - f(-i)) / 2h, H_ii = (f(+i) - 2 f + f(-i)) / h^2,
        H_ij = (f(+i+j) - f(+i-j) - f(-i+j) + f(-i-j)) / 4h^2. With h = 1e-4 the
        truncation (~h^2) and rounding (~eps / h^2) errors are both about 1e-8.
        """
        u0 = np.asarray(u, dtype=float)
        n = u0.size
        eye = np.eye(n) * h
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        rows = [u0[None, :], u0 + eye, u0 - eye]
        for si, sj in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            rows.append(np.array([u0 + si * eye[i] + sj * eye[j] for i, j in pairs]))
        f = self.batch(np.vstack(rows), extend_gains=True)
        f0, fp, fm = f[0], f[1 : n + 1], f[n + 1 : 2 * n + 1]
        m = len(pairs)
        q = f[2 * n + 1 :].reshape(4, m)
        g = (fp - fm) / (2 * h)
        H = np.diag((fp - 2 * f0 + fm) / h**2)
        for k, (i, j) in enumerate(pairs):
            H[i, j] = H[j, i] = (q[0, k] - q[1, k] - q[2, k] + q[3, k]) / (4 * h * h)
        return float(f0), g, H


def straightforward_objective(
    vehicle: VehicleParams, a_max: ArrayLike | Limits, cert: InitialSetParams, weights: tuple[float, float, float]
) -> Callable[[ArrayLike], float]:
    """(4.63) on physical variables through the reference :func:`uniform_bounds` (numpy.linalg, one point at a time).

    The peer of the benchmark and the cross-check of the tests; +PENALTY-like
    large value (1e6) where the reference refuses the point.
    """
    w1, w2, w3 = weights

    def f(x: ArrayLike) -> float:
        kp, kv, kR, kw, g1, g2 = (float(v) for v in np.asarray(x, dtype=float))
        try:
            b = uniform_bounds(vehicle, ControlGains(kp, kv, kR, kw), g1, g2, a_max, cert)
        except ParameterError:
            return 1e6
        return w1 * b.L_p + w2 * b.L_v + w3 * b.L_f

    return f


# ---------------------------------------------------------------------------
# Optimisers on normalised coordinates. Each returns (u_best, f_best).
# ---------------------------------------------------------------------------


def _local_lbfgsb(obj: TuningObjective, u0: Array, maxiter: int = 200) -> tuple[Array, float]:
    res = minimize(
        obj.value_and_grad,
        u0,
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.0, 1.0)] * u0.size,
        options={"maxiter": maxiter, "ftol": 1e-11, "gtol": 1e-10},
    )
    return np.clip(np.asarray(res.x, dtype=float), 0.0, 1.0), float(res.fun)


def _local_newton(obj: TuningObjective, u0: Array, maxiter: int = 100, tol: float = 1e-12) -> tuple[Array, float]:
    """Projected, damped Newton on the box with batched candidate steps (two batched calls per iteration).

    Each iteration takes g and H from one stencil (:meth:`TuningObjective.value_grad_hessian`),
    fixes the variables held at a face by the gradient, and evaluates in one batch
    the steps (H_FF + lambda I)^-1 g_F for a ladder of damping values lambda (from
    plain Newton, when H_FF is positive definite, to a short gradient step), each
    at full and half length, projected onto the box; the best is taken if it lowers
    f. The ladder makes one call do what a trust-region's rejected trials would do
    in several. Stops when no candidate improves, or f has improved by less than
    ``tol`` (log objective) three iterations running.
    """
    u = np.clip(np.asarray(u0, dtype=float), 0.0, 1.0)
    f, g, H = obj.value_grad_hessian(u)
    stalled = 0
    for _ in range(maxiter):
        at_lo = (u <= 0.0) & (g > 0.0)
        at_hi = (u >= 1.0) & (g < 0.0)
        free = ~(at_lo | at_hi)
        if not np.any(free):
            break
        gF = g[free]
        HF = 0.5 * (H[np.ix_(free, free)] + H[np.ix_(free, free)].T)
        w, V = np.linalg.eigh(HF)
        scale = max(float(np.max(np.abs(w))), 1e-12)
        steps = []
        for lam in (0.0, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0):
            shifted = np.maximum(w, 0.0) + lam * scale
            if np.any(shifted <= 1e-14 * scale):
                continue  # not positive definite without more damping
            dF = -(V @ ((V.T @ gF) / shifted))
            for t in (1.0, 0.5):
                d = np.zeros_like(u)
                d[free] = t * dF
                steps.append(np.clip(u + d, 0.0, 1.0))
        # Projected gradient steps of lengths 1e-7 .. 0.1: where f has a kink (beta is a
        # minimum over J's blocks, alpha_0 a minimum too) the quadratic model fails, a short
        # descent step does not.
        direction = np.zeros_like(u)
        direction[free] = -gF / max(float(np.linalg.norm(gF)), 1e-300)
        for length in 10.0 ** np.arange(-7.0, -0.5, 0.5):
            steps.append(np.clip(u + length * direction, 0.0, 1.0))
        cand = np.array(steps)
        fc = obj.batch(cand)
        k = int(np.argmin(fc))
        if not fc[k] < f:
            break
        improvement = f - float(fc[k])
        u = cand[k]
        f, g, H = obj.value_grad_hessian(u)
        stalled = stalled + 1 if improvement < tol else 0
        if stalled >= 3:
            break
    return u, f


def multistart(
    obj: TuningObjective,
    rng: np.random.Generator,
    *,
    n_samples: int = 4096,
    n_starts: int = 6,
    agree_starts: int = 2,
    agree_tol: float = 1e-4,
    polish: bool = True,
) -> tuple[Array, float]:
    """Random batch of ``n_samples`` candidates (one vectorised call), local searches from the best ``n_starts``.

    Starts are taken best-first, skipping candidates within 0.05 (normalised,
    infinity norm) of an earlier start, so they sample distinct basins. Each
    local search is :func:`_local_newton` (a few batched calls). The search stops
    early once ``agree_starts`` local searches have ended at the same best value
    (within ``agree_tol`` in log objective, a relative 1e-4 in the bound):
    independent starts agreeing on the minimum is the usual multistart stopping
    evidence. ``polish`` then runs L-BFGS-B from the best point: at the optimum
    the smallest eigenvalue of (4.53) typically becomes double, a kink where
    Newton steps stall at a relative 1e-5 or so, and the quasi-Newton line
    searches take the last digits.
    """
    if n_samples < 1 or n_starts < 1:
        raise ParameterError("tuning.multistart", f"n_samples and n_starts must be >= 1, got {n_samples}, {n_starts}")
    u = rng.random((n_samples, 6))
    f = obj.batch(u)
    order = np.argsort(f, kind="stable")
    starts: list[Array] = []
    for i in order:
        if len(starts) == n_starts:
            break
        if all(np.max(np.abs(u[i] - s)) > 0.05 for s in starts):
            starts.append(u[i])
    best_u, best_f = u[order[0]], float(f[order[0]])
    agree = 0
    for s in starts:
        ul, fl = _local_newton(obj, s)
        if abs(fl - best_f) <= agree_tol:
            agree += 1  # another basin led to the same minimum
        elif fl < best_f:
            agree = 1
        if fl < best_f:
            best_u, best_f = ul, fl
        if agree >= agree_starts:
            break
    if polish:
        up, fp = _local_lbfgsb(obj, best_u)
        if fp < best_f:
            best_u, best_f = up, fp
    return best_u, best_f


def dual_annealing_search(obj: TuningObjective, rng: np.random.Generator, *, maxiter: int = 100) -> tuple[Array, float]:
    """:func:`scipy.optimize.dual_annealing` over [0, 1]^6, local searches by L-BFGS-B with the batched gradient."""
    res = dual_annealing(
        obj.scalar,
        bounds=[(0.0, 1.0)] * 6,
        maxiter=maxiter,
        seed=rng,
        minimizer_kwargs={
            "method": "L-BFGS-B",
            "jac": lambda u: obj.value_and_grad(u)[1],
            "bounds": [(0.0, 1.0)] * 6,
        },
    )
    return np.clip(np.asarray(res.x, dtype=float), 0.0, 1.0), float(res.fun)


def simulated_annealing(
    obj: TuningObjective,
    rng: np.random.Generator,
    *,
    x0: ArrayLike | None = None,
    max_iter: int = 3000,
    T0: float = 1.0,
    cooling: float = 0.995,
    step: float = 0.25,
    delta: float = 1e-6,
    stall_iter: int = 500,
    chains: int = 1,
) -> tuple[Array, float]:
    """Algorithm 3 (thesis 4.4.2): simulated annealing with the Metropolis rule.

    From k_init (default, as the seed: every gain at the box's upper end and
    gamma1 = gamma2 = 0.5), repeat: k_new = Neighbor(k_current), a Gaussian step of
    size ``step * sqrt(T / T0)`` reflected into the box; accept when
    Delta L < 0 or e^{-Delta L / T} >= U(0, 1); cool T <- cooling * T. Stop after
    ``max_iter`` iterations, or once the best value has improved by less than
    ``delta`` over ``stall_iter`` iterations (the "Delta L > delta" test of
    Algorithm 3). Returns the best point visited (as MATLAB's simulannealbnd does).

    ``chains`` > 1 runs independent chains side by side (one batched evaluation
    per iteration); the thesis's algorithm is ``chains = 1``.
    """
    if chains < 1 or max_iter < 1:
        raise ParameterError(
            "tuning.simulated_annealing", f"chains and max_iter must be >= 1, got {chains}, {max_iter}"
        )
    # The seed's initial guess: every gain at the box's upper end, gamma1 = gamma2 = 0.5.
    start = np.array([1.0, 1.0, 1.0, 1.0, 0.5, 0.5]) if x0 is None else obj.encode(np.asarray(x0, dtype=float))
    cur = np.tile(start, (chains, 1))
    f_cur = obj.batch(cur)
    best_i = int(np.argmin(f_cur))
    best_u, best_f = cur[best_i].copy(), float(f_cur[best_i])
    last_best, last_improve = best_f, 0
    T = T0
    for i in range(1, max_iter + 1):
        prop = cur + rng.normal(0.0, step * math.sqrt(T / T0), cur.shape)
        # Reflect into [0, 1] (a clip would pile proposals on the faces).
        prop = np.abs(prop)
        prop = 1.0 - np.abs(1.0 - np.mod(prop, 2.0))
        f_new = obj.batch(prop)
        dL = f_new - f_cur
        accept = (dL < 0.0) | (np.exp(-np.maximum(dL, 0.0) / max(T, 1e-300)) >= rng.random(chains))
        cur = np.where(accept[:, None], prop, cur)
        f_cur = np.where(accept, f_new, f_cur)
        j = int(np.argmin(f_cur))
        if f_cur[j] < best_f:
            best_u, best_f = cur[j].copy(), float(f_cur[j])
        if last_best - best_f > delta:
            last_best, last_improve = best_f, i
        elif i - last_improve >= stall_iter:
            break
        T *= cooling
    return best_u, best_f


# ---------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------


def autotune(
    vehicle: VehicleParams,
    a_max: ArrayLike | Limits,
    cert: InitialSetParams,
    tuning: TuningParams,
    method: str | None = None,
    *,
    box: GainBox | None = None,
    **options: Any,
) -> TuneResult:
    """Solve (4.63) with ``method`` (default ``tuning.method``) over ``box`` (default the scenario's, :meth:`GainBox.from_tuning`).

    The thesis's problem, for the ideal loop. For the loop as flown (a delay margin
    required of the gains) see :func:`quadsafe_ros.bounds.loop_tuning.tune_for_loop`.

    ``options`` go to the optimiser (e.g. ``n_samples`` for multistart, ``chains``
    for simulated annealing). Raises :class:`ParameterError` for an unknown method
    and :class:`QuadsafeError` if no point of the box gives finite bounds.
    """
    name = check_method(tuning, method)
    obj = TuningObjective(vehicle, a_max, cert, tuning, box=box)
    rng = np.random.default_rng(tuning.seed)
    t0 = time.perf_counter()
    u, f = search(obj, name, rng, **options)
    wall = time.perf_counter() - t0
    if not f < PENALTY:
        raise QuadsafeError(f"tuning: no gains in {obj.box.describe()} give finite bounds for this vehicle")
    x = obj.decode(u)
    gains = ControlGains(float(x[0]), float(x[1]), float(x[2]), float(x[3]))
    bounds = uniform_bounds(vehicle, gains, float(x[4]), float(x[5]), a_max, cert)
    w1, w2, w3 = obj.weights
    return TuneResult(
        gains=gains,
        gamma1=float(x[4]),
        gamma2=float(x[5]),
        bounds=bounds,
        method=name,
        seed=tuning.seed,
        wall_time_s=wall,
        evaluations=obj.evaluations,
        objective=w1 * bounds.L_p + w2 * bounds.L_v + w3 * bounds.L_f,
        weights=(w1, w2, w3),
        box=box,
    )


def check_method(tuning: TuningParams, method: str | None) -> str:
    """The optimiser's name (``method``, default ``tuning.method``), refused with the field named if unknown."""
    name = tuning.method if method is None else method
    if name not in METHODS:
        raise ParameterError("tuning.method", f"unknown method {name!r} (choose from {', '.join(METHODS)})")
    return name


def search(obj: TuningObjective, name: str, rng: np.random.Generator, **options: Any) -> tuple[Array, float]:
    """Run the optimiser ``name`` on ``obj``: (u_best, log objective)."""
    if name == "multistart":
        return multistart(obj, rng, **options)
    if name == "dual_annealing":
        return dual_annealing_search(obj, rng, **options)
    return simulated_annealing(obj, rng, **options)
