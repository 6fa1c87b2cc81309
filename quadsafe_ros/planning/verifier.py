"""Independent verification of a plan: every claim of (3.7), thesis 3.2 and Corollary 3, re-derived.

:func:`verify_plan` takes a :class:`~quadsafe_ros.files.plan_file.Plan` and a scenario and
re-checks, from those two alone, what the guarantee of the thesis rests on:

* the margin: the bounds are recomputed from the recorded gains (Theorem 4.3.1,
  Corollaries 1-3) for the scenario's vehicle, a_max and initial-set parameters,
  and margin = p_safe >= L_p;
* the tube (3.7): p_0 = start, p_{i+1} in box i, every box inside the shrunk domain
  X_o - p_safe B (3.1) and meeting no inflated obstacle X_u^(i) + p_safe B (3.2) in its
  interior, the last box inside the shrunk target X_t - p_safe B (3.4);
* the trajectory (3.11) and the constraints of thesis 3.2 (seed-facts.md): control
  points of segment i in box i - 1, and the curve itself sampled densely; C^4
  junctions evaluated from both sides; |p_dot| <= v_max - L_v, |g e3 + p_dd| <= a_max
  (4.34) and m p_dd_3 >= L_f - m g + eps (Corollary 3) on the derivative control
  points (which bounds the curve, by the convex hull property) and on the samples;
  p(0) = start with zero velocity, acceleration and jerk; the final point in the
  last box and in the shrunk target with zero velocity (and zero acceleration and
  jerk if the plan says it ends at rest to that order);
* the optional limits.jerk_max and limits.snap_max (beyond the thesis) on the third and
  fourth derivatives, componentwise, when the scenario sets them.

None of the planner's code is used: curves are evaluated here from the difference control
points, sampled in the Bernstein basis and at the junctions by de Casteljau's algorithm, the sets are rebuilt from the
scenario with :class:`~quadsafe_ros.geometry.boxes.Box`, and the bounds come from
:func:`~quadsafe_ros.bounds.uniform_bounds.uniform_bounds` via the gains document.
Tolerances are for rounding only: 1e-9 m for containment, a relative 1e-9 for the
derivative bounds and 1e-6 of each derivative's scale at the junctions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.files.plan_file import Plan
from quadsafe_ros.files.scenario import Scenario
from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.values import Array

__all__ = ["RECEIVED_EPS", "Claim", "VerificationReport", "verify_curve", "verify_plan"]

POSITION_TOL = 1e-9
"""Metres of rounding allowed on containment claims."""
BOUND_RTOL = 1e-9
"""Relative rounding allowed on the derivative bounds."""
JUNCTION_RTOL = 1e-6
"""Jumps at the junctions, relative to the scale of that derivative over the whole curve."""
SAMPLES_PER_SEGMENT = 200
RECEIVED_EPS = 1e-9
"""N: eps of Corollary 3 for a received curve (the message does not carry the planner's; any eps > 0 will do)."""


@dataclass(frozen=True)
class Claim:
    """One checked claim: its name, whether it holds, and the evidence."""

    name: str
    ok: bool
    detail: str

    def __str__(self) -> str:
        return f"{'PASS' if self.ok else 'FAIL'}  {self.name}: {self.detail}"


@dataclass
class VerificationReport:
    """Every claim checked, in order; ``ok`` when all hold."""

    claims: list[Claim] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.claims)

    @property
    def failed(self) -> list[Claim]:
        return [c for c in self.claims if not c.ok]

    def add(self, name: str, ok: bool, detail: str) -> None:
        self.claims.append(Claim(name, bool(ok), detail))

    def __str__(self) -> str:
        lines = [str(c) for c in self.claims]
        n_fail = len(self.failed)
        lines.append(
            f"{len(self.claims) - n_fail}/{len(self.claims)} claims hold"
            + ("" if n_fail == 0 else f", {n_fail} FAILED")
        )
        return "\n".join(lines)


# -- curve evaluation, independent of quadsafe_ros.trajectories.bezier -----------------------------------
def _de_casteljau(points: Array, eta: Array) -> Array:
    """Bezier curves with control points (..., M, 3) at parameters eta (K,): (..., K, 3), by repeated interpolation."""
    lead = points.shape[:-2]
    b = np.broadcast_to(points[..., None, :, :], (*lead, eta.shape[0], *points.shape[-2:])).copy()
    e = eta[:, None, None]
    for m in range(points.shape[-2] - 1, 0, -1):
        b = (1.0 - e) * b[..., :m, :] + e * b[..., 1 : m + 1, :]
    return np.asarray(b[..., 0, :])


def _bernstein_samples(points: Array, eta: Array) -> Array:
    """Bezier curves (..., M, 3) at eta (K,) as sums of the Bernstein basis C(n, k) eta^k (1 - eta)^(n - k): (..., K, 3).

    The same polynomial as :func:`_de_casteljau` (to rounding), in one matrix product: the dense
    sampling of every segment costs O(K M) per segment instead of O(K M^2).
    """
    n = points.shape[-2] - 1
    k = np.arange(n + 1)
    coeff = np.array([math.comb(n, int(i)) for i in k], dtype=float)
    basis = coeff * eta[:, None] ** k * (1.0 - eta[:, None]) ** (n - k)  # (K, M)
    return np.asarray(basis @ points)


def _hodograph(points: Array, duration: Array | float, order: int) -> Array:
    """Control points (..., M - r, 3) of the order-th time derivative of segments (..., M, 3) lasting ``duration``
    (scalar or (...,)): n!/(n-r)!/delta^r times r-th differences."""
    n = points.shape[-2] - 1
    d = points
    delta = np.asarray(duration, dtype=float)[..., None, None]
    scale = np.ones_like(delta)
    for k in range(order):
        d = d[..., 1:, :] - d[..., :-1, :]
        scale = scale * ((n - k) / delta)
    return np.asarray(d * scale)


def _fmt(v: Any) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.asarray(v, dtype=float).ravel()) + "]"


def verify_plan(plan: Plan, scenario: Scenario | None = None) -> VerificationReport:
    """Re-check every claim of ``plan`` against ``scenario`` (default: the one embedded in the plan).

    Returns a :class:`VerificationReport`; it never raises for a wrong plan (each
    problem is a failed claim), only for a scenario that cannot be loaded.
    """
    rep = VerificationReport()
    sc = plan.load_scenario() if scenario is None else scenario
    bounds = None
    try:
        gf = plan.gains_file(sc.vehicle)
        bounds = gf.bounds
        rep.add(
            "gains: bounds recomputed",
            True,
            f"kp={bounds.gains.kp:.6g} kv={bounds.gains.kv:.6g} kR={bounds.gains.kR:.6g} kw={bounds.gains.kw:.6g} "
            f"gamma1={bounds.gamma1:.6g} gamma2={bounds.gamma2:.6g}: L_p={bounds.L_p:.6g} m, "
            f"L_v={bounds.L_v:.6g} m/s, L_f={bounds.L_f:.6g} N",
        )
    except QuadsafeError as exc:
        rep.add("gains: bounds recomputed", False, f"the recorded gains do not reproduce their bounds: {exc}")
    lo, hi = plan.tube_bounds()
    _check_all(
        rep,
        sc,
        bounds,
        plan.margin,
        lo,
        hi,
        plan.tube_centers,
        plan.control_points,
        plan.durations,
        final_rest_order=plan.final_rest_order,
        eps=plan.well_defined_eps,
    )
    return rep


def verify_curve(
    control_points: Array,
    durations: Array,
    scenario: Scenario,
    bounds: UniformBounds,
    *,
    final_rest_order: int = 1,
    eps: float = RECEIVED_EPS,
) -> VerificationReport:
    """Re-check a curve that comes without its tube (a received trajectory) against ``scenario``.

    The claims are those of :func:`verify_plan` with the margin p_safe = L_p of ``bounds``
    (the least that (3.1)-(3.4) allow) and, for the tube (3.7), the boxes the curve itself
    implies: box i is the bounding box of segment i's control points (the curve lies in it by
    the convex hull property), the last one the point p(T). A planner's trajectory passes:
    its control points lie in its own tube's boxes, which contain these. ``bounds`` must be the
    ones recomputed for this scenario's vehicle, a_max and initial set (trajectory_from_msg);
    ``final_rest_order`` (1: v(T) = 0) and ``eps`` of Corollary 3 are what a message does not carry.
    """
    C = np.asarray(control_points, dtype=float)
    D = np.asarray(durations, dtype=float)
    rep = VerificationReport()
    rep.add(
        "gains: bounds recomputed",
        True,
        f"from the received gains for this scenario: L_p={bounds.L_p:.6g} m, L_v={bounds.L_v:.6g} m/s, "
        f"L_f={bounds.L_f:.6g} N",
    )
    end = C[-1, -1]
    lo = np.concatenate([C.min(axis=1), end[None]])
    hi = np.concatenate([C.max(axis=1), end[None]])
    waypoints = np.concatenate([C[:, 0], end[None]])
    _check_all(
        rep, scenario, bounds, float(bounds.L_p), lo, hi, waypoints, C, D, final_rest_order=final_rest_order, eps=eps
    )
    return rep


def _check_all(
    rep: VerificationReport,
    sc: Scenario,
    bounds: UniformBounds | None,
    margin: float,
    lo: Array,
    hi: Array,
    P: Array,
    C: Array,
    D: Array,
    *,
    final_rest_order: int,
    eps: float,
) -> None:
    """Every claim after the gains: bound inputs, sets (3.1)-(3.4), tube (3.7), trajectory (thesis 3.2)."""
    vehicle = sc.vehicle
    m, g = vehicle.mass, vehicle.gravity
    if bounds is not None:
        same_a = np.allclose(bounds.a_max, sc.limits.a_max, rtol=1e-12, atol=0.0)
        rep.add(
            "gains: tuned for the scenario's a_max",
            same_a,
            f"gains a_max {_fmt(bounds.a_max)}, scenario limits.a_max {_fmt(sc.limits.a_max)}",
        )
        c_plan = (bounds.initial_set.psi_bar, bounds.initial_set.alpha_psi, bounds.initial_set.V1_bar)
        c_sc = (sc.initial_set.psi_bar, sc.initial_set.alpha_psi, sc.initial_set.V1_bar)
        rep.add(
            "gains: tuned for the scenario's initial set",
            np.allclose(c_plan, c_sc, rtol=1e-12, atol=0.0),
            f"(psi_bar, alpha_psi, V1_bar) gains {_fmt(c_plan)}, scenario {_fmt(c_sc)}",
        )
        rep.add(
            "margin >= L_p",
            margin >= bounds.L_p,
            f"p_safe = {margin:.9g} m, L_p = {bounds.L_p:.9g} m"
            + ("" if margin >= bounds.L_p else " (the inflation does not cover the certified tracking error)"),
        )

    # -- sets (3.1)-(3.4) -------------------------------------------------------------------
    dom = sc.domain.shrink(margin)
    tgt = sc.target.shrink(margin)
    rep.add("shrunk domain (3.1) non-empty", dom is not None, f"domain shrunk by {margin:.6g} m")
    rep.add("shrunk target (3.4) non-empty", tgt is not None, f"target shrunk by {margin:.6g} m")
    inflated = [o.inflate(margin) for o in sc.obstacles]
    nb = P.shape[0]

    # -- tube (3.7) -------------------------------------------------------------------------
    start = np.asarray(sc.start, dtype=float)
    err0 = float(np.max(np.abs(P[0] - start)))
    rep.add("tube: p_0 = start", err0 <= POSITION_TOL, f"p_0 = {_fmt(P[0])}, start = {_fmt(start)}")
    bad = [i for i in range(nb - 1) if not Box(tuple(lo[i]), tuple(hi[i])).contains(P[i + 1], POSITION_TOL)]  # type: ignore[arg-type]
    rep.add("tube: p_{i+1} in box i", not bad, f"{nb} boxes" if not bad else f"fails for i = {bad}")
    if dom is not None:
        bad = [
            i
            for i in range(nb)
            if not (np.all(lo[i] >= dom.lo - POSITION_TOL) and np.all(hi[i] <= dom.hi + POSITION_TOL))
        ]
        rep.add("tube: boxes inside the shrunk domain", not bad, "all boxes" if not bad else f"boxes {bad} stick out")
    hits = []
    for i in range(nb):
        for k, ob in enumerate(inflated):
            # The box meets the obstacle's interior: in every axis it reaches past the near face
            # (a flat box, e.g. a received straight segment's, counts as much as a solid one).
            if np.all(hi[i] > ob.lo + POSITION_TOL) and np.all(lo[i] < ob.hi - POSITION_TOL):
                overlap = np.minimum(hi[i], ob.hi) - np.maximum(lo[i], ob.lo)
                hits.append(f"box {i} x obstacles[{k}] (overlap {_fmt(overlap)} m)")
    rep.add(
        "tube: boxes avoid the inflated obstacles (3.2)",
        not hits,
        f"{nb} boxes x {len(inflated)} obstacles" if not hits else "; ".join(hits[:5]),
    )
    if tgt is not None:
        ok = bool(np.all(lo[-1] >= tgt.lo - POSITION_TOL) and np.all(hi[-1] <= tgt.hi + POSITION_TOL))
        rep.add("tube: last box inside the shrunk target", ok, f"last box [{_fmt(lo[-1])}, {_fmt(hi[-1])}]")

    # -- trajectory -------------------------------------------------------------------------
    S = C.shape[0]
    rep.add("trajectory: one segment per box", nb == S + 1 or (nb == 1 and S == 1), f"{S} segments, {nb} boxes")
    seg_box = [min(i, nb - 1) for i in range(S)]  # segment i (0-based) lies in box i
    blo, bhi = lo[seg_box][:, None, :], hi[seg_box][:, None, :]  # (S, 1, 3): the box of each segment
    outside_cp = np.max(np.maximum(blo - C, C - bhi), axis=(1, 2))
    worst_cp = [(float(w), i) for i, w in enumerate(outside_cp)]
    bad = [i for w, i in worst_cp if w > POSITION_TOL]
    rep.add(
        "trajectory: control points of segment i in box i-1",
        not bad,
        f"worst margin {-max(w for w, _ in worst_cp):.3g} m inside"
        if not bad
        else "; ".join(
            f"segment {i + 1} outside box {seg_box[i]} by {w:.3g} m" for w, i in worst_cp if w > POSITION_TOL
        )[:500],
    )

    eta = np.linspace(0.0, 1.0, SAMPLES_PER_SEGMENT)
    hods = [_hodograph(C, D, r) for r in range(5)]  # (S, Np - r, 3) each
    samples = [_bernstein_samples(hods[r], eta) for r in range(3)]  # (S, K, 3) each
    outside_s = np.max(np.maximum(blo - samples[0], samples[0] - bhi), axis=(1, 2))
    bad_s = [
        f"segment {i + 1} leaves box {b} by {float(outside_s[i]):.3g} m"
        for i, b in enumerate(seg_box)
        if outside_s[i] > POSITION_TOL
    ]
    rep.add(
        "trajectory: sampled curve inside the tube",
        not bad_s,
        f"{S * SAMPLES_PER_SEGMENT} samples" if not bad_s else "; ".join(bad_s[:5]),
    )

    # Initial and final conditions. Derivatives are compared with the scale of that
    # derivative over the whole curve (a jump of 1e-6 of it is rounding, not motion).
    scales = [float(np.max(np.abs(hods[r]))) for r in range(4)]

    def small(value: Array, r: int) -> bool:
        return float(np.max(np.abs(value))) <= JUNCTION_RTOL * (1.0 + scales[r])

    init = [hods[r][0, 0] for r in range(4)]
    err_p0 = float(np.max(np.abs(init[0] - start)))
    ok = err_p0 <= POSITION_TOL and all(small(init[r], r) for r in (1, 2, 3))
    rep.add(
        "trajectory: p(0) = start, v(0) = a(0) = j(0) = 0",
        ok,
        f"|p(0) - start| = {err_p0:.3g} m, |v(0)| = {np.max(np.abs(init[1])):.3g} m/s, "
        f"|a(0)| = {np.max(np.abs(init[2])):.3g} m/s^2, |j(0)| = {np.max(np.abs(init[3])):.3g} m/s^3",
    )

    pT = C[-1, -1]
    in_last = bool(np.all(pT >= lo[-1] - POSITION_TOL) and np.all(pT <= hi[-1] + POSITION_TOL))
    in_tgt = tgt is not None and bool(tgt.contains(pT, POSITION_TOL))
    rep.add(
        "trajectory: p(T) in the last box and the shrunk target",
        in_last and in_tgt,
        f"p(T) = {_fmt(pT)}, last box {'contains' if in_last else 'does NOT contain'} it, "
        f"shrunk target {'contains' if in_tgt else 'does NOT contain'} it",
    )
    order = final_rest_order
    final = [hods[r][-1, -1] for r in range(1, order + 1)]
    names = ["|v(T)|", "|a(T)|", "|j(T)|"]
    label = {1: "v(T) = 0", 2: "v(T) = a(T) = 0", 3: "v(T) = a(T) = j(T) = 0"}[order]
    rep.add(
        f"trajectory: at rest at T, {label}",
        all(small(x, r + 1) for r, x in enumerate(final)),
        ", ".join(f"{nm} = {float(np.max(np.abs(x))):.3g}" for nm, x in zip(names, final, strict=False)),
    )

    # C^4 junctions, evaluated from both sides.
    if S > 1:
        jumps = []
        for r in range(5):
            hod = hods[r]
            scale = float(np.max(np.abs(hod))) + 1e-12
            left = _de_casteljau(hod[:-1], np.array([1.0]))[:, 0]  # end of segment i
            right = _de_casteljau(hod[1:], np.array([0.0]))[:, 0]  # start of segment i + 1
            gaps = np.max(np.abs(left - right), axis=1)
            for i in np.flatnonzero(gaps > JUNCTION_RTOL * scale):
                jumps.append(
                    f"order {r} at junction {i + 1} (t = {float(np.sum(D[: i + 1])):.4g} s): "
                    f"jump {float(gaps[i]):.3g} (scale {scale:.3g})"
                )
        rep.add(
            "trajectory: C^4 at every junction",
            not jumps,
            f"{S - 1} junctions, orders 0-4" if not jumps else "; ".join(jumps[:5]),
        )

    # Derivative bounds on the control points and the samples.
    if bounds is not None:
        vb = sc.limits.v_max_arr - bounds.L_v
        a_max = sc.limits.a_max_arr
        g3 = np.array([0.0, 0.0, g])
        rep.add("trajectory: eps of Corollary 3 > 0", eps > 0, f"eps = {eps:.3g} N")
        vel_cp = hods[1].reshape(-1, 3)
        acc_cp = hods[2].reshape(-1, 3)
        vel_s = samples[1].reshape(-1, 3)
        acc_s = samples[2].reshape(-1, 3)
        for label, vel, acc in (("control points", vel_cp, acc_cp), ("samples", vel_s, acc_s)):
            v_use = float(np.max(np.abs(vel) / vb)) if np.all(vb > 0) else math.inf
            rep.add(
                f"trajectory: |p_dot| <= v_max - L_v ({label})",
                v_use <= 1 + BOUND_RTOL,
                f"max |p_dot| / (v_max - L_v) = {v_use:.6g}, v_max - L_v = {_fmt(vb)} m/s",
            )
            a_use = float(np.max(np.abs(acc + g3) / a_max))
            rep.add(
                f"trajectory: |g e3 + p_dd| <= a_max (4.34) ({label})",
                a_use <= 1 + BOUND_RTOL,
                f"max |g e3 + p_dd| / a_max = {a_use:.6g}",
            )
            need = bounds.L_f - m * g + eps
            worst = float(np.min(m * acc[:, 2]))
            rep.add(
                f"trajectory: m p_dd_3 >= L_f - m g + eps (Corollary 3) ({label})",
                worst >= need - BOUND_RTOL * m * g,
                f"min m p_dd_3 = {worst:.6g} N, L_f - m g + eps = {need:.6g} N",
            )
    _check_higher_limits(rep, sc, hods, eta)


def _check_higher_limits(rep: VerificationReport, sc: Scenario, hods: list[Array], eta: Array) -> None:
    """The optional limits.jerk_max / limits.snap_max on the derivative control points and on samples."""
    for order, name, limit in ((3, "jerk", sc.limits.jerk_max), (4, "snap", sc.limits.snap_max)):
        if limit is None:
            continue
        bound = np.asarray(limit, dtype=float)
        cps = hods[order].reshape(-1, 3)
        smp = _bernstein_samples(hods[order], eta).reshape(-1, 3)
        for label, values in (("control points", cps), ("samples", smp)):
            use = float(np.max(np.abs(values) / bound))
            rep.add(
                f"trajectory: |p_d^({order})| <= {name}_max ({label})",
                use <= 1 + BOUND_RTOL,
                f"max |p_d^({order})| / {name}_max = {use:.6g}, {name}_max = {_fmt(bound)}",
            )
