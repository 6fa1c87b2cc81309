"""The record of a batched closed-loop simulation: :class:`SimResult`, its recorder and its failures.

:func:`~quadsafe_ros.sim.closed_loop.simulate` writes into a :class:`_Recorder`
(preallocated (T, N, ...) buffers, NaN where nothing was recorded; in shared memory when
forked workers fill it, :mod:`quadsafe_ros.sim.batch`) and a :class:`_Failures` (which
run failed, when and why), and hands both back as one :class:`SimResult`.
"""

from __future__ import annotations

import math
import mmap
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.control.tracking_errors import TrackingErrors
from quadsafe_ros.geometry.so3 import orthogonality_error
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory, FlatOutput
from quadsafe_ros.values import Array

__all__ = ["SimResult"]


@dataclass
class SimResult:
    """Time series of a batched closed-loop simulation, recorded every ``record_dt``.

    Shapes (T record times, N runs): t (T,); p, v, w (T,N,3); R (T,N,3,3);
    errors.e_p, e_v, e_R, e_w (T,N,3) and errors.Psi (T,N) of (2.17)-(2.20),
    (2.39); f (T,N) and tau (T,N,3) are the inputs the plant received (after
    ``input_hook``); desired holds the flat output at the record times.
    After a run fails its state stays frozen and its errors and inputs are NaN.
    """

    t: Array
    p: Array
    v: Array
    R: Array
    w: Array
    errors: TrackingErrors
    f: Array
    tau: Array
    desired: FlatOutput
    orthogonality_drift: Array
    """(N,) max over the record times of ||R^T R - I||_F."""
    failed: NDArray[np.bool_]
    failure_message: list[str | None]
    failure_time: Array
    """(N,) time of the failure, NaN where the run did not fail."""
    wall_time: float
    method: str
    dt: float | None
    """The fixed step of "lie_rk4"; None for "rk45"."""
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def p_d(self) -> Array:
        """Desired position (T,3)."""
        return self.desired.p

    @property
    def n_runs(self) -> int:
        return int(self.p.shape[1])

    def state_at(self, k: int) -> QuadState:
        """The N recorded states at record index k."""
        return QuadState(self.p[k].copy(), self.v[k].copy(), self.R[k].copy(), self.w[k].copy())

    def final_state(self) -> QuadState:
        return self.state_at(-1)

    def max_position_error(self) -> Array:
        """(N,) max over time of ||e_p|| (over the recorded times before any failure)."""
        return np.asarray(np.nanmax(np.linalg.norm(self.errors.e_p, axis=-1), axis=0))


def _nan_array(shape: tuple[int, ...], shared: bool) -> Array:
    if not shared:
        return np.full(shape, np.nan)
    # An anonymous mmap is shared with forked workers, which write their runs into it in place.
    buf = mmap.mmap(-1, max(1, 8 * math.prod(shape)))
    out = np.frombuffer(buf, dtype=np.float64, count=math.prod(shape)).reshape(shape)
    out.fill(np.nan)
    return out


_RECORDED = ("p", "v", "R", "w", "e_p", "e_v", "e_R", "e_w", "Psi", "f", "tau")


class _Recorder:
    """Preallocated (T, N, ...) buffers; NaN where nothing was recorded."""

    t: Array
    p: Array
    v: Array
    R: Array
    w: Array
    e_p: Array
    e_v: Array
    e_R: Array
    e_w: Array
    Psi: Array
    f: Array
    tau: Array
    drift: Array

    def __init__(self, t_rec: Array, n: int, *, shared: bool = False) -> None:
        T = t_rec.shape[0]
        self.t = t_rec
        shapes = {"R": (T, n, 3, 3), "Psi": (T, n), "f": (T, n)}
        for name in _RECORDED:
            setattr(self, name, _nan_array(shapes.get(name, (T, n, 3)), shared))
        self.drift = np.zeros(n)

    def view(self, lo: int, hi: int) -> _Recorder:
        """A recorder writing runs lo:hi of this one (its drift is its own)."""
        sub = object.__new__(_Recorder)
        sub.t = self.t
        for name in _RECORDED:
            setattr(sub, name, getattr(self, name)[:, lo:hi])
        sub.drift = np.zeros(hi - lo)
        return sub

    def state(self, j: int, s: QuadState) -> None:
        self.p[j], self.v[j], self.R[j], self.w[j] = s.p, s.v, s.R, s.w
        np.maximum(self.drift, orthogonality_error(s.R), out=self.drift)

    def control(self, j: int, idx: NDArray[np.intp] | slice, f: Array, tau: Array, e: TrackingErrors) -> None:
        self.f[j, idx], self.tau[j, idx] = f, tau
        self.e_p[j, idx], self.e_v[j, idx], self.e_R[j, idx], self.e_w[j, idx] = e.e_p, e.e_v, e.e_R, e.e_w
        self.Psi[j, idx] = e.Psi


class _Failures:
    def __init__(self, n: int) -> None:
        self.failed = np.zeros(n, dtype=bool)
        self.message: list[str | None] = [None] * n
        self.time = np.full(n, np.nan)

    def mark(self, runs: NDArray[np.intp], t: float, messages: list[str] | str) -> None:
        for k, i in enumerate(runs):
            if self.failed[i]:
                continue
            self.failed[i] = True
            self.time[i] = t
            msg = messages if isinstance(messages, str) else messages[min(k, len(messages) - 1)]
            self.message[i] = f"t = {t:.4f} s: {msg}"


def _result(
    rec: _Recorder,
    trajectory: DesiredTrajectory,
    fails: _Failures,
    wall0: float,
    method: str,
    dt: float | None,
    stats: dict[str, Any],
) -> SimResult:
    return SimResult(
        t=rec.t,
        p=rec.p,
        v=rec.v,
        R=rec.R,
        w=rec.w,
        errors=TrackingErrors(rec.e_p, rec.e_v, rec.e_R, rec.e_w, rec.Psi),
        f=rec.f,
        tau=rec.tau,
        desired=trajectory.flat_output(rec.t),
        orthogonality_drift=rec.drift,
        failed=fails.failed,
        failure_message=fails.message,
        failure_time=fails.time,
        wall_time=time.perf_counter() - wall0,
        method=method,
        dt=dt,
        stats=stats,
    )
