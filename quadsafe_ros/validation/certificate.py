"""The certificate's record: the checks, the assumptions along the trajectory, the per-run verdicts, CERT.json.

:func:`~quadsafe_ros.validation.monte_carlo.certify` fills a :class:`Certificate`: one row per
run and one column per check, the checks being :data:`CHECKS` for the thesis's ideal loop
(5.1.4-5.1.5: Theorem 4.3.1 and Corollaries 2-3) or
:data:`~quadsafe_ros.validation.loop_checks.LOOP_CHECKS` for the loop as flown. Per check it
reports the worst ratio observed / bound over all runs and samples (<= 1 passes) and the
conservatism, its inverse: bound / worst observed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.bounds.initial_set import InitialSetMargins
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.parameters import LoopParams, to_dict
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory
from quadsafe_ros.values import Array

__all__ = [
    "CHECKS",
    "CHECK_TEXT",
    "AssumptionReport",
    "Certificate",
    "CertificateSeries",
    "CheckedBounds",
    "check_assumptions",
    "loop_text",
]

CHECKS = ("e_p", "e_v", "f", "V2", "V")
CHECK_TEXT = {
    "e_p": "||e_p|| <= L_p (4.58)",
    "e_v": "||e_v|| <= L_v (4.59)",
    "f": "||kp e_p + kv e_v|| <= L_f (4.60)",
    "V2": "V2(t) <= V2(0) exp(-2 beta t) (4.47)",
    "V": "sqrt(V(t)) <= L(V1(0), V2(0), t) (4.48)",
}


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
    trajectory: DesiredTrajectory, bounds: UniformBounds, t_final: float | None = None, *, L_f: float | None = None
) -> AssumptionReport:
    """Check (4.34) and m p_dd3 > L_f - m g on a fine grid of [0, t_final].

    ``L_f`` defaults to the bounds' (4.60); a loop certificate passes the L_f it checks against.
    """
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
    margin = m * a[:, 2] - ((bounds.L_f if L_f is None else float(L_f)) - m * g)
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


@dataclass(frozen=True)
class CheckedBounds:
    """The bounds a certificate checked: ``kind`` "ideal" (the thesis's, 4.58-4.60) or "loop" (the loop's)."""

    kind: str
    L_p: float
    L_v: float
    L_f: float

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "L_p": _json_num(self.L_p), "L_v": _json_num(self.L_v), "L_f": _json_num(self.L_f)}


@dataclass
class Certificate:
    """Per-run results of :func:`~quadsafe_ros.validation.monte_carlo.certify`: one row per run (N), one
    column per check (``checks``: :data:`CHECKS` for the ideal loop, ``LOOP_CHECKS`` for a ``loop``)."""

    certified: bool
    reasons: list[str]
    bounds: UniformBounds
    worst_ratio: Array  # (N, C) max over t > 0 of observed / (bound (1 + rtol) + floor); NaN if any NaN
    worst_time: Array  # (N, C) time of the worst ratio
    violations: NDArray[np.int64]  # (N, C) steps with ratio > 1
    nonfinite_steps: NDArray[np.int64]  # (N,) steps with a NaN or inf in any check
    floors: Array  # (N, C) the numerical floor used per run and check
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
    checks: tuple[str, ...] = CHECKS
    check_text: dict[str, str] = field(default_factory=lambda: dict(CHECK_TEXT))
    loop: LoopParams | None = None
    """The loop simulated; None: the thesis's ideal loop (continuous time, exact state)."""
    checked: CheckedBounds | None = None
    """The constant bounds checked (None: ``bounds``' own, the ideal certificate)."""
    worst_value: Array | None = None
    """(N, C) the observed value at the worst ratio (e.g. max ||e_p||); None where not kept."""

    @property
    def runs(self) -> int:
        return int(self.worst_ratio.shape[0])

    @property
    def run_ok(self) -> NDArray[np.bool_]:
        finite = np.all(np.isfinite(self.worst_ratio), axis=1)
        return np.asarray(finite & (self.violations.sum(axis=1) == 0) & (self.nonfinite_steps == 0) & ~self.failed)

    @property
    def checked_bounds(self) -> CheckedBounds:
        """The L_p, L_v, L_f this certificate checked."""
        if self.checked is not None:
            return self.checked
        b = self.bounds
        return CheckedBounds("ideal", b.L_p, b.L_v, b.L_f)

    def worst(self) -> dict[str, float]:
        """Worst ratio observed / bound over all runs per check (NaN if any is NaN)."""
        return {c: float(np.max(self.worst_ratio[:, i])) for i, c in enumerate(self.checks)}

    def conservatism(self) -> dict[str, float]:
        """Per check, bound / worst observed: 1 / :meth:`worst` (inf if nothing was observed, NaN if any NaN)."""
        out = {}
        for c, w in self.worst().items():
            out[c] = math.nan if not math.isfinite(w) else (math.inf if w <= 0.0 else 1.0 / w)
        return out

    def worst_observed(self) -> dict[str, float]:
        """Per check, the largest observed value at a run's worst ratio (e.g. max ||e_p|| for e_p)."""
        if self.worst_value is None:
            return {}
        return {c: float(np.max(self.worst_value[:, i])) for i, c in enumerate(self.checks)}

    def summary(self) -> str:
        """One line: verdict, runs, the loop, worst ratios and conservatism, violations."""
        w = self.worst()
        cons = self.conservatism()
        cb = self.checked_bounds
        head = "CERTIFIED" if self.certified else "NOT CERTIFIED"
        ratios = ", ".join(f"{c} {_fmt(w[c])}" for c in self.checks)
        conserv = ", ".join(f"{c} {_fmt(cons[c])}" for c in self.checks)
        n_bad = int(np.count_nonzero(~self.run_ok))
        text = (
            f"{head}: {self.runs - n_bad}/{self.runs} runs within every bound over {self.duration:.1f} s "
            f"({loop_text(self.loop)}, {self.method}); worst observed/bound: {ratios}; "
            f"conservatism bound/worst: {conserv}; violations {int(self.violations.sum())}; "
            f"{cb.kind} bounds L_p {cb.L_p:.4f} m, L_v {cb.L_v:.4f} m/s; {self.wall_time_s:.1f} s"
        )
        if not self.certified:
            text += "; " + "; ".join(self.reasons[:3]) + (" ..." if len(self.reasons) > 3 else "")
        return text

    def to_dict(self) -> dict[str, Any]:
        """CERT.json: the verdict, the loop, the bounds, the settings and a row per run (NaN written as null)."""
        b = self.bounds
        checks = self.checks
        rows = []
        for i in range(self.runs):
            rows.append(
                {
                    "run": i,
                    "ok": bool(self.run_ok[i]),
                    "worst_ratio": {c: _json_num(self.worst_ratio[i, k]) for k, c in enumerate(checks)},
                    "worst_time": {c: _json_num(self.worst_time[i, k]) for k, c in enumerate(checks)},
                    "violations": {c: int(self.violations[i, k]) for k, c in enumerate(checks)},
                    "nonfinite_steps": int(self.nonfinite_steps[i]),
                    "floor": {c: _json_num(self.floors[i, k]) for k, c in enumerate(checks)},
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
            "loop": None if self.loop is None else to_dict(self.loop),
            "checks": {c: self.check_text[c] for c in checks},
            "checked_bounds": self.checked_bounds.to_dict(),
            "worst_ratio": {k: _json_num(v) for k, v in self.worst().items()},
            "conservatism": {k: _json_num(v) for k, v in self.conservatism().items()},
            "worst_observed": {k: _json_num(v) for k, v in self.worst_observed().items()},
            "violations": {c: int(self.violations[:, k].sum()) for k, c in enumerate(checks)},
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


def loop_text(loop: LoopParams | None) -> str:
    """A short description of a loop, e.g. "onboard 100 Hz, 20 ms, 0.5 mm + 2 mrad, gyro rates"."""
    if loop is None:
        return "ideal loop"
    return (
        f"{loop.mode} {loop.control_rate:g} Hz, {1e3 * loop.latency:g} ms, "
        f"{1e3 * loop.position_noise:g} mm + {1e3 * loop.attitude_noise:g} mrad, {loop.rate_source} rates"
    )


def _json_num(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def _fmt(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.3g}"
