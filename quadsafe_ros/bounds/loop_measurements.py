"""What the loop bounds know of the loop as flown: timing, motion limits, estimator error gains.

The loop bounds (``docs/loop_bounds.md``, :mod:`quadsafe_ros.bounds.loop_bounds`) treat every
imperfection of the sampled, delayed, noisy loop as a bounded input error on force and
torque. This module holds the loop-side ingredients of those error bounds, none of which
depends on the Lyapunov analysis:

- :func:`command_ages`: how old the measurement behind the applied command can be (L16):
  A_pos = latency + max(1/control_rate, 1/pose_rate) for the position loop, and
  A_att = 1/firmware_rate (``onboard``: the firmware's attitude loop, gyro rates, no latency)
  or A_att = A_pos (``offboard``: the whole command is computed on the ground and held).
- :class:`MotionLimits`: bounds on the desired trajectory's derivatives (accel ... crackle),
  from a trajectory (:meth:`MotionLimits.of_trajectory`: rigorous for Bezier, polynomial and
  hover references) or declared (:meth:`MotionLimits.from_limits`).
- :class:`KalmanErrorGains` (:func:`kalman_error_gains`): the l1 norms of the impulse
  responses of the constant-velocity Kalman filter's velocity error to position noise and to
  the true acceleration (L20a), which make its worst-case error computable from bounded noise
  and bounded acceleration.
- :class:`RateFilterGains` (:func:`rate_filter_gains`): the same for the low-pass of
  differenced mocap attitudes (``rate_source: mocap``, L20b).

"Weighted" norms weigh the kernel by e^{nu age}: they bound the filtered error of an input
whose bound decays like e^{-mu t} (mu <= nu), the transient envelopes of
:mod:`quadsafe_ros.bounds.loop_errors`. They are ``inf`` when the kernel does not decay faster
than e^{-nu age}.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.polynomial import Polynomial as _NpPoly
from numpy.typing import ArrayLike

from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.parameters import Limits, LoopParams
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory
from quadsafe_ros.trajectories.reference import Hover, Polynomial
from quadsafe_ros.values import Array, finite_number

__all__ = [
    "CommandAges",
    "command_ages",
    "MotionLimits",
    "KalmanErrorGains",
    "kalman_error_gains",
    "RateFilterGains",
    "rate_filter_gains",
]


# ---------------------------------------------------------------------------
# Ages of the applied command (L16)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class CommandAges:
    """How old the measurement behind the applied command can be (L16), in seconds.

    ``position``: the position loop (F_d) in both modes. ``attitude``: the attitude loop
    (the firmware's hold 1/firmware_rate onboard; the same as ``position`` offboard).
    """

    position: float
    attitude: float


def command_ages(loop: LoopParams) -> CommandAges:
    """A_pos = latency + max(1/control_rate, 1/pose_rate); A_att per mode (L16).

    ``latency`` bounds the time from a pose's measurement to the first command computed from
    it acting on the motors (LoopParams); that command is replaced within one command period,
    or within one pose period when poses are the slower stream (the controller computes on
    each pose). ``onboard``, the firmware recomputes thrust and torque every 1/firmware_rate
    from its own attitude estimate and gyro, so the attitude loop's age is that hold alone.
    """
    a_pos = loop.worst_age  # latency + max(1/control_rate, 1/pose_rate)
    a_att = 1.0 / loop.firmware_rate if loop.mode == "onboard" else a_pos
    return CommandAges(position=a_pos, attitude=a_att)


# ---------------------------------------------------------------------------
# Motion limits of the desired trajectory
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class MotionLimits:
    """Bounds on ||p_d^(k)(t)|| (Euclidean) along the trajectory: k = 2 (accel) .. 5 (crackle).

    ``accel`` bounds ||p_d''|| (m/s^2), ``jerk`` ||p_d'''||, ``snap`` ||p_d''''||, ``crackle``
    ||p_d'''''|| (needed offboard only, where the feed-forward J R^T R_d omega_d_dot of (2.23) is
    held). ``rigorous`` says whether they were proven (hull of Bezier control points, exact
    polynomial extrema, a hover) or only sampled; ``source`` says where they come from.
    ``speed`` bounds ||p_d'|| (m/s) where known (None: not declared); the lifted bound
    (``docs/loop_bounds.md`` section 11) needs it (the firmware extrapolates its estimate, not the
    held position setpoint).
    """

    accel: float
    jerk: float
    snap: float
    crackle: float = 0.0
    rigorous: bool = field(default=True, compare=False)
    source: str = field(default="declared", compare=False)
    speed: float | None = None

    def __post_init__(self) -> None:
        for name in ("accel", "jerk", "snap", "crackle"):
            object.__setattr__(self, name, finite_number(f"motion.{name}", getattr(self, name), nonneg=True))
        if self.speed is not None:
            object.__setattr__(self, "speed", finite_number("motion.speed", self.speed, nonneg=True))

    @classmethod
    def hover(cls) -> MotionLimits:
        """A hover: every derivative zero."""
        return cls(0.0, 0.0, 0.0, 0.0, source="hover", speed=0.0)

    @classmethod
    def from_limits(
        cls, limits: Limits | ArrayLike, gravity: float, *, jerk: float, snap: float, crackle: float = 0.0
    ) -> MotionLimits:
        """Declared limits: |p_d''| <= (a_1, a_2, a_3 - g) componentwise, and the given jerk, snap, crackle.

        (4.34) bounds |g e3 + p_d''| <= a_max, which leaves downward accelerations up to free fall
        unbounded; this reading takes the band symmetric about hover (g - (a_3 - g) <= g + p_d3''
        <= a_3), a constraint the trajectory must then also satisfy (as must the jerk, snap and
        crackle declared here).
        """
        a = limits.a_max_arr if isinstance(limits, Limits) else np.asarray(limits, dtype=float).reshape(-1)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise ParameterError("limits.a_max", f"must be 3 finite numbers, got {a.tolist()}")
        g = finite_number("vehicle.gravity", gravity, positive=True)
        if a[2] < g:
            raise ParameterError("limits.a_max", f"a_max[2] = {a[2]} < g = {g}: the trajectory could not hover")
        accel = math.sqrt(float(a[0]) ** 2 + float(a[1]) ** 2 + (float(a[2]) - g) ** 2)
        speed = float(np.linalg.norm(limits.v_max_arr)) if isinstance(limits, Limits) else None
        return cls(accel, jerk, snap, crackle, source="declared from limits.a_max", speed=speed)

    @classmethod
    def of_trajectory(cls, trajectory: DesiredTrajectory, *, samples: int = 20001) -> MotionLimits:
        """The limits of one trajectory.

        Rigorous for a :class:`PiecewiseBezier` (each derivative lies in the convex hull of its
        control points, and the norm is convex), a :class:`Polynomial` (each axis's extrema are at
        the roots of its next derivative or the ends) and a :class:`Hover`. Any other trajectory is
        sampled at ``samples`` times (``rigorous`` False: not a proof).
        """
        if isinstance(trajectory, Hover):
            return cls.hover()
        if isinstance(trajectory, PiecewiseBezier):
            vals = []
            for order in (1, 2, 3, 4, 5):
                if order > trajectory.degree:
                    vals.append(0.0)
                    continue
                cp = trajectory.derivative_control_points(order)
                vals.append(float(np.max(np.linalg.norm(cp, axis=-1))))
            return cls(
                vals[1], vals[2], vals[3], vals[4], source=f"Bezier hull ({trajectory.segment_count} segments)",
                speed=vals[0],
            )  # fmt: skip
        if isinstance(trajectory, Polynomial):
            T = trajectory.duration
            vals = []
            for order in (1, 2, 3, 4, 5):
                per_axis = [_poly_abs_max(axis.deriv(order), T) for axis in trajectory.axes]
                vals.append(math.sqrt(sum(v * v for v in per_axis)))
            return cls(vals[1], vals[2], vals[3], vals[4], source="polynomial extrema", speed=vals[0])
        t = np.linspace(0.0, trajectory.duration, samples)
        out = trajectory.flat_output(t)
        dt = t[1] - t[0] if samples > 1 else 1.0
        crackle = np.diff(out.s, axis=0) / dt if samples > 1 else np.zeros((1, 3))
        return cls(
            float(np.max(np.linalg.norm(out.a, axis=1))),
            float(np.max(np.linalg.norm(out.j, axis=1))),
            float(np.max(np.linalg.norm(out.s, axis=1))),
            float(np.max(np.linalg.norm(crackle, axis=1))),
            speed=float(np.max(np.linalg.norm(out.v, axis=1))),
            rigorous=False,
            source=f"sampled at {samples} times",
        )

    def to_dict(self) -> dict[str, float | bool | str | None]:
        return {
            "accel": self.accel,
            "jerk": self.jerk,
            "snap": self.snap,
            "crackle": self.crackle,
            "speed": self.speed,
            "rigorous": self.rigorous,
            "source": self.source,
        }


def _poly_abs_max(poly: _NpPoly, T: float) -> float:
    """max |poly(t)| over [0, T]: at an end or at a real root of poly' inside."""
    cand = [0.0, T]
    d = poly.deriv()
    if d.degree() >= 1 and np.any(d.coef != 0.0):
        for r in np.asarray(d.roots(), dtype=complex):
            re, im = float(r.real), float(r.imag)
            if abs(im) <= 1e-9 * max(1.0, abs(re)) and 0.0 < re < T:
                cand.append(re)
    return float(np.max(np.abs(poly(np.asarray(cand)))))


# ---------------------------------------------------------------------------
# The velocity estimator's worst-case error (L20a)
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class KalmanErrorGains:
    """l1 norms of the steady-state Kalman filter's velocity-error kernels (L20a), per axis.

    With position noise |n| <= eta per axis and true acceleration ||a|| <= A, the velocity error
    is ||v_hat - v|| <= sqrt(3) ``noise`` eta + ``accel`` A; ``gain`` is the steady-state Kalman gain
    (position, velocity). ``accel_abs`` holds, per past pose
    period j, the integral of |kernel| over that period: the weighted norm for an acceleration
    bound decaying like e^{-mu t} is sum_j accel_abs[j] e^{nu (j + 1) dt} (:meth:`accel_weighted`).
    """

    dt: float
    noise: float
    accel: float
    accel_abs: Array = field(repr=False)
    spectral_radius: float
    gain: tuple[float, float] = (0.0, 0.0)

    def accel_weighted(self, nu: float) -> float:
        """sum_j accel_abs[j] e^{nu (j+1) dt}; inf when the filter does not decay faster than e^{-nu t}."""
        return _accel_weighted(self, float(nu))


@lru_cache(maxsize=1024)
def _accel_weighted(gains: KalmanErrorGains, nu: float) -> float:
    if gains.spectral_radius * math.exp(nu * gains.dt) >= 1.0:
        return math.inf
    j = np.arange(1, gains.accel_abs.size + 1, dtype=float)
    with np.errstate(over="ignore"):
        out = float(np.dot(gains.accel_abs, np.exp(nu * gains.dt * j)))
    return out if math.isfinite(out) else math.inf


def _abs_linear_integral(alpha: Array, beta: Array, h: float) -> Array:
    """int_0^h |alpha s + beta| ds, elementwise (a root inside splits the integral)."""
    full = np.abs(alpha * h * h / 2.0 + beta * h)
    with np.errstate(divide="ignore", invalid="ignore"):
        s0 = np.where(alpha != 0.0, -beta / np.where(alpha != 0.0, alpha, 1.0), -1.0)
    inside = (s0 > 0.0) & (s0 < h)
    s0c = np.clip(s0, 0.0, h)
    split = np.abs(alpha * s0c**2 / 2.0 + beta * s0c) + np.abs(alpha * (h * h - s0c**2) / 2.0 + beta * (h - s0c))
    return np.asarray(np.where(inside, split, full), dtype=float)


@lru_cache(maxsize=128)
def kalman_error_gains(params: VelocityEstimatorParams, pose_rate: float) -> KalmanErrorGains:
    """The kernels of :class:`~quadsafe_ros.control.velocity_estimator.VelocityEstimator` at steady state (L20a).

    Per axis, x = (p, v), x_k = F x_{k-1} + w_k with w_k = int (t_k - s, 1) a(s) ds over the
    period, y_k = p(t_k) + n_k. The filter at its steady-state gain K (the Riccati recursion of
    the estimator's own model, iterated to convergence) has error
    e_k = Phi e_{k-1} + K n_k - (I - K H) w_k, Phi = (I - K H) F, so the velocity error is
    sum_j e2^T Phi^j [K n_{k-j} - (I - K H) w_{k-j}]: its worst case over |n| <= eta, |a| <= A
    is the l1 norms of these kernels times eta and A.
    """
    dt = 1.0 / finite_number("loop.pose_rate", pose_rate, positive=True)
    r = params.position_noise**2
    q = params.accel_noise**2
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    P = np.array([[r, 0.0], [0.0, 1.0]])
    K = np.zeros(2)
    for _ in range(100000):
        Pm = F @ P @ F.T + Q
        K_new = Pm[:, 0] / (Pm[0, 0] + r)
        P = Pm - np.outer(K_new, Pm[0, :])
        P = 0.5 * (P + P.T)
        if np.max(np.abs(K_new - K)) <= 1e-15 * max(1.0, float(np.max(np.abs(K_new)))):
            K = K_new
            break
        K = K_new
    IKH = np.eye(2) - np.outer(K, [1.0, 0.0])
    Phi = IKH @ F
    rho = float(np.max(np.abs(np.linalg.eigvals(Phi))))
    if not rho < 1.0:
        raise ParameterError("velocity_estimator", f"the steady-state filter is not stable (spectral radius {rho})")
    # Kernels up to where Phi^j has decayed below 1e-16 of its start.
    n_terms = int(min(200000, max(10, math.ceil(math.log(1e-16) / math.log(max(rho, 1e-300))) + 10)))
    noise_k = np.empty(n_terms)
    alpha = np.empty(n_terms)
    beta = np.empty(n_terms)
    M = np.eye(2)
    # w = int_0^dt (tau, 1) a ds with tau = t_k - s: the kernel of period j is -e2^T Phi^j (I-KH) (tau, 1).
    for j in range(n_terms):
        row = M[1]  # e2^T Phi^j
        noise_k[j] = row @ K
        c = -(row @ IKH)
        alpha[j], beta[j] = c[0], c[1]
        M = Phi @ M
    accel_abs = _abs_linear_integral(alpha, beta, dt)
    accel_abs.setflags(write=False)
    return KalmanErrorGains(
        dt=dt,
        noise=float(np.sum(np.abs(noise_k))),
        accel=float(np.sum(accel_abs)),
        accel_abs=accel_abs,
        spectral_radius=rho,
        gain=(float(K[0]), float(K[1])),
    )


# ---------------------------------------------------------------------------
# The mocap body-rate estimate's worst-case error (L20b)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class RateFilterGains:
    """The first-order low-pass w_k = w_{k-1} + a (raw_k - w_{k-1}) of differenced attitudes (L20b).

    ``a`` = 1 - exp(-dt/T_r); ``lag`` = dt (1 - a) / a multiplies a bound on ||omega_dot|| (the
    filter's delay on a changing rate).
    """

    dt: float
    a: float
    lag: float

    def weighted(self, nu: float) -> tuple[float, float]:
        """(sum_j a (1-a)^j e^{nu j dt}, dt sum_j j a (1-a)^j e^{nu j dt}); inf if they diverge."""
        x = (1.0 - self.a) * math.exp(nu * self.dt)
        if x >= 1.0:
            return math.inf, math.inf
        return self.a / (1.0 - x), self.dt * self.a * x / (1.0 - x) ** 2


def rate_filter_gains(params: VelocityEstimatorParams, pose_rate: float) -> RateFilterGains:
    """The gains of the estimator's body-rate low-pass at the pose rate (L20b)."""
    dt = 1.0 / finite_number("loop.pose_rate", pose_rate, positive=True)
    a = 1.0 - math.exp(-dt / params.rate_time_constant)
    return RateFilterGains(dt=dt, a=a, lag=dt * (1.0 - a) / a)
