"""A straightforward reference planner for bench_planner: one RRT tube, one LP per axis at a fixed T.

The peer that issue 14 measures against ("a per-axis HiGHS reference planner, about 58 ms for
tube + Algorithm 2"): the thesis's tube (Algorithm 1 with the scenario's seed, shortest path),
then the LP of thesis 3.2 (the same constraints as quadsafe_ros.planning.bezier_lp: containment,
C^4 junctions with the duration ratios, initial (p, v, a, j) = (p0, 0, 0, 0), final rest to third
order, |p_dot| <= v_max - L_v, (4.34) and Corollary 3 on the derivative control points) built as
sparse matrices and solved axis by axis with scipy.optimize.linprog(method="highs"), no
objective, at T = T0 with the thesis's allocation q ~ length, grown by alpha_T until feasible
(Algorithm 2's loop, without any shorter-time search). Written for the benchmark only: its
plans are checked by the same independent verifier, and a plan that fails is reported as such.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from quadsafe_ros.planning.bezier_lp import DerivativeBounds
from quadsafe_ros.planning.safe_tube import SafeTube
from quadsafe_ros.trajectories.bezier import difference_matrix, falling_factorial

TIGHTEN = 1e-6  # relative tightening of the derivative bounds (HiGHS's feasibility tolerance is absolute)


@dataclass
class ReferenceResult:
    control_points: np.ndarray  # (S, Np, 3)
    durations: np.ndarray
    T: float
    solves: int
    growth_steps: int


def _axis_lp(
    lo: np.ndarray, hi: np.ndarray, p0: float, d: np.ndarray, Np: int, v: float, a_lo: float, a_hi: float
) -> np.ndarray | None:
    """One axis's LP (variables: the S*Np control points); None when infeasible."""
    S = d.shape[0]
    n = Np - 1
    N = S * Np
    D1 = sp.kron(sp.identity(S), sp.csr_matrix(difference_matrix(Np, 1)), format="csr")
    D2 = sp.kron(sp.identity(S), sp.csr_matrix(difference_matrix(Np, 2)), format="csr")
    s1 = sp.diags(np.repeat(n / d, Np - 1))
    s2 = sp.diags(np.repeat(falling_factorial(n, 2) / d**2, Np - 2))
    V = s1 @ D1
    A2 = s2 @ D2
    shrink = 1.0 - TIGHTEN
    A_ub = sp.vstack([V, -V, A2, -A2], format="csr")
    b_ub = np.concatenate(
        [
            np.full(V.shape[0], v * shrink),
            np.full(V.shape[0], v * shrink),
            np.full(A2.shape[0], a_hi * shrink),
            np.full(A2.shape[0], -a_lo * shrink),
        ]
    )
    rows: list[sp.spmatrix] = [sp.eye(4, N, format="csr")]
    rhs = [np.full(4, p0)]
    last = N - 1
    rows.append(sp.eye(3, N, last - 3, format="csr") - sp.eye(3, N, last - 2, format="csr"))
    rhs.append(np.zeros(3))
    for order in range(5):
        dm = difference_matrix(Np, order)
        e = sp.lil_matrix((S - 1, N))
        f = sp.lil_matrix((S - 1, N))
        for j in range(S - 1):
            e[j, j * Np + n - order : (j + 1) * Np] = dm[-1][n - order :]
            f[j, (j + 1) * Np : (j + 1) * Np + order + 1] = dm[0][: order + 1]
        rho = (d[1:] / d[:-1]) ** order
        rows.append(sp.diags(rho) @ e.tocsr() - f.tocsr())
        rhs.append(np.zeros(S - 1))
    A_eq = sp.vstack(rows, format="csr")
    b_eq = np.concatenate(rhs)
    res = linprog(
        np.zeros(N), A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=np.column_stack([lo, hi]), method="highs"
    )
    return np.asarray(res.x) if res.status == 0 else None


def reference_plan(
    tube: SafeTube, bounds: DerivativeBounds, control_points: int, T0: float, alpha_T: float, max_steps: int = 200
) -> ReferenceResult | None:
    """Algorithm 2's growth loop on one tube with one scipy HiGHS LP per axis (module docstring)."""
    w, r = tube.waypoints, tube.radii
    S = w.shape[0] - 1
    Np = control_points
    LO = np.repeat((w - r)[:S], Np, axis=0)
    HI = np.repeat((w + r)[:S], Np, axis=0)
    LO[-1] = np.maximum(LO[-1], (w - r)[S])
    HI[-1] = np.minimum(HI[-1], (w + r)[S])
    lengths = np.linalg.norm(np.diff(w, axis=0), axis=1)
    q = np.maximum(lengths, 1e-3 * max(float(lengths.mean()), 1e-9))
    q = q / q.sum()
    solves = 0
    for k in range(max_steps):
        T = T0 * alpha_T**k
        d = q * T
        out = np.empty((S, Np, 3))
        ok = True
        for axis in range(3):
            solves += 1
            x = _axis_lp(
                LO[:, axis], HI[:, axis], float(w[0, axis]), d, Np, bounds.v[axis], bounds.lo[axis], bounds.hi[axis]
            )
            if x is None:
                ok = False
                break
            out[:, :, axis] = x.reshape(S, Np)
        if ok:
            return ReferenceResult(out, d, T, solves, k)
        if not math.isfinite(T):
            break
    return None
