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

Runs are simulated in chunks of ``chunk`` (memory: about 35 float64 per run and
record, i.e. 0.2 GB for 250 runs of the seed's 146 s mission at record_dt = 0.05 s);
only per-run figures and, for the plots, the norms of the first ``keep_series``
runs are kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.bounds.initial_set import (
    InitialSetMargins,
    initial_set_margins,
    nominal_initial_state,
    sample_certified_initial_states,
)
from quadsafe_ros.bounds.lyapunov import V1_from_arrays, V2_from_arrays
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.sim.closed_loop import simulate
from quadsafe_ros.sim.integrators import INTEGRATORS
from quadsafe_ros.sim.result import SimResult
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory
from quadsafe_ros.values import Array

__all__ = ["CHECKS", "AssumptionReport", "Certificate", "CertificateSeries", "check_assumptions", "certify"]

CHECKS = ("e_p", "e_v", "f", "V2", "V")
CHECK_TEXT = {
    "e_p": "||e_p|| <= L_p (4.58)",
    "e_v": "||e_v|| <= L_v (4.59)",
    "f": "||kp e_p + kv e_v|| <= L_f (4.60)",
    "V2": "V2(t) <= V2(0) exp(-2 beta t) (4.47)",
    "V": "sqrt(V(t)) <= L(V1(0), V2(0), t) (4.48)",
}
_EPS = float(np.finfo(float).eps)


# ---------------------------------------------------------------------------
# Assumptions along the trajectory
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class AssumptionReport:
    """(4.34) and Corollary 3's condition m p_dd3 > L_f - m g, sampled along the trajectory.

    ``a_ratio`` is max_t max_i |g e3 + p_dd(t)|_i / a_max_i (<= 1 holds) at ``a_time``;
    ``thrust_margin`` is min_t (m p_dd3(t) - (L_f - m g)) in newtons (> 0 holds) at ``thrust_time``.
    """

    a_ratio: float
    a_time: float
    thrust_margin: float
    thrust_time: float
    samples: int

    @property
    def a_max_ok(self) -> bool:
        return math.isfinite(self.a_ratio) and self.a_ratio <= 1.0 + 1e-12

    @property
    def well_defined_ok(self) -> bool:
        return math.isfinite(self.thrust_margin) and self.thrust_margin > 0.0

    @property
    def ok(self) -> bool:
        return self.a_max_ok and self.well_defined_ok

    def to_dict(self) -> dict[str, Any]:
        return {
            "a_max_ok": self.a_max_ok,
            "a_ratio": _json_num(self.a_ratio),
            "a_time": self.a_time,
            "well_defined_ok": self.well_defined_ok,
            "thrust_margin_N": _json_num(self.thrust_margin),
            "thrust_time": self.thrust_time,
            "samples": self.samples,
        }


def check_assumptions(
    trajectory: DesiredTrajectory, bounds: UniformBounds, t_final: float | None = None
) -> AssumptionReport:
    """Check (4.34) and m p_dd3 > L_f - m g on a fine grid of [0, t_final]."""
    T = float(trajectory.duration if t_final is None else t_final)
    n = max(2001, math.ceil(T / 0.005) + 1)
    t = np.linspace(0.0, T, n)
    a = trajectory.flat_output(t).a
    g = bounds.vehicle.gravity
    m = bounds.vehicle.mass
    a_max = np.asarray(bounds.a_max, dtype=float)
    total = a + np.array([0.0, 0.0, g])
    ratio = np.abs(total) / a_max
    worst = np.nanmax(ratio, axis=1) if np.all(np.isfinite(ratio)) else np.full(n, np.nan)
    k = int(np.nanargmax(worst)) if np.any(np.isfinite(worst)) else 0
    margin = m * a[:, 2] - (bounds.L_f - m * g)
    j = int(np.nanargmin(margin)) if np.any(np.isfinite(margin)) else 0
    a_ratio = float(worst[k]) if np.all(np.isfinite(worst)) else math.nan
    thrust = float(margin[j]) if np.all(np.isfinite(margin)) else math.nan
    return AssumptionReport(a_ratio, float(t[k]), thrust, float(t[j]), n)


# ---------------------------------------------------------------------------
# The certificate
# ---------------------------------------------------------------------------


@dataclass
class CertificateSeries:
    """||e_p||, ||e_v|| (T, K) of the first K runs over the record times t (T,), for Figure 5.8."""

    t: Array
    e_p: Array
    e_v: Array


@dataclass
class Certificate:
    """Per-run results of :func:`certify`; arrays have one row per run (N) and one column per check (5)."""

    certified: bool
    reasons: list[str]
    bounds: UniformBounds
    worst_ratio: Array  # (N, 5) max over t > 0 of observed / (bound (1 + rtol) + floor); NaN if any NaN
    worst_time: Array  # (N, 5) time of the worst ratio
    violations: NDArray[np.int64]  # (N, 5) steps with ratio > 1
    nonfinite_steps: NDArray[np.int64]  # (N,) steps with a NaN or inf in any check
    floors: Array  # (N, 5) the numerical floor used per run and check
    failed: NDArray[np.bool_]  # (N,) failed in the simulator (e.g. controller singularity)
    failure_message: list[str | None]
    initial: InitialSetMargins  # Psi(0), e_w energy(0), V1(0) and their (4.62) thresholds
    V2_0: Array  # (N,)
    assumptions: AssumptionReport
    draws: int
    accepted: int
    seed: int
    method: str
    dt: float | None
    record_dt: float
    rtol: float
    floor_factor: float
    duration: float
    records: int
    wall_time_s: float
    series: CertificateSeries | None = None
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def runs(self) -> int:
        return int(self.worst_ratio.shape[0])

    @property
    def run_ok(self) -> NDArray[np.bool_]:
        finite = np.all(np.isfinite(self.worst_ratio), axis=1)
        return np.asarray(finite & (self.violations.sum(axis=1) == 0) & (self.nonfinite_steps == 0) & ~self.failed)

    def worst(self) -> dict[str, float]:
        """Worst ratio over all runs per check (NaN if any is NaN)."""
        return {c: float(np.max(self.worst_ratio[:, i])) for i, c in enumerate(CHECKS)}

    def summary(self) -> str:
        """One line: verdict, runs, worst ratios, violations."""
        w = self.worst()
        head = "CERTIFIED" if self.certified else "NOT CERTIFIED"
        ratios = ", ".join(f"{c} {_fmt(w[c])}" for c in CHECKS)
        n_bad = int(np.count_nonzero(~self.run_ok))
        text = (
            f"{head}: {self.runs - n_bad}/{self.runs} runs within every bound over {self.duration:.1f} s "
            f"({self.method}); worst observed/bound: {ratios}; violations {int(self.violations.sum())}; "
            f"L_p {self.bounds.L_p:.4f} m, L_v {self.bounds.L_v:.4f} m/s; {self.wall_time_s:.1f} s"
        )
        if not self.certified:
            text += "; " + "; ".join(self.reasons[:3]) + (" ..." if len(self.reasons) > 3 else "")
        return text

    def to_dict(self) -> dict[str, Any]:
        """CERT.json: the verdict, the bounds, the settings and a row per run (NaN written as null)."""
        b = self.bounds
        rows = []
        for i in range(self.runs):
            rows.append(
                {
                    "run": i,
                    "ok": bool(self.run_ok[i]),
                    "worst_ratio": {c: _json_num(self.worst_ratio[i, k]) for k, c in enumerate(CHECKS)},
                    "worst_time": {c: _json_num(self.worst_time[i, k]) for k, c in enumerate(CHECKS)},
                    "violations": {c: int(self.violations[i, k]) for k, c in enumerate(CHECKS)},
                    "nonfinite_steps": int(self.nonfinite_steps[i]),
                    "floor": {c: _json_num(self.floors[i, k]) for k, c in enumerate(CHECKS)},
                    "failed": bool(self.failed[i]),
                    "failure": self.failure_message[i],
                    "Psi_0": _json_num(self.initial.psi[i]),
                    "ew_energy_0": _json_num(self.initial.ew_energy[i]),
                    "V1_0": _json_num(self.initial.V1[i]),
                    "V2_0": _json_num(self.V2_0[i]),
                }
            )
        return {
            "format": "quadsafe-certificate",
            "version": 1,
            "certified": self.certified,
            "reasons": list(self.reasons),
            "summary": self.summary(),
            "checks": dict(CHECK_TEXT),
            "worst_ratio": {k: _json_num(v) for k, v in self.worst().items()},
            "violations": {c: int(self.violations[:, k].sum()) for k, c in enumerate(CHECKS)},
            "runs": self.runs,
            "runs_ok": int(np.count_nonzero(self.run_ok)),
            "bounds": {k: _json_num(v) for k, v in b.to_dict().items()},
            "gains": b.gains.to_dict(),
            "gamma1": b.gamma1,
            "gamma2": b.gamma2,
            "vehicle": {
                "name": b.vehicle.name,
                "mass": b.vehicle.mass,
                "inertia": [list(r) for r in b.vehicle.inertia],
            },
            "a_max": list(b.a_max),
            "initial_set_params": {
                "psi_bar": b.initial_set.psi_bar,
                "alpha_psi": b.initial_set.alpha_psi,
                "V1_bar": b.initial_set.V1_bar,
            },
            "initial_set": {
                "psi_max": self.initial.psi_max,
                "ew_energy_max": self.initial.ew_energy_max,
                "V1_max": self.initial.V1_max,
                "all_meet_4_62": bool(np.all(self.initial.ok)),
                "draws": self.draws,
                "accepted": self.accepted,
            },
            "assumptions": self.assumptions.to_dict(),
            "settings": {
                "seed": self.seed,
                "method": self.method,
                "dt": self.dt,
                "record_dt": self.record_dt,
                "rtol": self.rtol,
                "floor_factor": self.floor_factor,
                "duration": self.duration,
                "records": self.records,
            },
            "wall_time_s": self.wall_time_s,
            "per_run": rows,
        }


def _json_num(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def _fmt(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.3g}"


def _norm(a: Array) -> Array:
    return np.asarray(np.sqrt(np.einsum("...i,...i->...", a, a)), dtype=float)


@dataclass
class _ChunkResult:
    worst: Array
    when: Array
    violations: NDArray[np.int64]
    nonfinite: NDArray[np.int64]
    floors: Array
    failed: NDArray[np.bool_]
    messages: list[str | None]
    t: Array
    ep: Array
    ev: Array
    nominal_ok: bool


def _floors(sim: SimResult, bounds: UniformBounds, factor: float) -> Array:
    """(n, 5) numerical floors of the runs 1..n of ``sim`` from its nominal run 0 (see the module docstring)."""
    e = sim.errors
    kp, kv, kR = bounds.gains.kp, bounds.gains.kv, bounds.gains.kR
    m, c1, c2 = bounds.vehicle.mass, bounds.c1, bounds.c2
    lam_max = bounds.vehicle.lambda_max_J

    def nominal_max(x: Array) -> float:
        v = np.abs(x[:, 0]) if x.ndim == 2 else _norm(x[:, 0])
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


def _check_chunk(sim: SimResult, bounds: UniformBounds, rtol: float, factor: float, keep: int) -> _ChunkResult:
    e = sim.errors
    t = sim.t
    kp, kv = bounds.gains.kp, bounds.gains.kv
    ep_v, ev_v = e.e_p[:, 1:], e.e_v[:, 1:]
    ep = _norm(ep_v)
    ev = _norm(ev_v)
    ff = _norm(kp * ep_v + kv * ev_v)
    v1 = V1_from_arrays(ep_v, ev_v, kp, bounds.vehicle.mass, bounds.c1)
    v2 = V2_from_arrays(e.e_R[:, 1:], e.e_w[:, 1:], e.Psi[:, 1:], bounds.vehicle.J, kR=bounds.gains.kR, c2=bounds.c2)
    # Rounding can make V a tiny negative number at the floor; sqrt of that is 0, and NaN stays NaN.
    with np.errstate(invalid="ignore"):
        sqrt_v = np.sqrt(np.where(v1 + v2 < 0.0, 0.0, v1 + v2))
    x0, y0 = v1[0], v2[0]
    b4 = y0[None, :] * np.exp(-2.0 * bounds.beta * t)[:, None]
    b5 = bounds.L(x0[None, :], y0[None, :], t[:, None])
    floors = _floors(sim, bounds, factor)
    observed = (ep, ev, ff, v2, sqrt_v)
    limits = (bounds.L_p, bounds.L_v, bounds.L_f, b4, b5)
    n = ep.shape[1]
    worst = np.empty((n, len(CHECKS)))
    when = np.empty((n, len(CHECKS)))
    viol = np.zeros((n, len(CHECKS)), dtype=np.int64)
    bad_steps = np.zeros((t.shape[0], n), dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for k, (obs, lim) in enumerate(zip(observed, limits, strict=True)):
            allowed = np.asarray(lim) * (1.0 + rtol) + floors[None, :, k]
            ratio = obs / allowed
            fin = np.isfinite(ratio)
            bad_steps |= ~fin
            viol[:, k] = np.count_nonzero(fin & (ratio > 1.0), axis=0)
            r = np.where(fin, ratio, -np.inf)
            # Report the worst over t > 0: at t = 0 the decay bounds (4.47)-(4.48) are tight by
            # construction (V2(0) <= V2(0)), which says nothing. Violations count every record.
            idx = np.argmax(r[1:], axis=0) + 1 if r.shape[0] > 1 else np.argmax(r, axis=0)
            worst[:, k] = np.where(np.all(fin, axis=0), r[idx, np.arange(n)], np.nan)
            when[:, k] = t[idx]
    nonfinite_steps = np.count_nonzero(bad_steps, axis=0).astype(np.int64)
    return _ChunkResult(
        worst=worst,
        when=when,
        violations=viol,
        nonfinite=nonfinite_steps,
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
) -> Certificate:
    """Simulate ``runs`` closed-loop runs from certified initial states and check the bounds (module docstring).

    ``seed`` seeds the initial-state sampler (numpy Generator); ``method``, ``dt``,
    ``record_dt`` and ``attitude`` go to the simulator; ``t_final`` defaults to the
    trajectory's duration. ``progress`` shows tqdm bars (runs done, and simulated time of the
    chunk in flight); ``on_chunk(done,
    total)`` is called after every chunk.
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
    wall0 = time.perf_counter()
    T = float(trajectory.duration if t_final is None else t_final)
    if not (math.isfinite(T) and T > 0.0):
        raise ParameterError("t_final", f"must be finite and > 0, got {T}")

    reasons: list[str] = []
    for name, value in bounds.to_dict().items():
        if not math.isfinite(value):
            reasons.append(f"bound {name} is not finite")
    assumptions = check_assumptions(trajectory, bounds, T)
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
    desired0 = trajectory.flat_output(np.array([0.0]))
    nominal, _, _ = nominal_initial_state(desired0, bounds, attitude)

    bar = None
    if progress:
        from tqdm import tqdm  # imported only when asked for

        bar = tqdm(total=int(runs), unit="run", desc="certify")
    parts: list[_ChunkResult] = []
    keep_left = max(0, int(keep_series))
    sim_stats: list[dict[str, Any]] = []
    try:
        for start in range(0, int(runs), int(chunk)):
            stop = min(int(runs), start + int(chunk))
            x0 = _stack(nominal, sample.states[start:stop])
            sim = simulate(
                x0,
                trajectory,
                bounds.gains,
                bounds.vehicle,
                t_final=T,
                method=method,
                dt=dt,
                record_dt=record_dt,
                attitude=attitude,
                progress=progress,
            )
            keep = min(keep_left, stop - start)
            parts.append(_check_chunk(sim, bounds, rtol, floor_factor, keep))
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

    worst = np.concatenate([p.worst for p in parts])
    when = np.concatenate([p.when for p in parts])
    viol = np.concatenate([p.violations for p in parts])
    nonfinite = np.concatenate([p.nonfinite for p in parts])
    floors = np.concatenate([p.floors for p in parts])
    failed = np.concatenate([p.failed for p in parts])
    messages = [m for p in parts for m in p.messages]
    t_rec = parts[0].t
    series = CertificateSeries(
        t=t_rec, e_p=np.concatenate([p.ep for p in parts], axis=1), e_v=np.concatenate([p.ev for p in parts], axis=1)
    )
    margins = initial_set_margins(sample.errors, bounds)
    v2_0 = V2_from_arrays(
        sample.errors.e_R, sample.errors.e_w, sample.errors.Psi, bounds.vehicle.J, bounds.gains.kR, bounds.c2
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
    for k, c in enumerate(CHECKS):
        n_bad = int(np.count_nonzero(viol[:, k]))
        if n_bad:
            i = int(np.argmax(np.where(np.isfinite(worst[:, k]), worst[:, k], -np.inf)))
            reasons.append(
                f"{CHECK_TEXT[c]} violated in {n_bad} runs (worst: run {i}, ratio {_fmt(worst[i, k])} at t = {when[i, k]:.2f} s)"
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
        method=method,
        dt=dt if method == "lie_rk4" else None,
        record_dt=float(t_rec[1] - t_rec[0]) if t_rec.shape[0] > 1 else T,
        rtol=rtol,
        floor_factor=floor_factor,
        duration=T,
        records=int(t_rec.shape[0]),
        wall_time_s=time.perf_counter() - wall0,
        series=series,
        stats={"chunks": sim_stats},
    )
