"""Closed-loop simulation of the quadrotor (2.5)-(2.8) under the geometric controller (2.23).

:func:`simulate` integrates N runs at once with one of the two integrators of
:mod:`quadsafe_ros.sim.integrators`: ``"lie_rk4"`` (default; fixed step, R stays on
SO(3)) or ``"rk45"`` (scipy's adaptive RK45 on the stacked system, as the thesis's
MATLAB validation, 5.1.4).

In both, the controller runs inside the right-hand side (a continuous-time
closed loop: each RK stage evaluates (2.23) at the stage state and time), as in
the thesis's MATLAB simulations. ``input_hook`` maps (t, f, tau) -> (f, tau)
between controller and plant, for example
:func:`~quadsafe_ros.sim.input_hooks.motor_saturation` (the PWM path).

A :class:`~quadsafe_ros.control.geometric_controller.ControllerSingularity` in one run
(F_d pointing down through the singular direction of 2.28, or ||F_d|| = 0) does
not stop the others: that run is frozen at its last state, flagged in
:attr:`~quadsafe_ros.sim.result.SimResult.failed` with a message and time, and its recorded errors and
inputs are NaN from then on (there is no command to record). A run whose state
becomes non-finite is treated the same way.

:class:`~quadsafe_ros.sim.rigid_body.RigidBodySim` is the stepping API for the
software-in-the-loop sim node: it advances a vehicle under a constant (f, tau) with the
same :func:`~quadsafe_ros.sim.integrators.lie_rk4_step`.

``workers`` > 1 splits the runs into groups integrated in forked processes
(each group vectorised as above) that write their records into shared memory
(:mod:`quadsafe_ros.sim.batch`).

Memory: a record holds 35 float64 per run (p, v, w, R, e_p, e_v, e_R, e_w, Psi,
f, tau), i.e. 5.6 kB per run and simulated second at the default record_dt of
0.05 s; 1000 runs of the 146 s mission take about 0.82 GB. Raise record_dt for
larger batches; the integration itself only holds a few (N, 18) arrays.
"""

from __future__ import annotations

import multiprocessing
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import (
    ATTITUDE_MODES,
    ControllerSingularity,
    ControlOutput,
    geometric_controller,
)
from quadsafe_ros.control.tracking_errors import TrackingErrors
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.model.dynamics import dynamics, dynamics_state
from quadsafe_ros.model.state import STATE_DIM, QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.sim.batch import _run_parallel
from quadsafe_ros.sim.input_hooks import InputHook, _apply_hook
from quadsafe_ros.sim.integrators import (
    INTEGRATORS,
    _check_initial,
    _lie_grid,
    _nonfinite_rows,
    _rk45_grid,
    lie_rk4_step,
)
from quadsafe_ros.sim.result import SimResult, _Failures, _Recorder, _result
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory, FlatOutput
from quadsafe_ros.values import Array, finite_number

__all__ = ["DEFAULT_RECORD_DT", "simulate"]

DEFAULT_RECORD_DT = 0.05

# Steps whose desired flat outputs are evaluated in one vectorised call.
_CHUNK_STEPS = 1024


# --------------------------------------------------------------------------- failures


class _RunsFailedError(Exception):
    """Raised inside a right-hand side: these runs (mask over the evaluated batch) are singular."""

    def __init__(self, mask: NDArray[np.bool_], messages: list[str]) -> None:
        super().__init__("runs failed")
        self.mask = mask
        self.messages = messages


def _failing_runs(
    state: QuadState, desired: FlatOutput, gains: ControlGains, vehicle: VehicleParams, attitude: str
) -> tuple[NDArray[np.bool_], list[str]]:
    """Which runs of ``state`` make the controller raise, by bisection.

    Only used after a batch raised an error that names no run (e.g. an overflow
    in a diverging run); ControllerSingularity names its runs itself.
    """
    mask = np.zeros(state.n, dtype=bool)
    messages: list[str] = []

    def probe(lo: int, hi: int) -> None:
        try:
            geometric_controller(state[lo:hi], desired, gains, vehicle, attitude)
        except QuadsafeError as exc:
            if hi - lo == 1:
                mask[lo] = True
                messages.append(str(exc))
                return
            mid = (lo + hi) // 2
            probe(lo, mid)
            probe(mid, hi)

    probe(0, state.n)
    return mask, messages


def _control(
    state: QuadState, desired: FlatOutput, gains: ControlGains, vehicle: VehicleParams, attitude: str
) -> ControlOutput:
    """The controller (2.23) on a batch; raises _RunsFailedError naming the runs it refuses."""
    try:
        return geometric_controller(state, desired, gains, vehicle, attitude)
    except ControllerSingularity as exc:
        mask = np.zeros(state.n, dtype=bool)
        mask[np.asarray(exc.runs, dtype=np.intp)] = True
        if not np.any(mask):
            raise
        # The controller names runs by their index in the batch it was given, which is not the
        # caller's once runs have dropped out or the batch is split: keep the reason, drop the index.
        reason = re.sub(r" at (run \d+|\d+ runs \(first: run \d+\))", "", str(exc))
        raise _RunsFailedError(mask, [f"controller singularity: {reason}"]) from exc
    except QuadsafeError as exc:
        mask, messages = _failing_runs(state, desired, gains, vehicle, attitude)
        if not np.any(mask):  # only jointly failing: cannot attribute it to a run
            raise
        raise _RunsFailedError(mask, [f"controller refused: {m}" for m in messages]) from exc


# --------------------------------------------------------------------------- simulate


def _check_problem(initial: Any, trajectory: Any, gains: Any, vehicle: Any) -> QuadState:
    """The validated initial batch; refuses a trajectory, gains or vehicle of the wrong kind, naming it."""
    x0 = _check_initial(initial)
    if not isinstance(trajectory, DesiredTrajectory):
        raise ParameterError("trajectory", "must implement DesiredTrajectory (duration and flat_output(t))")
    if not isinstance(gains, ControlGains):
        raise ParameterError("gains", f"must be ControlGains, got {type(gains).__name__}")
    if not isinstance(vehicle, VehicleParams):
        raise ParameterError("vehicle", f"must be VehicleParams, got {type(vehicle).__name__}")
    return x0


def simulate(
    initial: QuadState,
    trajectory: DesiredTrajectory,
    gains: ControlGains,
    vehicle: VehicleParams,
    *,
    t_final: float | None = None,
    method: str = "lie_rk4",
    dt: float = 0.005,
    record_dt: float | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-9,
    input_hook: InputHook | None = None,
    attitude: str = "minimal",
    workers: int = 1,
    progress: bool = False,
) -> SimResult:
    """Integrate N closed-loop runs of (2.5)-(2.8) under the controller (2.23) tracking ``trajectory``.

    ``initial`` holds the N initial states; all runs track the same desired
    trajectory with the same gains and vehicle. ``t_final`` defaults to
    ``trajectory.duration``. ``method`` is "lie_rk4" (fixed step ``dt``) or
    "rk45" (adaptive, ``rtol``/``atol``; ``dt`` unused). Records are taken every
    ``record_dt`` (default 0.05 s; for "lie_rk4" a multiple of ``dt``) and at
    ``t_final``. ``attitude`` selects the controller's R_d: "minimal" (2.28) or
    "yaw" (2.45). ``workers`` > 1 splits the runs into that many contiguous
    groups integrated in forked processes (0: one per CPU; POSIX only, else
    one process), each group still vectorised; records land in shared memory,
    so results equal the single-process ones for "lie_rk4" (for "rk45" each
    group has its own step control). See the module docstring for the
    integrators and failures.
    """
    x0 = _check_problem(initial, trajectory, gains, vehicle)
    if method not in INTEGRATORS:
        raise ParameterError("method", f"must be one of {', '.join(INTEGRATORS)}, got {method!r}")
    tf = finite_number("t_final", trajectory.duration if t_final is None else t_final, positive=True)
    h = finite_number("dt", dt, positive=True)
    if input_hook is not None and not callable(input_hook):
        raise ParameterError("input_hook", "must be callable (t, f, tau) -> (f, tau)")
    if attitude not in ATTITUDE_MODES:
        raise ParameterError("attitude", f"must be one of {', '.join(ATTITUDE_MODES)}, got {attitude!r}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 0:
        raise ParameterError("workers", f"must be an integer >= 0 (0: one per CPU), got {workers!r}")
    stride = 1
    rdt = DEFAULT_RECORD_DT
    if method == "lie_rk4":
        if record_dt is None:
            stride = max(1, round(DEFAULT_RECORD_DT / h))
        else:
            ratio = finite_number("record_dt", record_dt, positive=True) / h
            stride = round(ratio)
            if stride < 1 or abs(ratio - stride) > 1e-6 * ratio:
                raise ParameterError("record_dt", f"must be a positive multiple of dt = {h}, got {record_dt}")
    elif record_dt is not None:
        rdt = finite_number("record_dt", record_dt, positive=True)
    tols = (finite_number("rtol", rtol, positive=True), finite_number("atol", atol, positive=True))
    job = _Job(method, x0, trajectory, gains, vehicle, attitude, tf, h, stride, rdt, tols, input_hook, progress)
    n_workers = min(x0.n, int(workers) or (os.cpu_count() or 1))
    if n_workers > 1 and "fork" in multiprocessing.get_all_start_methods():
        dt_used = job.h if job.method == "lie_rk4" else None
        return _run_parallel(_group_run(job), x0.n, job.record_times, trajectory, job.method, dt_used, n_workers)
    return _run(job)


@dataclass
class _Job:
    """The validated arguments of one simulate() call."""

    method: str
    x0: QuadState
    trajectory: DesiredTrajectory
    gains: ControlGains
    vehicle: VehicleParams
    attitude: str
    tf: float
    h: float
    stride: int
    rdt: float
    tols: tuple[float, float]
    hook: InputHook | None
    progress: bool

    def record_times(self) -> Array:
        if self.method == "lie_rk4":
            return _lie_grid(self.tf, self.h, self.stride)[1]
        return _rk45_grid(self.tf, self.rdt)


def _run(job: _Job, rec: _Recorder | None = None) -> SimResult:
    # Overflow in a diverging run is detected (non-finite state) and reported per run; no warning spam.
    with np.errstate(over="ignore", invalid="ignore"):
        if job.method == "lie_rk4":
            return _simulate_lie_rk4(
                job.x0,
                job.trajectory,
                job.gains,
                job.vehicle,
                job.attitude,
                job.tf,
                job.h,
                job.stride,
                job.hook,
                job.progress,
                rec,
            )
        return _simulate_rk45(
            job.x0,
            job.trajectory,
            job.gains,
            job.vehicle,
            job.attitude,
            job.tf,
            job.rdt,
            job.tols,
            job.hook,
            job.progress,
            rec,
        )


def _group_run(job: _Job) -> Callable[[int, int, _Recorder], SimResult]:
    """What a forked worker runs: runs lo:hi of ``job`` into a view of the shared recorder."""

    def run(lo: int, hi: int, rec: _Recorder) -> SimResult:
        return _run(_Job(**{**job.__dict__, "x0": job.x0[lo:hi], "progress": False}), rec)

    return run


def _progress_bar(enabled: bool, total: float, unit: str) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm  # optional nicety: imported only when asked for

    return tqdm(total=total, unit=unit, desc="simulate")


def _simulate_lie_rk4(
    x0: QuadState,
    trajectory: DesiredTrajectory,
    gains: ControlGains,
    vehicle: VehicleParams,
    attitude: str,
    tf: float,
    h: float,
    stride: int,
    hook: InputHook | None,
    progress: bool,
    rec: _Recorder | None = None,
) -> SimResult:
    wall0 = time.perf_counter()
    n = x0.n
    n_steps, t_rec = _lie_grid(tf, h, stride)
    if rec is None:
        rec = _Recorder(t_rec, n)
    fails = _Failures(n)
    state = x0
    active: NDArray[np.intp] = np.arange(n)
    bar = _progress_bar(progress, n_steps, "step")

    desired: FlatOutput | None = None
    k0 = 0
    t_k = 0.0
    step_h = h

    def field(node: int, s: QuadState) -> tuple[Array, Array, tuple[Array, Array, TrackingErrors]]:
        assert desired is not None
        d = desired[2 * (k - k0) + node]
        t = t_k + 0.5 * node * step_h
        out = _control(s, d, gains, vehicle, attitude)
        f, tau = _apply_hook(hook, t, out.f, out.tau)
        _, v_dot, _, w_dot = dynamics_state(s, f, tau, vehicle)
        return v_dot, w_dot, (f, tau, out.errors)

    j = 0  # next record index
    for k in range(n_steps):
        if k % _CHUNK_STEPS == 0:
            # The desired flat output at every node of the next chunk, in one vectorised call.
            k0 = k
            k1 = min(n_steps, k + _CHUNK_STEPS)
            starts = np.arange(k0, k1) * h
            ends = starts + h
            if k1 == n_steps:
                ends[-1] = tf
            nodes = np.empty(2 * (k1 - k0) + 1)
            nodes[0:-1:2] = starts
            nodes[1:-1:2] = 0.5 * (starts + ends)
            nodes[-1] = ends[-1]
            desired = trajectory.flat_output(nodes)
            if bar is not None:
                bar.update(k1 - k0)
        t_k = k * h
        step_h = tf - t_k if k == n_steps - 1 else h
        record = k % stride == 0
        if record:
            rec.state(j, state)
        while active.size:
            sub = state if active.size == n else state[active]
            try:
                new, (f, tau, errs) = lie_rk4_step(sub, step_h, field)
                break
            except _RunsFailedError as exc:
                fails.mark(active[exc.mask], t_k, exc.messages)
                active = active[~exc.mask]
        else:
            new = None
        if new is not None:
            if record:
                rec.control(j, active if active.size < n else slice(None), f, tau, errs)
            bad = _nonfinite_rows(new.p, new.v, new.R, new.w)
            if np.any(bad):
                fails.mark(active[bad], t_k + step_h, "state became non-finite (diverged)")
                keep = ~bad
                new = new[np.flatnonzero(keep)]
                active = active[keep]
            if active.size == n:
                state = new
            else:
                state = state.copy()
                state.p[active], state.v[active], state.R[active], state.w[active] = new.p, new.v, new.R, new.w
        if record:
            j += 1
    # The final record, with the control at tf.
    rec.state(j, state)
    d_final = trajectory.flat_output(np.array([tf]))
    while active.size:
        sub = state if active.size == n else state[active]
        try:
            out = _control(sub, d_final, gains, vehicle, attitude)
            f, tau = _apply_hook(hook, tf, out.f, out.tau)
            rec.control(j, active if active.size < n else slice(None), f, tau, out.errors)
            break
        except _RunsFailedError as exc:
            fails.mark(active[exc.mask], tf, exc.messages)
            active = active[~exc.mask]
    if bar is not None:
        bar.close()
    return _result(rec, trajectory, fails, wall0, "lie_rk4", h, {"steps": n_steps, "rhs_evaluations": 4 * n_steps})


def _simulate_rk45(
    x0: QuadState,
    trajectory: DesiredTrajectory,
    gains: ControlGains,
    vehicle: VehicleParams,
    attitude: str,
    tf: float,
    rdt: float,
    tols: tuple[float, float],
    hook: InputHook | None,
    progress: bool,
    rec: _Recorder | None = None,
) -> SimResult:
    from scipy.integrate import solve_ivp  # here, not at the top: it costs ~0.4 s to import, and
    # the sim node (RigidBodySim) and every lie_rk4 run never need it

    wall0 = time.perf_counter()
    n = x0.n
    t_rec = _rk45_grid(tf, rdt)
    fails = _Failures(n)
    bar = _progress_bar(progress, tf, "s")
    last_t = [0.0]

    def rhs(t: float, y: Array) -> Array:
        X = y.reshape(n, STATE_DIM)
        xdot = np.zeros_like(X)
        active = np.flatnonzero(~fails.failed)
        d = trajectory.flat_output(np.array([t]))
        while active.size:
            Xa = X if active.size == n else X[active]
            try:
                out = _control(QuadState.from_vector(Xa), d, gains, vehicle, attitude)
                break
            except _RunsFailedError as exc:
                fails.mark(active[exc.mask], t, exc.messages)
                active = active[~exc.mask]
        else:
            return xdot.reshape(-1)
        f, tau = _apply_hook(hook, t, out.f, out.tau)
        xa_dot = dynamics(Xa, f, tau, vehicle)
        bad = _nonfinite_rows(Xa, xa_dot)
        if np.any(bad):
            # Freeze a diverged run (zero derivative) so the solver can carry on with the others.
            fails.mark(active[bad], t, "state became non-finite (diverged)")
            xa_dot[bad] = 0.0
        xdot[active] = xa_dot
        if bar is not None and t > last_t[0]:
            bar.update(t - last_t[0])
            last_t[0] = t
        return xdot.reshape(-1)

    sol = solve_ivp(rhs, (0.0, tf), x0.to_vector().reshape(-1), method="RK45", t_eval=t_rec, rtol=tols[0], atol=tols[1])
    if bar is not None:
        bar.close()
    Y = sol.y.T.reshape(-1, n, STATE_DIM)
    reached = Y.shape[0]
    if reached < t_rec.shape[0]:
        # The solver gave up (step size underflow): report it on every run still flying and
        # hold the last state for the records it never reached.
        stop_t = float(sol.t[-1]) if sol.t.size else 0.0
        fails.mark(np.flatnonzero(~fails.failed), stop_t, f"rk45 stopped: {sol.message}")
        last = Y[-1:] if reached else x0.to_vector()[None]
        Y = np.concatenate([Y, np.repeat(last, t_rec.shape[0] - reached, axis=0)], axis=0)
    if rec is None:
        rec = _Recorder(t_rec, n)
    desired_rec = trajectory.flat_output(t_rec)
    for j in range(t_rec.shape[0]):
        s = QuadState.from_vector(Y[j])
        rec.state(j, s)
        # Runs that had not failed by t_j: the control they received at t_j.
        active = np.flatnonzero(~fails.failed | (fails.time > t_rec[j]))
        while active.size:
            sub = s if active.size == n else s[active]
            try:
                out = _control(sub, desired_rec[j], gains, vehicle, attitude)
                f, tau = _apply_hook(hook, float(t_rec[j]), out.f, out.tau)
                rec.control(j, active if active.size < n else slice(None), f, tau, out.errors)
                break
            except _RunsFailedError as exc:
                fails.mark(active[exc.mask], float(t_rec[j]), exc.messages)
                active = active[~exc.mask]
    return _result(
        rec, trajectory, fails, wall0, "rk45", None, {"rhs_evaluations": int(sol.nfev), "status": sol.status}
    )
