"""The total time of the trajectory: Algorithm 2's growth rule and a shorter-time search (thesis 3.2).

Durations. Algorithm 2 sets delta_i = q_i T with q_i = l_i / L, l_i = ||p_i - p_{i-1}||,
and grows T <- alpha_T T from T_0 until the LP of
:class:`~quadsafe_ros.planning.bezier_lp.BezierLP` is feasible
(:func:`synthesize_trajectory` runs exactly that loop). For fixed q the feasible set only
grows with T: the same control points stretched over a longer time have velocities
scaled by T/T' and accelerations by (T/T')^2, and every bound contains 0. The
shorter-time search uses that structure:

1. *Exact time scale.* With sigma = (T_ref / T)^2 and y = sigma c, the minimum-time
   problem for fixed q is convex (an SOCP per axis, see
   :meth:`~quadsafe_ros.planning.bezier_lp.BezierLP.minimum_time`). Maximising sigma gives
   the minimal T of the allocation in one SOCP per axis (what a bisection on T between
   the last infeasible and the first feasible growth value converges to).
2. *Time re-allocation.* At that minimum some segments saturate a bound and others
   do not. Each segment's duration is multiplied by its usage u_i = max(|p_dot| / v,
   sqrt(p_dd / a)) over its derivative control points (so it would just saturate
   with the same shape), then step 1 is solved again; repeated while T drops by more
   than 1 %. Then a budgeted pass shortens one segment at a time while the LP stays
   feasible.
3. The returned control points come from the effort LP at the durations found
   (stretched by 1e-4 so the LP has an interior), solved by a simplex solver whose
   equalities hold to rounding.

No trajectory longer than :data:`~quadsafe_ros.parameters.MAX_DURATION_S` is returned (the
growth stops there with an error), and ``progress=True`` shows a tqdm bar of the LP solves
when the synthesis takes longer than :data:`PROGRESS_DELAY_S` (a large tube, many control points).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.parameters import MAX_DURATION_S, TrajectoryParams
from quadsafe_ros.planning.bezier_lp import BezierLP, DerivativeBounds, MinimumTime, TrajectoryInfeasibleError
from quadsafe_ros.trajectories.bezier import PiecewiseBezier, falling_factorial
from quadsafe_ros.values import Array

__all__ = [
    "Prepared",
    "TrajectoryResult",
    "exact_time_scale",
    "TubeLike",
    "allocation_weights",
    "segment_usage",
    "synthesize_trajectory",
]


MAX_GROWTH_STEPS = 200
"""Cap on k in T = T0 alpha_T^k."""

GROWTH_STEPS_BEFORE_JUMP = 10
"""After this many infeasible growth steps the exact minimum time tells where the loop will
stop (monotonicity in T), and the loop jumps there instead of solving every step."""

MAX_TIME_FACTOR = 1e5
"""A minimum time above MAX_TIME_FACTOR * T0 means the tube cannot host the curve at all."""

REALLOCATION_GAIN = 0.01
"""Usage re-allocation stops once a round shortens T by less than this fraction."""

PROGRESS_DELAY_S = 1.0
"""The progress bar appears only once the synthesis has run this long (small plans stay quiet)."""


class _Progress:
    """A tqdm bar counting the LP solves, with the stage and its T (or nothing when disabled)."""

    def __init__(self, enabled: bool, lp: BezierLP) -> None:
        self.lp = lp
        self.bar: Any = None
        if enabled:
            from tqdm import tqdm  # imported only when asked for

            self.bar = tqdm(desc=f"trajectory ({lp.S} segments x {lp.Np} points)", unit="LP", delay=PROGRESS_DELAY_S)

    def __call__(self, stage: str, T: float) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(f"{stage}, T = {T:.4g} s", refresh=False)
            self.bar.update(self.lp.solves - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class TubeLike(Protocol):
    """What the synthesis needs from a safe tube: waypoints p_i and radii r_i of (3.7)."""

    @property
    def waypoints(self) -> Array: ...

    @property
    def radii(self) -> Array: ...


def allocation_weights(waypoints: ArrayLike, beta: float = 1.0) -> Array:
    """Time fractions q_i of Algorithm 2, step 1: q_i = l_i^beta / sum_j l_j^beta.

    beta = 1 is the thesis's allocation (proportional to the length l_i = ||p_i - p_{i-1}||).
    Lengths are floored at 1e-3 of their mean so that a repeated waypoint still gets time.
    """
    w = np.asarray(waypoints, dtype=float)
    lengths = np.linalg.norm(np.diff(w, axis=0), axis=1)
    floor = 1e-3 * max(float(lengths.mean()), 1e-9)
    weights = np.maximum(lengths, floor) ** beta
    return np.asarray(weights / weights.sum())


def segment_usage(control_points: Array, durations: Array, bounds: DerivativeBounds) -> Array:
    """Per segment, the largest fraction of the derivative bounds its control points use, as a time scale.

    u_i = max over axes and derivative control points of max(|p_dot| / v_bound,
    sqrt(p_dd / a_upper or p_dd / a_lower), and the r-th root of the jerk / snap ratios when those
    limits are set): stretching segment i alone by u_i (< 1)
    would make it just saturate. Shape (S,).
    """
    c = np.asarray(control_points, dtype=float)
    d = np.asarray(durations, dtype=float)[:, None, None]
    n = c.shape[1] - 1
    vel = np.abs(np.diff(c, axis=1)) * n / d / bounds.v
    acc = np.diff(c, n=2, axis=1) * falling_factorial(n, 2) / d**2
    acc_ratio = np.where(acc > 0, acc / bounds.hi, acc / bounds.lo)
    usage = np.maximum(vel.max(axis=(1, 2)), np.sqrt(np.maximum(acc_ratio.max(axis=(1, 2)), 0.0)))
    for r, bound in bounds.higher.items():  # jerk, snap: the r-th derivative scales as 1 / delta^r
        der = np.abs(np.diff(c, n=r, axis=1)) * falling_factorial(n, r) / d**r / bound
        usage = np.maximum(usage, der.max(axis=(1, 2)) ** (1.0 / r))
    return np.asarray(usage)


@dataclass
class TrajectoryResult:
    """Outcome of :func:`synthesize_trajectory`.

    ``T_growth`` is the total time of Algorithm 2's growth rule (T0 alpha_T^k, k =
    ``growth_steps``); ``T_scale`` the exact minimum for the thesis's allocation;
    ``T_search`` the shortest time found with re-allocation (None without search).
    ``trajectory`` has duration ``T_search`` when the search ran, else ``T_growth``;
    ``growth_trajectory`` is the growth rule's curve.
    """

    trajectory: PiecewiseBezier
    growth_trajectory: PiecewiseBezier
    T_growth: float
    T_scale: float | None
    T_search: float | None
    growth_steps: int
    lp_solves: int
    time_growth_s: float
    time_search_s: float
    allocation: str
    solver: str
    final_rest_order: int
    search_log: list[tuple[str, float]] = field(default_factory=list)
    compiles: int = 0
    compile_cpu_s: float = 0.0
    solve_cpu_s: float = 0.0

    @property
    def duration(self) -> float:
        return self.trajectory.duration


def _too_long(T: float) -> str:
    return (
        f"trajectory: the shortest trajectory found through this tube takes {T:g} s, more than the limit of "
        f"{MAX_DURATION_S:g} s (no quadrotor battery lasts that long)"
    )


def synthesize_trajectory(
    tube: TubeLike | tuple[ArrayLike, ArrayLike],
    bounds: DerivativeBounds,
    config: TrajectoryParams | None = None,
    *,
    time_search: bool = True,
    final_rest_order: int = 3,
    reallocation_rounds: int = 3,
    shrink_passes: int = 0,
    solver: str | None = None,
    psi: float = 0.0,
    progress: bool = False,
    deadline: float | None = None,
    prepared: Prepared | None = None,
) -> TrajectoryResult:
    """Algorithm 2 (thesis 3.2), then a search for a shorter total time (module docstring).

    ``tube`` is a safe tube (``waypoints`` and ``radii`` of shape (N_s + 1, 3) meeting 3.7)
    or a ``(waypoints, radii)`` pair; segment i runs inside box i - 1. Growth rule:
    delta_i = q_i T with q_i = l_i / L and T = T0, alpha_T T0, ... until the LP is
    feasible. Search (``time_search``): the exact minimum time for that allocation, up to
    ``reallocation_rounds`` usage-based re-allocations (while T drops by > 1 %), then
    ``shrink_passes`` passes shortening one segment at a time by 15 % while the LP stays
    feasible. Deterministic: no time budgets, no randomness.

    Raises :class:`TrajectoryInfeasibleError` when the tube cannot host a C^4 curve with these
    end conditions for any T, or no T up to T0 alpha_T^MAX_GROWTH_STEPS (nor up to
    MAX_DURATION_S) works. ``progress`` shows a tqdm bar (stderr) of a long synthesis.
    ``deadline`` (a time.perf_counter() value) stops the re-allocation rounds once passed (the
    curve found so far is returned); ``prepared`` is :func:`exact_time_scale`'s answer for this
    tube, so that a tube already ranked by it is not solved twice.
    """
    cfg = config or TrajectoryParams()
    for name, value in (("reallocation_rounds", reallocation_rounds), ("shrink_passes", shrink_passes)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ParameterError(name, f"must be an integer >= 0, got {value!r}")
    if isinstance(tube, tuple):
        waypoints, radii = np.asarray(tube[0], dtype=float), np.asarray(tube[1], dtype=float)
    else:
        waypoints, radii = np.asarray(tube.waypoints, dtype=float), np.asarray(tube.radii, dtype=float)
    if waypoints.ndim == 2 and waypoints.shape[0] == 1 and waypoints.shape[1] == 3:
        # The start already lies in the shrunk target: a single stationary segment.
        c = np.repeat(waypoints[None, :1, :], cfg.control_points, axis=1)
        traj = PiecewiseBezier(c, [cfg.T0], psi=psi)
        return TrajectoryResult(
            traj, traj, cfg.T0, None, None, 0, 0, 0.0, 0.0, "stationary (start in target)", "none", final_rest_order
        )
    t_start = time.perf_counter()
    if prepared is None:
        lp = BezierLP(waypoints, radii, bounds, cfg.control_points, final_rest_order=final_rest_order, solver=solver)
        prepared = Prepared(lp, None)
    lp = prepared.lp
    bar = _Progress(progress, lp)
    try:
        if time_search and not shrink_passes:
            if prepared.exact is None and not prepared.done:
                prepared.exact = lp.minimum_time(allocation_weights(waypoints, 1.0) * cfg.T0)
            fast = _fast_search(
                prepared, cfg, bounds, bar, t_start, final_rest_order, reallocation_rounds, psi, deadline
            )
            if fast is not None:
                return fast
        return _synthesize(
            lp,
            waypoints,
            cfg,
            bounds,
            bar,
            t_start,
            time_search,
            final_rest_order,
            reallocation_rounds,
            shrink_passes,
            psi,
        )
    finally:
        bar.close()


def _growth_steps(T_min: float, cfg: TrajectoryParams) -> int:
    """The k at which Algorithm 2's loop T = T0 alpha_T^k stops, given the exact minimum T_min.

    Feasibility is monotone in T for fixed q (module docstring), so the loop stops at the first
    k with T0 alpha_T^k >= T_min; the curve there is the minimum-time one stretched, no LP needed.
    """
    if T_min <= cfg.T0:
        return 0
    k = max(0, math.ceil(math.log(T_min / cfg.T0) / math.log(cfg.alpha_T)) - 1)
    while cfg.T0 * cfg.alpha_T**k < T_min * (1.0 + 1e-9):
        k += 1
    return k


def _checked_curve(lp: BezierLP, control_points: Array, durations: Array) -> Array | None:
    """``control_points`` polished axis by axis at ``durations`` if they then meet every constraint exactly."""
    out = np.empty_like(control_points)
    for axis in range(3):
        x = lp.polish(control_points[:, :, axis].reshape(-1), axis, durations)
        out[:, :, axis] = x.reshape(lp.S, lp.Np)
    return out if lp.violation(out, durations) <= 0.0 else None


def _curve_at(lp: BezierLP, control_points: Array, durations: Array) -> tuple[Array, Array] | None:
    """A valid curve at durations a hair longer than ``durations`` (the minimum-time curve stretched,
    which keeps every bound since each contains 0), else the feasibility LP's curve there."""
    for extra in (1e-4, 1e-3, 1e-2):
        d = durations * (1.0 + extra)
        cps = _checked_curve(lp, control_points, d)
        if cps is not None:
            return cps, d
    for extra in (1e-3, 1e-2):
        d = durations * (1.0 + extra)
        cps = lp.solve(d, effort=False)
        if cps is not None:
            return cps, d
    return None


@dataclass
class Prepared:
    """A tube's LP, the exact time scale of the thesis's allocation, and the re-allocation rounds done so far.

    ``rounds`` are the successive improving minimum times (each > REALLOCATION_GAIN shorter than
    the previous); ``done`` once a round brought no such gain (or failed, or was cut off).
    """

    lp: BezierLP
    exact: MinimumTime | None
    rounds: list[MinimumTime] = field(default_factory=list)
    done: bool = False

    @property
    def T(self) -> float | None:
        """The shortest minimum time found so far (None when not even the exact time scale exists)."""
        if self.exact is None:
            return None
        return self.rounds[-1].T if self.rounds else self.exact.T


def _reallocation_step(
    lp: BezierLP, current: MinimumTime, bounds: DerivativeBounds, cutoff: float | None = None
) -> MinimumTime | None:
    """One usage re-allocation: durations times each segment's usage, the exact minimum again; None without gain."""
    usage = segment_usage(current.control_points, current.durations, bounds)
    # A round is kept only when it gains REALLOCATION_GAIN: once one axis needs longer, the
    # others need not be solved (the total is the slowest axis's time).
    gain_cut = current.T * (1.0 - REALLOCATION_GAIN)
    cutoff = gain_cut if cutoff is None else min(cutoff, gain_cut)
    # Re-allocated durations can be badly scaled: an inaccurate answer is taken, since every
    # curve is checked exactly before it is used (and an earlier round's taken if it fails).
    trial = lp.minimum_time(current.durations * np.clip(usage, 0.25, 1.0), cutoff=cutoff, inaccurate_ok=True)
    if trial is None or trial.T > current.T * (1.0 - REALLOCATION_GAIN):
        return None
    return trial


def exact_time_scale(
    tube: TubeLike,
    bounds: DerivativeBounds,
    config: TrajectoryParams | None = None,
    *,
    final_rest_order: int = 3,
    solver: str | None = None,
    rounds: int = 0,
    cutoff: float | None = None,
    first_axis: int | None = None,
    shape_segments: int | None = None,
) -> Prepared:
    """A tube's LP, the exact minimum T of the thesis's allocation q ~ length (one SOCP per axis), and
    ``rounds`` usage re-allocation rounds (3 SOCPs each).

    What :func:`synthesize_trajectory`'s search starts from (pass it back as ``prepared``: nothing is
    solved twice), and a ranking of tubes by the time a curve through them takes. ``cutoff`` stops the
    last round as soon as one axis needs longer (the tube then cannot beat a ranking's best);
    ``first_axis`` is solved first (the one expected to bind, so that a cutoff stops soonest);
    ``shape_segments`` pads the LP to that many segments (one compiled shape for several tubes, with
    each tube's own optimum: :mod:`~quadsafe_ros.planning.axis_problems`).
    """
    cfg = config or TrajectoryParams()
    w = np.asarray(tube.waypoints, dtype=float)
    lp = BezierLP(
        w,
        tube.radii,
        bounds,
        cfg.control_points,
        final_rest_order=final_rest_order,
        solver=solver,
        shape_segments=shape_segments,
    )
    if first_axis is not None:
        lp.prefer_axis(first_axis)
    out = Prepared(lp, lp.minimum_time(allocation_weights(w, 1.0) * cfg.T0))
    if out.exact is None or out.exact.T > MAX_DURATION_S:
        out.done = True
        return out
    current = out.exact
    for k in range(rounds):
        step = _reallocation_step(lp, current, bounds, cutoff if k == rounds - 1 else None)
        if step is None:
            out.done = True
            break
        out.rounds.append(step)
        current = step
    return out


def _fast_search(
    prepared: Prepared,
    cfg: TrajectoryParams,
    bounds: DerivativeBounds,
    bar: _Progress,
    t_start: float,
    final_rest_order: int,
    reallocation_rounds: int,
    psi: float,
    deadline: float | None,
) -> TrajectoryResult | None:
    """The time search in few solves: exact time scale, then usage re-allocation (module docstring).

    1. One SOCP per axis gives the exact minimum T of the thesis's allocation q ~ length; Algorithm 2's
       growth rule stops at the first T0 alpha_T^k above it (:func:`_growth_steps`), and its curve is
       the minimum-time curve stretched to that T (checked exactly), so the growth loop costs no solve.
    2. Usage re-allocation: each segment's duration times its usage of the bounds, one SOCP per axis
       per round, while T drops by more than REALLOCATION_GAIN.
    3. The curve at the best durations is the minimum-time curve stretched by 1e-4 (polished and
       checked exactly), else the feasibility LP's.
    Returns None when a step fails (the caller then runs Algorithm 2's loop literally).
    """
    lp, exact = prepared.lp, prepared.exact
    if exact is None:
        return None
    if exact.T > MAX_TIME_FACTOR * cfg.T0 or exact.T > MAX_DURATION_S:
        return None  # Algorithm 2's loop, run literally, names the cause
    bar("exact time scale", exact.T)
    k = _growth_steps(exact.T, cfg)
    T_growth = cfg.T0 * cfg.alpha_T**k
    growth = _curve_at(lp, exact.control_points, exact.durations * (T_growth / exact.T) / (1.0 + 1e-4))
    if growth is None:
        return None
    growth_traj = PiecewiseBezier(growth[0], growth[1], psi=psi)
    time_growth = time.perf_counter() - t_start
    t_search = time.perf_counter()
    log: list[tuple[str, float]] = [("growth rule", growth_traj.duration), ("exact time scale", exact.T)]
    allocation = "thesis allocation (q ~ length), exact time scale"
    current = exact
    history: list[tuple[MinimumTime, str]] = [(exact, allocation)]
    done = prepared.done
    for rnd in range(reallocation_rounds):
        if rnd < len(prepared.rounds):  # done while ranking the tube
            trial: MinimumTime | None = prepared.rounds[rnd]
        elif done:
            break
        elif deadline is not None and time.perf_counter() > deadline:
            allocation += " (time budget spent: re-allocation stopped)"
            log.append(("time budget spent", current.T))
            break
        else:
            trial = _reallocation_step(lp, current, bounds)
        bar(f"re-allocation {rnd + 1}", current.T if trial is None else trial.T)
        if trial is None:
            break
        current = trial
        allocation = f"usage re-allocation ({rnd + 1} rounds)"
        log.append((f"re-allocation {rnd + 1}", trial.T))
        history.append((trial, allocation))
    final = None
    for h in range(len(history) - 1, -1, -1):  # the shortest first
        found, allocation = history[h]
        final = _curve_at(lp, found.control_points, found.durations)
        if final is not None:
            if h < len(history) - 1:
                allocation += " (a later round's curve failed the exact check)"
            break
    if final is None:
        return None
    traj = PiecewiseBezier(final[0], final[1], psi=psi)
    bar("done", traj.duration)
    if traj.duration > MAX_DURATION_S:
        raise TrajectoryInfeasibleError(_too_long(traj.duration))
    return TrajectoryResult(
        trajectory=traj,
        growth_trajectory=growth_traj,
        T_growth=growth_traj.duration,
        T_scale=exact.T,
        T_search=traj.duration,
        growth_steps=k,
        lp_solves=lp.solves,
        time_growth_s=time_growth,
        time_search_s=time.perf_counter() - t_search,
        allocation=allocation,
        solver=lp.socp_solver,
        final_rest_order=final_rest_order,
        search_log=log,
        compiles=lp.compiles,
        compile_cpu_s=lp.compile_cpu_s,
        solve_cpu_s=lp.solve_cpu_s,
    )


def _synthesize(
    lp: BezierLP,
    waypoints: Array,
    cfg: TrajectoryParams,
    bounds: DerivativeBounds,
    bar: _Progress,
    t_start: float,
    time_search: bool,
    final_rest_order: int,
    reallocation_rounds: int,
    shrink_passes: int,
    psi: float,
) -> TrajectoryResult:
    """The body of :func:`synthesize_trajectory` once the LP is built."""
    q = allocation_weights(waypoints, 1.0)
    no_curve = (
        f"tube: no C^4 piecewise Bezier curve ({lp.S} segments, {lp.Np} control points each) with the initial "
        "and final conditions fits in these boxes for any T; consecutive boxes must overlap with room to turn"
    )

    # Algorithm 2, steps 3-6: T <- alpha_T T until the LP is feasible.
    k = 0
    while not lp.feasible(q * cfg.T0 * cfg.alpha_T**k):
        bar("growth rule", cfg.T0 * cfg.alpha_T**k)
        k += 1
        if k == GROWTH_STEPS_BEFORE_JUMP:
            # Monotonicity in T: the loop stops at the first T0 alpha^k >= T*; jump close to it.
            exact = lp.minimum_time(q * cfg.T0 * cfg.alpha_T**k)
            if exact is None or exact.T > MAX_TIME_FACTOR * cfg.T0:
                raise TrajectoryInfeasibleError(no_curve)
            if exact.T > MAX_DURATION_S:
                raise TrajectoryInfeasibleError(_too_long(exact.T))
            k = max(k, math.floor(math.log(exact.T / cfg.T0) / math.log(cfg.alpha_T)) - 1)
        if k > MAX_GROWTH_STEPS:
            raise TrajectoryInfeasibleError(
                f"trajectory: no feasible T up to T0 alpha_T^{MAX_GROWTH_STEPS} = {cfg.T0 * cfg.alpha_T**MAX_GROWTH_STEPS:g} s"
            )
        if cfg.T0 * cfg.alpha_T**k > MAX_DURATION_S:
            raise TrajectoryInfeasibleError(
                f"trajectory: no feasible T up to the limit of {MAX_DURATION_S:g} s (T0 = {cfg.T0:g} s, "
                f"alpha_T = {cfg.alpha_T:g}, {k} growth steps)"
            )
    T_growth = cfg.T0 * cfg.alpha_T**k
    growth_d = q * T_growth
    # The growth rule's curve: the effort LP when it is the result, else (the search result
    # replaces it) the feasibility LP's solution, which needs no further compilation.
    growth_cp = lp.solve(growth_d, effort=not time_search)
    for stretch in (1e-6, 1e-4, 1e-2):
        if growth_cp is not None:
            break
        # Feasible for the oracle, but no solution passes the exact check: a hair more time.
        growth_d = q * T_growth * (1.0 + stretch)
        growth_cp = lp.solve(growth_d, effort=not time_search)
    if growth_cp is None:
        raise TrajectoryInfeasibleError(
            f"trajectory: the LP at T = {T_growth:g} s is feasible but no solver returns a valid solution"
        )
    growth_traj = PiecewiseBezier(growth_cp, growth_d, psi=psi)
    time_growth = time.perf_counter() - t_start
    bar("growth rule", growth_traj.duration)
    thesis = "thesis allocation (q ~ length), growth rule"
    if not time_search:
        return TrajectoryResult(
            growth_traj,
            growth_traj,
            growth_traj.duration,
            None,
            None,
            k,
            lp.solves,
            time_growth,
            0.0,
            thesis,
            lp.solver,
            final_rest_order,
            [("growth rule", growth_traj.duration)],
        )

    t_search = time.perf_counter()
    log: list[tuple[str, float]] = [("growth rule", growth_traj.duration)]
    best_d = growth_d
    allocation = thesis
    T_scale: float | None = None
    exact = lp.minimum_time(growth_d)
    bar("exact time scale", growth_traj.duration if exact is None else exact.T)
    if exact is not None and growth_traj.duration > exact.T:
        T_scale = exact.T
        best_d = exact.durations
        allocation = "thesis allocation (q ~ length), exact time scale"
        log.append(("exact time scale", exact.T))
        current = exact
        for rnd in range(reallocation_rounds):
            usage = segment_usage(current.control_points, current.durations, bounds)
            trial = lp.minimum_time(current.durations * np.clip(usage, 0.25, 1.0))
            bar(f"re-allocation {rnd + 1}", current.T if trial is None else trial.T)
            if trial is None or trial.T > current.T * (1.0 - REALLOCATION_GAIN):
                break
            current = trial
            best_d = trial.durations
            allocation = f"usage re-allocation ({rnd + 1} rounds)"
            log.append((f"re-allocation {rnd + 1}", trial.T))
    # Shorten one segment at a time while the LP stays feasible (longest segments first).
    stretch = 1.0 + 1e-4  # the effort LP gets a hair of interior
    d_work = best_d * stretch
    if shrink_passes and lp.feasible(d_work):
        shortened = False
        for _ in range(shrink_passes):
            improved = False
            for i in np.argsort(-d_work):
                trial_d = d_work.copy()
                trial_d[i] *= 0.85
                if lp.feasible(trial_d):
                    d_work, improved, shortened = trial_d, True, True
                bar("single-segment shortening", float(d_work.sum()))
            if not improved:
                break
        if shortened:
            best_d = d_work / stretch
            allocation += " + single-segment shortening"
            log.append(("single-segment shortening", float(best_d.sum())))

    # Control points at the best durations from the effort LP (stretched for an interior).
    final_cp: Array | None = None
    final_d = best_d
    for extra in (1e-4, 1e-3, 1e-2):
        final_d = best_d * (1.0 + extra)
        final_cp = lp.solve(final_d)
        if final_cp is not None:
            break
    if final_cp is None:
        final_cp, final_d = growth_cp, growth_d
        allocation = thesis + " (the search result had no valid effort solution)"
    traj = PiecewiseBezier(final_cp, final_d, psi=psi)
    bar("done", traj.duration)
    if traj.duration > MAX_DURATION_S:
        raise TrajectoryInfeasibleError(_too_long(traj.duration))
    time_search = time.perf_counter() - t_search
    return TrajectoryResult(
        trajectory=traj,
        growth_trajectory=growth_traj,
        T_growth=growth_traj.duration,
        T_scale=T_scale,
        T_search=traj.duration,
        growth_steps=k,
        lp_solves=lp.solves,
        time_growth_s=time_growth,
        time_search_s=time_search,
        allocation=allocation,
        solver=lp.solver if lp.socp_solver == lp.solver else f"{lp.solver} (SOCP: {lp.socp_solver})",
        final_rest_order=final_rest_order,
        search_log=log,
        compiles=lp.compiles,
        compile_cpu_s=lp.compile_cpu_s,
        solve_cpu_s=lp.solve_cpu_s,
    )
