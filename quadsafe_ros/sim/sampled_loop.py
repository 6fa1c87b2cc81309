"""The loop as flown, simulated for N runs at once: sampled, delayed, noisy, estimated, offboard or onboard.

:func:`~quadsafe_ros.sim.closed_loop.simulate` is the thesis's loop: the controller (2.23)
inside the right-hand side, on the exact state, in continuous time. :func:`simulate_loop`
flies the loop that :class:`~quadsafe_ros.parameters.LoopParams` declares instead. The plant
is the same rigid body (2.5)-(2.8) with the same Lie-group RK4
(:func:`~quadsafe_ros.sim.integrators.lie_rk4_step`), integrated from one event to the next
under a constant input (:mod:`~quadsafe_ros.sim.loop_timeline`), in sub-steps of at most
``max_step``: every instant at which something is measured or an input changes is a node of
the integration, so the hold and the latency are exact in time.

Measurements (:mod:`~quadsafe_ros.sim.loop_measurement`). A pose is taken at every
i / pose_rate: the true position plus an error within ``position_noise`` per axis, the true
attitude times exp(hat(n)) with |n| <= ``attitude_noise``. A gyro reading is the true body
rate plus a per-run bias and a per-reading noise, within ``gyro_noise`` per axis. Errors
come from one numpy Generator per run (``rng``), ``noise`` "uniform" or "truncated_normal".

``mode: offboard`` (thrust/torque, or PWM with ``pwm``, computed on the ground)
    At every control instant c_j = j / control_rate the controller (default the geometric
    controller (2.23), ``offboard_law`` to replace it) is evaluated on the estimate at c_j
    against the desired flat output at c_j, as the controller node does (its desired point
    is the one of the pose's stamp). The estimate is the velocity estimator's
    (:class:`~quadsafe_ros.control.velocity_estimator.BatchVelocityEstimator`: Kalman position and
    velocity, predicted to c_j) with the last pose's attitude, and body rates from the gyro
    read at c_j (``rate_source: gyro``) or the estimator's low-passed differenced attitudes
    (``mocap``). The command acts from c_j + latency to c_{j+1} + latency (zero-order hold).
``mode: onboard`` (the firmware's controller at ``firmware_rate`` from full-state setpoints)
    The ground sends at every c_j the full-state setpoint of trajectory time c_j
    (:func:`full_state_targets`: what ``crazyflie.setpoint_packing.full_state_from_flat``
    packs, quantised to the radio's 1 mm, 1 mm/s, 1 mm/s^2 and 1 mrad/s), which the vehicle
    holds from c_j + latency on. Each pose reaches the vehicle's estimator latency after it
    was taken; that estimator (a stand-in for the firmware's EKF, which fuses an external
    pose as if it were current) is the same Kalman filter, run on the arrival times and
    predicted to each tick. The attitude estimate follows the gyro (current, off by the
    mocap's attitude error of the last pose), and the body rates are the gyro's, read at
    every tick. At every tick k / firmware_rate ``onboard_law`` (the firmware's controller,
    e.g. the Lee controller of ``crazyflie.firmware_gains``: the sim layer does not import
    the firmware's side, the caller hands it in) maps that estimate and the setpoint in
    force to (f, tau), held to the next tick. (``rate_source`` is ``gyro``: LoopParams refuses
    ``mocap`` onboard, since the firmware's attitude loop reads its own gyro.)

Start (t = 0). The estimators have converged on the vehicle while it hovered before
tracking (the arming gate waits for that): they start from the true state at t = 0 (as if
the vehicle had moved at v(0), w(0) before), their covariance at its steady state. The
command computed at 0 (offboard) also acts during [0, latency); onboard, the setpoint of
trajectory time 0 is in force until the next one arrives.

Records are taken every ``record_dt`` (default: every control instant, or every k-th where
the hold is shorter than 5 ms) and at t_final: the true state, the tracking errors
(2.17)-(2.20) and Psi (2.39) of the true state against the desired trajectory (as the
thesis's controller defines them, whatever flies), and the (f, tau) applied. A run whose
controller is singular or whose state becomes non-finite is frozen and flagged, as in
:func:`~quadsafe_ros.sim.closed_loop.simulate`. ``workers`` splits the runs over forked
processes (:mod:`quadsafe_ros.sim.batch`); with one Generator per run a run's result does
not depend on the split.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import ATTITUDE_MODES
from quadsafe_ros.control.velocity_estimator import BatchVelocityEstimator, VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import euler_zyx_from_rotation, exp_so3
from quadsafe_ros.model.dynamics import dynamics_state
from quadsafe_ros.model.flatness import flat_states
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import LoopParams, to_dict
from quadsafe_ros.sim.batch import _run_parallel
from quadsafe_ros.sim.closed_loop import _check_problem, _control, _RunsFailedError
from quadsafe_ros.sim.gyro import GyroModel
from quadsafe_ros.sim.input_hooks import _saturate
from quadsafe_ros.sim.integrators import _nonfinite_rows, lie_rk4_step
from quadsafe_ros.sim.loop_measurement import NOISE_DISTRIBUTIONS, BoundedNoise, run_generators
from quadsafe_ros.sim.loop_timeline import Timeline, build_timeline, grid
from quadsafe_ros.sim.result import SimResult, _Failures, _Recorder, _result
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory, FlatOutput
from quadsafe_ros.values import Array, finite_number

__all__ = ["DEFAULT_MAX_STEP", "FullStateTarget", "OffboardLaw", "OnboardLaw", "full_state_targets", "simulate_loop"]

DEFAULT_MAX_STEP = 0.005
"""s: the longest integration sub-step between two events (as simulate's default dt)."""

_QUANTUM = 1e-3  # the full-state setpoint's int16 units: mm, mm/s, mm/s^2, mrad/s


@dataclass(frozen=True)
class FullStateTarget:
    """One full-state setpoint as the firmware reads it (``crtp_commander_generic.c``'s fullStateDecoder).

    ``t`` is the trajectory time it was computed for; ``position``, ``velocity``,
    ``acceleration`` (3,) world frame; ``R`` (3,3) the flat attitude (2.45) whose quaternion
    it carries, ``yaw`` that attitude's ZYX yaw; ``body_rate`` (3,) the flat body rates
    (2.53, 2.54, 2.63), of which the Lee controller uses the yaw rate only.
    """

    t: float
    position: Array
    velocity: Array
    acceleration: Array
    R: Array
    yaw: float
    body_rate: Array

    @property
    def yaw_rate(self) -> float:
        return float(self.body_rate[2])


def full_state_targets(
    trajectory: DesiredTrajectory, times: ArrayLike, vehicle: VehicleParams, *, quantise: bool = True
) -> list[FullStateTarget]:
    """The setpoints streamed at ``times`` (the flat states of thesis 2.5), rounded as the radio packs them.

    ``quantise`` rounds position, velocity, acceleration and body rates to the int16 units of
    the packet (``crazyflie.setpoint_packing``: the nearest mm, mm/s, mm/s^2, mrad/s); the
    attitude is kept exact (its 32-bit compression moves the yaw by about 1e-3 rad).
    """
    t = np.atleast_1d(np.asarray(times, dtype=float))
    flat = trajectory.flat_output(t)
    fs = flat_states(flat, vehicle)

    def q(x: Array) -> Array:
        return np.round(x / _QUANTUM) * _QUANTUM if quantise else np.asarray(x, dtype=float)

    p, v, a, w = q(fs.p), q(fs.v), q(flat.a), q(fs.omega)
    yaw = euler_zyx_from_rotation(fs.R)[:, 2]
    return [FullStateTarget(float(t[k]), p[k], v[k], a[k], fs.R[k], float(yaw[k]), w[k]) for k in range(t.shape[0])]


class OnboardLaw(Protocol):
    """The firmware's controller: (f (N,), tau (N,3)) from its estimate (gyro rates in ``estimate.w``) and setpoint."""

    def __call__(self, estimate: QuadState, setpoint: FullStateTarget) -> tuple[ArrayLike, ArrayLike]: ...


class OffboardLaw(Protocol):
    """A ground controller in place of (2.23): (f (N,), tau (N,3)) from the estimate and the desired point."""

    def __call__(self, estimate: QuadState, desired: FlatOutput) -> tuple[ArrayLike, ArrayLike]: ...


@dataclass
class _LoopJob:
    """The validated arguments of one simulate_loop() call."""

    x0: QuadState
    trajectory: DesiredTrajectory
    gains: ControlGains
    vehicle: VehicleParams
    loop: LoopParams
    rngs: list[np.random.Generator]
    tf: float
    max_step: float
    record_times: Array
    estimator: VelocityEstimatorParams
    noise: str
    onboard_law: OnboardLaw | None
    offboard_law: OffboardLaw | None
    pwm: bool
    attitude: str


def _record_times(loop: LoopParams, tf: float, record_dt: float | None) -> Array:
    if record_dt is None:
        hold = loop.hold
        rdt = hold * max(1, math.ceil(0.005 / hold - 1e-9))
    else:
        rdt = finite_number("record_dt", record_dt, positive=True)
    t = grid(1.0 / rdt, tf)
    if tf - t[-1] > 1e-9:
        t = np.append(t, tf)
    t[-1] = tf
    return t


def simulate_loop(
    initial: QuadState,
    trajectory: DesiredTrajectory,
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    *,
    rng: np.random.Generator | Sequence[np.random.Generator],
    t_final: float | None = None,
    max_step: float = DEFAULT_MAX_STEP,
    record_dt: float | None = None,
    estimator: VelocityEstimatorParams | None = None,
    noise: str = "uniform",
    onboard_law: OnboardLaw | None = None,
    offboard_law: OffboardLaw | None = None,
    pwm: bool = False,
    attitude: str = "minimal",
    workers: int = 1,
) -> SimResult:
    """N runs of the loop ``loop`` declares, from ``initial`` along ``trajectory`` (module docstring).

    ``rng``: one Generator (spawned into one per run) or one per run. ``estimator``: the
    velocity estimator's parameters (default: the controller node's defaults). ``pwm``: each
    command goes through the PWM path of the motors (clamped, rounded: thesis 5.3.3).
    ``attitude`` selects R_d of the geometric controller and of the recorded errors.
    Deterministic for given generators.
    """
    x0 = _check_problem(initial, trajectory, gains, vehicle)
    if not isinstance(loop, LoopParams):
        raise ParameterError("loop", f"must be LoopParams, got {type(loop).__name__}")
    if loop.mode == "onboard":  # (rate_source is the gyro: LoopParams refuses mocap rates onboard)
        if onboard_law is None or not callable(onboard_law):
            raise ParameterError(
                "onboard_law",
                "mode 'onboard' needs the firmware's controller (estimate, setpoint) -> (f, tau), "
                "e.g. quadsafe_ros.crazyflie.onboard_firmware.firmware_lee_law(bounds)",
            )
        ratio = loop.firmware_rate / loop.control_rate
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ParameterError(
                "loop.firmware_rate",
                f"must be a whole multiple of control_rate ({loop.control_rate} Hz) to be simulated, "
                f"got {loop.firmware_rate} Hz",
            )
    if offboard_law is not None and not callable(offboard_law):
        raise ParameterError("offboard_law", "must be callable (estimate, desired) -> (f, tau)")
    if noise not in NOISE_DISTRIBUTIONS:
        raise ParameterError("noise", f"must be one of {', '.join(NOISE_DISTRIBUTIONS)}, got {noise!r}")
    if attitude not in ATTITUDE_MODES:
        raise ParameterError("attitude", f"must be one of {', '.join(ATTITUDE_MODES)}, got {attitude!r}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 0:
        raise ParameterError("workers", f"must be an integer >= 0 (0: one per CPU), got {workers!r}")
    tf = finite_number("t_final", trajectory.duration if t_final is None else t_final, positive=True)
    if estimator is not None and not isinstance(estimator, VelocityEstimatorParams):
        raise ParameterError("estimator", f"must be VelocityEstimatorParams, got {type(estimator).__name__}")
    job = _LoopJob(
        x0=x0,
        trajectory=trajectory,
        gains=gains,
        vehicle=vehicle,
        loop=loop,
        rngs=run_generators(rng, x0.n),
        tf=tf,
        max_step=finite_number("max_step", max_step, positive=True),
        record_times=_record_times(loop, tf, record_dt),
        estimator=estimator or VelocityEstimatorParams(),
        noise=noise,
        onboard_law=onboard_law,
        offboard_law=offboard_law,
        pwm=bool(pwm),
        attitude=attitude,
    )
    n_workers = min(x0.n, int(workers) or (os.cpu_count() or 1))
    if n_workers > 1 and "fork" in multiprocessing.get_all_start_methods():
        return _run_parallel(_group(job), x0.n, lambda: job.record_times, trajectory, "lie_rk4", None, n_workers)
    return _LoopRun(job).run()


def _group(job: _LoopJob) -> Callable[[int, int, _Recorder], SimResult]:
    def run(lo: int, hi: int, rec: _Recorder) -> SimResult:
        sub = _LoopJob(**{**job.__dict__, "x0": job.x0[lo:hi], "rngs": job.rngs[lo:hi]})
        return _LoopRun(sub, rec).run()

    return run


class _LoopRun:
    """One simulate_loop() integration (module docstring); ``run`` walks the timeline once."""

    def __init__(self, job: _LoopJob, rec: _Recorder | None = None) -> None:
        self.job = job
        loop = job.loop
        n = job.x0.n
        self.n = n
        self.state = job.x0.copy()
        self.timeline: Timeline = build_timeline(loop, job.tf, job.record_times)
        self.rec = rec if rec is not None else _Recorder(job.record_times, n)
        self.fails = _Failures(n)
        # Four streams per run: pose position, pose attitude, gyro bias, gyro noise.
        streams = [g.spawn(4) for g in job.rngs]
        self.pos_noise = BoundedNoise([s[0] for s in streams], loop.position_noise, distribution=job.noise)
        self.att_noise = BoundedNoise(
            [s[1] for s in streams], loop.attitude_noise, shape="ball", distribution=job.noise
        )
        self.gyro = GyroModel.within_bound(
            [s[2] for s in streams], [s[3] for s in streams], loop.gyro_noise, distribution=job.noise
        )
        self.estimator = BatchVelocityEstimator(job.estimator)
        self.f = np.full(n, job.vehicle.mass * job.vehicle.gravity)
        self.tau = np.zeros((n, 3))
        self.err_max = {"p": 0.0, "v": 0.0, "R": 0.0, "w": 0.0}
        self.steps = 0
        self.ticks = 0
        # estimation errors are noted at every control instant: every k-th tick onboard
        self.note_every = max(1, round(loop.firmware_rate / loop.control_rate))

    # ------------------------------------------------------------------ helpers

    def _alive(self) -> NDArray[np.intp]:
        return np.flatnonzero(~self.fails.failed)

    def _warm_start(self, first_update: float) -> None:
        """The estimator as converged on the vehicle: one pose period before its first update (module docstring)."""
        s = self.state
        period = 1.0 / self.job.loop.pose_rate
        R_prev = s.R @ exp_so3(-period * s.w)
        self.estimator.start(first_update - period, s.p - period * s.v, s.v, R_prev, s.w, period=period)
        self.last_R = s.R.copy()
        self.att_err = np.tile(np.eye(3), (self.n, 1, 1))  # exp(hat(n)) of the last pose's attitude error

    def _take_pose(self) -> tuple[Array, Array, Array]:
        s = self.state
        n_R = self.att_noise.draw()
        return s.p + self.pos_noise.draw(), s.R @ exp_so3(n_R), n_R

    def _note_errors(self, est: QuadState) -> None:
        """Keep the largest estimation errors (position, velocity, attitude angle, rates) of the runs flying."""
        s = self.state
        alive = ~self.fails.failed
        cos = 0.5 * (np.einsum("nij,nij->n", est.R, s.R) - 1.0)  # trace(R_est^T R) = 1 + 2 cos(angle)
        for key, sq in (
            ("p", np.einsum("ni,ni->n", est.p - s.p, est.p - s.p)),
            ("v", np.einsum("ni,ni->n", est.v - s.v, est.v - s.v)),
            ("w", np.einsum("ni,ni->n", est.w - s.w, est.w - s.w)),
            ("R", np.arccos(np.clip(cos, -1.0, 1.0)) ** 2),
        ):
            worst = float(np.max(sq[alive], initial=0.0))
            if math.isfinite(worst):
                self.err_max[key] = max(self.err_max[key], math.sqrt(worst))

    def _law_output(self, t: float, f: ArrayLike, tau: ArrayLike, who: str) -> tuple[Array, Array]:
        n = self.n
        try:
            f_a = np.broadcast_to(np.asarray(f, dtype=float), (n,)).copy()
            tau_a = np.broadcast_to(np.asarray(tau, dtype=float), (n, 3)).copy()
        except ValueError:
            raise ParameterError(who, f"must return f of shape ({n},) and tau of shape ({n}, 3)") from None
        bad = _nonfinite_rows(f_a[:, None], tau_a) & ~self.fails.failed
        if np.any(bad):
            self.fails.mark(np.flatnonzero(bad), t, f"{who} returned a non-finite command")
        f_a[self.fails.failed] = 0.0
        tau_a[self.fails.failed] = 0.0
        if self.job.pwm:
            f_a, tau_a, _ = _saturate(f_a, tau_a, self.job.vehicle)
        return f_a, tau_a

    def _offboard_command(self, t: float, est: QuadState, desired: FlatOutput) -> tuple[Array, Array]:
        job = self.job
        if job.offboard_law is not None:
            f, tau = job.offboard_law(est, desired)
            return self._law_output(t, f, tau, "offboard_law")
        f_out = np.zeros(self.n)
        tau_out = np.zeros((self.n, 3))
        active = self._alive()
        while active.size:
            sub = est if active.size == self.n else est[active]
            try:
                out = _control(sub, desired, job.gains, job.vehicle, job.attitude)
                f_out[active], tau_out[active] = out.f, out.tau
                break
            except _RunsFailedError as exc:
                self.fails.mark(active[exc.mask], t, exc.messages)
                active = active[~exc.mask]
        return self._law_output(t, f_out, tau_out, "controller")

    def _record(self, m: int, t: float, desired: FlatOutput) -> None:
        job = self.job
        self.rec.state(m, self.state)
        active = self._alive()
        while active.size:
            sub = self.state if active.size == self.n else self.state[active]
            try:
                out = _control(sub, desired, job.gains, job.vehicle, job.attitude)
            except _RunsFailedError as exc:
                self.fails.mark(active[exc.mask], t, exc.messages)
                active = active[~exc.mask]
                continue
            idx = active if active.size < self.n else slice(None)
            self.rec.control(m, idx, self.f[active], self.tau[active], out.errors)
            break

    def _integrate(self, t0: float, t1: float) -> None:
        job = self.job
        f, tau, vehicle = self.f, self.tau, job.vehicle

        def field(node: int, s: QuadState) -> tuple[Array, Array, None]:
            _, v_dot, _, w_dot = dynamics_state(s, f, tau, vehicle)
            return v_dot, w_dot, None

        m = max(1, math.ceil((t1 - t0) / job.max_step - 1e-9))
        h = (t1 - t0) / m
        old = self.state
        state = old
        for _substep in range(m):
            state, _ = lie_rk4_step(state, h, field)
        self.steps += m
        failed = self.fails.failed
        bad = _nonfinite_rows(state.p, state.v, state.R, state.w) & ~failed
        if np.any(bad):
            self.fails.mark(np.flatnonzero(bad), t1, "state became non-finite (diverged)")
        if np.any(failed):  # failed runs stay frozen at their last state
            for name in ("p", "v", "R", "w"):
                getattr(state, name)[failed] = getattr(old, name)[failed]
        self.state = state

    # ------------------------------------------------------------------ the walk

    def run(self) -> SimResult:
        wall0 = time.perf_counter()
        job, loop, tl = self.job, self.job.loop, self.timeline
        onboard = loop.mode == "onboard"
        desired_rec = job.trajectory.flat_output(job.record_times)
        if onboard:
            setpoints = full_state_targets(job.trajectory, tl.control_times, job.vehicle)
            setpoint = setpoints[0]
            pending: dict[int, tuple[Array, Array]] = {}
            self._warm_start(loop.latency)
        else:
            desired_ctl = job.trajectory.flat_output(tl.control_times)
            commands: dict[int, tuple[Array, Array]] = {}
            self._warm_start(0.0)
        times = tl.t.tolist()
        with np.errstate(over="ignore", invalid="ignore"):
            for e, t in enumerate(times):
                i = tl.pose[e]
                if i >= 0:
                    p_m, R_m, n_R = self._take_pose()
                    if onboard:
                        pending[i] = (p_m, n_R)
                    else:
                        self.estimator.update(t, p_m, R_m if loop.rate_source == "mocap" else None)
                        self.last_R = R_m
                if onboard:
                    self._onboard_event(e, t, setpoints, pending)
                    if tl.setpoint[e] >= 0:
                        setpoint = setpoints[tl.setpoint[e]]
                    if tl.tick[e] >= 0:
                        self._tick(t, setpoint)
                else:
                    j = tl.control[e]
                    if j >= 0:
                        commands[j] = self._control_at(t, desired_ctl[j])
                        if j == 0:
                            self.f, self.tau = commands[0]  # also acts before 0 + latency
                    a = tl.apply[e]
                    if a >= 0:
                        self.f, self.tau = commands.pop(a)
                m = tl.record[e]
                if m >= 0:
                    self._record(m, t, desired_rec[m])
                if e + 1 < len(times):
                    self._integrate(t, times[e + 1])
        stats: dict[str, Any] = {
            "loop": to_dict(loop),
            "events": tl.events,
            "steps": self.steps,
            "estimate_error_max": dict(self.err_max),
            "noise": job.noise,
            "pwm": job.pwm,
        }
        return _result(self.rec, job.trajectory, self.fails, wall0, "lie_rk4", None, stats)

    def _onboard_event(
        self, e: int, t: float, setpoints: list[FullStateTarget], pending: dict[int, tuple[Array, Array]]
    ) -> None:
        i = self.timeline.arrive[e]
        if i >= 0:
            p_m, n_R = pending.pop(i)
            self.estimator.update(t, p_m)
            self.att_err = exp_so3(n_R)

    def _tick(self, t: float, setpoint: FullStateTarget) -> None:
        assert self.job.onboard_law is not None
        s = self.state
        p, v = self.estimator.predict(t)
        est = QuadState(p, v, s.R @ self.att_err, self.gyro.measure(s.w))
        self.ticks += 1
        if self.ticks % self.note_every == 1 or self.note_every == 1:
            self._note_errors(est)
        f, tau = self.job.onboard_law(est, setpoint)
        self.f, self.tau = self._law_output(t, f, tau, "onboard_law")

    def _control_at(self, t: float, desired: FlatOutput) -> tuple[Array, Array]:
        s = self.state
        p, v = self.estimator.predict(t)
        w = self.gyro.measure(s.w) if self.job.loop.rate_source == "gyro" else self.estimator.w
        est = QuadState(p, v, self.last_R, w)
        self._note_errors(est)
        return self._offboard_command(t, est, desired)
