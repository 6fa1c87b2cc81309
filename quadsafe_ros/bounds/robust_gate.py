"""The arming gate under measurement noise: (4.62) for every true state the estimate can hide (G1)-(G9).

The thesis's gate (5.2) and the certified test (4.62) are evaluated on the controller's
*estimate*. With mocap noise an estimate inside (4.62) does not put the true state inside, and
a gate tight enough to be safe never holds on a noisy estimate. This module is the gate of
``docs/loop_bounds.md`` section 12:

- :func:`kalman_state_error_gains` (G1): the l1 norms of the steady-state Kalman filter's
  position- *and* velocity-error kernels (the velocity ones are L20a's), and its transient;
- :class:`HoverLimits`: what the hover before tracking is assumed to keep within (true
  acceleration, rate, angular acceleration, the speed when the gate starts listening);
- :func:`estimate_error_bounds` (G2): ||p_hat - p||, ||v_hat - v||, the attitude angle and
  ||w_hat - w|| of the gate's own estimator (:data:`GATE_ESTIMATOR`: the same Kalman filter
  and body-rate low-pass as the controller's, tuned slow for a hover), from the declared loop;
- :func:`robust_margins` (G3)-(G7): upper bounds on V1, Psi and the e_w energy of every true
  state within those bounds of the estimate, against the thresholds of (4.62): where they
  hold, the true state is in the certified set;
- :func:`gate_room` / :func:`require_gate_admissible` (G8): the gate can hold only if the
  error bounds fit inside the set with room; ``quadsafe tune``, ``plan`` and ``certify``
  refuse a loop whose noise leaves none, naming ``loop.position_noise`` or
  ``loop.attitude_noise`` and the largest value that would work (G9);
- :class:`RobustArmingGate`: the stateful gate the controller node feeds each pose.

Only the minimal desired attitude (2.28) is covered (the bound (L18d) on R_d's change is for it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.bounds.initial_set import ArmingGate, InitialSetMargins, certified_initial
from quadsafe_ros.bounds.loop_bounds import LoopNotAdmissible, _bisect_upper
from quadsafe_ros.bounds.loop_measurements import _abs_linear_integral, kalman_error_gains
from quadsafe_ros.bounds.lyapunov import ErrorsLike, V1_from_arrays, ew_energy
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.control.geometric_controller import ControlOutput, geometric_controller
from quadsafe_ros.control.velocity_estimator import BatchVelocityEstimator, VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.values import Array, finite_number

__all__ = [
    "GATE_ESTIMATOR",
    "GATE_ROOM",
    "HoverLimits",
    "KalmanStateGains",
    "kalman_state_error_gains",
    "EstimateErrorBounds",
    "estimate_error_bounds",
    "psi_upper",
    "desired_attitude_shift",
    "robust_margins",
    "GateRoom",
    "gate_room",
    "largest_gate_noise",
    "require_gate_admissible",
    "RobustArmingGate",
    "LoopArmingGate",
]

SQRT3 = math.sqrt(3.0)

GATE_ESTIMATOR = VelocityEstimatorParams(position_noise=1e-3, accel_noise=0.05, rate_time_constant=0.005)
"""The gate's own estimator: the controller's filter with a 10x smaller acceleration density.

A hover accelerates little, so a slow filter trades a small acceleration term for a 3x smaller
noise gain (G1: 21.4 against 67.6 per second at 100 Hz): the worst-case velocity error of the
controller's filter at 0.5 mm is 0.06 m/s, 0.8 of the initial set's sqrt(2 V1_bar / m) (lab).
"""

GATE_ROOM = 0.1
"""The fraction of each of (4.62)'s three budgets the error bounds must leave free at the nominal hover (G8)."""

PERIOD_TOLERANCE = 0.05
"""A pose interval off the declared period by more than this fraction restarts the gate's estimator."""


@dataclass(frozen=True)
class HoverLimits:
    """What the hover before tracking stays within, the assumption behind (G2).

    ``accel`` >= ||p''|| (m/s^2), ``rate`` >= ||omega|| (rad/s), ``ang_accel`` >= ||omega_dot||
    (rad/s^2) of the true motion over the gate estimator's memory; ``speed`` >= ||v|| at the first
    pose the gate hears (its estimator starts at rest: the start's error decays as Phi^k, G2).
    The defaults hold with a wide margin in the lab hover with 0.5-1 mm + 2 mrad noise
    (tests/test_robust_gate.py checks them on the simulated truth).
    """

    accel: float = 0.3
    rate: float = 1.0
    ang_accel: float = 20.0
    speed: float = 2.0

    def __post_init__(self) -> None:
        for name in ("accel", "rate", "ang_accel", "speed"):
            object.__setattr__(self, name, finite_number(f"hover.{name}", getattr(self, name), nonneg=True))


# ---------------------------------------------------------------------------
# (G1) the Kalman filter's position and velocity error kernels
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class KalmanStateGains:
    """l1 norms of the steady-state filter's error kernels (G1), per axis.

    Position error |p_hat - p| <= ``noise_p`` eta + ``accel_p`` A, velocity error |v_hat - v| <=
    ``noise_v`` eta + ``accel_v`` A (noise |n| <= eta, acceleration |a| <= A, an infinite past).
    ``free_p``/``free_v`` (k, 2): the rows e_i^T Phi^k in absolute value, the start's transient.
    """

    dt: float
    noise_p: float
    accel_p: float
    noise_v: float
    accel_v: float
    spectral_radius: float
    free_p: Array = field(repr=False)
    free_v: Array = field(repr=False)


@lru_cache(maxsize=64)
def kalman_state_error_gains(params: VelocityEstimatorParams, pose_rate: float) -> KalmanStateGains:
    """(G1): e_k = Phi e_{k-1} + K n_k - (I - K H) w_k, Phi = (I - K H) F, for both rows of e = (p, v).

    K is the steady-state gain of :func:`~quadsafe_ros.bounds.loop_measurements.kalman_error_gains`
    (L20a, whose velocity norms these repeat); w_k = int_0^dt (tau, 1) a ds over the period.
    """
    kal = kalman_error_gains(params, pose_rate)
    dt = kal.dt
    K = np.array(kal.gain)
    F = np.array([[1.0, dt], [0.0, 1.0]])
    IKH = np.eye(2) - np.outer(K, [1.0, 0.0])
    Phi = IKH @ F
    n_terms = int(max(10, math.ceil(math.log(1e-16) / math.log(max(kal.spectral_radius, 1e-300))) + 10))
    M = np.eye(2)
    rows = np.empty((n_terms, 2, 2))
    for j in range(n_terms):
        rows[j] = M
        M = Phi @ M
    noise = np.abs(rows @ K)  # (n, 2): e_i^T Phi^j K
    c = -(rows @ IKH)  # (n, 2, 2): kernel of period j is c[j, i] . (tau, 1)
    accel = [float(np.sum(_abs_linear_integral(c[:, i, 0], c[:, i, 1], dt))) for i in (0, 1)]
    free = np.abs(rows)
    free.setflags(write=False)
    return KalmanStateGains(
        dt=dt,
        noise_p=float(np.sum(noise[:, 0])),
        accel_p=accel[0],
        noise_v=float(np.sum(noise[:, 1])),
        accel_v=accel[1],
        spectral_radius=kal.spectral_radius,
        free_p=free[:, 0, :],
        free_v=free[:, 1, :],
    )


# ---------------------------------------------------------------------------
# (G2) the estimate's error bounds
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class EstimateErrorBounds:
    """Euclidean bounds on the gate estimate's errors (G2): ||p_hat - p||, ||v_hat - v||, the angle
    of R_hat^T R, ||w_hat - w||, once the estimator has settled (:meth:`at`: k poses after its start)."""

    position: float
    velocity: float
    attitude: float
    rate: float
    gains: KalmanStateGains = field(repr=False, compare=False)
    hover: HoverLimits = field(repr=False, compare=False)
    rate_decay: float = field(default=0.0, repr=False, compare=False)  # 1 - a of the body-rate low-pass
    position_noise: float = field(default=0.0, repr=False, compare=False)

    def at(self, k: int) -> EstimateErrorBounds:
        """The bounds k >= 0 poses after the estimator started at rest: plus the start's decaying error (G2)."""
        g = self.gains
        eta3 = SQRT3 * self.position_noise
        start = np.array([eta3, self.hover.speed])  # |p_hat(0) - p(0)| <= sqrt(3) eta, |0 - v(0)| <= speed
        if k >= g.free_p.shape[0]:
            return self
        dp = float(g.free_p[k] @ start)
        dv = float(g.free_v[k] @ start)
        dw = self.rate_decay**k * self.hover.rate
        return EstimateErrorBounds(
            self.position + dp, self.velocity + dv, self.attitude, self.rate + dw,
            g, self.hover, self.rate_decay, self.position_noise,
        )  # fmt: skip

    def to_dict(self) -> dict[str, float]:
        return {"position": self.position, "velocity": self.velocity, "attitude": self.attitude, "rate": self.rate}


def estimate_error_bounds(
    loop: LoopParams, estimator: VelocityEstimatorParams = GATE_ESTIMATOR, hover: HoverLimits | None = None
) -> EstimateErrorBounds:
    """(G2) for poses at ``loop.pose_rate`` with ``loop.position_noise`` per axis and ``loop.attitude_noise``.

    Position and velocity: (G1) with eta = position_noise and A = hover.accel (Euclidean: sqrt(3)
    on the noise, the acceleration's norm as it is). Attitude: the last pose's, off by at most
    attitude_noise. Rate: the low-pass of differenced attitudes (L20b), xi + W1 lag with
    xi = (2 eta_R + W1 dt^2 / 2) g(theta) / dt, theta = W0 dt + 2 eta_R + W1 dt^2 / 2 < pi.
    """
    if not isinstance(loop, LoopParams):
        raise ParameterError("loop", f"must be LoopParams, got {type(loop).__name__}")
    hv = hover or HoverLimits()
    g = kalman_state_error_gains(estimator, loop.pose_rate)
    eta3 = SQRT3 * loop.position_noise
    dt = g.dt
    eta_R = loop.attitude_noise
    W0, W1 = hv.rate, hv.ang_accel
    theta = W0 * dt + 2.0 * eta_R + W1 * dt * dt / 2.0
    if not theta < math.pi:
        raise ParameterError("loop.attitude_noise", f"the attitude can change by {theta:.3g} rad between poses")
    gfac = 1.0 if theta == 0.0 else (theta / 2.0) / math.sin(theta / 2.0)
    a = 1.0 - math.exp(-dt / estimator.rate_time_constant)
    lag = dt * (1.0 - a) / a
    rate = (2.0 * eta_R + W1 * dt * dt / 2.0) * gfac / dt + W1 * lag
    return EstimateErrorBounds(
        position=g.noise_p * eta3 + g.accel_p * hv.accel,
        velocity=g.noise_v * eta3 + g.accel_v * hv.accel,
        attitude=eta_R,
        rate=rate,
        gains=g,
        hover=hv,
        rate_decay=1.0 - a,
        position_noise=loop.position_noise,
    )


# ---------------------------------------------------------------------------
# (G4), (G5) the attitude
# ---------------------------------------------------------------------------


def psi_upper(psi: ArrayLike, angle: ArrayLike) -> Array:
    """(G4): Psi(R_d'^T R') <= 1 - cos(min(pi, arccos(1 - Psi(R_d^T R)) + angle)) when R' and R_d'
    are rotated from R and R_d by angles whose sum is <= ``angle``.

    Psi = 1 - cos(theta), theta the angle of R_d^T R, and theta(A, B) = angle of A^T B is a
    bi-invariant metric on SO(3): theta(R_d', R') <= theta(R_d', R_d) + theta(R_d, R) + theta(R, R').
    """
    th = _angle_of_psi(psi)
    return np.asarray(1.0 - np.cos(np.minimum(math.pi, th + np.asarray(angle, dtype=float))))


PSI_EPS = 1e-14
"""Psi computed from a trace carries an absolute rounding error below this; the angle is taken for Psi + it."""


def _angle_of_psi(psi: ArrayLike) -> Array:
    """theta = 2 arcsin(sqrt(Psi / 2)) (Psi = 1 - cos theta = 2 sin^2(theta / 2)), for Psi + PSI_EPS."""
    half = np.clip((np.asarray(psi, dtype=float) + PSI_EPS) / 2.0, 0.0, 1.0)
    return np.asarray(2.0 * np.arcsin(np.sqrt(half)))


def desired_attitude_shift(F_d: ArrayLike, dF: ArrayLike) -> tuple[Array, Array]:
    """(G5) = (L18d) at the estimate: the minimal R_d (2.28) of any force within dF of F_d is within
    arcsin(dF / ||F_d||) / kappa' of R_d(F_d), kappa' = cos(phi'/2), cos phi' = (F_3 - dF) / (||F_d|| + dF).

    Returns (angle, kappa'); angle is inf where dF >= ||F_d|| or the widened cone reaches -e3.
    """
    F = np.asarray(F_d, dtype=float)
    d = np.asarray(dF, dtype=float)
    n = np.linalg.norm(F, axis=-1)
    cphi = np.clip((F[..., 2] - d) / (n + d), -1.0, 1.0)
    kappa = np.sqrt(0.5 * (1.0 + cphi))
    ok = (d < n) & (kappa > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ang = np.where(ok, np.arcsin(np.clip(d / np.where(ok, n, 1.0), 0.0, 1.0)) / np.where(ok, kappa, 1.0), np.inf)
    return np.asarray(ang), np.asarray(kappa)


# ---------------------------------------------------------------------------
# (G3)-(G7) the robust test
# ---------------------------------------------------------------------------


def _norm(x: Array) -> Array:
    return np.asarray(np.linalg.norm(x, axis=-1))


def robust_margins(
    out: ControlOutput, desired: FlatOutput, bounds: UniformBounds, err: EstimateErrorBounds
) -> InitialSetMargins:
    """Upper bounds on V1, Psi and the e_w energy of every true state within ``err`` of the estimate (G3)-(G7).

    ``out`` is the geometric controller (2.23) at the estimate (N rows) against ``desired``; the
    thresholds are (4.62)'s. Where :attr:`InitialSetMargins.ok`, every such true state meets (4.62).
    """
    gains, veh = bounds.gains, bounds.vehicle
    kp, kv, m = gains.kp, gains.kv, veh.mass
    e = out.errors
    rp, rv = err.position, err.velocity
    # (G3) V1 is a squared norm: sqrt(V1(x + d)) <= sqrt(V1(x)) + max_{|d_p| <= rp, |d_v| <= rv} sqrt(V1(d))
    v1_e = V1_from_arrays(e.e_p, e.e_v, kp, m, bounds.c1)
    v1_d = 0.5 * kp * rp * rp + 0.5 * m * rv * rv + abs(bounds.c1) * rp * rv
    v1 = (np.sqrt(np.maximum(v1_e, 0.0)) + math.sqrt(v1_d)) ** 2
    # (G5) the desired force and attitude of the true state
    dF = kp * rp + kv * rv
    theta_d, kappa = desired_attitude_shift(out.F_d, dF)
    # (G4) Psi: the true R is within err.attitude of the estimate, R_d within theta_d
    tilt = err.attitude + theta_d
    psi = psi_upper(e.Psi, tilt)
    theta_t = np.minimum(math.pi, _angle_of_psi(e.Psi) + tilt)  # >= the true angle of R_d^T R
    # (G6) ||omega_d|| of the true state: (L18a) with the model's e_v_dot (2.23) at the true state
    n_e = _norm(out.F_d)
    Fb = _norm(kp * e.e_p + kv * e.e_v) + dF
    edot = (Fb + (n_e + dF) * np.sin(np.minimum(theta_t, 0.5 * math.pi))) / m
    F1 = kp * (_norm(e.e_v) + rv) + kv * edot + m * _norm(np.broadcast_to(desired.j, out.F_d.shape))
    with np.errstate(divide="ignore", invalid="ignore"):
        wd_t = np.where((n_e > dF) & (kappa > 0.0), F1 / (n_e - dF) / kappa, np.inf)
    # (G7) e_w energy: sqrt(2 E) is the J-norm; |e_w' - e_w| <= rate error + |omega_d'| + |omega_d|
    lam = float(np.max(np.linalg.eigvalsh(veh.J)))
    dw = err.rate + wd_t + _norm(out.omega_d)
    energy = (np.sqrt(2.0 * ew_energy(e.e_w, veh.J)) + math.sqrt(lam) * dw) ** 2 / 2.0
    c = bounds.initial_set
    return InitialSetMargins(
        psi=np.asarray(np.where(np.isfinite(tilt), psi, np.inf)),
        ew_energy=np.asarray(energy),
        V1=np.asarray(v1),
        psi_max=c.alpha_psi * c.psi_bar,
        ew_energy_max=gains.kR * (1.0 - c.alpha_psi) * c.psi_bar,
        V1_max=c.V1_bar,
    )


# ---------------------------------------------------------------------------
# (G8), (G9) admissibility
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class GateRoom:
    """The fraction of each budget of (4.62) the error bounds use at the nominal hover (G8).

    ``V1``: sqrt(V1 bound / V1_bar); ``psi``: the angle bound over arccos(1 - alpha_psi Psi_bar);
    ``ew``: sqrt(energy bound / energy budget). The gate can hold when each is <= 1 - room.
    """

    V1: float
    psi: float
    ew: float
    room: float

    @property
    def ok(self) -> bool:
        return max(self.V1, self.psi, self.ew) <= 1.0 - self.room

    @property
    def limiting(self) -> str:
        """The loop quantity the largest share depends on: position_noise (V1) or attitude_noise."""
        return "position_noise" if max(self.psi, self.ew) <= self.V1 else "attitude_noise"


def _nominal(bounds: UniformBounds) -> tuple[ControlOutput, FlatOutput]:
    desired = FlatOutput.constant(np.zeros(3), 0.0)
    state = QuadState(np.zeros((1, 3)), np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3)))
    return geometric_controller(state, desired, bounds.gains, bounds.vehicle, "minimal"), desired


def gate_room(
    bounds: UniformBounds,
    loop: LoopParams,
    *,
    estimator: VelocityEstimatorParams = GATE_ESTIMATOR,
    hover: HoverLimits | None = None,
    room: float = GATE_ROOM,
    holding: bool = False,
) -> GateRoom:
    """(G8): the robust bounds (G3)-(G7) at the estimate on the nominal hover, as shares of (4.62)'s budgets.

    ``holding``: (G8') the e_w share for a nominal *true* state, the estimate's rate off by r_w (the
    rate is a difference of noisy attitudes, so its error is as large as its bound in practice,
    unlike the filtered position and velocity): whether the gate can actually hold, not only exist.
    """
    room = finite_number("gate.room", room, nonneg=True)
    try:
        err = estimate_error_bounds(loop, estimator, hover)
    except ParameterError:
        return GateRoom(math.inf, math.inf, math.inf, room)
    out, desired = _nominal(bounds)
    mg = robust_margins(out, desired, bounds, err)
    ang = float(_angle_of_psi(mg.psi[0])) if math.isfinite(mg.psi[0]) else math.inf
    return GateRoom(
        V1=math.sqrt(float(mg.V1[0]) / mg.V1_max),
        psi=ang / math.acos(1.0 - mg.psi_max),
        ew=(math.sqrt(2.0 * float(mg.ew_energy[0])) + (_sqrt_lam(bounds) * err.rate if holding else 0.0))
        / math.sqrt(2.0 * mg.ew_energy_max),
        room=room,
    )


def _sqrt_lam(bounds: UniformBounds) -> float:
    return math.sqrt(float(np.max(np.linalg.eigvalsh(bounds.vehicle.J))))


def largest_gate_noise(bounds: UniformBounds, loop: LoopParams, quantity: str, **kw: object) -> float:
    """(G9): the largest ``loop.<quantity>`` (position_noise, attitude_noise) the gate has room for (bisection)."""
    if quantity not in ("position_noise", "attitude_noise"):
        raise ParameterError("quantity", f"must be position_noise or attitude_noise, got {quantity!r}")

    def ok(v: float) -> bool:
        return gate_room(bounds, replace(loop, **{quantity: v}), **kw).ok  # type: ignore[arg-type]

    return float(_bisect_upper(ok, float(getattr(loop, quantity)), 1.0, 1e-3))


def require_gate_admissible(bounds: UniformBounds, loop: LoopParams | None, **kw: object) -> GateRoom | None:
    """Refuse a loop whose noise leaves the arming gate no room in (4.62) (G8), naming the quantity (G9).

    None for no loop or the ideal one (exact state: the gate is (4.62) itself). Raises
    :class:`~quadsafe_ros.bounds.loop_bounds.LoopNotAdmissible` with ``largest``.
    """
    if loop is None or (loop.position_noise == 0.0 and loop.attitude_noise == 0.0):
        return None
    r = gate_room(bounds, loop, **kw)  # type: ignore[arg-type]
    if r.ok:
        return r
    # the quantity of the largest share first; the other where changing that one alone cannot help
    order = [r.limiting, *(x for x in ("position_noise", "attitude_noise") if x != r.limiting)]
    q, lim = order[0], -math.inf
    for cand in order:
        lim_c = largest_gate_noise(bounds, loop, cand, **kw)
        if lim_c > -math.inf:
            q, lim = cand, lim_c
            break
    unit = "m" if q == "position_noise" else "rad"
    c = bounds.initial_set
    why = (
        f"the arming gate's estimate errors (docs/loop_bounds.md G2) use {r.V1:.0%} of sqrt(V1_bar), {r.psi:.0%} "
        f"of the Psi angle and {r.ew:.0%} of the e_w energy of the initial set (4.62) (V1_bar = {c.V1_bar:g}, "
        f"Psi_bar = {c.psi_bar:g}), more than the {1 - r.room:.0%} that leaves the gate room to hold"
    )
    if lim == -math.inf:
        problem = (
            f"{getattr(loop, q):.4g} {unit}: no noise level alone makes the gate admissible for these gains; {why}"
        )
        raise LoopNotAdmissible(f"loop.{q}", problem, reason=why)
    raise LoopNotAdmissible(
        f"loop.{q}",
        f"{getattr(loop, q):.4g} {unit} exceeds the largest {lim:.4g} {unit} the arming gate has room for; {why} "
        "(lower the noise, or raise initial_set.V1_bar / psi_bar)",
        largest=lim,
        reason=why,
    )


# ---------------------------------------------------------------------------
# The gate the controller node feeds
# ---------------------------------------------------------------------------


class RobustArmingGate:
    """The arming test on the gate's own estimate with the error bounds (G2): (4.62) for the true state.

    :meth:`observe` every accepted pose (stamp, position, attitude); :meth:`holds` while ARMED.
    The estimator starts at rest with its steady-state covariance (so its gain is the (G1) gain)
    and restarts when a pose interval is off the declared period by more than
    :data:`PERIOD_TOLERANCE`; the bounds include the start's decaying error (:meth:`EstimateErrorBounds.at`).
    ``thresholds`` (a parameterised :class:`ArmingGate`, e.g. the thesis's Webots one) are applied to
    the same worst-case values: the gate then also holds them for every hidden true state.
    """

    def __init__(
        self,
        loop: LoopParams,
        *,
        estimator: VelocityEstimatorParams = GATE_ESTIMATOR,
        hover: HoverLimits | None = None,
        attitude: str = "minimal",
        thresholds: ArmingGate | None = None,
    ) -> None:
        if attitude != "minimal":
            raise ParameterError(
                "attitude", f"the robust arming gate covers the minimal R_d (2.28) only, got {attitude!r}"
            )
        self.loop = loop
        self.estimator = estimator
        self.errors = estimate_error_bounds(loop, estimator, hover)
        self.thresholds = thresholds
        self.period = 1.0 / loop.pose_rate
        self._filter = BatchVelocityEstimator(estimator)
        self._t: float | None = None
        self._k = 0
        self.last: InitialSetMargins | None = None

    def reset(self) -> None:
        self._t = None
        self._k = 0

    def observe(self, t: float, p: ArrayLike, R: ArrayLike) -> None:
        """Fuse one pose (never raises on a stream fault: the estimator restarts)."""
        pa = np.asarray(p, dtype=float).reshape(1, 3)
        Ra = np.asarray(R, dtype=float).reshape(1, 3, 3)
        if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(Ra))):
            self.reset()
            return
        if self._t is None or abs((t - self._t) / self.period - 1.0) > PERIOD_TOLERANCE:
            self._filter.start(t, pa, np.zeros((1, 3)), Ra, np.zeros((1, 3)), period=self.period)
            self._k = 0
        else:
            self._filter.update(t, pa, Ra)
            self._k += 1
        self._t = float(t)

    def state(self) -> QuadState:
        f = self._filter
        return QuadState(f.x[:, 0, :].copy(), f.x[:, 1, :].copy(), f.R.copy(), f.w.copy())

    def check(self, desired: FlatOutput, bounds: UniformBounds) -> bool:
        """(4.62) for every true state the current estimate can hide (G3)-(G7)."""
        if self._t is None:
            return False
        try:
            out = geometric_controller(self.state(), desired, bounds.gains, bounds.vehicle, "minimal")
        except QuadsafeError:
            return False
        mg = robust_margins(out, desired, bounds, self.errors.at(self._k))
        self.last = mg
        ok = bool(mg.ok[0] and certified_initial(out.errors, bounds)[0])
        th = self.thresholds
        if th is not None:  # the parameterised gate's thresholds, on the same worst-case values
            ok = ok and bool(mg.V1[0] <= th.V1_max and mg.psi[0] <= th.psi_max and mg.ew_energy[0] <= th.ew_energy_max)
        return ok

    def holds(self, desired: FlatOutput, bounds: UniformBounds, *, valid: bool, t: float, start_time: float) -> bool:
        """The arming test while ARMED (as :meth:`ArmingGate.holds`), on the gate's estimate at ``t``."""
        return bool(valid and t >= start_time and self.check(desired, bounds))


class LoopArmingGate:
    """The controller's arming gate for its loop: the robust gate where it can hold, else the estimate gate.

    Built from the scenario's loop, R_d's mode and the parameterised thresholds (an
    :class:`ArmingGate`); its estimator hears every pose (:meth:`observe`). Each accepted trajectory's
    gains decide (:meth:`select`): the robust gate (G3)-(G7) when the loop declares mocap noise, R_d is
    the minimal one (2.28) and (G8') leaves the gate room to hold; otherwise the estimate gate (5.2)
    with (4.62) on the estimate (for an exact loop it is the state; otherwise the note says the arming
    is not certified under the noise). :meth:`holds` is the one test the controller asks while ARMED.
    """

    def __init__(self, loop: LoopParams, attitude: str, thresholds: ArmingGate) -> None:
        self.loop = loop
        self.thresholds = thresholds
        self.robust: RobustArmingGate | None = None
        self.why = ""
        if loop.position_noise == 0.0 and loop.attitude_noise == 0.0:
            self.why = "the loop declares exact poses"
        elif attitude != "minimal":
            self.why = f"the noise-robust gate covers the minimal R_d only, not {attitude!r}"
        else:
            self.robust = RobustArmingGate(loop, attitude=attitude, thresholds=thresholds)
        self.active = False

    def observe(self, t: float, p: ArrayLike, R: ArrayLike) -> None:
        if self.robust is not None:
            self.robust.observe(t, p, R)

    def reset(self) -> None:
        if self.robust is not None:
            self.robust.reset()

    def select(self, bounds: UniformBounds) -> str:
        """Choose the gate for a trajectory's gains; returns what it is, for the log."""
        self.active = False
        if self.robust is None:
            return f"arming gate on the estimate ({self.why})"
        r = gate_room(bounds, self.loop, holding=True)
        if not r.ok:
            return (
                f"arming gate on the estimate, NOT certified under the loop's noise: for these gains the robust gate "
                f"has no room to hold (shares of (4.62): V1 {r.V1:.2f}, Psi {r.psi:.2f}, e_w {r.ew:.2f} > "
                f"{1 - r.room:.2f}; docs/loop_bounds.md G8')"
            )
        self.active = True
        e = self.robust.errors
        return (
            f"arming gate for every true state within the gate estimate's error bounds (|p| {e.position * 1e3:.2f} mm, "
            f"|v| {e.velocity * 1e3:.1f} mm/s, {e.attitude * 1e3:.1f} mrad, |w| {e.rate:.2f} rad/s; docs/loop_bounds.md G2)"
        )

    def holds(
        self,
        errors: ErrorsLike,
        desired: FlatOutput,
        bounds: UniformBounds,
        *,
        valid: bool,
        t: float,
        start_time: float,
    ) -> bool:
        """The arming test while ARMED: the robust gate's, or the thresholds' on ``errors`` (the controller's estimate)."""
        if self.active and self.robust is not None:
            return self.robust.holds(desired, bounds, valid=valid, t=t, start_time=start_time)
        return self.thresholds.holds(errors, bounds, valid=valid, t=t, start_time=start_time)
