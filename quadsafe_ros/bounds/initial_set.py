"""The certified initial set (4.62) of Corollary 3: test, sampler, arming gate, Figure 5.7.

Corollary 3 guarantees ||e_p(t)|| <= L_p(V1_bar, V2_bar) (and the L_v, L_f bounds)
for every initial state with

    Psi(0) <= alpha_psi Psi_bar                                  (4.62a = 4.35)
    e_w(0)^T J e_w(0) / 2 <= kR (1 - alpha_psi) Psi_bar          (4.62b = 4.36)
    V1(0) <= V1_bar                                              (4.62c)

This module provides

- :func:`initial_set_margins` / :func:`certified_initial`: the test, vectorised
  over any number of states (errors of shape (..., 3));
- :func:`sample_certified_initial_states`: the sampler of thesis 5.1.4
  (p(0) = p_d(0) + U(0.2 [-1,1]^3), v(0) = U(0.05 [-1,1]^3),
  R(0) = exp(hat(U(0.05 [-1,1]^3))), w(0) = U(0.05 [-1,1]^3), keeping the
  states that meet (4.62)), seeded by a numpy Generator;
- :class:`ArmingGate`: the thresholds the thesis's Webots runs armed on (5.2:
  V1(0) <= 1e-4, Psi(0) <= 2e-3, e_w energy <= 3e-5), as a parameterised gate,
  and the certified gate :meth:`ArmingGate.from_bounds` with the thresholds of (4.62);
- :func:`classify_position_errors`: the one-million-point picture of Figure 5.7
  (e_p(0) in 0.08 [-1,1]^3, the other errors zero).

The errors of a state are those the controller acts on (2.17)-(2.20): R_d and
omega_d depend on the state through F_d (2.23), so they are computed by
:func:`~quadsafe_ros.control.geometric_controller.geometric_controller`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.bounds.lyapunov import ErrorsLike, V1_from_arrays, ew_energy
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.geometric_controller import geometric_controller
from quadsafe_ros.control.tracking_errors import TrackingErrors
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory, FlatOutput
from quadsafe_ros.values import Array

__all__ = [
    "InitialSetMargins",
    "initial_set_margins",
    "certified_initial",
    "InitialSample",
    "nominal_initial_state",
    "initial_errors",
    "sample_certified_initial_states",
    "ArmingGate",
    "WEBOTS_GATE",
    "classify_position_errors",
]


@dataclass(frozen=True)
class InitialSetMargins:
    """Values and thresholds of the three conditions of (4.62), one entry per state.

    A margin is threshold - value: >= 0 means the condition holds. ``ok`` is
    True where all three hold and every value is finite (NaN is never certified).
    """

    psi: Array
    ew_energy: Array
    V1: Array
    psi_max: float
    ew_energy_max: float
    V1_max: float

    @property
    def psi_margin(self) -> Array:
        return self.psi_max - self.psi

    @property
    def ew_energy_margin(self) -> Array:
        return self.ew_energy_max - self.ew_energy

    @property
    def V1_margin(self) -> Array:
        return self.V1_max - self.V1

    @property
    def ok(self) -> NDArray[np.bool_]:
        finite = np.isfinite(self.psi) & np.isfinite(self.ew_energy) & np.isfinite(self.V1)
        inside = (self.psi <= self.psi_max) & (self.ew_energy <= self.ew_energy_max) & (self.V1_max >= self.V1)
        return np.asarray(finite & inside)


def _consistent(bounds: UniformBounds, gains: ControlGains | None, vehicle: VehicleParams | None) -> None:
    # The thresholds and V1 come from ``bounds``; a caller passing other gains or
    # another vehicle has mixed up two tunings, which must not pass silently.
    if gains is not None and gains != bounds.gains:
        raise ParameterError("gains", f"{gains} are not the gains the bounds were computed for ({bounds.gains})")
    if vehicle is not None and (vehicle.mass != bounds.vehicle.mass or not np.array_equal(vehicle.J, bounds.vehicle.J)):
        raise ParameterError("vehicle", "is not the vehicle the bounds were computed for (mass or inertia differ)")


def _margins(
    errors: ErrorsLike, bounds: UniformBounds, psi_max: float, ew_max: float, v1_max: float
) -> InitialSetMargins:
    v1 = V1_from_arrays(errors.e_p, errors.e_v, bounds.gains.kp, bounds.vehicle.mass, bounds.c1)
    energy = ew_energy(errors.e_w, bounds.vehicle.J)
    psi = np.broadcast_to(np.asarray(errors.Psi, dtype=float), v1.shape)
    return InitialSetMargins(
        psi=np.asarray(psi), ew_energy=energy, V1=v1, psi_max=psi_max, ew_energy_max=ew_max, V1_max=v1_max
    )


def initial_set_margins(
    errors: ErrorsLike,
    bounds: UniformBounds,
    gains: ControlGains | None = None,
    vehicle: VehicleParams | None = None,
) -> InitialSetMargins:
    """The three conditions of (4.62) for every state in ``errors`` (vectorised).

    ``gains`` and ``vehicle`` are optional: when given they must be the ones
    ``bounds`` was computed for.
    """
    _consistent(bounds, gains, vehicle)
    c = bounds.initial_set
    return _margins(
        errors, bounds, c.alpha_psi * c.psi_bar, bounds.gains.kR * (1.0 - c.alpha_psi) * c.psi_bar, c.V1_bar
    )


def certified_initial(
    errors: ErrorsLike,
    bounds: UniformBounds,
    gains: ControlGains | None = None,
    vehicle: VehicleParams | None = None,
) -> NDArray[np.bool_]:
    """True where the state meets (4.62), i.e. Corollary 3's bounds apply from it."""
    return initial_set_margins(errors, bounds, gains, vehicle).ok


# ---------------------------------------------------------------------------
# Sampling (thesis 5.1.4)
# ---------------------------------------------------------------------------


def nominal_initial_state(
    desired0: FlatOutput, bounds: UniformBounds, attitude: str = "minimal"
) -> tuple[QuadState, Array, Array]:
    """The state on the trajectory at t = 0 (all errors zero) and its R_d(0), omega_d(0).

    At zero error F_d = m (g e3 + a_d) does not depend on the attitude, so R_d(0)
    is computed once; omega_d(0) then follows with R = R_d(0).
    """
    p = desired0.p[:1]
    v = desired0.v[:1]
    probe = QuadState(p.copy(), v.copy(), np.eye(3)[None].copy(), np.zeros((1, 3)))
    out = geometric_controller(probe, desired0, bounds.gains, bounds.vehicle, attitude)
    R_d = out.R_d[0]
    on = QuadState(p.copy(), v.copy(), R_d[None].copy(), np.zeros((1, 3)))
    w_d = geometric_controller(on, desired0, bounds.gains, bounds.vehicle, attitude).omega_d[0]
    return QuadState(p.copy(), v.copy(), R_d[None].copy(), w_d[None].copy()), R_d, w_d


def initial_errors(
    states: QuadState, trajectory: DesiredTrajectory, bounds: UniformBounds, attitude: str = "minimal", t0: float = 0.0
) -> TrackingErrors:
    """The errors (2.17)-(2.20) and Psi (2.39) of ``states`` against the trajectory at ``t0``."""
    desired0 = trajectory.flat_output(np.array([t0]))
    return geometric_controller(states, desired0, bounds.gains, bounds.vehicle, attitude).errors


@dataclass(frozen=True)
class InitialSample:
    """Certified initial states and what the sampling took."""

    states: QuadState
    errors: TrackingErrors
    margins: InitialSetMargins
    draws: int  # candidates drawn
    accepted: int  # candidates meeting (4.62) (>= len(states); the first n are kept)

    @property
    def acceptance_rate(self) -> float:
        return self.accepted / self.draws if self.draws else 0.0


def _uniform(rng: np.random.Generator, half: float, n: int) -> Array:
    return rng.uniform(-half, half, (n, 3))


def sample_certified_initial_states(
    trajectory: DesiredTrajectory,
    bounds: UniformBounds,
    n: int,
    rng: np.random.Generator,
    *,
    p_halfwidth: float = 0.2,
    v_halfwidth: float = 0.05,
    R_halfwidth: float = 0.05,
    w_halfwidth: float = 0.05,
    batch: int = 8192,
    max_draws: int | None = None,
    attitude: str = "minimal",
) -> InitialSample:
    """Draw initial states as thesis 5.1.4 and keep the first ``n`` that meet (4.62).

    Each candidate is p(0) = p_d(0) + U(p_halfwidth [-1,1]^3), v(0) = v_d(0) + U(v_halfwidth ...),
    R(0) = R_d0 exp(hat(U(R_halfwidth ...))) and w(0) = omega_d0 + U(w_halfwidth ...), where
    R_d0, omega_d0 are the desired attitude and rate on the trajectory at t = 0
    (for a start at rest with zero yaw, v_d = 0, R_d0 = I, omega_d0 = 0: the
    thesis's formulas exactly). Candidates are drawn in batches of ``batch``
    from ``rng`` and tested at once. Raises :class:`QuadsafeError` if fewer than
    ``n`` are accepted within ``max_draws`` draws (default max(10^6, 2000 n)).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError("runs", f"must be an integer >= 1, got {n!r}")
    for name, val in (
        ("p_halfwidth", p_halfwidth),
        ("v_halfwidth", v_halfwidth),
        ("R_halfwidth", R_halfwidth),
        ("w_halfwidth", w_halfwidth),
    ):
        if not (math.isfinite(val) and val >= 0.0):
            raise ParameterError(name, f"must be finite and >= 0, got {val}")
    limit = max(10**6, 2000 * int(n)) if max_draws is None else int(max_draws)
    desired0 = trajectory.flat_output(np.array([0.0]))
    nominal, R_d0, w_d0 = nominal_initial_state(desired0, bounds, attitude)
    kept: list[tuple[QuadState, TrackingErrors]] = []
    got = 0
    draws = 0
    accepted = 0
    while got < n and draws < limit:
        m = min(batch, limit - draws)
        p = nominal.p + _uniform(rng, p_halfwidth, m)
        v = nominal.v + _uniform(rng, v_halfwidth, m)
        R = R_d0[None] @ exp_so3(_uniform(rng, R_halfwidth, m))
        w = w_d0[None] + _uniform(rng, w_halfwidth, m)
        states = QuadState(p, v, R, w)
        errs = geometric_controller(states, desired0, bounds.gains, bounds.vehicle, attitude).errors
        ok = certified_initial(errs, bounds)
        draws += m
        idx = np.flatnonzero(ok)
        accepted += idx.size
        if idx.size:
            kept.append((states[idx], errs[idx]))
            got += idx.size
    if got < n:
        raise QuadsafeError(
            f"initial states: only {got} of {draws} sampled states meet (4.62), {n} needed; "
            "the certified set is very small for these gains (raise V1_bar or Psi_bar, or shrink the sampling box)"
        )
    states = QuadState(
        np.concatenate([s.p for s, _ in kept])[:n],
        np.concatenate([s.v for s, _ in kept])[:n],
        np.concatenate([s.R for s, _ in kept])[:n],
        np.concatenate([s.w for s, _ in kept])[:n],
    )
    errs = TrackingErrors(
        *(np.concatenate([getattr(e, k) for _, e in kept])[:n] for k in ("e_p", "e_v", "e_R", "e_w", "Psi"))
    )
    return InitialSample(
        states=states, errors=errs, margins=initial_set_margins(errs, bounds), draws=draws, accepted=accepted
    )


# ---------------------------------------------------------------------------
# Arming gate (thesis 5.2)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmingGate:
    """Arm tracking only while V1 <= V1_max, Psi <= psi_max and e_w^T J e_w / 2 <= ew_energy_max.

    The defaults are the thresholds of the thesis's Webots runs (5.2). Those are
    not (4.62) for every gain choice (the seed's energy threshold 3e-5 exceeds
    kR (1 - alpha_psi) Psi_bar = 1.5e-5 at kR = 0.005): use
    :meth:`from_bounds` for a gate that implies Corollary 3, and
    :meth:`implies_certified` to check a given gate.
    """

    V1_max: float = 1e-4
    psi_max: float = 2e-3
    ew_energy_max: float = 3e-5

    def __post_init__(self) -> None:
        for name in ("V1_max", "psi_max", "ew_energy_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0.0:
                raise ParameterError(f"gate.{name}", f"must be a finite number > 0, got {v!r}")

    @classmethod
    def from_bounds(cls, bounds: UniformBounds) -> ArmingGate:
        """The gate whose thresholds are exactly those of (4.62) for ``bounds``."""
        c = bounds.initial_set
        return cls(
            V1_max=c.V1_bar,
            psi_max=c.alpha_psi * c.psi_bar,
            ew_energy_max=bounds.gains.kR * (1 - c.alpha_psi) * c.psi_bar,
        )

    def margins(self, errors: ErrorsLike, bounds: UniformBounds) -> InitialSetMargins:
        return _margins(errors, bounds, self.psi_max, self.ew_energy_max, self.V1_max)

    def check(self, errors: ErrorsLike, bounds: UniformBounds) -> NDArray[np.bool_]:
        """True where the gate holds (vectorised; NaN never passes)."""
        return self.margins(errors, bounds).ok

    def holds(self, errors: ErrorsLike, bounds: UniformBounds, *, valid: bool, t: float, start_time: float) -> bool:
        """The controller's arming test while ARMED (thesis 5.2 and (4.62)) at the state stamped ``t``.

        True when the state estimate is ``valid`` (the velocity estimator has converged), the
        trajectory's ``start_time`` has come, and both this gate and the certified initial set
        (4.62) hold at the first sample of ``errors``.
        """
        return bool(
            valid and t >= start_time and self.check(errors, bounds)[0] and certified_initial(errors, bounds)[0]
        )

    def implies_certified(self, bounds: UniformBounds) -> bool:
        """True when every state passing this gate also meets (4.62) for ``bounds``."""
        cert = ArmingGate.from_bounds(bounds)
        return self.V1_max <= cert.V1_max and self.psi_max <= cert.psi_max and self.ew_energy_max <= cert.ew_energy_max


WEBOTS_GATE = ArmingGate()
"""The thesis's Webots thresholds (5.2)."""


# ---------------------------------------------------------------------------
# Figure 5.7
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _PositionOnly:
    """Errors with only e_p nonzero (Figure 5.7): the others broadcast zeros (no memory)."""

    e_p: Array

    @property
    def e_v(self) -> Array:
        return np.broadcast_to(0.0, self.e_p.shape)

    @property
    def e_R(self) -> Array:
        return np.broadcast_to(0.0, self.e_p.shape)

    @property
    def e_w(self) -> Array:
        return np.broadcast_to(0.0, self.e_p.shape)

    @property
    def Psi(self) -> Array:
        return np.broadcast_to(0.0, self.e_p.shape[:-1])


def classify_position_errors(
    bounds: UniformBounds, rng: np.random.Generator, n: int = 1_000_000, half_width: float = 0.08
) -> tuple[Array, NDArray[np.bool_]]:
    """Figure 5.7: sample e_p(0) in half_width [-1,1]^3 (e_v, e_R, e_w zero) and classify by (4.62).

    Returns the samples (n, 3) and the mask of those in the certified set. With
    the other errors zero, (4.62) reduces to kp |e_p|^2 / 2 <= V1_bar, a ball of
    radius sqrt(2 V1_bar / kp), which the tests use as the exact answer.
    """
    if n < 1 or not (math.isfinite(half_width) and half_width > 0):
        raise ParameterError("classify_position_errors", f"need n >= 1 and half_width > 0, got {n}, {half_width}")
    e_p = rng.uniform(-half_width, half_width, (int(n), 3))
    return e_p, certified_initial(_PositionOnly(e_p), bounds)
