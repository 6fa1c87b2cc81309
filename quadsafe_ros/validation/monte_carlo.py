"""Monte Carlo certificate of the tracking bounds along a desired trajectory (thesis 5.1.4-5.1.5).

N closed-loop runs start from certified initial states (sampled as in 5.1.4 and
kept only if they meet (4.62)) and are simulated with
:func:`~quadsafe_ros.sim.closed_loop.simulate`. At every recorded step of every run
five claims of Theorem 4.3.1 and Corollaries 2-3 are checked:

    ======== ======================================= =========================
    check    observed                                bound
    ======== ======================================= =========================
    e_p      ||e_p(t)||                               L_p(V1_bar, V2_bar)  (4.58)
    e_v      ||e_v(t)||                               L_v(V1_bar, V2_bar)  (4.59)
    f        ||kp e_p(t) + kv e_v(t)||                L_f(V1_bar, V2_bar)  (4.60)
    V2       V2(t)                                    V2(0) e^{-2 beta t}  (4.47)
    V        sqrt(V(t))                               L(V1(0), V2(0), t)   (4.48)
    ======== ======================================= =========================

and so are the assumptions along the trajectory: |g e3 + p_dd(t)| <= a_max
componentwise (4.34) and m p_dd3(t) > L_f - m g (Corollary 3's well-definedness
condition), on a grid of step min(0.005 s, T/2000).

Tolerance (documented, because the bounds (4.47)-(4.48) decay exponentially and
after a few seconds fall below what floating point can represent of the
errors): a step passes when

    observed <= bound (1 + rtol) + floor

with ``rtol`` (default 1e-6) for the integrator's relative error, and a
per-run numerical floor measured, not guessed. Every chunk of runs is simulated
together with one extra *nominal* run that starts exactly on the trajectory:
its exact errors are identically zero, so whatever it records is numerical
error of that integrator on that trajectory (for "rk45" also with the same
steps, since solve_ivp steps a batch together). The floor of a run is
``floor_factor`` (default 10) times the nominal run's largest recorded errors,
plus the run's own orthogonality drift ||R^T R - I|| (which offsets Psi as
computed from a non-orthogonal R, notably with "rk45"), plus a few ulps;
V-type floors are V evaluated at those error levels. For the constant bounds
L_p, L_v, L_f the floor is negligible (about 1e-12 against 0.2); it only
matters for (4.47)-(4.48) once their bound is below about 1e-7.

The ratio reported per run and check is observed / (bound (1 + rtol) + floor),
maximised over time: <= 1 passes. A run is certified only if none of its
ratios exceeds 1, every number is finite and the simulator did not fail it;
the certificate is certified only if every run is, the initial states meet
(4.62), the assumptions hold and the bounds are finite. NaN anywhere is a
failure, never a pass.

**The loop as flown** (``loop``, issue 11): the runs fly the sampled, delayed, noisy loop
that a :class:`~quadsafe_ros.parameters.LoopParams` declares
(:func:`~quadsafe_ros.sim.sampled_loop.simulate_loop`), and every sample is checked against
the bounds the caller supplies, :mod:`~quadsafe_ros.validation.loop_checks` (L_p, L_v, L_f
and a time-varying position bound; the thesis's by default). There is no nominal run: its
errors would be the loop's, not numerical error, and against bounds of about 0.2 the floor is
a few ulps. Per check the certificate reports the worst observed / bound ratio and the
conservatism bound / worst observed, and records the loop.

Runs are simulated in chunks of ``chunk`` (memory: about 35 float64 per run and
record, i.e. 0.2 GB for 250 runs of the seed's 146 s mission at record_dt = 0.05 s);
only per-run figures and, for the plots, the norms of the first ``keep_series``
runs are kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from quadsafe_ros.bounds.initial_set import (
    initial_set_margins,
    nominal_initial_state,
    sample_certified_initial_states,
)
from quadsafe_ros.bounds.lyapunov import V1_from_arrays, V2_from_arrays
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.sim.closed_loop import simulate
from quadsafe_ros.sim.integrators import INTEGRATORS
from quadsafe_ros.sim.result import SimResult
from quadsafe_ros.sim.sampled_loop import OnboardLaw, simulate_loop
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory
from quadsafe_ros.validation.certificate import (
    CHECK_TEXT,
    CHECKS,
    AssumptionReport,
    Certificate,
    CertificateSeries,
    CheckedBounds,
    _fmt,
    check_assumptions,
)
from quadsafe_ros.validation.loop_checks import (
    LOOP_CHECK_TEXT,
    LOOP_CHECKS,
    ChunkResult,
    IdealLoopBounds,
    LoopBoundsLike,
    check_loop_chunk,
    norm,
    ratio_table,
)
from quadsafe_ros.values import Array

__all__ = ["CHECKS", "AssumptionReport", "Certificate", "CertificateSeries", "check_assumptions", "certify"]

_EPS = float(np.finfo(float).eps)


def _floors(sim: SimResult, bounds: UniformBounds, factor: float) -> Array:
    """(n, 5) numerical floors of the runs 1..n of ``sim`` from its nominal run 0 (see the module docstring)."""
    e = sim.errors
    kp, kv, kR = bounds.gains.kp, bounds.gains.kv, bounds.gains.kR
    m, c1, c2 = bounds.vehicle.mass, bounds.c1, bounds.c2
    lam_max = bounds.vehicle.lambda_max_J

    def nominal_max(x: Array) -> float:
        v = np.abs(x[:, 0]) if x.ndim == 2 else norm(x[:, 0])
        return float(np.max(v)) if np.all(np.isfinite(v)) else math.inf

    scale_p = float(np.max(np.abs(sim.p_d))) + 1.0
    scale_v = float(np.max(np.abs(sim.desired.v))) + 1.0
    fp = factor * nominal_max(e.e_p) + 8 * _EPS * scale_p
    fv = factor * nominal_max(e.e_v) + 8 * _EPS * scale_v
    fw = factor * nominal_max(e.e_w) + 8 * _EPS
    drift = np.maximum(sim.orthogonality_drift[1:], sim.orthogonality_drift[0])
    fR = factor * nominal_max(e.e_R) + drift + 8 * _EPS
    fpsi = factor * nominal_max(e.Psi) + drift + 16 * _EPS
    v1 = 0.5 * kp * fp**2 + 0.5 * m * fv**2 + c1 * fp * fv
    v2 = 0.5 * lam_max * fw**2 + kR * fpsi + c2 * fR * fw
    n = drift.shape[0]
    out = np.empty((n, len(CHECKS)))
    out[:, 0] = fp
    out[:, 1] = fv
    out[:, 2] = kp * fp + kv * fv
    out[:, 3] = v2
    out[:, 4] = np.sqrt(v1 + v2)
    return out


def _check_chunk(sim: SimResult, bounds: UniformBounds, rtol: float, factor: float, keep: int) -> ChunkResult:
    e = sim.errors
    t = sim.t
    kp, kv = bounds.gains.kp, bounds.gains.kv
    ep_v, ev_v = e.e_p[:, 1:], e.e_v[:, 1:]
    ep = norm(ep_v)
    ev = norm(ev_v)
    ff = norm(kp * ep_v + kv * ev_v)
    v1 = V1_from_arrays(ep_v, ev_v, kp, bounds.vehicle.mass, bounds.c1)
    v2 = V2_from_arrays(e.e_R[:, 1:], e.e_w[:, 1:], e.Psi[:, 1:], bounds.vehicle.J, kR=bounds.gains.kR, c2=bounds.c2)
    # Rounding can make V a tiny negative number at the floor; sqrt of that is 0, and NaN stays NaN.
    with np.errstate(invalid="ignore"):
        sqrt_v = np.sqrt(np.where(v1 + v2 < 0.0, 0.0, v1 + v2))
    x0, y0 = v1[0], v2[0]
    b4 = y0[None, :] * np.exp(-2.0 * bounds.beta * t)[:, None]
    b5 = bounds.L(x0[None, :], y0[None, :], t[:, None])
    floors = _floors(sim, bounds, factor)
    table = ratio_table(t, (ep, ev, ff, v2, sqrt_v), (bounds.L_p, bounds.L_v, bounds.L_f, b4, b5), floors, rtol)
    return ChunkResult(
        table=table,
        floors=floors,
        failed=np.asarray(sim.failed[1:], dtype=bool),
        messages=list(sim.failure_message[1:]),
        t=t,
        ep=ep[:, :keep].copy(),
        ev=ev[:, :keep].copy(),
        nominal_ok=bool(not sim.failed[0] and np.all(np.isfinite(floors))),
    )


def _stack(nominal: QuadState, states: QuadState) -> QuadState:
    return QuadState(
        np.concatenate([nominal.p, states.p]),
        np.concatenate([nominal.v, states.v]),
        np.concatenate([nominal.R, states.R]),
        np.concatenate([nominal.w, states.w]),
    )


def _loop_generators(seed: int, runs: int) -> list[np.random.Generator]:
    """One Generator per run for the loop's measurement errors, independent of the initial-state sampler's."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence([int(seed) & (2**63 - 1), 1]).spawn(runs)]


def certify(
    trajectory: DesiredTrajectory,
    bounds: UniformBounds,
    *,
    runs: int,
    seed: int = 0,
    method: str = "lie_rk4",
    dt: float = 0.005,
    record_dt: float | None = None,
    rtol: float = 1e-6,
    floor_factor: float = 10.0,
    chunk: int = 250,
    attitude: str = "minimal",
    t_final: float | None = None,
    keep_series: int = 20,
    progress: bool = False,
    on_chunk: Callable[[int, int], None] | None = None,
    loop: LoopParams | None = None,
    loop_bounds: LoopBoundsLike | None = None,
    onboard_law: OnboardLaw | None = None,
    noise: str = "uniform",
    estimator: VelocityEstimatorParams | None = None,
    pwm: bool = False,
    workers: int = 1,
) -> Certificate:
    """Simulate ``runs`` closed-loop runs from certified initial states and check the bounds (module docstring).

    ``seed`` seeds the initial-state sampler (numpy Generator); ``method``, ``dt``,
    ``record_dt`` and ``attitude`` go to the simulator; ``t_final`` defaults to the
    trajectory's duration. ``progress`` shows tqdm bars (runs done, and simulated time of the
    chunk in flight); ``on_chunk(done, total)`` is called after every chunk.

    ``loop`` None certifies the thesis's ideal loop (:data:`CHECKS`). With a ``loop`` the runs
    fly it (:func:`~quadsafe_ros.sim.sampled_loop.simulate_loop`: ``onboard_law``, ``noise``,
    ``estimator``, ``pwm`` go there, ``dt`` is its longest sub-step, ``method`` must be
    "lie_rk4"; the measurement errors come from one Generator per run seeded by ``seed``, so
    neither ``chunk`` nor ``workers`` changes a run) and every sample is checked against
    ``loop_bounds`` (:data:`~quadsafe_ros.validation.loop_checks.LOOP_CHECKS`; default the
    ideal bounds, :class:`~quadsafe_ros.validation.loop_checks.IdealLoopBounds`).
    """
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise ParameterError("runs", f"must be an integer >= 1, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParameterError("seed", f"must be an integer, got {seed!r}")
    if method not in INTEGRATORS:
        raise ParameterError("method", f"must be one of {', '.join(INTEGRATORS)}, got {method!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise ParameterError("chunk", f"must be an integer >= 1, got {chunk!r}")
    for name, val in (("rtol", rtol), ("floor_factor", floor_factor)):
        if not (math.isfinite(val) and val >= 0.0):
            raise ParameterError(name, f"must be finite and >= 0, got {val}")
    if not isinstance(trajectory, DesiredTrajectory):
        raise ParameterError("trajectory", "must implement DesiredTrajectory (duration and flat_output(t))")
    if loop is not None:
        if not isinstance(loop, LoopParams):
            raise ParameterError("loop", f"must be LoopParams or None, got {type(loop).__name__}")
        if method != "lie_rk4":
            raise ParameterError("method", f"the loop as flown is integrated with lie_rk4 only, got {method!r}")
        if loop_bounds is not None and not isinstance(loop_bounds, LoopBoundsLike):
            raise ParameterError("loop_bounds", "must have L_p, L_v, L_f and position_bound(x, y, t)")
    elif loop_bounds is not None:
        raise ParameterError("loop_bounds", "needs a loop: the ideal certificate checks the thesis's bounds")
    wall0 = time.perf_counter()
    T = float(trajectory.duration if t_final is None else t_final)
    if not (math.isfinite(T) and T > 0.0):
        raise ParameterError("t_final", f"must be finite and > 0, got {T}")
    checked: LoopBoundsLike | None = None
    if loop is not None:
        checked = IdealLoopBounds(bounds) if loop_bounds is None else loop_bounds
    L_f = None if checked is None else float(checked.L_f)

    reasons: list[str] = []
    for name, value in bounds.to_dict().items():
        if not math.isfinite(value):
            reasons.append(f"bound {name} is not finite")
    if checked is not None:
        for name in ("L_p", "L_v", "L_f"):
            if not math.isfinite(float(getattr(checked, name))):
                reasons.append(f"loop bound {name} is not finite")
    assumptions = check_assumptions(trajectory, bounds, T, L_f=L_f)
    if not assumptions.a_max_ok:
        reasons.append(
            f"assumption (4.34) fails: |g e3 + p_dd| reaches {_fmt(assumptions.a_ratio)} x a_max at t = {assumptions.a_time:.2f} s"
        )
    if not assumptions.well_defined_ok:
        reasons.append(
            f"Corollary 3 fails: m p_dd3 - (L_f - m g) = {_fmt(assumptions.thrust_margin)} N at t = {assumptions.thrust_time:.2f} s"
        )

    rng = np.random.default_rng(int(seed))
    sample = sample_certified_initial_states(trajectory, bounds, int(runs), rng, attitude=attitude)
    margins = initial_set_margins(sample.errors, bounds)
    v2_0 = V2_from_arrays(
        sample.errors.e_R, sample.errors.e_w, sample.errors.Psi, bounds.vehicle.J, bounds.gains.kR, bounds.c2
    )
    desired0 = trajectory.flat_output(np.array([0.0]))
    nominal, _, _ = nominal_initial_state(desired0, bounds, attitude)
    loop_rngs = _loop_generators(int(seed), int(runs)) if loop is not None else []

    bar = None
    if progress:
        from tqdm import tqdm  # imported only when asked for

        bar = tqdm(total=int(runs), unit="run", desc="certify")
    parts: list[ChunkResult] = []
    keep_left = max(0, int(keep_series))
    sim_stats: list[dict[str, Any]] = []
    try:
        for start in range(0, int(runs), int(chunk)):
            stop = min(int(runs), start + int(chunk))
            keep = min(keep_left, stop - start)
            if loop is None:
                sim = simulate(
                    _stack(nominal, sample.states[start:stop]),
                    trajectory,
                    bounds.gains,
                    bounds.vehicle,
                    t_final=T,
                    method=method,
                    dt=dt,
                    record_dt=record_dt,
                    attitude=attitude,
                    progress=progress,
                    workers=workers,
                )
                parts.append(_check_chunk(sim, bounds, rtol, floor_factor, keep))
            else:
                assert checked is not None
                sim = simulate_loop(
                    sample.states[start:stop],
                    trajectory,
                    bounds.gains,
                    bounds.vehicle,
                    loop,
                    rng=loop_rngs[start:stop],
                    t_final=T,
                    max_step=dt,
                    record_dt=record_dt,
                    estimator=estimator,
                    noise=noise,
                    onboard_law=onboard_law,
                    pwm=pwm,
                    attitude=attitude,
                    workers=workers,
                )
                parts.append(check_loop_chunk(sim, checked, bounds, v2_0[start:stop], rtol, keep))
            keep_left -= keep
            sim_stats.append({"runs": stop - start, "wall_time_s": sim.wall_time, **sim.stats})
            del sim
            if bar is not None:
                bar.update(stop - start)
            if on_chunk is not None:
                on_chunk(stop, int(runs))
    finally:
        if bar is not None:
            bar.close()

    checks = CHECKS if loop is None else LOOP_CHECKS
    texts = CHECK_TEXT if loop is None else LOOP_CHECK_TEXT
    worst = np.concatenate([p.table.worst for p in parts])
    when = np.concatenate([p.table.when for p in parts])
    value = np.concatenate([p.table.value for p in parts])
    viol = np.concatenate([p.table.violations for p in parts])
    nonfinite = np.concatenate([p.table.nonfinite for p in parts])
    floors = np.concatenate([p.floors for p in parts])
    failed = np.concatenate([p.failed for p in parts])
    messages = [m for p in parts for m in p.messages]
    t_rec = parts[0].t
    series = CertificateSeries(
        t=t_rec, e_p=np.concatenate([p.ep for p in parts], axis=1), e_v=np.concatenate([p.ev for p in parts], axis=1)
    )

    if not np.all(margins.ok):
        reasons.append(f"{int(np.count_nonzero(~margins.ok))} initial states do not meet (4.62)")
    if not all(p.nominal_ok for p in parts):
        reasons.append("the nominal run (zero initial error) failed or was not finite: the numerical floor is unknown")
    if np.any(failed):
        first = int(np.flatnonzero(failed)[0])
        reasons.append(f"{int(failed.sum())} runs failed in the simulator (run {first}: {messages[first]})")
    if np.any(nonfinite):
        reasons.append(f"{int(np.count_nonzero(nonfinite))} runs have non-finite values")
    for k, c in enumerate(checks):
        n_bad = int(np.count_nonzero(viol[:, k]))
        if n_bad:
            i = int(np.argmax(np.where(np.isfinite(worst[:, k]), worst[:, k], -np.inf)))
            reasons.append(
                f"{texts[c]} violated in {n_bad} runs (worst: run {i}, ratio {_fmt(worst[i, k])} at t = {when[i, k]:.2f} s)"
            )
    if not np.all(np.isfinite(worst)) and not np.any(nonfinite):
        reasons.append("a worst ratio is not finite")
    certified = not reasons

    return Certificate(
        certified=certified,
        reasons=reasons,
        bounds=bounds,
        worst_ratio=worst,
        worst_time=when,
        violations=viol,
        nonfinite_steps=nonfinite,
        floors=floors,
        failed=failed,
        failure_message=messages,
        initial=margins,
        V2_0=v2_0,
        assumptions=assumptions,
        draws=sample.draws,
        accepted=sample.accepted,
        seed=int(seed),
        method=method if loop is None else f"{method}, sampled loop",
        dt=dt if method == "lie_rk4" else None,
        record_dt=float(t_rec[1] - t_rec[0]) if t_rec.shape[0] > 1 else T,
        rtol=rtol,
        floor_factor=floor_factor,
        duration=T,
        records=int(t_rec.shape[0]),
        wall_time_s=time.perf_counter() - wall0,
        series=series,
        stats={"chunks": sim_stats},
        checks=checks,
        check_text=dict(texts),
        loop=loop,
        checked=None
        if checked is None
        else CheckedBounds(
            "ideal" if isinstance(checked, IdealLoopBounds) else "loop",
            float(checked.L_p),
            float(checked.L_v),
            float(checked.L_f),
        ),
        worst_value=value,
    )
