"""Closed-loop simulation of the quadrotor (2.5)-(2.8) under the geometric controller (2.23).

Two integrators, both batched over N runs (no Python loop over runs):

``"lie_rk4"`` (default)
    A fixed-step Runge-Kutta-Munthe-Kaas method of order 4 (RKMK4, Munthe-Kaas
    1999; Iserles et al., *Lie-group methods*, Acta Numerica 2000). p, v and
    omega live in R^9 and take classical RK4 stages; the attitude is written as
    R(t) = R_k exp(hat(theta(t))) with theta(t_k) = 0, and theta obeys

        theta_dot = dexp^-1_{theta}(omega) = omega + theta x omega / 2
                    + theta x (theta x omega) / 12 + O(|theta|^4),

    the inverse of the right Jacobian of exp (right trivialisation, because
    R_dot = R hat(omega) with omega in the body frame, eq. 2.7). The series
    truncated after the theta^2 term is enough for order 4. Every stage
    attitude is R_k exp(...), a product of rotations, so R stays on SO(3) to
    rounding: ||R^T R - I|| grows only by floating-point error (about 1e-15
    over the seed's 146 s flight), never by truncation error.

``"rk45"``
    scipy.integrate.solve_ivp(method="RK45") on the stacked (N*18) closed-loop
    system, as the thesis's MATLAB validation (5.1.4, RK45). R is integrated as
    nine independent numbers and drifts off SO(3); the drift is measured and
    reported (:attr:`SimResult.orthogonality_drift`), not hidden. The controller
    is handed the integrated R as it is (no projection), as MATLAB's ode45
    does; at the default tolerances the drift stays far below the errors the
    controller acts on. Note that solve_ivp controls the RMS error of the whole
    stacked vector, so a batch of N runs takes the same steps for all runs and
    is only tolerance-equal to N single runs.

In both, the controller runs inside the right-hand side (a continuous-time
closed loop: each RK stage evaluates (2.23) at the stage state and time), as in
the thesis's MATLAB simulations. ``input_hook`` maps (t, f, tau) -> (f, tau)
between controller and plant, for example :func:`motor_saturation` (the PWM path).

A :class:`~quadsafe_ros.control.geometric_controller.ControllerSingularity` in one run
(F_d pointing down through the singular direction of 2.28, or ||F_d|| = 0) does
not stop the others: that run is frozen at its last state, flagged in
:attr:`SimResult.failed` with a message and time, and its recorded errors and
inputs are NaN from then on (there is no command to record). A run whose state
becomes non-finite is treated the same way.

:class:`RigidBodySim` is the stepping API for the software-in-the-loop sim node:
it advances a vehicle under a constant (f, tau) with the same
:func:`lie_rk4_step`.

``workers`` > 1 splits the runs into groups integrated in forked processes
(each group vectorised as above) that write their records into shared memory.

Memory: a record holds 35 float64 per run (p, v, w, R, e_p, e_v, e_R, e_w, Psi,
f, tau), i.e. 5.6 kB per run and simulated second at the default record_dt of
0.05 s; 1000 runs of the 146 s mission take about 0.82 GB. Raise record_dt for
larger batches; the integration itself only holds a few (N, 18) arrays.
"""

from __future__ import annotations

import itertools
import math
import mmap
import multiprocessing
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import (
    ATTITUDE_MODES,
    ControllerSingularity,
    ControlOutput,
    geometric_controller,
)
from quadsafe_ros.control.tracking_errors import TrackingErrors
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.geometry.so3 import exp_so3, orthogonality_error
from quadsafe_ros.geometry.vectors import cross
from quadsafe_ros.model.dynamics import dynamics, dynamics_state
from quadsafe_ros.model.motor_mixing import pwm_command, pwm_to_wrench
from quadsafe_ros.model.state import STATE_DIM, QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory, FlatOutput
from quadsafe_ros.values import Array

A = TypeVar("A")

__all__ = [
    "INTEGRATORS",
    "DEFAULT_RECORD_DT",
    "InputHook",
    "SimResult",
    "RigidBodySim",
    "lie_rk4_step",
    "motor_saturation",
    "simulate",
]

INTEGRATORS = ("lie_rk4", "rk45")
DEFAULT_RECORD_DT = 0.05

InputHook = Callable[[float, Array, Array], tuple[ArrayLike, ArrayLike]]
"""(t, f (N,), tau (N,3)) -> (f, tau): what the plant receives instead of the controller's command."""

AccelField = Callable[[int, QuadState], tuple[Array, Array, A]]
"""field(node, state) -> (v_dot, omega_dot, aux) at node 0, 1, 2 = t, t + h/2, t + h of a step."""

# Steps whose desired flat outputs are evaluated in one vectorised call.
_CHUNK_STEPS = 1024


# --------------------------------------------------------------------------- integrator


def _dexpinv(theta: Array, omega: Array) -> Array:
    """theta_dot = J_r(theta)^-1 omega for R = R_k exp(hat theta), truncated after theta^2 (RKMK4)."""
    t_x_w = cross(theta, omega)
    return omega + 0.5 * t_x_w + (1.0 / 12.0) * cross(theta, t_x_w)  # type: ignore[no-any-return]


def lie_rk4_step(state: QuadState, h: float, field: AccelField[A]) -> tuple[QuadState, A]:
    """One RKMK4 step of length h of (2.5)-(2.8); returns the new state and the ``aux`` of node 0.

    ``field(node, state)`` returns (v_dot, omega_dot, aux) for the batched
    ``state`` at node 0 (t), 1 (t + h/2) or 2 (t + h): the accelerations (2.6)
    and (2.8) under whatever input the caller applies (closed loop, or a
    constant command). The kinematics p_dot = v (2.5) and R_dot = R hat(omega)
    (2.7) are built in: p takes RK4 stages and R is advanced through the
    exponential map (see the module docstring), so it stays on SO(3).
    """
    p0, v0, R0, w0 = state.p, state.v, state.R, state.w
    hh = 0.5 * h
    a1, b1, aux = field(0, state)
    th2 = hh * w0
    s2 = QuadState(p0 + hh * v0, v0 + hh * a1, R0 @ exp_so3(th2), w0 + hh * b1)
    a2, b2, _ = field(1, s2)
    k2 = _dexpinv(th2, s2.w)
    th3 = hh * k2
    s3 = QuadState(p0 + hh * s2.v, v0 + hh * a2, R0 @ exp_so3(th3), w0 + hh * b2)
    a3, b3, _ = field(1, s3)
    k3 = _dexpinv(th3, s3.w)
    th4 = h * k3
    s4 = QuadState(p0 + h * s3.v, v0 + h * a3, R0 @ exp_so3(th4), w0 + h * b3)
    a4, b4, _ = field(2, s4)
    k4 = _dexpinv(th4, s4.w)
    h6 = h / 6.0
    out = QuadState(
        p0 + h6 * (v0 + 2.0 * (s2.v + s3.v) + s4.v),
        v0 + h6 * (a1 + 2.0 * (a2 + a3) + a4),
        R0 @ exp_so3(h6 * (w0 + 2.0 * (k2 + k3) + k4)),
        w0 + h6 * (b1 + 2.0 * (b2 + b3) + b4),
    )
    return out, aux


# --------------------------------------------------------------------------- validation


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(name, f"must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ParameterError(name, f"must be finite and > 0, got {v}")
    return v


def _check_initial(initial: Any) -> QuadState:
    if not isinstance(initial, QuadState):
        raise ParameterError("initial", f"must be a QuadState, got {type(initial).__name__}")
    n = initial.n if np.ndim(initial.p) == 2 else -1
    shapes = {"p": (n, 3), "v": (n, 3), "R": (n, 3, 3), "w": (n, 3)}
    arrays = {}
    for name, shape in shapes.items():
        arr = np.asarray(getattr(initial, name), dtype=float)
        if arr.shape != shape or n < 1:
            raise ParameterError(f"initial.{name}", f"expected shape {shape} with N >= 1, got {arr.shape}")
        bad = ~np.all(np.isfinite(arr.reshape(n, -1)), axis=1)
        if np.any(bad):
            raise ParameterError(f"initial.{name}", f"contains a non-finite value (run {int(np.argmax(bad))})")
        arrays[name] = arr
    err = orthogonality_error(arrays["R"])
    det = np.linalg.det(arrays["R"])
    bad = (err > 1e-6) | (det <= 0.0)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ParameterError(
            "initial.R",
            f"run {i} is not a rotation (||R^T R - I|| = {err[i]:.3g}, det = {det[i]:.3g}); "
            "build the state with QuadState.from_arrays to project a nearly orthogonal R",
        )
    return QuadState(arrays["p"].copy(), arrays["v"].copy(), arrays["R"].copy(), arrays["w"].copy())


def _apply_hook(hook: InputHook | None, t: float, f: Array, tau: Array) -> tuple[Array, Array]:
    if hook is None:
        return f, tau
    n = f.shape[0]
    f2, tau2 = hook(t, f, tau)
    f_a = np.asarray(f2, dtype=float)
    tau_a = np.asarray(tau2, dtype=float)
    if f_a.shape != (n,) or tau_a.shape != (n, 3):
        raise ParameterError(
            "input_hook", f"must return f of shape {(n,)} and tau of shape {(n, 3)}, got {f_a.shape}, {tau_a.shape}"
        )
    return f_a, tau_a


def _saturate(f: Array, tau: Array, vehicle: VehicleParams) -> tuple[Array, Array, NDArray[np.bool_]]:
    """The wrench the Crazyflie's motors produce for the PWM command of (f, tau) (thesis 5.3.3)."""
    cmd = pwm_command(f, tau, vehicle)
    f_out, tau_out = pwm_to_wrench(cmd.pwm, vehicle)
    return f_out, tau_out, cmd.saturated


def motor_saturation(vehicle: VehicleParams) -> InputHook:
    """An ``input_hook`` that passes (f, tau) through the PWM path: each motor clamped to 0..pwm_max.

    The plant then receives the wrench of the uint16 PWM command the vehicle would
    be sent (motor_mixing.pwm_command, then its inverse pwm_to_wrench), so
    saturation and PWM rounding act as on the Crazyflie.
    """

    def hook(t: float, f: Array, tau: Array) -> tuple[Array, Array]:
        f_out, tau_out, _ = _saturate(f, tau, vehicle)
        return f_out, tau_out

    return hook


# --------------------------------------------------------------------------- result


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


def _nonfinite_rows(*arrays: Array) -> NDArray[np.bool_]:
    """(N,) True where a row of any array holds a NaN or an infinity."""
    bad = np.zeros(arrays[0].shape[0], dtype=bool)
    # Fast path, every step: a NaN or infinity anywhere makes the total non-finite.
    if math.isfinite(sum(float(np.add.reduce(a, None)) for a in arrays)):
        return bad
    for a in arrays:
        bad |= ~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)
    return bad


# --------------------------------------------------------------------------- simulate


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
    x0 = _check_initial(initial)
    if not isinstance(trajectory, DesiredTrajectory):
        raise ParameterError("trajectory", "must implement DesiredTrajectory (duration and flat_output(t))")
    if not isinstance(gains, ControlGains):
        raise ParameterError("gains", f"must be ControlGains, got {type(gains).__name__}")
    if not isinstance(vehicle, VehicleParams):
        raise ParameterError("vehicle", f"must be VehicleParams, got {type(vehicle).__name__}")
    if method not in INTEGRATORS:
        raise ParameterError("method", f"must be one of {', '.join(INTEGRATORS)}, got {method!r}")
    tf = _positive("t_final", trajectory.duration if t_final is None else t_final)
    h = _positive("dt", dt)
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
            ratio = _positive("record_dt", record_dt) / h
            stride = round(ratio)
            if stride < 1 or abs(ratio - stride) > 1e-6 * ratio:
                raise ParameterError("record_dt", f"must be a positive multiple of dt = {h}, got {record_dt}")
    elif record_dt is not None:
        rdt = _positive("record_dt", record_dt)
    tols = (_positive("rtol", rtol), _positive("atol", atol))
    job = _Job(method, x0, trajectory, gains, vehicle, attitude, tf, h, stride, rdt, tols, input_hook, progress)
    n_workers = min(x0.n, int(workers) or (os.cpu_count() or 1))
    if n_workers > 1 and "fork" in multiprocessing.get_all_start_methods():
        return _run_parallel(job, n_workers)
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
                job.x0, job.trajectory, job.gains, job.vehicle, job.attitude,
                job.tf, job.h, job.stride, job.hook, job.progress, rec,
            )  # fmt: skip
        return _simulate_rk45(
            job.x0, job.trajectory, job.gains, job.vehicle, job.attitude,
            job.tf, job.rdt, job.tols, job.hook, job.progress, rec,
        )  # fmt: skip


# The job of the parallel run in progress: forked workers inherit it (nothing is pickled on the way in).
_PARALLEL: tuple[_Job, _Recorder] | None = None


def _parallel_group(bounds: tuple[int, int]) -> tuple[str, Any]:
    """Worker: integrate runs lo:hi of the inherited job into the shared recorder."""
    assert _PARALLEL is not None
    job, rec = _PARALLEL
    lo, hi = bounds
    sub_job = _Job(**{**job.__dict__, "x0": job.x0[lo:hi], "progress": False})
    try:
        r = _run(sub_job, rec.view(lo, hi))
    except ParameterError as exc:
        return "parameter", (exc.field, exc.problem)
    except Exception as exc:
        return "error", f"{type(exc).__name__}: {exc}"
    return "ok", (r.orthogonality_drift, r.failed, r.failure_message, r.failure_time, r.stats)


def _run_parallel(job: _Job, workers: int) -> SimResult:
    global _PARALLEL
    wall0 = time.perf_counter()
    n = job.x0.n
    rec = _Recorder(job.record_times(), n, shared=True)
    edges = np.linspace(0, n, workers + 1).round().astype(int)
    groups = [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]
    _PARALLEL = (job, rec)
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
            if key == "rhs_evaluations" and job.method == "rk45":
                stats[key] = stats.get(key, 0) + value  # each group has its own step control
            elif key == "status":
                stats[key] = min(stats.get(key, 0), value)
            else:
                stats.setdefault(key, value)
    return _result(rec, job.trajectory, fails, wall0, job.method, job.h if job.method == "lie_rk4" else None, stats)


def _lie_grid(tf: float, h: float, stride: int) -> tuple[int, Array]:
    """Number of steps and record times of "lie_rk4".

    Step k runs from k h to (k + 1) h, the last one to tf exactly (its length is
    within (1e-6 h, (1 + 1e-6) h]); records at steps 0, stride, ... and at tf.
    """
    n_steps = max(1, math.ceil(tf / h - 1e-6))
    return n_steps, np.append(np.arange(0, n_steps, stride) * h, tf)


def _rk45_grid(tf: float, rdt: float) -> Array:
    """Record times of "rk45": multiples of rdt, and tf."""
    n_rec = math.floor(tf / rdt + 1e-9)
    t_rec: Array = np.arange(n_rec + 1, dtype=float) * rdt
    if tf - t_rec[-1] > 1e-9 * tf:
        t_rec = np.append(t_rec, tf)
    t_rec[-1] = tf
    return t_rec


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


# --------------------------------------------------------------------------- stepping API


class RigidBodySim:
    """A vehicle (or a batch) advanced under a constant (f, tau) per step, for the sim node.

    ``step(f, tau, dt)`` holds the command for ``dt`` seconds (zero-order hold,
    as a real vehicle receives commands) and integrates (2.5)-(2.8) with the
    same :func:`lie_rk4_step` as :func:`simulate`, in sub-steps of at most
    ``max_substep``. ``input_hook`` (t, f, tau) -> (f, tau) is applied to the
    command first; then, with ``saturate_motors``, the command goes through the
    PWM path (:func:`motor_saturation`) and :attr:`last_saturated` tells whether a
    motor was capped.
    """

    def __init__(
        self,
        initial: QuadState,
        vehicle: VehicleParams | None = None,
        *,
        t0: float = 0.0,
        max_substep: float = 0.005,
        input_hook: InputHook | None = None,
        saturate_motors: bool = False,
    ) -> None:
        self.vehicle = VehicleParams() if vehicle is None else vehicle
        if not isinstance(self.vehicle, VehicleParams):
            raise ParameterError("vehicle", f"must be VehicleParams, got {type(vehicle).__name__}")
        if not (isinstance(t0, (int, float)) and math.isfinite(t0)):
            raise ParameterError("t0", f"must be a finite number, got {t0!r}")
        self.max_substep = _positive("max_substep", max_substep)
        if input_hook is not None and not callable(input_hook):
            raise ParameterError("input_hook", "must be callable (t, f, tau) -> (f, tau)")
        self.input_hook = input_hook
        self.saturate_motors = bool(saturate_motors)
        self._state = _check_initial(initial)
        self.last_saturated: NDArray[np.bool_] = np.zeros(self._state.n, dtype=bool)
        self._t = float(t0)

    @property
    def t(self) -> float:
        return self._t

    @property
    def state(self) -> QuadState:
        """A copy of the current state."""
        return self._state.copy()

    def reset(self, state: QuadState, t: float = 0.0) -> None:
        self._state = _check_initial(state)
        self._t = float(t)
        self.last_saturated = np.zeros(self._state.n, dtype=bool)

    def step(self, f: ArrayLike, tau: ArrayLike, dt: float) -> QuadState:
        """Hold thrust ``f`` (N,) or scalar and torque ``tau`` (N,3) or (3,) for ``dt`` s; return the new state.

        A non-finite command is refused (ParameterError), never integrated.
        """
        h = _positive("dt", dt)
        n = self._state.n
        try:
            f_a = np.broadcast_to(np.asarray(f, dtype=float), (n,)).copy()
            tau_a = np.broadcast_to(np.asarray(tau, dtype=float), (n, 3)).copy()
        except (ValueError, TypeError):
            raise ParameterError("f/tau", f"expected f of shape ({n},) and tau of shape ({n}, 3)") from None
        if not np.all(np.isfinite(f_a)):
            raise ParameterError("f", "contains a non-finite value")
        if not np.all(np.isfinite(tau_a)):
            raise ParameterError("tau", "contains a non-finite value")
        f_a, tau_a = _apply_hook(self.input_hook, self._t, f_a, tau_a)
        vehicle = self.vehicle
        if self.saturate_motors:
            f_a, tau_a, self.last_saturated = _saturate(f_a, tau_a, vehicle)

        def field(node: int, s: QuadState) -> tuple[Array, Array, None]:
            _, v_dot, _, w_dot = dynamics_state(s, f_a, tau_a, vehicle)
            return v_dot, w_dot, None

        m = max(1, math.ceil(h / self.max_substep - 1e-9))
        sub = h / m
        state = self._state
        with np.errstate(over="ignore", invalid="ignore"):  # checked just below
            for _substep in range(m):
                state, _ = lie_rk4_step(state, sub, field)
        if _nonfinite_rows(state.p, state.v, state.R, state.w).any():
            raise QuadsafeError("RigidBodySim.step: the state became non-finite (command too large for dt?)")
        self._state = state
        self._t += h
        return state.copy()
