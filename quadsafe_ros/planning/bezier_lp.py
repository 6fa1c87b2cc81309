"""Desired-trajectory synthesis through the safe tube: the LP of Algorithm 2 (thesis 3.2).

The unknowns are the control points c_i^k (i in [1; N_s], k in [0; n], Np = n + 1
points per segment) of the piecewise Bezier curve (3.11). Given the segment
durations delta_i, every constraint of thesis 3.2 (as pinned down in
seed-facts.md, "Trajectory constraints") is linear in the control points:

* initial (p, v, a, jerk) = (p_0, 0, 0, 0): c_1^0 = c_1^1 = c_1^2 = c_1^3 = p_0;
* C^4 junctions: for r = 0..4 the r-th derivative at the end of segment i equals
  the one at the start of segment i + 1. With the derivative control points
  n!/(n - r)! Delta^r c / delta^r (see :mod:`quadsafe_ros.trajectories.bezier`) this reads
  Delta^r c_i^{end} (delta_{i+1} / delta_i)^r = Delta^r c_{i+1}^{start},
  so different durations are accounted for;
* containment: every control point of segment i in box i - 1 (p_{i-1} +- r_{i-1}),
  so the segment lies in that box (convex hull property of Bezier curves);
* acceleration (4.34) and well-definedness (Corollary 3):
  -a_max - g e3 <= p_dd <= a_max - g e3 and m p_dd_3 >= L_f - m g + eps, imposed on
  the second-difference control points n (n - 1) Delta^2 c / delta_i^2;
* velocity: |p_dot| <= v_max - L_v componentwise, on the first-difference control
  points n Delta c / delta_i, so that the real velocity (within L_v of p_dot_d)
  stays under v_max;
* optional jerk and snap limits (``limits.jerk_max``, ``limits.snap_max``, beyond the
  thesis): |p_d^(3)| <= jerk_max and |p_d^(4)| <= snap_max componentwise, on the third- and
  fourth-difference control points n!/(n-r)! Delta^r c / delta_i^r (r = 3, 4), like a_max;
* final point in the last box (p_{N_s} +- r_{N_s}) and final velocity zero. We also
  set the final acceleration and jerk to zero, mirroring the initial conditions:
  the curve then ends at rest to third order, so holding the final point after T
  (as :class:`~quadsafe_ros.trajectories.bezier.PiecewiseBezier` does) keeps p_d C^3 and the
  controller's feed-forward does not jump when the mission ends. ``final_rest_order``
  selects 1 (the thesis: velocity only), 2 or 3 (the default).

Every constraint acts on one axis at a time, so the LP splits into three
independent LPs (x, y, z) that share the durations; feasibility is checked axis by
axis and stops at the first infeasible one.

Objective: minimise sum_i (n / delta_i) sum_k |Delta^2 c_i^k|, the convex-hull upper
bound of the acceleration effort integral of |p_dd| dt (each Bernstein polynomial of
degree n - 2 integrates to delta_i / (n - 1)). It stays an LP (cvxpy adds the
epigraph variables of |.|) and gives gentle solutions instead of an arbitrary vertex.

Minimum time for a fixed allocation (:meth:`BezierLP.minimum_time`). With delta_i =
q_i T for fixed fractions q the feasible set only grows with T: the same control points
stretched over a longer time have velocities scaled by T/T' and accelerations by
(T/T')^2, and every bound contains 0. With sigma = (T_ref / T)^2 and y = sigma c, the
minimum-time problem for fixed q is convex: the boxes become lo sigma <= y <= hi sigma,
the accelerations a_lo d_i^2 <= n (n - 1) Delta^2 y <= a_hi d_i^2 (d = q T_ref) stay
linear, the velocities |n Delta y| <= v d_i sqrt(sigma) are second-order-cone
constraints, and the junctions stay homogeneous. Maximising sigma gives the minimal T
of the allocation in one SOCP per axis. Algorithm 2's growth of T and the search for a
shorter time built on these are in :mod:`quadsafe_ros.planning.time_search`.

The problems are built once per tube with cvxpy Parameters (DPP): the boxes of the
axis, the duration-dependent bounds and the junction ratios are parameters, so each
re-solve for new durations or another axis only re-fills numbers.
cvxpy is imported here only (DEVELOPERS.md architecture rules). The derivative bounds
(:class:`DerivativeBounds`, :func:`derivative_bounds`) live in
:mod:`~quadsafe_ros.planning.motion_limits` and are re-exported here.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.planning.axis_problems import CONTINUITY_ORDER, axis_problems, equality_projector
from quadsafe_ros.planning.motion_limits import (
    WELL_DEFINED_EPS,
    DerivativeBounds,
    TrajectoryInfeasibleError,
    derivative_bounds,
)
from quadsafe_ros.trajectories.bezier import falling_factorial
from quadsafe_ros.values import Array

__all__ = [
    "MAX_LP_BYTES",
    "WELL_DEFINED_EPS",
    "BezierLP",
    "DerivativeBounds",
    "MinimumTime",
    "TrajectoryInfeasibleError",
    "derivative_bounds",
    "lp_memory_estimate",
]


BOUND_TIGHTENING = 1e-5
"""Relative tightening of the velocity and acceleration bounds in the LP, so that a solution
within the solver's tolerance, then polished onto the exact boxes and equalities
(:meth:`BezierLP.polish`), still meets the exact bounds. The boxes are *not* tightened:
the RRT places each waypoint on the boundary of the previous box (ClosestPoint, 3.8), so
consecutive boxes may meet in a single face, and any shrinking would disconnect them."""


FAST_OPTIONS: dict[str, dict[str, object]] = {"CLARABEL": {"iterative_refinement_enable": False}}
"""Solver settings of a first attempt. Clarabel's iterative refinement of each KKT solve takes 40 % of
a solve of these small, well-scaled problems and buys accuracy far below what matters: every answer
used is polished and re-checked exactly (:meth:`BezierLP.violation`), and a solve that ends neither
OPTIMAL nor INFEASIBLE (or that the solver gives up on) is repeated with the solver's defaults
(:data:`CAREFUL_OPTIONS`)."""

CAREFUL_OPTIONS: dict[str, dict[str, object]] = {"CLARABEL": {"iterative_refinement_enable": True}}
"""The solver's default settings, spelled out so that a cached solver (cvxpy's warm start) takes them."""


@functools.cache
def _installed() -> tuple[str, ...]:
    """cvxpy's installed solvers, asked once (each call tries to import every solver cvxpy knows)."""
    return tuple(cp.installed_solvers())


def _pick(preferences: tuple[str, ...]) -> str:
    installed = _installed()
    for name in preferences:
        if name in installed:
            return name
    raise QuadsafeError(f"cvxpy has none of the solvers {', '.join(preferences)} installed (found {installed})")


@dataclass(frozen=True)
class MinimumTime:
    """Exact minimum total time for one allocation shape (step 1 of the time search).

    ``durations`` sum to ``T``; ``axis_T`` is each axis's own minimum; ``control_points``
    (S, Np, 3) is feasible at ``durations`` (each axis's minimiser, stretched).
    """

    T: float
    durations: Array
    axis_T: tuple[float, float, float]
    control_points: Array


MAX_BRACKET_FACTOR = 1e4
"""With jerk/snap limits, give up when the LP is still infeasible at this multiple of the SOCP's lower bound."""

MAX_LP_BYTES = 8 * 1024**3
"""Refuse a tube whose LP would need more memory than this (estimated by :func:`lp_memory_estimate`)."""


def lp_memory_estimate(segments: int, control_points: int) -> float:
    """Bytes the LPs of :class:`BezierLP` take for S segments of Np control points, roughly.

    Measured (cvxpy 1.9, Clarabel): about 2 KiB x S Np (S + Np), from the dense junction maps
    and equality projector (S^2 Np) and cvxpy's parameter tensors (S Np^2); 0.1 GiB for the
    seed's 15 x 15, 1.2 GiB for 200 x 15, 2 GiB for 20 x 200. An estimate to refuse absurd
    sizes before allocating, not a budget.
    """
    S, Np = int(segments), int(control_points)
    return 2048.0 * S * Np * (S + Np)


class BezierLP:
    """The LP of Algorithm 2, step 4, for one tube: built once (cvxpy DPP), re-solved per durations.

    * ``feasible(durations)``: do the constraints of thesis 3.2 admit a curve (axis by axis)?
    * ``solve(durations)``: the control points (S, Np, 3) minimising the acceleration
      effort, or None when infeasible;
    * ``minimum_time(durations)``: the exact minimum T for the shape of ``durations`` (one SOCP
      per axis; with jerk/snap limits the SOCP's T is a lower bound, refined by LP bisection).

    One solver serves every problem (CLARABEL by default: the fastest here on these small
    LPs, and it also solves the SOCP), because cvxpy recompiles a problem whenever its
    solver changes. Every answer that is used is re-checked by :meth:`violation`; one
    that fails is re-solved with HIGHS (simplex) or SciPy's HiGHS.
    """

    def __init__(
        self,
        waypoints: ArrayLike,
        radii: ArrayLike,
        bounds: DerivativeBounds,
        control_points: int = 15,
        *,
        final_rest_order: int = 3,
        solver: str | None = None,
        shape_segments: int | None = None,
    ) -> None:
        w = np.asarray(waypoints, dtype=float)
        r = np.asarray(radii, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2:
            raise ParameterError("tube.waypoints", f"must have shape (N_s + 1 >= 2, 3), got {w.shape}")
        if r.shape != w.shape:
            raise ParameterError("tube.radii", f"must have the shape of the waypoints {w.shape}, got {r.shape}")
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(r))) or np.any(r < 0):
            raise ParameterError("tube", "waypoints and radii must be finite, radii >= 0")
        if isinstance(control_points, bool) or not isinstance(control_points, int):
            raise ParameterError("trajectory.control_points", f"must be an integer, got {control_points!r}")
        if control_points < 2 * (CONTINUITY_ORDER + 1):
            raise ParameterError(
                "trajectory.control_points",
                f"must be >= {2 * (CONTINUITY_ORDER + 1)} (C^4 junctions and fixed initial p, v, a, j), got {control_points}",
            )
        if final_rest_order not in (1, 2, 3):
            raise ParameterError("final_rest_order", f"must be 1, 2 or 3, got {final_rest_order}")
        self.waypoints = w
        self.radii = r
        self.bounds = bounds
        self.final_rest_order = final_rest_order
        self.solver = solver or _pick(("CLARABEL", "ECOS", "HIGHS", "SCIPY"))
        # The SOCP needs a conic solver; LP-only solvers (HiGHS) hand it to Clarabel or ECOS.
        self.socp_solver = (
            self.solver if self.solver in ("CLARABEL", "ECOS", "SCS") else _pick(("CLARABEL", "ECOS", "SCS"))
        )
        self.fallback_solvers = [s for s in ("HIGHS", "SCIPY", "CLARABEL") if s != self.solver and s in _installed()]
        S = w.shape[0] - 1
        Np = control_points
        if shape_segments is not None and (
            isinstance(shape_segments, bool) or not isinstance(shape_segments, int) or shape_segments < 1
        ):
            raise ParameterError("shape_segments", f"must be an integer >= 1, got {shape_segments!r}")
        # The compiled shape: the tube's own segments, or more (padding, axis_problems) so that the
        # candidate tubes of a plan share one compilation.
        self.shape_segments = max(S, shape_segments or S)
        need = lp_memory_estimate(self.shape_segments, Np)
        if need > MAX_LP_BYTES:
            raise ParameterError(
                "trajectory.control_points",
                f"a tube of {S} segments x {Np} control points needs about {need / 1024**3:.3g} GiB for its LP "
                f"(limit {MAX_LP_BYTES / 1024**3:.3g} GiB): use fewer control points per segment or a scenario "
                "whose tube has fewer boxes",
            )
        self.S, self.Np, self.n = S, Np, Np - 1
        self.solves = 0
        self.retries = 0  # solves repeated with CAREFUL_OPTIONS
        self._token = object()
        self.compiles = 0
        self.compile_cpu_s = 0.0
        self.solve_cpu_s = 0.0
        self._axis_order = [0, 1, 2]
        self._time_order = [0, 1, 2]  # minimum_time's axis order: the slowest last time first

        # Containment (3.7 and the convex hull property): segment i (0-based) in box i.
        lo_t = w - r
        hi_t = w + r
        LO = np.repeat(lo_t[:S], Np, axis=0)
        HI = np.repeat(hi_t[:S], Np, axis=0)
        # The final point is also in the last box p_{N_s} +- r_{N_s}.
        LO[-1] = np.maximum(LO[-1], lo_t[S])
        HI[-1] = np.minimum(HI[-1], hi_t[S])
        if np.any(LO[-1] > HI[-1]):
            raise TrajectoryInfeasibleError(
                f"tube: boxes {S - 1} and {S} do not intersect, so the final point cannot lie in both (check 3.7)"
            )
        p0 = w[0]
        if np.any(p0 < LO[0]) or np.any(p0 > HI[0]):
            raise TrajectoryInfeasibleError(f"tube: the start {p0.tolist()} is not inside box 0 (check 3.7)")
        self._LO, self._HI = LO, HI
        # The points whose box the per-segment box Parameters take: each segment's first, and the last point.
        self._box_points = np.append(np.arange(S) * Np, S * Np - 1)
        self._problems = axis_problems(self.shape_segments, Np, final_rest_order, tuple(bounds.higher))
        self._projector = equality_projector(S, Np, final_rest_order)

    # -- parameters ---------------------------------------------------------------------
    def _check_durations(self, durations: ArrayLike) -> Array:
        d = np.asarray(durations, dtype=float)
        if d.shape != (self.S,) or not np.all(np.isfinite(d)) or np.any(d <= 0):
            raise ParameterError("durations", f"must be {self.S} finite positive values, got {d}")
        return d

    def _set(self, axis: int, d: Array) -> None:
        """Fill the shared Parameters for one axis and durations, skipping those already holding these values.

        The two Parameters belong to the shape's :class:`~quadsafe_ros.planning.axis_problems.AxisProblems`,
        shared by every tube of that shape (padded when the tube has fewer segments): the box and bound
        values are keyed by this LP and the axis, the duration-dependent ones by the durations' bytes
        (cvxpy validates every assignment).
        """
        P = self._problems
        b = self.bounds
        shrink = 1.0 - BOUND_TIGHTENING
        points = self._box_points
        P.fill(
            "axis",
            (self._token, axis),
            lambda: P.axis_vector(
                self._LO[points, axis],
                self._HI[points, axis],
                float(self.waypoints[0, axis]),
                b.v[axis] * shrink,
                b.lo[axis] * shrink,
                b.hi[axis] * shrink,
                {r: bound[axis] * shrink for r, bound in b.higher.items()},
            ),
        )
        P.fill("durations", d.tobytes(), lambda: P.duration_vector(d))

    def _run(self, problem: cp.Problem, solver: str, *, inaccurate_ok: bool = False) -> bool:
        """Solve; True for a status of OPTIMAL (and OPTIMAL_INACCURATE when ``inaccurate_ok``).

        The first solve of a problem object (per solver) compiles it (cvxpy DPP); its CPU time
        goes to ``compile_cpu_s``, every later one to ``solve_cpu_s`` (time.process_time).
        """
        self.solves += 1
        key = (id(problem), solver)
        first = key not in self._problems.compiled
        # The solver's own warm start (Clarabel updates its factorisation in place) assumes the
        # sparsity of the last solve: only within one tube, whose boxes fix it.
        warm = self._problems.owner.get(key) == self._token
        self._problems.owner[key] = self._token
        t0 = time.process_time()
        with warnings.catch_warnings():
            # cvxpy warns on inaccurate solutions; those are treated as failures unless asked.
            warnings.simplefilter("ignore", UserWarning)
            try:
                try:
                    problem.solve(solver=solver, warm_start=warm, **FAST_OPTIONS.get(solver, {}))
                    raised = False
                except cp.error.SolverError:
                    raised = True
                if solver in CAREFUL_OPTIONS and (raised or problem.status not in (cp.OPTIMAL, cp.INFEASIBLE)):
                    self.solves += 1
                    self.retries += 1
                    problem.solve(solver=solver, warm_start=warm, **CAREFUL_OPTIONS[solver])
                elif raised:
                    return False
            except cp.error.SolverError:
                return False
            finally:
                spent = time.process_time() - t0
                if first:
                    self._problems.compiled.add(key)
                    self.compile_cpu_s += spent
                    self.compiles += 1
                else:
                    self.solve_cpu_s += spent
        ok = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) if inaccurate_ok else (cp.OPTIMAL,)
        return problem.status in ok

    # -- public -------------------------------------------------------------------------
    def feasible(self, durations: ArrayLike) -> bool:
        """Whether every axis's LP is feasible for these durations (stops at the first failing axis)."""
        d = self._check_durations(durations)
        for axis in list(self._axis_order):
            self._set(axis, d)
            if not self._run(self._problems.feasibility, self.solver):
                # Check the failing axis first next time: it is usually the binding one.
                self._axis_order.remove(axis)
                self._axis_order.insert(0, axis)
                return False
        return True

    def solve(self, durations: ArrayLike, *, effort: bool = True) -> Array | None:
        """Control points (S, Np, 3) minimising the acceleration effort, or None if infeasible.

        ``effort=False`` takes the feasibility LP's solution instead (no objective; the
        interior-point solver returns a point well inside the feasible set). A solution
        failing the exact constraint check (:meth:`violation`) after :meth:`polish` is
        re-solved with the fallback solvers before giving up.
        """
        d = self._check_durations(durations)
        out = np.empty((self.S, self.Np, 3))
        P = self._problems
        problem = P.effort if effort else P.feasibility
        for axis in range(3):
            self._set(axis, d)
            ok = False
            for solver in [self.solver, *self.fallback_solvers]:
                if self._run(problem, solver) and P.x.value is not None:
                    x = self.polish(np.asarray(P.x.value[: self.S * self.Np], dtype=float), axis, d)
                    out[:, :, axis] = x.reshape(self.S, self.Np)
                    if self.violation(out, d, axes=(axis,)) <= 0.0:
                        ok = True
                        break
                elif problem.status == cp.INFEASIBLE:
                    return None
            if not ok:
                return None
        return out

    def polish(self, x: ArrayLike, axis: int, durations: Array, rounds: int = 6) -> Array:
        """Alternate projections onto the equalities and the exact boxes (ending in the boxes).

        A solver's answer is within ~1e-9 of both convex sets; a few rounds bring it to
        rounding on the equalities and exactly into the boxes (both sets contain the true
        solution, so alternating projections converge to a point of their intersection),
        then a few projections that move only the points off their box faces.
        """
        v = np.asarray(x, dtype=float)
        lo, hi = self._LO[:, axis], self._HI[:, axis]
        p0 = float(self.waypoints[0, axis])
        for _ in range(rounds):
            v = np.clip(self._projector.project(v, p0, durations), lo, hi)
        # Where a point sits on its box, alternating projections converge slowly: project the
        # equality residual onto the points off the boxes only (those on them stay put).
        A, _, b = self._projector.matrices(durations)
        At = self._projector.transpose
        for _ in range(3):
            r = A @ v - b * p0
            if float(np.max(np.abs(r), initial=0.0)) <= 1e-13 * (1.0 + float(np.max(np.abs(v)))):
                break
            free = (v > lo) & (v < hi)
            AtF = At[free]  # (A restricted to the free points)^T, rows of the CSR transpose
            gram = (AtF.T @ AtF).toarray()
            try:
                factor = scipy.linalg.cho_factor(gram)
            except np.linalg.LinAlgError:
                break
            w = v.copy()
            w[free] -= AtF @ scipy.linalg.cho_solve(factor, r)
            v = np.clip(w, lo, hi)
        return v

    @property
    def slowest_axis(self) -> int:
        """The axis :meth:`minimum_time` solves first: the slowest of its last answer, or the one that hit the cutoff."""
        return self._time_order[0]

    def prefer_axis(self, axis: int) -> None:
        """Solve ``axis`` first in :meth:`minimum_time` (the one expected to bind: a cutoff then stops soonest)."""
        if axis not in (0, 1, 2):
            raise ParameterError("axis", f"must be 0, 1 or 2, got {axis!r}")
        self._time_order.remove(axis)
        self._time_order.insert(0, axis)

    def minimum_time(
        self, durations: ArrayLike, cutoff: float | None = None, *, inaccurate_ok: bool = False
    ) -> MinimumTime | None:
        """The exact minimum total time for durations proportional to ``durations`` (one SOCP per axis).

        An axis on which the start lies in every box needs no motion (the constant curve is
        feasible for any T, and its SOCP would be unbounded): its minimum is 0. Returns None
        when no axis needs motion (no positive minimum), when the tube cannot host the
        curve for any T (sigma* = 0) or when the solver fails, and also as soon as one axis
        needs more than ``cutoff`` seconds (the total can only be longer: ranking tubes stops
        there). The axis that bound last is solved first. ``inaccurate_ok`` accepts the solver's
        OPTIMAL_INACCURATE (for a search whose curves are checked exactly afterwards).
        """
        d_ref = self._check_durations(durations)
        P = self._problems
        sigmas = np.full(3, np.inf)
        cps = np.empty((self.S, self.Np, 3))
        p0 = self.waypoints[0]
        T_ref = float(d_ref.sum())
        for axis in list(self._time_order):
            if np.all(self._LO[:, axis] <= p0[axis]) and np.all(p0[axis] <= self._HI[:, axis]):
                cps[:, :, axis] = p0[axis]
                continue
            self._set(axis, d_ref)
            if not self._run(P.min_time, self.socp_solver, inaccurate_ok=inaccurate_ok):
                return None
            s = float(P.sigma.value) if P.sigma.value is not None else 0.0
            if not s > 0.0 or P.y.value is None:
                return None
            sigmas[axis] = s
            cps[:, :, axis] = np.asarray(P.y.value[: self.S * self.Np]).reshape(self.S, self.Np) / s
            if cutoff is not None and T_ref / math.sqrt(s) > cutoff:
                self._time_order.remove(axis)
                self._time_order.insert(0, axis)
                return None
        if np.all(np.isinf(sigmas)):
            return None
        axis_T = T_ref / np.sqrt(sigmas)
        slowest = int(np.argmax(axis_T))
        self._time_order.remove(slowest)
        self._time_order.insert(0, slowest)
        T = float(axis_T.max())
        if not (math.isfinite(T) and T > 0.0):
            return None
        if self.bounds.higher:
            return self._minimum_time_higher(d_ref / T_ref, T)
        return MinimumTime(T, d_ref * (T / T_ref), (float(axis_T[0]), float(axis_T[1]), float(axis_T[2])), cps)

    def _minimum_time_higher(self, q: Array, T_low: float, rtol: float = 2e-3) -> MinimumTime | None:
        """Minimum T for durations q T with jerk/snap limits: bisection with the LP above the SOCP's bound.

        The SOCP ignores the jerk and snap rows (they are not convex in (y, sigma)), so its T is a
        lower bound; feasibility stays monotone in T (stretching scales the r-th derivative by
        (T/T')^r), so a bracket [T_low, T_high] is grown by 1.5 and halved to ``rtol``.
        """
        lo_T, hi_T = T_low, T_low
        if not self.feasible(q * hi_T):
            while True:
                lo_T, hi_T = hi_T, hi_T * 1.5
                if hi_T > MAX_BRACKET_FACTOR * T_low:
                    return None
                if self.feasible(q * hi_T):
                    break
            while hi_T - lo_T > rtol * hi_T:
                mid = 0.5 * (lo_T + hi_T)
                if self.feasible(q * mid):
                    hi_T = mid
                else:
                    lo_T = mid
        cps = self.solve(q * hi_T, effort=False)
        if cps is None:
            return None
        return MinimumTime(hi_T, q * hi_T, (hi_T, hi_T, hi_T), cps)

    def violation(self, control_points: Array, durations: Array, axes: tuple[int, ...] = (0, 1, 2)) -> float:
        """Largest violation of the constraints by these control points beyond rounding (<= 0: none).

        Boxes and end
        conditions in metres with 1e-9 m slack; derivative bounds relative, with 1e-9 slack;
        junctions relative to the r-th differences, with 1e-8 slack. Used to accept a solver's
        answer without trusting it."""
        ax = list(axes)
        c = np.asarray(control_points, dtype=float)[:, :, ax]
        d = np.asarray(durations, dtype=float)
        flat = c.reshape(-1, len(ax))
        tol_m, tol_rel = 1e-9, 1e-9
        worst = [float(np.max(self._LO[:, ax] - flat)) - tol_m, float(np.max(flat - self._HI[:, ax])) - tol_m]
        worst.append(float(np.max(np.abs(c[0, :4] - self.waypoints[0, ax]))) - tol_m)
        k = self.final_rest_order
        worst.append(float(np.max(np.abs(np.diff(c[-1, -(k + 1) :], axis=0)))) - tol_m)
        n = self.n
        b = self.bounds
        vel = np.abs(np.diff(c, axis=1)) * n / d[:, None, None]
        worst.append(float(np.max(vel / b.v[ax])) - 1.0 - tol_rel)
        acc = np.diff(c, n=2, axis=1) * falling_factorial(n, 2) / d[:, None, None] ** 2
        worst.append(float(np.max(acc / b.hi[ax])) - 1.0 - tol_rel)
        worst.append(float(np.max(acc / b.lo[ax])) - 1.0 - tol_rel)
        for r, bound in b.higher.items():
            der = np.abs(np.diff(c, n=r, axis=1)) * falling_factorial(n, r) / d[:, None, None] ** r
            worst.append(float(np.max(der / bound[ax])) - 1.0 - tol_rel)
        for order in range(CONTINUITY_ORDER + 1):
            if self.S < 2:
                break
            end = np.diff(c[:-1], n=order, axis=1)[:, -1] if order else c[:-1, -1]
            start = np.diff(c[1:], n=order, axis=1)[:, 0] if order else c[1:, 0]
            rho = (d[1:] / d[:-1])[:, None] ** order
            scale = 1.0 + np.abs(start)
            worst.append(float(np.max(np.abs(end * rho - start) / scale)) - 1e-8)
        return max(worst)
