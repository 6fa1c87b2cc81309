"""Plain-data parameters of the method (RotorPy-style), with the seed's values as defaults.

Each section mirrors a section of a scenario file (see ``scenario.py``):
``limits``, ``initial_set``, ``loop``, ``tuning``, ``planner`` and ``trajectory``.
Validation runs on construction and names the field. Values must lie in physically sensible
ranges for a quadrotor (the constants below): a value far outside them is a typo or an attack,
and it would make the planner allocate terabytes (10^6 control points), solve a problem whose
data overflows (T0 = 1e-300 s) or certify a plan that lasts 10^299 s.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.values import finite_number, integer, vec3

__all__ = [
    "ALPHA_T_MAX",
    "A_MAX_LIMIT",
    "FLIGHT_MODES",
    "JERK_MAX_LIMIT",
    "MAX_CONTROL_POINTS",
    "MAX_DURATION_S",
    "MAX_TREE_EXTEND",
    "MAX_TUBES",
    "MAX_VERTICES_LIMIT",
    "MIN_CONTROL_POINTS",
    "RATE_SOURCES",
    "SNAP_MAX_LIMIT",
    "T0_RANGE",
    "V_MAX_LIMIT",
    "InitialSetParams",
    "Limits",
    "LoopParams",
    "PlannerParams",
    "TrajectoryParams",
    "TuningParams",
    "from_section",
]

RATE_SOURCES = ("gyro", "mocap")
FLIGHT_MODES = ("onboard", "offboard")

V_MAX_LIMIT = 100.0
"""Largest v_max component (m/s): racing quadrotors reach about 40 m/s, a Crazyflie a few."""
A_MAX_LIMIT = 200.0
"""Largest a_max component (m/s^2, about 20 g; a_max bounds |g e3 + p_dd|, 4.34)."""
JERK_MAX_LIMIT = 1.0e4
"""Largest jerk_max component (m/s^3)."""
SNAP_MAX_LIMIT = 1.0e6
"""Largest snap_max component (m/s^4)."""
MAX_CONTROL_POINTS = 200
"""Most control points per Bezier segment (degree 199; memory grows with their square)."""
MIN_CONTROL_POINTS = 10
"""Fewest control points per segment: C^4 junctions plus fixed initial (p, v, a, j) need degree >= 9."""
T0_RANGE = (0.1, 3600.0)
"""Initial time horizon T0 of Algorithm 2 (s): from a tenth of a second to an hour."""
ALPHA_T_MAX = 10.0
"""Largest growth factor alpha_T of Algorithm 2 (T <- alpha_T T)."""
MAX_DURATION_S = 3600.0
"""Longest trajectory a plan may have (s): no quadrotor battery lasts an hour (a Crazyflie 2.1's ~7 min)."""
MAX_VERTICES_LIMIT = 1_000_000
"""Most RRT vertices (Algorithm 1's N_sample); the tree's arrays are preallocated."""


@dataclass(frozen=True)
class Limits:
    """v_max (m/s), a_max (m/s^2) and the optional jerk_max (m/s^3), snap_max (m/s^4), componentwise.

    v_max and a_max are the thesis's (5.1.1; a_max bounds |g e3 + p_dd|, 4.34), components in
    (0, V_MAX_LIMIT] and (0, A_MAX_LIMIT]. ``jerk_max`` and ``snap_max`` (beyond the thesis) bound
    the third and fourth derivatives of the desired trajectory componentwise, imposed like a_max on
    the Bezier control points of those derivatives (convex hull property); None (the default)
    imposes nothing, so plans without them are the thesis's. Components in (0, JERK_MAX_LIMIT] and
    (0, SNAP_MAX_LIMIT].
    """

    v_max: tuple[float, float, float] = (1.0, 1.0, 1.0)
    a_max: tuple[float, float, float] = (0.1, 0.1, 9.9)
    jerk_max: tuple[float, float, float] | None = None
    snap_max: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        checks = (
            ("v_max", V_MAX_LIMIT, "m/s"),
            ("a_max", A_MAX_LIMIT, "m/s^2"),
            ("jerk_max", JERK_MAX_LIMIT, "m/s^3"),
            ("snap_max", SNAP_MAX_LIMIT, "m/s^4"),
        )
        for name, top, unit in checks:
            raw = getattr(self, name)
            if raw is None and name in ("jerk_max", "snap_max"):
                continue
            v = vec3(f"limits.{name}", raw)
            if min(v) <= 0:
                raise ParameterError(f"limits.{name}", f"every component must be > 0 {unit}, got {list(v)}")
            if max(v) > top:
                raise ParameterError(
                    f"limits.{name}", f"every component must be <= {top:g} {unit} (a quadrotor's range), got {list(v)}"
                )
            object.__setattr__(self, name, v)

    @property
    def v_max_arr(self) -> NDArray[np.float64]:
        return np.asarray(self.v_max, dtype=float)

    @property
    def a_max_arr(self) -> NDArray[np.float64]:
        return np.asarray(self.a_max, dtype=float)

    @property
    def jerk_max_arr(self) -> NDArray[np.float64] | None:
        """jerk_max as an array, or None when unset."""
        return None if self.jerk_max is None else np.asarray(self.jerk_max, dtype=float)

    @property
    def snap_max_arr(self) -> NDArray[np.float64] | None:
        """snap_max as an array, or None when unset."""
        return None if self.snap_max is None else np.asarray(self.snap_max, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON without the unset optional limits (documents written before them read the same)."""
        out = to_dict(self)
        for name in ("jerk_max", "snap_max"):
            if out[name] is None:
                del out[name]
        return out


@dataclass(frozen=True)
class InitialSetParams:
    """Psi_bar in (0, 2), alpha_psi in (0, 1) and V1_bar > 0 of Theorem 4.3.1 / Corollary 3."""

    psi_bar: float = 0.005
    alpha_psi: float = 0.4
    V1_bar: float = 1e-4

    def __post_init__(self) -> None:
        pb = finite_number("initial_set.psi_bar", self.psi_bar)
        ap = finite_number("initial_set.alpha_psi", self.alpha_psi)
        v1 = finite_number("initial_set.V1_bar", self.V1_bar)
        if not 0.0 < pb < 2.0:
            raise ParameterError("initial_set.psi_bar", f"must be in (0, 2), got {pb}")
        if not 0.0 < ap < 1.0:
            raise ParameterError("initial_set.alpha_psi", f"must be in (0, 1), got {ap}")
        if v1 <= 0.0:
            raise ParameterError("initial_set.V1_bar", f"must be > 0, got {v1}")
        object.__setattr__(self, "psi_bar", pb)
        object.__setattr__(self, "alpha_psi", ap)
        object.__setattr__(self, "V1_bar", v1)


@dataclass(frozen=True)
class LoopParams:
    """The loop as it is flown: sampling, latency, measurement errors, rate source, who closes the attitude loop.

    The thesis's bounds (Theorem 4.3.1) are for the ideal loop: continuous time, exact
    state, exact control. A lab flies a sampled, delayed, noisy one, and this is its
    description (the defaults describe a Crazyflie lab: mocap at 100 Hz over a Crazyradio,
    the firmware's Lee controller onboard):

    - ``control_rate`` (Hz): the rate at which the command is computed and then held
      (zero-order hold) until the next one; in ``onboard`` mode the rate of the full-state
      setpoints the ground sends.
    - ``pose_rate`` (Hz): the motion-capture pose rate (at most ``control_rate`` is useful).
    - ``latency`` (s): the worst time from a pose's measurement to the command computed from
      it acting on the motors (mocap processing + network + waiting for the computing tick +
      controller + radio).
    - ``position_noise`` (m): a bound on the error of one mocap position sample, per axis.
    - ``attitude_noise`` (rad): a bound on the angle of the error of one mocap attitude.
    - ``rate_source``: where the body rates come from: ``gyro`` (the vehicle's IMU) or
      ``mocap`` (differenced poses, through the estimator's low-pass). Only ``offboard``
      has a choice: ``onboard`` the firmware's attitude loop reads its own gyro, so
      ``mode: onboard`` with ``rate_source: mocap`` describes a loop that cannot be flown
      and is refused (``loop.rate_source``), rather than certified as the gyro loop it
      would really be.
    - ``gyro_noise`` (rad/s): a bound on the gyro's error (noise and residual bias) per axis.
    - ``mode``: ``onboard`` (the firmware's Lee controller at ``firmware_rate`` from full-state
      setpoints) or ``offboard`` (thrust/torque or PWM computed on the ground at ``control_rate``).
    - ``firmware_rate`` (Hz): the firmware's attitude-loop rate (``onboard`` mode).

    Three time scales follow from these (properties), each read one way everywhere:

    - :attr:`hold` = 1 / control_rate: how long one command (onboard: one setpoint) is held
      before the next is computed, the zero-order hold of the actuation.
    - :attr:`feedback_period` = 1 / min(control_rate, pose_rate) = max(hold, 1 / pose_rate):
      how long a command computed from one pose acts before it is replaced by one computed
      from a newer pose: a command can only react to a new measurement, so the feedback is
      sampled at the slower of the two streams. It is the sampling period h of the delay
      margin's lifted loop (:mod:`quadsafe_ros.bounds.delay_margin`). It equals the hold
      when poses come at least as fast as commands (offboard requires pose_rate <= control_rate,
      so offboard it is the pose period).
    - :attr:`worst_age` = latency + feedback_period: the oldest the measurement behind the
      command acting on the motors can be (A_pos of the loop bounds, L16). A pose's command
      acts at most ``latency`` after the pose was measured and keeps acting until the command
      from the next pose used replaces it, at most ``latency`` after that pose, which is one
      feedback period later (schedules whose rates are whole multiples of one another, as the
      sampled-loop simulator flies them). Not latency + hold + pose period: the latency
      already includes the wait for the computing tick, so adding a hold as well would count
      it twice. (Onboard, the firmware's own attitude loop recomputes every 1 / firmware_rate
      from its gyro: that loop's age is its tick, not this.)
    """

    control_rate: float = 100.0
    pose_rate: float = 100.0
    latency: float = 0.020
    position_noise: float = 0.0005
    attitude_noise: float = 0.002
    rate_source: str = "gyro"
    gyro_noise: float = 0.01
    mode: str = "onboard"
    firmware_rate: float = 500.0

    def __post_init__(self) -> None:
        for name in ("control_rate", "pose_rate", "firmware_rate"):
            object.__setattr__(self, name, finite_number(f"loop.{name}", getattr(self, name), positive=True))
        for name in ("latency", "position_noise", "attitude_noise", "gyro_noise"):
            object.__setattr__(self, name, finite_number(f"loop.{name}", getattr(self, name), nonneg=True))
        if self.rate_source not in RATE_SOURCES:
            raise ParameterError(
                "loop.rate_source", f"must be one of {', '.join(RATE_SOURCES)}, got {self.rate_source!r}"
            )
        if self.mode not in FLIGHT_MODES:
            raise ParameterError("loop.mode", f"must be one of {', '.join(FLIGHT_MODES)}, got {self.mode!r}")
        if self.mode == "onboard" and self.rate_source != "gyro":
            raise ParameterError(
                "loop.rate_source",
                f"{self.rate_source!r} with mode 'onboard': the firmware's attitude loop reads its own gyro; "
                "declare rate_source: gyro (its error bound is gyro_noise), or fly mode: offboard for mocap rates",
            )
        if self.pose_rate > self.control_rate * (1.0 + 1e-9) and self.mode == "offboard":
            # a pose the controller never reads is not a measurement of this loop
            raise ParameterError(
                "loop.pose_rate", f"must be <= control_rate ({self.control_rate} Hz) offboard, got {self.pose_rate}"
            )
        if self.mode == "onboard" and self.firmware_rate < self.control_rate:
            raise ParameterError(
                "loop.firmware_rate", f"must be >= control_rate ({self.control_rate} Hz), got {self.firmware_rate}"
            )

    @property
    def hold(self) -> float:
        """The zero-order hold of one command, 1 / control_rate (s) (class docstring)."""
        return 1.0 / self.control_rate

    @property
    def feedback_period(self) -> float:
        """How long a command from one pose acts before one from a newer pose replaces it (s):
        1 / min(control_rate, pose_rate) (class docstring)."""
        return 1.0 / min(self.control_rate, self.pose_rate)

    @property
    def worst_age(self) -> float:
        """The oldest the measurement behind the command acting can be (s): latency + feedback_period (L16)."""
        return self.latency + self.feedback_period

    @classmethod
    def ideal(cls) -> LoopParams:
        """The thesis's loop as closely as parameters can say: exact, instantaneous, offboard at 10 kHz."""
        return cls(
            control_rate=1e4,
            pose_rate=1e4,
            latency=0.0,
            position_noise=0.0,
            attitude_noise=0.0,
            rate_source="gyro",
            gyro_noise=0.0,
            mode="offboard",
            firmware_rate=1e4,
        )


@dataclass(frozen=True)
class TuningParams:
    """Gain box [gain_lower, gain_upper] and weights (w1, w2, w3) of L_p, L_v, L_f in (4.63)."""

    gain_lower: float = 0.001
    gain_upper: float = 0.05
    weights: tuple[float, float, float] = (1.0, 0.0, 0.0)
    method: str = "multistart"
    seed: int = 0

    def __post_init__(self) -> None:
        lo = finite_number("tuning.gain_lower", self.gain_lower)
        hi = finite_number("tuning.gain_upper", self.gain_upper)
        if lo <= 0:
            raise ParameterError("tuning.gain_lower", f"must be > 0, got {lo}")
        if hi <= lo:
            raise ParameterError("tuning.gain_upper", f"must be > gain_lower ({lo}), got {hi}")
        w = vec3("tuning.weights", self.weights)
        if min(w) < 0 or sum(w) <= 0:
            raise ParameterError("tuning.weights", f"must be >= 0 and not all zero, got {list(w)}")
        if not isinstance(self.method, str):
            raise ParameterError("tuning.method", f"must be a string, got {self.method!r}")
        integer("tuning.seed", self.seed)
        object.__setattr__(self, "gain_lower", lo)
        object.__setattr__(self, "gain_upper", hi)
        object.__setattr__(self, "weights", w)


MAX_TUBES = 64
"""Most candidate tubes (independent RRTs) one plan may compare."""
MAX_TREE_EXTEND = 10.0
"""Largest ``planner.tree_extend`` (the tree keeps growing to (1 + tree_extend) times its size)."""


@dataclass(frozen=True)
class PlannerParams:
    """Modified RRT (Algorithm 1) and the choice among candidate tubes.

    Algorithm 1: alpha in [0, 1), N_sample max vertices, C_sample in (0, 1], seed. Beyond the thesis
    (:mod:`~quadsafe_ros.planning.tube_search`): ``tubes`` independent RRTs (seeds derived from
    ``seed``; 1 is the thesis's single tube) ranked by the exact minimum time of a curve through
    them; ``tree_extend`` >= 0 keeps each tree growing after it reaches the target, to
    (1 + tree_extend) times its size (at most max_vertices), for a shorter path; ``time_budget_s``
    (None: no budget) stops comparing tubes and refining the time once spent, returning the best
    plan found so far (the plan says so).
    """

    alpha: float = 0.9
    max_vertices: int = 400
    c_sample: float = 0.9
    seed: int = 0
    tubes: int = 4
    tree_extend: float = 1.0
    time_budget_s: float | None = None

    def __post_init__(self) -> None:
        a = finite_number("planner.alpha", self.alpha)
        if not 0.0 <= a < 1.0:
            raise ParameterError("planner.alpha", f"must be in [0, 1), got {a}")
        c = finite_number("planner.c_sample", self.c_sample)
        if not 0.0 < c <= 1.0:
            raise ParameterError("planner.c_sample", f"must be in (0, 1], got {c}")
        integer("planner.seed", self.seed)
        n = integer("planner.max_vertices", self.max_vertices, minimum=2)
        if n > MAX_VERTICES_LIMIT:
            raise ParameterError("planner.max_vertices", f"must be <= {MAX_VERTICES_LIMIT}, got {n}")
        k = integer("planner.tubes", self.tubes, minimum=1)
        if k > MAX_TUBES:
            raise ParameterError("planner.tubes", f"must be <= {MAX_TUBES}, got {k}")
        e = finite_number("planner.tree_extend", self.tree_extend, nonneg=True)
        if e > MAX_TREE_EXTEND:
            raise ParameterError("planner.tree_extend", f"must be <= {MAX_TREE_EXTEND:g}, got {e:g}")
        if self.time_budget_s is not None:
            tb = finite_number("planner.time_budget_s", self.time_budget_s, positive=True)
            if tb > MAX_DURATION_S:
                raise ParameterError("planner.time_budget_s", f"must be <= {MAX_DURATION_S:g} s, got {tb:g}")
            object.__setattr__(self, "time_budget_s", tb)
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "c_sample", c)
        object.__setattr__(self, "tree_extend", e)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON without an unset time budget (documents written before it read the same)."""
        out = to_dict(self)
        if out["time_budget_s"] is None:
            del out["time_budget_s"]
        return out


@dataclass(frozen=True)
class TrajectoryParams:
    """Piecewise Bezier synthesis (Algorithm 2): control points per segment, T0 (s), alpha_T > 1.

    control_points in [MIN_CONTROL_POINTS, MAX_CONTROL_POINTS], T0 in T0_RANGE, alpha_T in (1, ALPHA_T_MAX].
    """

    control_points: int = 15
    T0: float = 100.0
    alpha_T: float = 1.1

    def __post_init__(self) -> None:
        n = integer("trajectory.control_points", self.control_points)
        # C^4 junctions plus fixed initial (p, v, a, j) need degree >= 9 in general; 10 is a hard floor.
        if n < MIN_CONTROL_POINTS:
            raise ParameterError(
                "trajectory.control_points", f"must be >= {MIN_CONTROL_POINTS} for C^4 junctions, got {n}"
            )
        if n > MAX_CONTROL_POINTS:
            raise ParameterError("trajectory.control_points", f"must be <= {MAX_CONTROL_POINTS}, got {n}")
        t0 = finite_number("trajectory.T0", self.T0)
        if t0 <= 0:
            raise ParameterError("trajectory.T0", f"must be > 0, got {t0}")
        lo, hi = T0_RANGE
        if not lo <= t0 <= hi:
            raise ParameterError("trajectory.T0", f"must be in [{lo:g}, {hi:g}] s, got {t0:g}")
        at = finite_number("trajectory.alpha_T", self.alpha_T)
        if at <= 1.0:
            raise ParameterError("trajectory.alpha_T", f"must be > 1, got {at}")
        if at > ALPHA_T_MAX:
            raise ParameterError("trajectory.alpha_T", f"must be <= {ALPHA_T_MAX:g}, got {at:g}")
        object.__setattr__(self, "T0", t0)
        object.__setattr__(self, "alpha_T", at)


T = TypeVar("T")


def from_section(cls: type[T], data: Any, where: str) -> T:
    """Build a config dataclass from a mapping; unknown keys and wrong types name ``where.key``."""
    if data is None:
        return cls()
    if not isinstance(data, Mapping):
        raise ParameterError(where, f"must be a mapping, got {type(data).__name__}")
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    for key in data:
        if key not in names:
            raise ParameterError(f"{where}.{key}", f"unknown key (allowed: {', '.join(sorted(names))})")
    kwargs = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        section = exc.field.split(".", 1)
        field = f"{where}.{section[1]}" if len(section) == 2 else where
        raise ParameterError(field, exc.problem) from None


def to_dict(obj: Any) -> dict[str, Any]:
    """Plain-JSON dict of a config dataclass (tuples as lists)."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(obj).items()}
