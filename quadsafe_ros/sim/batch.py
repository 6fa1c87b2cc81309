"""``simulate(..., workers=k)``: the runs split into k groups integrated in forked processes.

Each group is still vectorised (one batched integration per process). The parent
allocates the :class:`~quadsafe_ros.sim.result._Recorder` in shared memory (anonymous
mmap) before forking; each worker inherits the job (nothing is pickled on the way in) and
writes its runs' records into that memory in place, and sends back only its small
per-run figures (drift, failures, statistics). Results therefore equal the
single-process ones for "lie_rk4" (for "rk45" each group has its own step control).
POSIX only (``fork``); elsewhere simulate runs in one process.
"""

from __future__ import annotations

import itertools
import multiprocessing
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.sim.result import SimResult, _Failures, _Recorder, _result
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory
from quadsafe_ros.values import Array

__all__: list[str] = []

GroupRun = Callable[[int, int, _Recorder], SimResult]
"""run(lo, hi, rec): integrate runs lo:hi of the job into ``rec`` (a view of those runs)."""

# The run of the parallel batch in progress: forked workers inherit it (nothing is pickled on the way in).
_PARALLEL: tuple[GroupRun, _Recorder] | None = None


def _parallel_group(bounds: tuple[int, int]) -> tuple[str, Any]:
    """Worker: integrate runs lo:hi of the inherited job into the shared recorder."""
    assert _PARALLEL is not None
    run, rec = _PARALLEL
    lo, hi = bounds
    try:
        r = run(lo, hi, rec.view(lo, hi))
    except ParameterError as exc:
        return "parameter", (exc.field, exc.problem)
    except Exception as exc:
        return "error", f"{type(exc).__name__}: {exc}"
    return "ok", (r.orthogonality_drift, r.failed, r.failure_message, r.failure_time, r.stats)


def _run_parallel(
    run: GroupRun,
    n: int,
    record_times: Callable[[], Array],
    trajectory: DesiredTrajectory,
    method: str,
    dt: float | None,
    workers: int,
) -> SimResult:
    """The n runs of a job in ``workers`` contiguous groups, one forked process each."""
    global _PARALLEL
    wall0 = time.perf_counter()
    rec = _Recorder(record_times(), n, shared=True)
    edges = np.linspace(0, n, workers + 1).round().astype(int)
    groups = [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]
    _PARALLEL = (run, rec)
    try:
        with multiprocessing.get_context("fork").Pool(len(groups)) as pool:
            outs = pool.map(_parallel_group, groups)
    finally:
        _PARALLEL = None
    fails = _Failures(n)
    stats: dict[str, Any] = {"workers": len(groups)}
    for (lo, hi), (kind, payload) in zip(groups, outs, strict=True):
        if kind == "parameter":
            raise ParameterError(*payload)
        if kind == "error":
            raise QuadsafeError(f"simulate worker (runs {lo}..{hi - 1}) failed: {payload}")
        drift, failed, messages, times, sub_stats = payload
        rec.drift[lo:hi] = drift
        fails.failed[lo:hi] = failed
        fails.message[lo:hi] = messages
        fails.time[lo:hi] = times
        for key, value in sub_stats.items():
            if key == "rhs_evaluations" and method == "rk45":
                stats[key] = stats.get(key, 0) + value  # each group has its own step control
            elif key == "status":
                stats[key] = min(stats.get(key, 0), value)
            else:
                stats.setdefault(key, value)
    return _result(rec, trajectory, fails, wall0, method, dt, stats)
