"""The checks of a certificate of the loop as flown: every sample of every run against the bounds the caller supplies.

A loop certificate (:func:`~quadsafe_ros.validation.monte_carlo.certify` with ``loop``)
simulates the sampled, delayed, noisy loop (:func:`~quadsafe_ros.sim.sampled_loop.simulate_loop`)
and checks at every recorded sample

    ======== ============================ =========================================
    check    observed                     bound
    ======== ============================ =========================================
    e_p      ||e_p(t)||                   L_p
    e_v      ||e_v(t)||                   L_v
    f        ||kp e_p(t) + kv e_v(t)||    L_f
    p(t)     ||e_p(t)||                   position_bound(V1(0), V2(0), t)
    ======== ============================ =========================================

against any object with those attributes (:class:`LoopBoundsLike`): the bounds of the loop
(``quadsafe_ros.bounds.loop_bounds``, beyond the thesis) when they are supplied, else the
thesis's ideal-loop bounds (:class:`IdealLoopBounds`: L_p, L_v, L_f of (4.58)-(4.60) and
norm_p L(V1(0), V2(0), t) of (4.48)). The thesis's decay claims (4.47)-(4.48) on V are not
checked: under measurement noise V does not decay to zero, and no bound of the flown loop
says it does.

A sample passes when observed <= bound (1 + rtol) + floor, the floor a few ulps of the
trajectory's scale (the constant bounds are about 0.2; integration error is not a concern
at that level). NaN is a failure, never a pass. The ratio observed / allowed, maximised
over t > 0, is the run's worst ratio per check; its inverse over all runs is the
**conservatism** of the bound (bound / worst observed): how much of it the runs used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.bounds.lyapunov import V1_from_arrays
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.sim.result import SimResult
from quadsafe_ros.values import Array

__all__ = ["LOOP_CHECKS", "LOOP_CHECK_TEXT", "IdealLoopBounds", "LoopBoundsLike"]

LOOP_CHECKS = ("e_p", "e_v", "f", "p(t)")
LOOP_CHECK_TEXT = {
    "e_p": "||e_p|| <= L_p",
    "e_v": "||e_v|| <= L_v",
    "f": "||kp e_p + kv e_v|| <= L_f",
    "p(t)": "||e_p(t)|| <= position_bound(V1(0), V2(0), t)",
}
_EPS = float(np.finfo(float).eps)


@runtime_checkable
class LoopBoundsLike(Protocol):
    """What a loop certificate checks against: constant bounds and a time-varying position bound.

    ``quadsafe_ros.bounds.loop_bounds.loop_bounds(bounds, loop)`` (the bounds of the sampled,
    delayed loop) returns one; :class:`IdealLoopBounds` is the thesis's.
    """

    @property
    def L_p(self) -> float: ...

    @property
    def L_v(self) -> float: ...

    @property
    def L_f(self) -> float: ...

    def position_bound(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """A bound on ||e_p(t)|| from V1(0) = x, V2(0) = y; broadcasts."""
        ...


@dataclass(frozen=True)
class IdealLoopBounds:
    """The thesis's bounds as a :class:`LoopBoundsLike`: L_p, L_v, L_f (4.58)-(4.60), norm_p L(x, y, t) (4.48)."""

    bounds: UniformBounds

    @property
    def L_p(self) -> float:
        return self.bounds.L_p

    @property
    def L_v(self) -> float:
        return self.bounds.L_v

    @property
    def L_f(self) -> float:
        return self.bounds.L_f

    def position_bound(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """||e_p(t)|| <= norm_p sqrt(V(t)) <= norm_p L(V1(0), V2(0), t) (4.48), as L_p = norm_p L_u (4.58)."""
        return self.bounds.norm_p * self.bounds.L(x, y, t)  # type: ignore[no-any-return]


@dataclass
class RatioTable:
    """Per run and check: worst ratio over t > 0, its time and observed value, violations; per run: non-finite samples."""

    worst: Array
    when: Array
    value: Array
    violations: NDArray[np.int64]
    nonfinite: NDArray[np.int64]


@dataclass
class ChunkResult:
    """Per-run figures of one simulated chunk (rows: runs, columns: the checks), and the kept series."""

    table: RatioTable
    floors: Array
    failed: NDArray[np.bool_]
    messages: list[str | None]
    t: Array
    ep: Array
    ev: Array
    nominal_ok: bool = True
    """The ideal certificate's nominal run (its numerical floor) was fine; a loop certificate has none."""


def norm(a: Array) -> Array:
    """||a|| over the last axis."""
    return np.asarray(np.sqrt(np.einsum("...i,...i->...", a, a)), dtype=float)


def ratio_table(
    t: Array, observed: tuple[Array, ...], limits: tuple[float | Array, ...], floors: Array, rtol: float
) -> RatioTable:
    """observed / (bound (1 + rtol) + floor) at every sample (T, n) of every check (module docstring).

    The worst ratio is taken over t > 0 (at t = 0 a decay bound is tight by construction, which
    says nothing); violations count every sample; a run with a non-finite ratio anywhere has a
    NaN worst ratio.
    """
    n = observed[0].shape[1]
    c = len(observed)
    worst = np.empty((n, c))
    when = np.empty((n, c))
    value = np.empty((n, c))
    viol = np.zeros((n, c), dtype=np.int64)
    bad_steps = np.zeros((t.shape[0], n), dtype=bool)
    cols = np.arange(n)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for k, (obs, lim) in enumerate(zip(observed, limits, strict=True)):
            allowed = np.asarray(lim) * (1.0 + rtol) + floors[None, :, k]
            ratio = obs / allowed
            fin = np.isfinite(ratio)
            bad_steps |= ~fin
            viol[:, k] = np.count_nonzero(fin & (ratio > 1.0), axis=0)
            r = np.where(fin, ratio, -np.inf)
            idx = np.argmax(r[1:], axis=0) + 1 if r.shape[0] > 1 else np.argmax(r, axis=0)
            all_fin = np.all(fin, axis=0)
            worst[:, k] = np.where(all_fin, r[idx, cols], np.nan)
            when[:, k] = t[idx]
            value[:, k] = np.where(all_fin, obs[idx, cols], np.nan)
    return RatioTable(worst, when, value, viol, np.count_nonzero(bad_steps, axis=0).astype(np.int64))


def check_loop_chunk(
    sim: SimResult,
    checked: LoopBoundsLike,
    bounds: UniformBounds,
    V2_0: Array,
    rtol: float,
    keep: int,
) -> ChunkResult:
    """Every sample of every run of ``sim`` against ``checked`` (module docstring).

    ``V2_0`` (n,) are the runs' V2(0) (from their initial errors); V1(0) is taken from the
    first record. ``bounds`` gives the gains and c1 of V1.
    """
    e = sim.errors
    t = sim.t
    kp, kv = bounds.gains.kp, bounds.gains.kv
    ep = norm(e.e_p)
    ev = norm(e.e_v)
    ff = norm(kp * e.e_p + kv * e.e_v)
    x0 = V1_from_arrays(e.e_p[0], e.e_v[0], kp, bounds.vehicle.mass, bounds.c1)
    b_pt = np.asarray(checked.position_bound(x0[None, :], np.asarray(V2_0)[None, :], t[:, None]), dtype=float)
    scale_p = float(np.max(np.abs(sim.p_d))) + 1.0
    scale_v = float(np.max(np.abs(sim.desired.v))) + 1.0
    n = ep.shape[1]
    fp, fv = 8 * _EPS * scale_p, 8 * _EPS * scale_v
    floors = np.tile([fp, fv, kp * fp + kv * fv, fp], (n, 1))
    limits: tuple[float | Array, ...] = (float(checked.L_p), float(checked.L_v), float(checked.L_f), b_pt)
    table = ratio_table(t, (ep, ev, ff, ep), limits, floors, rtol)
    return ChunkResult(
        table=table,
        floors=floors,
        failed=np.asarray(sim.failed, dtype=bool),
        messages=list(sim.failure_message),
        t=t,
        ep=ep[:, :keep].copy(),
        ev=ev[:, :keep].copy(),
    )
