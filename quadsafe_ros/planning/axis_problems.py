"""The compiled cvxpy problems of one tube shape (thesis 3.2), shared by every tube of that shape.

:class:`AxisProblems` holds, for S segments of Np control points, the per-axis feasibility LP,
effort LP and minimum-time SOCP of :mod:`~quadsafe_ros.planning.bezier_lp` with everything that
differs between tubes (boxes, p0), time scales and allocations (duration-dependent bounds,
junction ratios) as cvxpy Parameters (DPP). :func:`axis_problems` keeps one per shape per
process, so cvxpy compiles each problem once per shape. A tube of fewer segments can be solved on a
larger shape (:meth:`AxisProblems.axis_vector`, :meth:`AxisProblems.duration_vector`: padding, one
compilation for the candidate tubes of a plan), with exactly its own feasible set and optimum.
:class:`EqualityProjector` is the least-norm projection onto the equality constraints used to polish
a solver's answer. cvxpy is imported here and in bezier_lp only.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.linalg
import scipy.sparse as sp

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.trajectories.bezier import difference_matrix, falling_factorial
from quadsafe_ros.values import Array

__all__ = [
    "CONTINUITY_ORDER",
    "SHAPE_CACHE_SIZE",
    "AxisProblems",
    "EqualityProjector",
    "axis_problems",
    "clear_shape_cache",
    "equality_projector",
]


CONTINUITY_ORDER = 4
"""C^4 junctions: the controller uses p_d up to snap (2.26)-(2.27)."""


def _junction_maps(S: int, Np: int) -> list[tuple[sp.csr_matrix, sp.csr_matrix]]:
    """Per order r = 0..4, (E_r, F_r): row j of E_r takes the r-th difference at the end of segment j,
    row j of F_r the one at the start of segment j + 1 (shape (S - 1, S Np))."""
    n = Np - 1
    junctions: list[tuple[sp.csr_matrix, sp.csr_matrix]] = []
    shape = (max(S - 1, 0), S * Np)
    rows_j = np.arange(S - 1)
    for order in range(CONTINUITY_ORDER + 1):
        dm = difference_matrix(Np, order)
        k = np.arange(order + 1)
        # Row j: the last order + 1 points of segment j, and the first order + 1 of segment j + 1.
        r_idx = np.repeat(rows_j, order + 1)
        e_cols = (rows_j[:, None] * Np + n - order + k[None, :]).ravel()
        f_cols = ((rows_j[:, None] + 1) * Np + k[None, :]).ravel()
        e_end = sp.csr_matrix((np.tile(dm[-1][n - order :], S - 1), (r_idx, e_cols)), shape=shape)
        f_start = sp.csr_matrix((np.tile(dm[0][: order + 1], S - 1), (r_idx, f_cols)), shape=shape)
        junctions.append((e_end, f_start))
    return junctions


class AxisProblems:
    """The per-axis problems of one tube shape (S segments, Np points), sharing their Parameters.

    * ``feasibility``: the constraints of thesis 3.2 for one axis with zero objective;
    * ``effort``: the same with the acceleration-effort objective;
    * ``min_time``: the minimum-time SOCP of the module docstring (variables y, sigma) for
      the reference durations whose bounds fill the same parameters.

    The Parameters come in two groups, filled together (:meth:`fill`): one axis's boxes, p0 and bounds
    (:meth:`axis_vector`) and the durations' scales, effort weights and junction ratios
    (:meth:`duration_vector`).

    Padding (a tube of S' < S segments on this shape): segments S'..S-1 sit in the final point's box
    with the last real duration; the junction after segment S' - 1 imposes the real end's rest
    (r-th differences zero for r <= final_rest_order, weight ``phi`` = 0 on the padding's side) and
    leaves its higher orders free (ratio 0). The padding can then stay at the real end point, and
    a padded solution's first S' segments are a solution of the tube's own problem and conversely.
    """

    def __init__(self, S: int, Np: int, final_rest_order: int, higher: tuple[int, ...] = ()) -> None:
        n = Np - 1
        eye_s = sp.identity(S, format="csr")
        D1 = sp.kron(eye_s, sp.csr_matrix(difference_matrix(Np, 1)), format="csr")
        D2 = sp.kron(eye_s, sp.csr_matrix(difference_matrix(Np, 2)), format="csr")
        junctions = _junction_maps(S, Np)
        self.S, self.Np, self.n = S, Np, n
        self._rest = final_rest_order
        self.compiled: set[tuple[int, str]] = set()  # (problem, solver) pairs already compiled
        self.owner: dict[tuple[int, str], object] = {}  # (problem, solver) -> the BezierLP that solved it last
        self._filled: dict[str, object] = {}  # Parameter group -> key of the values it holds (fill)

        # One value per segment, spread over its rows by a constant 0/1 matrix (PER_SEGMENT): cvxpy's
        # DPP compilation builds one slice per parameter entry, so S entries compile ~Np times faster
        # than S Np. The boxes have S + 1 entries: the last control point also lies in the last box.
        box_rows = np.repeat(np.arange(S), Np)
        box_rows[-1] = S
        self._box_map = sp.csr_matrix((np.ones(S * Np), (np.arange(S * Np), box_rows)), shape=(S * Np, S + 1))
        self.higher = tuple(higher)
        J = max(S - 1, 0)
        self.lo = cp.Parameter(S + 1, name="box_lower")
        self.hi = cp.Parameter(S + 1, name="box_upper")
        self.p0 = cp.Parameter(name="p0")
        # Derivative bounds in physical units (m/s, m/s^2): the rows are scaled by n / delta_i
        # and n (n - 1) / delta_i^2 so the solver's absolute tolerances mean the same on
        # every segment, however short.
        self.s1 = cp.Parameter(S, nonneg=True, name="velocity_scale")
        self.s2 = cp.Parameter(S, nonneg=True, name="acceleration_scale")
        self.vb = cp.Parameter(nonneg=True, name="v_bound")
        self.alo = cp.Parameter(nonpos=True, name="a_lower")
        self.ahi = cp.Parameter(nonneg=True, name="a_upper")
        # The effort weights n / delta_i (module docstring of bezier_lp) are the velocity scales.
        self.weights = self.s1
        # Optional jerk (order 3) and snap (order 4) limits: rows scaled by n!/(n-r)!/delta_i^r.
        self.s_high = {r: cp.Parameter(S, nonneg=True, name=f"scale_order{r}") for r in self.higher}
        self.b_high = {r: cp.Parameter(nonneg=True, name=f"bound_order{r}") for r in self.higher}
        # No junctions with one segment; cvxpy < 1.7 refuses zero-size parameters. (One Parameter
        # for all of these, sliced, would be validated once per fill, but compiles ~50 % slower.)
        self.rho = (
            [cp.Parameter(J, nonneg=True, name=f"rho_pow{k}") for k in range(1, CONTINUITY_ORDER + 1)] if J else []
        )
        self.phi = cp.Parameter(J, nonneg=True, name="rest_weight") if J else None
        self.D_high = {r: sp.kron(eye_s, sp.csr_matrix(difference_matrix(Np, r)), format="csr") for r in self.higher}
        spread = {r: sp.kron(eye_s, np.ones((Np - r, 1)), format="csr") for r in {1, 2, *self.higher}}

        def common(x: cp.Variable, scale: cp.Expression | float) -> list[Any]:
            last = S * Np - 1
            lo, hi = self._box_map @ self.lo, self._box_map @ self.hi
            cons: list[Any] = [
                x >= lo * scale if not isinstance(scale, float) else x >= lo,
                x <= hi * scale if not isinstance(scale, float) else x <= hi,
                x[0:4] == (self.p0 * scale if not isinstance(scale, float) else self.p0),
                x[last - final_rest_order : last] == x[last - final_rest_order + 1 : last + 1],
            ]
            if J:
                e0, f0 = junctions[0]
                cons.append(e0 @ x == f0 @ x)
                for k, rho in enumerate(self.rho, start=1):
                    ek, fk = junctions[k]
                    # The rest orders weigh the start side by phi (0 only where padding begins).
                    start = cp.multiply(self.phi, fk @ x) if k <= final_rest_order else fk @ x
                    cons.append(cp.multiply(rho, ek @ x) == start)
            acc = cp.multiply(spread[2] @ self.s2, D2 @ x)
            cons += [acc >= self.alo, acc <= self.ahi]
            return cons

        def higher_rows(x: cp.Variable) -> list[Any]:
            out: list[Any] = []
            for r in self.higher:
                der = cp.multiply(spread[r] @ self.s_high[r], self.D_high[r] @ x)
                out += [der <= self.b_high[r], -der <= self.b_high[r]]
            return out

        self._higher_rows = higher_rows
        self._common = common
        self._spread = spread
        self._D1, self._D2 = D1, D2
        self.x = cp.Variable(S * Np, name="control_points")
        self._lp_cons: list[Any] | None = None
        self._feasibility: cp.Problem | None = None
        self._effort: cp.Problem | None = None
        self._min_time: cp.Problem | None = None
        self.y = cp.Variable(S * Np, name="scaled_control_points")
        self.sigma = cp.Variable(nonneg=True, name="sigma")

    def axis_vector(
        self, box_lo: Array, box_hi: Array, p0: float, v: float, a_lo: float, a_hi: float, higher: dict[int, float]
    ) -> dict[str, Any]:
        """The per-axis Parameter values for a tube of S' <= S segments: its S' + 1 box corners (each
        segment's box, then the final point's), p0 and one axis's bounds; padding gets the final point's box."""
        s = box_lo.shape[0] - 1
        if not 1 <= s <= self.S or box_hi.shape != box_lo.shape:
            raise ParameterError("segments", f"a tube of {s} segments does not fit a shape of {self.S}")
        pad = self.S - s
        out: dict[str, Any] = {
            "lo": np.concatenate([box_lo[:s], np.repeat(box_lo[-1:], pad + 1)]),
            "hi": np.concatenate([box_hi[:s], np.repeat(box_hi[-1:], pad + 1)]),
            "p0": p0,
            "vb": v,
            "alo": a_lo,
            "ahi": a_hi,
        }
        out.update({f"b_high{r}": higher[r] for r in self.higher})
        return out

    def duration_vector(self, durations: Array) -> dict[str, Any]:
        """The duration-dependent Parameter values for the S' <= S durations of a tube (padding: class docstring)."""
        s = durations.shape[0]
        if not 1 <= s <= self.S:
            raise ParameterError("segments", f"a tube of {s} segments does not fit a shape of {self.S}")
        n, S = self.n, self.S
        d = np.concatenate([durations, np.repeat(durations[-1:], S - s)])
        out: dict[str, Any] = {"s1": n / d, "s2": falling_factorial(n, 2) / d**2}
        out.update({f"s_high{r}": falling_factorial(n, r) / d**r for r in self.higher})
        if S > 1:
            ratio = d[1:] / d[:-1]
            rho = [ratio**k for k in range(1, CONTINUITY_ORDER + 1)]
            phi = np.ones(S - 1)
            if s < S:  # the junction into the padding: the real end at rest, its higher orders free
                phi[s - 1] = 0.0
                for k in range(1, CONTINUITY_ORDER + 1):
                    rho[k - 1][s - 1] = 1.0 if k <= self._rest else 0.0
            out.update({f"rho{k}": rho[k - 1] for k in range(1, CONTINUITY_ORDER + 1)})
            out["phi"] = phi
        return out

    def _parameter(self, name: str) -> cp.Parameter:
        if name.startswith("rho"):
            return self.rho[int(name[3:]) - 1]
        if name.startswith("s_high"):
            return self.s_high[int(name[6:])]
        if name.startswith("b_high"):
            return self.b_high[int(name[6:])]
        par: cp.Parameter = getattr(self, name)
        return par

    def fill(self, group: str, key: object, values: Any) -> None:
        """Set the Parameters of ``values()`` (:meth:`axis_vector` or :meth:`duration_vector`'s dictionary)
        unless ``group`` already holds the values made for ``key``.

        ``key`` identifies the values (the caller's LP and axis, or the durations' bytes); a group
        assigned under the same key is left alone, since cvxpy validates every assignment.
        """
        if self._filled.get(group) == key:
            return
        for name, value in values().items():
            self._parameter(name).value = value
        self._filled[group] = key

    # The problems are built on first use: cvxpy's DPP compilation is the costly part of a
    # first solve, and a growth-rule-only synthesis never needs the effort LP or the SOCP.
    def _lp_constraints(self) -> list[Any]:
        if self._lp_cons is None:
            cons = self._common(self.x, 1.0)
            vel = cp.multiply(self._spread[1] @ self.s1, self._D1 @ self.x)
            self._lp_cons = cons + [vel <= self.vb, -vel <= self.vb] + self._higher_rows(self.x)
        return self._lp_cons

    @property
    def feasibility(self) -> cp.Problem:
        if self._feasibility is None:
            self._feasibility = cp.Problem(cp.Minimize(0), self._lp_constraints())
        return self._feasibility

    @property
    def effort(self) -> cp.Problem:
        if self._effort is None:
            self._effort = cp.Problem(
                cp.Minimize((self._spread[2] @ self.weights) @ cp.abs(self._D2 @ self.x)), self._lp_constraints()
            )
        return self._effort

    @property
    def min_time(self) -> cp.Problem:
        """The minimum-time SOCP without the jerk and snap rows (they are not convex in y, sigma)."""
        if self._min_time is None:
            cons = self._common(self.y, self.sigma)
            # |v| <= vb sqrt(sigma) as two row blocks on one hypograph variable (cp.abs would add a
            # variable and a row per velocity point to every solve).
            vel = cp.multiply(self._spread[1] @ self.s1, self._D1 @ self.y)
            root = cp.Variable(nonneg=True, name="sqrt_sigma")
            cons += [root <= cp.sqrt(self.sigma), vel <= self.vb * root, -vel <= self.vb * root]
            self._min_time = cp.Problem(cp.Maximize(self.sigma), cons)
        return self._min_time


class EqualityProjector:
    """The equality constraints of a tube of S segments (Np points) and the least-norm projection onto them."""

    def __init__(self, S: int, Np: int, final_rest_order: int) -> None:
        self._S, self._Np, self._rest = S, Np, final_rest_order
        self._junctions = _junction_maps(S, Np)
        self._key: bytes | None = None
        self._proj: tuple[sp.csr_matrix, Any, Array] = (sp.csr_matrix((0, 0)), None, np.zeros(0))
        self.transpose = sp.csr_matrix((0, 0))  # A^T of the last matrices(), as CSR (scipy's .T builds one per call)

    def matrices(self, durations: Array) -> tuple[sp.csr_matrix, Any, Array]:
        """(A, Cholesky factor of A A^T, b without p0) of the equality constraints for these durations.

        Rows: the first four control points equal p0 (b holds 1 there, scaled by p0 by the
        caller), the last ``final_rest_order`` + 1 are equal, and the five junction orders,
        which depend on the durations only through their ratios (the cache key, shared by the
        three axes and by a curve stretched in time). A is sparse and the factor is SciPy's
        (numpy's threaded BLAS costs more than these small products on a busy machine).
        """
        ratios = durations[1:] / durations[:-1] if durations.shape[0] > 1 else np.zeros(0)
        key = np.round(ratios, 12).tobytes()
        if self._key != key:
            S, Np, k = self._S, self._Np, self._rest
            N = S * Np
            rows = [sp.eye(4, N, format="csr")]
            last = N - 1
            rows.append(sp.eye(k, N, last - k, format="csr") - sp.eye(k, N, last - k + 1, format="csr"))
            if S > 1:
                for order, (e, f) in enumerate(self._junctions):
                    rows.append(sp.diags(ratios**order) @ e - f)
            A = sp.vstack(rows, format="csr")
            b = np.zeros(A.shape[0])
            b[:4] = 1.0
            # Rows are independent (C^4 junctions touch 5 points at each end of a segment,
            # the start 4, the end <= 4, and a segment has >= 10): A A^T is positive definite.
            factor = scipy.linalg.cho_factor((A @ A.T).toarray())
            self._key, self._proj = key, (A, factor, b)
            self.transpose = A.T.tocsr()
        return self._proj

    def project(self, x: Array, p0: float, durations: Array) -> Array:
        """Least-norm correction of one axis's control points onto the equality constraints.

        Interior-point solvers meet the equalities (initial p0, final rest, junctions) to
        about 1e-10 m, which the r-th derivative scales by ~n^r / delta^r; this projection
        x - A^T (A A^T)^-1 (A x - b) makes them hold to rounding. The correction is far
        smaller than the relative tightening of the derivative bounds.
        """
        A, factor, b = self.matrices(durations)
        return np.asarray(x - self.transpose @ scipy.linalg.cho_solve(factor, A @ x - b * p0))


SHAPE_CACHE_SIZE = 8
"""Compiled problems kept per process, one entry per tube shape (segments, control points, rest order, limits)."""

_SHAPES: OrderedDict[tuple[int, int, int, tuple[int, ...]], AxisProblems] = OrderedDict()
_PROJECTORS: OrderedDict[tuple[int, int, int], EqualityProjector] = OrderedDict()


def axis_problems(S: int, Np: int, final_rest_order: int, higher: tuple[int, ...] = ()) -> AxisProblems:
    """The parametrised problems of one tube shape, compiled once per process (an LRU cache).

    Everything that differs between two tubes of the same shape (the boxes, p0) and between two
    time scales or allocations (the duration-dependent bounds, the junction ratios) is a cvxpy
    Parameter (DPP: ``problem.is_dpp()``), so a second tube of the same shape, or a re-plan,
    re-fills numbers and skips cvxpy's compilation, which dominates these small problems.
    At most SHAPE_CACHE_SIZE shapes are kept.
    """
    key = (S, Np, final_rest_order, tuple(higher))
    problems = _SHAPES.get(key)
    if problems is None:
        problems = AxisProblems(S, Np, final_rest_order, tuple(higher))
        _SHAPES[key] = problems
        while len(_SHAPES) > SHAPE_CACHE_SIZE:
            _SHAPES.popitem(last=False)
    else:
        _SHAPES.move_to_end(key)
    return problems


def equality_projector(S: int, Np: int, final_rest_order: int) -> EqualityProjector:
    """The :class:`EqualityProjector` of a tube of S segments (an LRU cache like :func:`axis_problems`)."""
    key = (S, Np, final_rest_order)
    proj = _PROJECTORS.get(key)
    if proj is None:
        proj = _PROJECTORS[key] = EqualityProjector(S, Np, final_rest_order)
        while len(_PROJECTORS) > SHAPE_CACHE_SIZE:
            _PROJECTORS.popitem(last=False)
    else:
        _PROJECTORS.move_to_end(key)
    return proj


def clear_shape_cache() -> None:
    """Forget every compiled problem (the next plan compiles again, as a fresh process would)."""
    _SHAPES.clear()
    _PROJECTORS.clear()
