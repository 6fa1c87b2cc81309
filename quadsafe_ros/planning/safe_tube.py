"""Safe tube of boxes by the modified RRT (thesis 3.1.2, Algorithm 1) and a shortest path.

Sets (all with the infinity-norm margin p_safe = ``margin``, normally the certified L_p):

- shrunk domain        X~_o = X_o - p_safe B_inf                      (3.1)
- inflated obstacles   X~_u^(i) = [[x_u^(i), x_u^(i)']] + p_safe B_inf  (3.2), X~_u their union (3.3)
- shrunk target        X~_t = X_t - p_safe B_inf                      (3.4)

The result is waypoints p_0..p_N and radii r_0..r_N meeting (3.7):

    p_0 = start,   p_{i+1} in p_i + [[-r_i, r_i]],   p_i + [[-r_i, r_i]] in X~_o minus int(X~_u),
    p_N + [[-r_N, r_N]] in X~_t.

Every box, the last included, lies in the shrunk domain and meets no inflated obstacle's interior
(a box may touch an inflated obstacle's face, which (3.7) read with the closed X~_u forbids;
the tracking error stays within p_safe, so a touching box still keeps the vehicle out of the
interior of the real obstacle X_u^(i), at worst on its boundary; only a start on such a face
or a degenerate safe box produces one, since alpha < 1 keeps every other box strictly clear). The claims hold exactly in floating point, not
within a tolerance: every radius is rounded down until ``p - r`` and ``p + r`` (the way every
consumer rebuilds a box) satisfy them.

Safe box R(y) (the sampling region of Algorithm 1). The thesis defines
R(y, X~_o, X~_u, alpha) = H(y, X~_o) intersected with S(y, X~_u^(i), alpha) for every i, with
H(v, [[a, b]]) = v + [[-r_H, r_H]], r_H = radius([[a, b]]) - |center([[a, b]]) - v|, the largest
box centred at v inside [[a, b]], and S(x, [[a, b]], alpha) a *Euclidean* ball of radius
alpha d_i about x, where d_i = ||x - ClosestPoint(x, X~_u^(i))||_inf. The intersection with a
ball is not a box, and the tube (3.7) needs boxes centred at the waypoints, so this module
reads S as a box region (``region`` argument of :func:`safe_radius`):

- ``"slab"`` (default): S_i = {z : |z_k - x_k| <= alpha d_i} for the axis k along which x is
  farthest from X~_u^(i) (the axis attaining the inf-norm distance d_i), and S_i = R^3 when H
  alone already clears X~_u^(i) along some axis (r_H,k <= alpha times the separation along k).
  The box then stops short of each obstacle along one axis, a distance >= (1 - alpha) times the
  separation, so it avoids the obstacle whatever its extent on the other axes. This keeps the
  boxes as large as the distances d_i certify (wide along corridors, not just across them), and
  is the default because larger boxes mean fewer of them.
- ``"cube"``: S_i = x + alpha d_i B_inf, the ball of the text taken in the inf-norm (a subset
  of the slab); the conservative literal reading.

Either way R(y) is a box centred at y, inside X~_o, disjoint from every inflated obstacle.

Termination and path. The tree grows as in Algorithm 1 (uniform samples of X~_o minus X~_u,
then samples of X~_t once more than C_sample N_sample vertices exist; nearest vertex by the
inf-norm distance from the sample to its safe box; the new vertex is ClosestPoint (3.8) of the
sample on that box) until a vertex lands in X~_t. Then a shortest path is taken over the graph
in which vertex j is a successor of vertex i when x_j lies in R(x_i) (so every tree edge is in
it, and so are the shortcuts), weighted by the Euclidean distance between vertices. The last
waypoint is defined as follows: a vertex x_i whose safe box meets X~_t may end the path, the
last box being R(x_i) intersected with X~_t and p_N its centre. This box lies in X~_t, in the
previous box (so p_N is in it) and hence in the safe set; it is usually much larger than a box
centred at the vertex that entered the target, which gives the trajectory room to stop.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.files.scenario import Scenario, check_margin
from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.parameters import PlannerParams
from quadsafe_ros.values import Array

Region = Literal["slab", "cube"]

__all__ = [
    "THIN_RADIUS",
    "NoPathFound",
    "RRTTree",
    "SafeTube",
    "closest_point",
    "grow_tree",
    "safe_radius",
    "safe_tube",
    "tree_tube",
    "tube_invariants",
]

_AXES = np.arange(3)
_BATCH = 64  # samples drawn per call to the generator (a constant, so results depend on the seed only)
_PASS_MAX = 16  # samples per speculative pass of the RRT (see safe_tube)
_EARLIER = np.tril(np.ones((_PASS_MAX, _PASS_MAX), dtype=bool), k=-1)  # [k, k']: k' before k


def _pass_size(n: int) -> int:
    """Samples per pass with n vertices: a sample picks a box made in the same pass with
    probability of about (pass size) / n, so passes grow like sqrt(n)."""
    return max(1, min(_PASS_MAX, math.isqrt(n)))


@dataclass
class SafeTube:
    """Waypoints p_i (N+1, 3) and radii r_i (N+1, 3) of a safe tube (3.7); box i = p_i +- r_i.

    Boxes 0..N-1 hold the N trajectory segments (thesis 3.2); box N holds the final point.
    ``margin`` is the p_safe the tube was built for, ``vertices_explored`` the size of the RRT,
    ``wall_time_s`` the planning time.
    """

    waypoints: Array
    radii: Array
    margin: float
    vertices_explored: int
    wall_time_s: float

    @property
    def boxes(self) -> list[Box]:
        """Box i = waypoints[i] + [[-radii[i], radii[i]]]."""
        return [Box.from_center_radius(p, r) for p, r in zip(self.waypoints, self.radii, strict=True)]

    @property
    def n_boxes(self) -> int:
        return int(self.waypoints.shape[0])

    @property
    def lower(self) -> Array:
        """Lower corners p_i - r_i, (N+1, 3)."""
        return np.asarray(self.waypoints - self.radii)

    @property
    def upper(self) -> Array:
        """Upper corners p_i + r_i, (N+1, 3)."""
        return np.asarray(self.waypoints + self.radii)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``tube`` as a list of ``{center, radius}`` (PLAN.json), plus the figures."""
        return {
            "margin": self.margin,
            "tube": [
                {"center": [float(x) for x in p], "radius": [float(x) for x in r]}
                for p, r in zip(self.waypoints, self.radii, strict=True)
            ],
            "vertices_explored": self.vertices_explored,
            "wall_time_s": self.wall_time_s,
        }

    @classmethod
    def from_dict(cls, data: Any, where: str = "tube") -> SafeTube:
        """Inverse of :meth:`to_dict`; errors name ``where``."""
        if not isinstance(data, dict) or "tube" not in data or "margin" not in data:
            raise ParameterError(where, "must be a mapping with 'margin' and 'tube'")
        rows = data["tube"]
        if not isinstance(rows, list) or not rows:
            raise ParameterError(f"{where}.tube", "must be a non-empty list of {center, radius}")
        try:
            p = np.array([row["center"] for row in rows], dtype=float)
            r = np.array([row["radius"] for row in rows], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError(f"{where}.tube", f"each entry needs numeric 'center' and 'radius' ({exc})") from None
        if p.shape != (len(rows), 3) or r.shape != p.shape:
            raise ParameterError(f"{where}.tube", "center and radius must have 3 values each")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(r))) or np.any(r < 0):
            raise ParameterError(f"{where}.tube", "centers must be finite and radii finite and >= 0")
        margin = data["margin"]
        if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0 <= margin < math.inf:
            raise ParameterError(f"{where}.margin", f"must be a finite number >= 0, got {margin!r}")
        return cls(
            waypoints=p,
            radii=r,
            margin=float(margin),
            vertices_explored=int(data.get("vertices_explored", 0)),
            wall_time_s=float(data.get("wall_time_s", 0.0)),
        )


class NoPathFound(QuadsafeError):  # noqa: N818 - the name is the planner contract
    """The RRT used up ``max_vertices`` without a vertex in the shrunk target X~_t (3.4)."""

    def __init__(
        self,
        closest_distance: float,
        closest_vertex: ArrayLike,
        vertices_explored: int,
        margin: float,
        source: str,
        reason: str = "",
    ) -> None:
        self.closest_distance = float(closest_distance)
        self.closest_vertex = np.asarray(closest_vertex, dtype=float)
        self.vertices_explored = int(vertices_explored)
        self.margin = float(margin)
        self.source = source
        self.reason = reason
        v = ", ".join(f"{x:.4g}" for x in self.closest_vertex)
        super().__init__(
            f"{source}: no safe tube to the target shrunk by the margin {self.margin:.6g} m within "
            f"{self.vertices_explored} vertices{reason}; closest approach {self.closest_distance:.4g} m "
            f"(inf-norm) at vertex [{v}]. Raise planner.max_vertices, lower the margin, or check "
            f"that the target is reachable."
        )

    def __reduce__(self) -> tuple[type[NoPathFound], tuple[Any, ...]]:
        return (
            type(self),
            (self.closest_distance, self.closest_vertex, self.vertices_explored, self.margin, self.source, self.reason),
        )


def closest_point(x: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> Array:
    """ClosestPoint(x, [[a, b]]) (3.8), vectorised over leading axes.

    (3.8) keeps x_i when a_i <= x_i <= b_i and otherwise returns c_i + r_i sgn(x_i - c_i), i.e.
    the face of the box on the side of x: that is exactly clipping x to [a_i, b_i], which is how
    it is computed (and which keeps the result inside the box in floating point).
    """
    return np.minimum(np.maximum(np.asarray(x, dtype=float), lower), upper)


def _round_down(p: Array, r: Array, lo: Array, hi: Array) -> Array:
    """Largest r' <= r with p - r' >= lo and p + r' <= hi in floating point (p in [lo, hi]), elementwise."""
    r = np.maximum(r, 0.0)
    for _ in range(64):
        bad = (p - r < lo) | (p + r > hi)
        if not bad.any():
            return r
        r = np.where(bad, np.nextafter(r, 0.0), r)
    return np.where(bad, 0.0, r)  # unreachable in practice: r = 0 always fits since lo <= p <= hi


def safe_radius(
    y: ArrayLike,
    domain_lo: ArrayLike,
    domain_hi: ArrayLike,
    obstacles_lo: ArrayLike,
    obstacles_hi: ArrayLike,
    alpha: float,
    region: Region = "slab",
) -> Array:
    """Radius of the safe box R(y, X~_o, X~_u, alpha) of Algorithm 1 (the box is y +- radius).

    ``domain_*`` are the corners of X~_o (3.1) and ``obstacles_*`` the (N_u, 3) corners of the
    inflated obstacles (3.2); y must lie in X~_o and in no obstacle's interior. The radius is
    min(r_H, the S limits) with r_H = radius(X~_o) - |center(X~_o) - y| (H of Algorithm 1) and
    S read as a slab or an inf-norm cube (module docstring), then rounded down if need be so
    that the box rebuilt as y +- radius provably stays in X~_o and off every obstacle.
    """
    if region not in ("slab", "cube"):
        raise ParameterError("region", f"must be 'slab' or 'cube', got {region!r}")
    yv = np.asarray(y, dtype=float)
    dlo = np.asarray(domain_lo, dtype=float)
    dhi = np.asarray(domain_hi, dtype=float)
    olo = np.asarray(obstacles_lo, dtype=float).reshape(-1, 3)
    ohi = np.asarray(obstacles_hi, dtype=float).reshape(-1, 3)
    if yv.shape != (3,) or not np.all((yv >= dlo) & (yv <= dhi)):
        raise ParameterError("y", f"must be a point of the domain [{dlo.tolist()}, {dhi.tolist()}], got {yv.tolist()}")
    if np.any(np.all((yv > olo) & (yv < ohi), axis=1)):
        raise ParameterError("y", f"{yv.tolist()} is inside an obstacle: no safe box exists")
    return _safe_radii(yv[None, :], dlo, dhi, olo, ohi, float(alpha), region == "slab")[0]


def _safe_radii(Y: Array, dlo: Array, dhi: Array, olo: Array, ohi: Array, alpha: float, slab: bool) -> Array:
    """:func:`safe_radius` of K validated points Y (K, 3) at once, vectorised over points and obstacles."""
    # H(y, X~_o): radius - |center - y| = min(y - a, b - y) componentwise.
    r = np.minimum(Y - dlo, dhi - Y)
    np.maximum(r, 0.0, out=r)
    if olo.shape[0] == 0:
        ok = ((Y - r) >= dlo).all(axis=1) & ((Y + r) <= dhi).all(axis=1)
        if not ok.all():
            r[~ok] = _round_down(Y[~ok], r[~ok], dlo, dhi)
        return r
    Yb = Y[:, None, :]
    gap = np.maximum(Yb - ohi, olo - Yb)  # (K, N_u, 3) per-axis separation (>= 0: on one side)
    # alpha * separation, the half-width S_i allows along each axis (-1 where y is not clear of it).
    G = np.where(gap >= 0.0, alpha * gap, -1.0)
    if slab:
        # An obstacle that H already clears along some axis constrains nothing; every other one
        # limits the axis attaining its inf-norm distance d_i = max_k gap_ik (3.8).
        unsat: NDArray[np.bool_] = np.all(r[:, None, :] > G, axis=2)
        chosen = (G.argmax(axis=2)[..., None] == _AXES) & unsat[..., None]
        limit = np.where(chosen, G, np.inf).min(axis=1)
        np.minimum(r, np.maximum(limit, 0.0), out=r)
    else:
        np.minimum(r, np.maximum(G.max(axis=2).min(axis=1), 0.0)[:, None], out=r)  # alpha min_i d_i
    lo, hi = Y - r, Y + r
    # Exact check as every consumer rebuilds the box: inside X~_o, and for every obstacle an axis
    # on which the box ends at or before the obstacle's face. Fails only by rounding (or when
    # alpha d is below an ulp); then round r down against the faces of the axis with most slack.
    ok = (
        (lo >= dlo).all(axis=1)
        & (hi <= dhi).all(axis=1)
        & np.all(np.any((hi[:, None, :] <= olo) | (lo[:, None, :] >= ohi), axis=2), axis=1)
    )
    bad = np.nonzero(~ok)[0]
    if bad.size:
        # All failing points at once (a third of the vertices: ClosestPoint puts them on a face),
        # elementwise the same as one point at a time.
        y, Gi, ri = Y[bad], G[bad], r[bad]
        sep = np.argmax(Gi - ri[:, None, :], axis=2)[..., None] == _AXES
        yb = y[:, None, :]
        is_above = (olo - yb) >= (yb - ohi)
        face_hi = np.where(sep & is_above, olo, np.inf).min(axis=1)
        face_lo = np.where(sep & ~is_above, ohi, -np.inf).max(axis=1)
        lo_lim = np.maximum(dlo, np.minimum(face_lo, y))
        hi_lim = np.minimum(dhi, np.maximum(face_hi, y))
        r[bad] = _round_down(y, ri, lo_lim, hi_lim)
    return r


def _free_samples(rng: np.random.Generator, lo: Array, hi: Array, olo: Array, ohi: Array) -> Iterator[Array]:
    """Uniform samples of X~_o minus int(X~_u) (Algorithm 1, line 4) by rejection, in batches.

    When the free set is too thin for rejection to find a point, the raw sample is used: it
    only steers the tree (the new vertex is its ClosestPoint on a safe box), so safety does not
    depend on it.
    """
    misses = 0
    while True:
        x = rng.uniform(lo, hi, size=(_BATCH, 3))
        if olo.shape[0]:
            hit = np.any(np.all((x[:, None, :] > olo) & (x[:, None, :] < ohi), axis=2), axis=1)
            free = x[~hit]
        else:
            free = x
        if free.shape[0] == 0:
            misses += 1
            free = x if misses >= 16 else free
        else:
            misses = 0
        yield from free


def _box_samples(rng: np.random.Generator, lo: Array, hi: Array) -> Iterator[Array]:
    """Uniform samples of X~_t (Algorithm 1, line 6), in batches."""
    while True:
        yield from rng.uniform(lo, hi, size=(_BATCH, 3))


def safe_tube(
    scenario: Scenario,
    margin: float,
    config: PlannerParams | None = None,
    *,
    region: Region = "slab",
    box_cost: float = 0.0,
    thin_cost: float = 0.0,
) -> SafeTube:
    """Safe tube (3.7) for ``scenario`` with p_safe = ``margin``, by Algorithm 1 and a shortest path.

    ``config`` defaults to ``scenario.planner`` (alpha, N_sample = max_vertices, C_sample, seed);
    ``region`` is the reading of the safe box (module docstring). The path over the tree
    minimises its Euclidean length plus ``box_cost`` metres per box: 0 (the default) gives the
    shortest path, a large value the fewest boxes (fewer Bezier segments, a slightly longer
    path). ``thin_cost`` (metres) is charged for entering a box per axis on which its radius is below
    THIN_RADIUS, in proportion to the shortfall: a thin box forces the trajectory to nearly stop on
    that axis (its control points must stay within the box), so paths through roomier boxes are
    faster to fly. The same arguments give the same tube. Raises
    :class:`~quadsafe_ros.files.scenario.ScenarioError` when the margin does not fit the scenario
    (:func:`~quadsafe_ros.files.scenario.check_margin`) and :class:`NoPathFound` when no vertex reaches
    the shrunk target within max_vertices.
    """
    t_start = time.perf_counter()
    for name, value in (("box_cost", box_cost), ("thin_cost", thin_cost)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
            raise ParameterError(name, f"must be a finite number >= 0 (metres), got {value!r}")
    tree = grow_tree(scenario, margin, config, region=region)
    return tree_tube(tree, float(box_cost), float(thin_cost), t_start)


def grow_tree(
    scenario: Scenario,
    margin: float,
    config: PlannerParams | None = None,
    *,
    region: Region = "slab",
    extend: float = 0.0,
    deadline: float | None = None,
) -> RRTTree:
    """Algorithm 1's tree until a vertex lands in the shrunk target (see :func:`safe_tube`).

    ``extend`` > 0 keeps growing it (uniform samples, the same rule for every new vertex) until it
    has (1 + extend) times the vertices it had then, at most max_vertices: every vertex and box is
    made as Algorithm 1 makes them, so the tube's guarantees (3.7) are unchanged, and the shortest
    path over the denser graph is shorter. Past ``deadline`` (a time.perf_counter() value) it stops:
    with the target reached it returns the tree so far, else it raises :class:`NoPathFound`.

    Raises :class:`~quadsafe_ros.files.scenario.ScenarioError` for a margin that does not fit the
    scenario and :class:`NoPathFound` when max_vertices are used up first.
    """
    cfg = scenario.planner if config is None else config
    if region not in ("slab", "cube"):
        raise ParameterError("region", f"must be 'slab' or 'cube', got {region!r}")
    check_margin(scenario, margin)
    m = float(margin)
    dom = scenario.domain.shrink(m)  # X~_o (3.1)
    tgt = scenario.target.shrink(m)  # X~_t (3.4)
    assert dom is not None and tgt is not None  # check_margin guarantees both
    dlo, dhi, tlo, thi = dom.lo, dom.hi, tgt.lo, tgt.hi
    olo, ohi = scenario.obstacle_bounds()
    olo, ohi = olo - m, ohi + m  # X~_u^(i) (3.2), the same arithmetic as Box.inflate
    # Obstacles whose inflation misses the shrunk domain can never constrain a box in it.
    keep = np.all((olo < dhi) & (ohi > dlo), axis=1)
    olo, ohi = olo[keep], ohi[keep]
    alpha = cfg.alpha
    n_max = cfg.max_vertices

    slab = region == "slab"
    V = np.empty((n_max, 3))  # vertices x_i
    RAD = np.empty((n_max, 3))  # radii of their safe boxes R(x_i) = x_i +- RAD_i
    LO = np.empty((n_max, 3))  # corners of the safe boxes, built as every consumer does: x -+ r
    HI = np.empty((n_max, 3))
    p0 = scenario.start_arr
    r0 = _safe_radii(p0[None, :], dlo, dhi, olo, ohi, alpha, slab)[0]
    V[0], RAD[0], LO[0], HI[0] = p0, r0, p0 - r0, p0 + r0
    n = 1
    rng = np.random.default_rng(cfg.seed)
    uniform = _free_samples(rng, dlo, dhi, olo, ohi)
    goal = _box_samples(rng, tlo, thi)
    n_uniform = math.floor(cfg.c_sample * n_max)
    reached = bool(np.all((p0 >= tlo) & (p0 <= thi)))
    # Algorithm 1 is sequential: each vertex may be the nearest of the next sample. It is run
    # here speculatively on a few samples at once, with exactly the sequential result: every
    # pending sample gets its nearest existing vertex, new vertex and safe box in one vectorised
    # step; the new vertices are then accepted in order up to the first sample whose nearest box
    # is one of those just made (strictly nearer: ties go to the older vertex, as the strict "<"
    # of line 11), or the first one in the target (line 18). That sample is redone on the next
    # pass. Few samples pick a box made in the same pass, so most passes accept most samples.
    goal_n = n_max  # set once the target is reached, when extending
    extending = False
    out_of_time = False
    while (not reached or extending) and n < min(n_max, goal_n):
        if deadline is not None and time.perf_counter() > deadline:
            out_of_time = True
            break
        if extending:
            sampler, cap = uniform, n_max
        elif n <= n_uniform:  # line 3: uniform samples while i <= C_sample N_sample
            sampler, cap = uniform, n_uniform - n + 1
        else:
            sampler, cap = goal, n_max
        count = min(_pass_size(n), cap, min(n_max, goal_n) - n)
        pending = np.array(list(itertools.islice(sampler, count)))
        while pending.shape[0] and (extending or not reached):
            P = pending.shape[0]
            Pb = pending[:, None, :]
            # d' = ||x_s - ClosestPoint(x_s, R(x_j))||_inf for every sample and vertex (lines 8-14).
            D = np.maximum(np.maximum(LO[None, :n] - Pb, Pb - HI[None, :n]), 0.0).max(axis=2)
            j = D.argmin(axis=1)  # first minimum, as the strict "<" of line 11
            d = D[np.arange(P), j]
            cand = closest_point(pending, LO[j], HI[j])  # line 16
            rc = _safe_radii(cand, dlo, dhi, olo, ohi, alpha, slab)
            clo, chi = cand - rc, cand + rc
            D_new = np.maximum(np.maximum(clo[None] - Pb, Pb - chi[None]), 0.0).max(axis=2)
            changed = (np.where(_EARLIER[:P, :P], D_new, np.inf) < d[:, None]).any(axis=1)
            inside = ((cand >= tlo) & (cand <= thi)).all(axis=1) & (not extending)
            first_change = int(np.argmax(changed)) if changed.any() else P
            first_reach = int(np.argmax(inside)) if inside.any() else P
            take = min(first_change, first_reach + 1)  # >= 1: the first sample never changes
            V[n : n + take], RAD[n : n + take] = cand[:take], rc[:take]
            LO[n : n + take], HI[n : n + take] = clo[:take], chi[:take]
            n += take
            pending = pending[take:]
            if not extending and first_reach < first_change:
                reached = True
                if extend > 0.0:
                    extending, goal_n = True, math.ceil((1.0 + extend) * n)
                    break

    if not reached:
        d_t = np.max(np.maximum(np.maximum(tlo - V[:n], V[:n] - thi), 0.0), axis=1)
        k = int(np.argmin(d_t))
        why = " (the planning time budget ran out)" if out_of_time else ""
        raise NoPathFound(float(d_t[k]), V[k], n, m, scenario.source, why)

    return RRTTree(V[:n], RAD[:n], LO[:n], HI[:n], tlo, thi, float(np.linalg.norm(dhi - dlo)), m, n)


THIN_RADIUS = 0.1
"""Radius (m) below which :func:`safe_tube`'s ``thin_cost`` charges a box, per axis."""


@dataclass(frozen=True)
class RRTTree:
    """What Algorithm 1 grew: vertices, their safe boxes (radii and corners), the shrunk target, the margin."""

    V: Array
    RAD: Array
    LO: Array
    HI: Array
    tlo: Array
    thi: Array
    scale: float
    margin: float
    vertices: int


def tree_tube(tree: RRTTree, box_cost: float = 0.0, thin_cost: float = 0.0, t_start: float | None = None) -> SafeTube:
    """The tube of the cheapest path over a grown tree (:func:`safe_tube`'s last step, reusable per cost)."""
    t0 = time.perf_counter() if t_start is None else t_start
    waypoints, radii = _shortest_tube(
        tree.V, tree.RAD, tree.LO, tree.HI, tree.tlo, tree.thi, tree.scale, box_cost, thin_cost
    )
    return SafeTube(
        waypoints=waypoints,
        radii=radii,
        margin=tree.margin,
        vertices_explored=tree.vertices,
        wall_time_s=time.perf_counter() - t0,
    )


def _shortest_tube(
    V: Array,
    RAD: Array,
    LO: Array,
    HI: Array,
    tlo: Array,
    thi: Array,
    scale: float,
    box_cost: float,
    thin_cost: float = 0.0,
) -> tuple[Array, Array]:
    """Shortest path from vertex 0 over "x_j in R(x_i)" to a box meeting X~_t; waypoints and radii.

    Edge weight: Euclidean length plus ``box_cost`` (metres charged per box).
    """
    n = V.shape[0]
    # Successors: j follows i when x_j lies in R(x_i) (the second line of 3.7).
    # Axis by axis on contiguous columns: about 10x faster than one (n, n, 3) comparison.
    VT, LT, HT = (np.ascontiguousarray(a.T) for a in (V, LO, HI))
    inside = np.ones((n, n), dtype=bool)
    for k in range(3):
        inside &= VT[k][None, :] >= LT[k][:, None]
        inside &= VT[k][None, :] <= HT[k][:, None]
    np.fill_diagonal(inside, False)
    rows, cols = np.nonzero(inside)
    # On top of box_cost, a tiny cost per box breaks ties between collinear paths toward fewer
    # boxes (and keeps every weight > 0, which csgraph needs to tell an edge from no edge).
    per_box = box_cost + 1e-9 * max(scale, 1.0)
    weights = np.linalg.norm(V[cols] - V[rows], axis=1) + per_box
    if thin_cost > 0.0:
        shortfall = np.maximum(0.0, 1.0 - RAD / THIN_RADIUS).sum(axis=1)  # per box, 0..3
        weights = weights + thin_cost * shortfall[cols]
    # The final box is R(x_i) cap X~_t; prefer vertices whose intersection has volume.
    ilo = np.maximum(LO, tlo)
    ihi = np.minimum(HI, thi)
    ends = np.all(ilo <= ihi, axis=1)
    solid = ends & np.all(ilo < ihi, axis=1)
    if solid.any():
        ends = solid
    end_idx = np.nonzero(ends)[0]
    centres = 0.5 * (ilo[end_idx] + ihi[end_idx])
    sink = n
    rows = np.concatenate([rows, end_idx])
    cols = np.concatenate([cols, np.full(end_idx.shape, sink)])
    weights = np.concatenate([weights, np.linalg.norm(centres - V[end_idx], axis=1) + per_box])
    graph = csr_matrix((weights, (rows, cols)), shape=(n + 1, n + 1))
    _, pred = dijkstra(graph, directed=True, indices=0, return_predecessors=True)
    path = []
    node = int(pred[sink])
    if node < 0:  # pragma: no cover - the tree edges always connect 0 to the vertex in X~_t
        raise QuadsafeError("safe tube: the tree does not reach the target (internal error)")
    while node >= 0:
        path.append(node)
        node = int(pred[node])
    path.reverse()
    last = path[-1]
    p_last = 0.5 * (ilo[last] + ihi[last])
    r_last = _round_down(p_last, 0.5 * (ihi[last] - ilo[last]), ilo[last], ihi[last])
    idx = np.asarray(path)
    waypoints = np.vstack([V[idx], p_last])
    radii = np.vstack([RAD[idx], r_last])
    return waypoints, radii


def tube_invariants(tube: SafeTube, scenario: Scenario) -> list[str]:
    """Every claim of (3.7) that ``tube`` violates for ``scenario`` (empty when all hold), exactly.

    Checked: shapes and finiteness; p_0 = start; p_{i+1} in box i; every box inside the shrunk
    domain X~_o (3.1) and disjoint from the interior of every inflated obstacle X~_u^(i) (3.2);
    the last box inside the shrunk target X~_t (3.4). Boxes are rebuilt as p +- r.
    """
    out: list[str] = []
    P = np.asarray(tube.waypoints, dtype=float)
    R = np.asarray(tube.radii, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 1 or R.shape != P.shape:
        return [f"waypoints {P.shape} and radii {R.shape} must both be (N+1, 3) with N+1 >= 1"]
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(R))):
        return ["waypoints and radii must be finite"]
    if np.any(R < 0):
        out.append(f"negative radius in boxes {np.nonzero(np.any(R < 0, axis=1))[0].tolist()}")
    m = float(tube.margin)
    try:
        check_margin(scenario, m)
    except QuadsafeError as exc:
        return out + [f"margin {m}: {exc}"]
    dom = scenario.domain.shrink(m)
    tgt = scenario.target.shrink(m)
    assert dom is not None and tgt is not None
    lo, hi = P - R, P + R
    if not np.array_equal(P[0], scenario.start_arr):
        out.append(f"p_0 = {P[0].tolist()} is not the start {list(scenario.start)}")
    nxt = np.all((P[1:] >= lo[:-1]) & (P[1:] <= hi[:-1]), axis=1)
    for i in np.nonzero(~nxt)[0]:
        out.append(f"p_{i + 1} = {P[i + 1].tolist()} is not in box {i}")
    in_dom = np.all((lo >= dom.lo) & (hi <= dom.hi), axis=1)
    for i in np.nonzero(~in_dom)[0]:
        out.append(f"box {i} [{lo[i].tolist()}, {hi[i].tolist()}] is not inside the shrunk domain")
    olo, ohi = scenario.obstacle_bounds()
    olo, ohi = olo - m, ohi + m
    if olo.shape[0]:
        # A closed box meets the open box (olo, ohi) iff on every axis lo < ohi, hi > olo and olo < ohi.
        meets = np.all(
            (lo[:, None, :] < ohi[None]) & (hi[:, None, :] > olo[None]) & (olo < ohi)[None],
            axis=2,
        )
        for i, k in zip(*np.nonzero(meets), strict=True):
            out.append(f"box {i} meets the interior of obstacles[{k}] inflated by {m}")
    if not bool(np.all((lo[-1] >= tgt.lo) & (hi[-1] <= tgt.hi))):
        out.append(f"last box [{lo[-1].tolist()}, {hi[-1].tolist()}] is not inside the shrunk target")
    return out
