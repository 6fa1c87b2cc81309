"""Uniform tracking-error bounds of Theorem 4.3.1 and Corollaries 1-3 (thesis 4.3).

Given the vehicle (m, J), the gains (kp, kv, kR, kw), gamma1, gamma2 (which fix
c1 and c2, thesis 4.4.1), a_max (4.34) and the certificate parameters
(Psi_bar, alpha_psi, V1_bar), this module computes

- c1, c2 (4.41)-(4.42) through gamma1, gamma2 (thesis 4.4.1),
- the 6x6 matrices M'_1, W'_1, M'_21, M'_22, W'_2 of (4.37)-(4.40),
- beta, alpha_0, alpha_1, alpha_2 (4.52)-(4.55),
- the time-varying bound L(x, y, t) (4.49)-(4.51) and its maximiser t_m (4.57),
- V2_bar (4.61), L_u = L(V1_bar, V2_bar, t_m) (4.56) and L_p, L_v, L_f (4.58)-(4.60).

The formulas the text garbles follow ``shared/reference/seed-facts.md``:
beta = lambda_min(M'_22^-1/2 W'_2 M'_22^-1/2) / 2, alpha_0 = min(lambda_min(M'_1^-1/2
W'_1 M'_1^-1/2), 2 beta), V2_bar uses lambda_min(J), and the first case of (4.57)
has its prefactor's sign flipped (t_m = ln(X/Y) / (beta - alpha_0/2)).

Two implementations of the same mathematics live here on purpose:

- :func:`uniform_bounds` builds the matrices explicitly and uses ``numpy.linalg``
  (any symmetric J). It is the readable reference and what every other module uses.
- :func:`closed_form_bounds` evaluates the same numbers for many gain vectors at
  once. Every block is I3 (x) 2x2, or decouples along the eigenvectors of J into three
  2x2 blocks, so eigenvalues and spectral norms are 2x2 closed forms. The
  autotuner (4.63) calls it tens of thousands of times; the tests check that
  both agree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import CertificateParams, Limits
from quadsafe_ros.values import Array

__all__ = [
    "UniformBounds",
    "uniform_bounds",
    "c1_c2",
    "v2_bar",
    "bound_L",
    "bound_t_m",
    "BoundProblem",
    "ClosedFormBounds",
    "closed_form_bounds",
    "Theorem421Bound",
    "theorem_421_bound",
]

# Relative gap under which alpha_0 / 2 and beta count as equal in (4.57) / (4.51).
# The formulas below are written so that both cases are continuous in that gap
# (log1p / expm1), so the switch only avoids a 0/0, it does not move the result.
_EQUAL_RATE_RTOL = 1e-12


# ---------------------------------------------------------------------------
# Input validation
# ---------------------------------------------------------------------------


def _check_gamma(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(name, f"must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or not 0.0 < v < 1.0:
        raise ParameterError(name, f"must be in (0, 1), got {v}")
    return v


def _a_max_vector(a_max: ArrayLike | Limits) -> Array:
    a = a_max.a_max_arr if isinstance(a_max, Limits) else np.asarray(a_max, dtype=float)
    if a.shape != (3,):
        raise ParameterError("limits.a_max", f"must be 3 components, got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a <= 0.0):
        raise ParameterError("limits.a_max", f"every component must be finite and > 0, got {a.tolist()}")
    return a


def _check_cert(cert: CertificateParams) -> None:
    # CertificateParams validates itself, but it is a plain dataclass that a
    # caller may have built with object.__setattr__ or from a stale file.
    if not 0.0 < cert.psi_bar < 2.0:
        raise ParameterError("certificate.psi_bar", f"must be in (0, 2), got {cert.psi_bar}")
    if not 0.0 < cert.alpha_psi < 1.0:
        raise ParameterError("certificate.alpha_psi", f"must be in (0, 1), got {cert.alpha_psi}")
    if not (math.isfinite(cert.V1_bar) and cert.V1_bar > 0.0):
        raise ParameterError("certificate.V1_bar", f"must be finite and > 0, got {cert.V1_bar}")


# ---------------------------------------------------------------------------
# Scalar pieces shared by both implementations
# ---------------------------------------------------------------------------


def c1_c2(mass: float, lambda_min_J: float, gains: ControlGains, gamma1: float, gamma2: float) -> tuple[float, float]:
    """c1, c2 from gamma1, gamma2 (thesis 4.4.1); they satisfy (4.41) and (4.42) strictly."""
    kp, kv, kR, kw = gains.kp, gains.kv, gains.kR, gains.kw
    c1 = gamma1 * min(math.sqrt(kp * mass), 4.0 * mass * kp * kv / (kv**2 + 4.0 * mass * kp))
    c2 = gamma2 * min(math.sqrt(kR * lambda_min_J), 4.0 * lambda_min_J * kR * kw / (kw**2 + 4.0 * lambda_min_J * kR))
    return c1, c2


def v2_bar(kR: float, c2: float, lambda_min_J: float, cert: CertificateParams) -> float:
    """V2_bar of (4.61) with lambda_min(J) (seed-facts: the sound bound).

    From (4.62): ||e_R||^2 <= 2 Psi <= 2 alpha_psi Psi_bar and
    ||e_w||^2 <= 2 kR (1 - alpha_psi) Psi_bar / lambda_min(J), so
    V2(0) = e_w^T J e_w / 2 + kR Psi + c2 e_R.e_w <= V2_bar.
    """
    ap = cert.alpha_psi
    return (kR + 2.0 * c2 * math.sqrt(kR * ap * (1.0 - ap) / lambda_min_J)) * cert.psi_bar


def _rate_gap(alpha_0: float | Array, beta: float | Array) -> Array:
    """d = alpha_0/2 - beta (<= 0 since alpha_0 <= 2 beta), snapped to 0 when negligible."""
    d = np.asarray(alpha_0, dtype=float) / 2.0 - np.asarray(beta, dtype=float)
    return np.where(np.abs(d) <= _EQUAL_RATE_RTOL * np.abs(beta), 0.0, d)


def _integral(d: Array, t: Array) -> Array:
    """int_0^t e^{d s} ds of (4.51): expm1(d t)/d, and t when d = 0 (the second case)."""
    safe = np.where(d == 0.0, 1.0, d)
    return np.where(d == 0.0, t, np.expm1(d * t) / safe)


def bound_t_m(x: ArrayLike, y: ArrayLike, alpha_0: float | Array, alpha_2: float | Array, beta: float | Array) -> Array:
    """t_m(x, y) of (4.57): where dL/dt = 0 (vectorised over x, y).

    With D = 2 beta - alpha_0 >= 0, X = alpha_2 sqrt(y) beta / D and
    Y = alpha_0/2 sqrt(x+y) + alpha_0 alpha_2 sqrt(y) / (2 D):

    - alpha_0/2 != beta, y > 0: t_m = max(0, ln(X/Y) / (beta - alpha_0/2))
      (seed-facts: the printed prefactor 1/(alpha_0/2 - beta) has its sign flipped).
      Since Y - X = (alpha_0 sqrt(x+y) - alpha_2 sqrt(y)) / 2 exactly, ln(X/Y) =
      -log1p(u D) with u = (alpha_0 sqrt(x+y) - alpha_2 sqrt(y)) / (2 alpha_2 sqrt(y) beta),
      which stays accurate as D -> 0 and tends to the second case.
    - alpha_0/2 = beta, y > 0: t_m = max(0, 2 (alpha_2 sqrt(y) - alpha_0 sqrt(x+y)) / (alpha_0 alpha_2 sqrt(y))).
    - otherwise (y = 0): t_m = 0, L is decreasing.
    """
    xa, ya = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    a0 = np.asarray(alpha_0, dtype=float)
    a2 = np.asarray(alpha_2, dtype=float)
    b = np.asarray(beta, dtype=float)
    sy = np.sqrt(np.maximum(ya, 0.0))
    sxy = np.sqrt(np.maximum(xa + ya, 0.0))
    d = _rate_gap(a0, b)  # alpha_0/2 - beta = -D/2
    D = -2.0 * d
    positive_y = ya > 0.0
    denom = np.where(positive_y, a2 * sy, 1.0)
    # Case 2 (D = 0) and the numerator of case 1.
    case2 = 2.0 * (a2 * sy - a0 * sxy) / (a0 * denom)
    u = (a0 * sxy - a2 * sy) / (2.0 * denom * b)
    safe_D = np.where(D == 0.0, 1.0, D)
    # 1 + u D = alpha_0 (alpha_2 sqrt(y) + sqrt(x+y) D) / (2 alpha_2 sqrt(y) beta) > 0 exactly;
    # log1p is accurate while u D is not close to -1, the product form (no cancellation) beyond.
    uD = u * safe_D
    with np.errstate(divide="ignore", invalid="ignore"):
        log_ratio = np.where(
            uD > -0.5,
            np.log1p(np.maximum(uD, -0.5)),
            np.log(a0) + np.log(denom + sxy * safe_D) - np.log(2.0 * denom * b),
        )
    case1 = -2.0 * log_ratio / safe_D
    t = np.where(D == 0.0, case2, case1)
    return np.asarray(np.where(positive_y, np.maximum(t, 0.0), 0.0), dtype=float)


def bound_L(
    x: ArrayLike,
    y: ArrayLike,
    t: ArrayLike,
    alpha_0: float | Array,
    alpha_1: float | Array,
    alpha_2: float | Array,
    beta: float | Array,
) -> Array:
    """L(x, y, t) = L1 + L2 of (4.49)-(4.51), vectorised (x, y, t broadcast).

    L1 = e^{alpha_1 sqrt(y) / (2 beta)} sqrt(x + y) e^{-alpha_0 t / 2}
    L2 = e^{alpha_1 sqrt(y) / (2 beta)} alpha_2 sqrt(y) / 2 e^{-alpha_0 t / 2} int_0^t e^{(alpha_0/2 - beta) s} ds
    """
    # Overflow gives +inf, which every caller treats as "no bound" (never as a pass).
    with np.errstate(over="ignore"):
        return np.exp(_log_L(x, y, t, alpha_0, alpha_1, alpha_2, beta))


def _log_L(
    x: ArrayLike,
    y: ArrayLike,
    t: ArrayLike,
    alpha_0: float | Array,
    alpha_1: float | Array,
    alpha_2: float | Array,
    beta: float | Array,
) -> Array:
    """log L(x, y, t): the prefactor e^{alpha_1 sqrt(y) / (2 beta)} overflows for poor gains, its log does not."""
    xa = np.asarray(x, dtype=float)
    ya = np.asarray(y, dtype=float)
    ta = np.asarray(t, dtype=float)
    a0 = np.asarray(alpha_0, dtype=float)
    a1 = np.asarray(alpha_1, dtype=float)
    a2 = np.asarray(alpha_2, dtype=float)
    b = np.asarray(beta, dtype=float)
    sy = np.sqrt(np.maximum(ya, 0.0))
    d = _rate_gap(a0, b)
    inner = np.sqrt(np.maximum(xa + ya, 0.0)) + 0.5 * a2 * sy * _integral(d, ta)
    with np.errstate(divide="ignore"):
        return np.asarray(a1 * sy / (2.0 * b) - 0.5 * a0 * ta + np.log(inner), dtype=float)


# ---------------------------------------------------------------------------
# The reference implementation: explicit 6x6 matrices and numpy.linalg
# ---------------------------------------------------------------------------


def _inv_sqrt_spd(name: str, a: Array) -> Array:
    """A^{-1/2} of a symmetric positive definite matrix; refuses one that is not."""
    w, v = np.linalg.eigh(a)
    scale = max(float(np.max(np.abs(w))), 1e-300)
    if not np.all(np.isfinite(w)) or float(w.min()) <= 1e-13 * scale:
        raise ParameterError(name, f"is not positive definite (eigenvalues {np.array2string(w, precision=3)})")
    return np.asarray((v / np.sqrt(w)) @ v.T, dtype=float)


def _check_pd(name: str, a: Array) -> None:
    w = np.linalg.eigvalsh(0.5 * (a + a.T))
    scale = max(float(np.max(np.abs(w))), 1e-300)
    if not np.all(np.isfinite(w)) or float(w.min()) <= 1e-13 * scale:
        raise ParameterError(name, f"is not positive definite (eigenvalues {np.array2string(w, precision=3)})")


def _frozen(a: Array) -> Array:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class UniformBounds:
    """The certified bounds of Theorem 4.3.1 / Corollaries 1-3 for one gain choice.

    Scalars are Python floats; matrices are read-only 6x6 arrays. ``norm_p``,
    ``norm_v``, ``norm_f`` are the spectral norms of [I 0] M'_1^-1/2, [0 I] M'_1^-1/2
    and [kp I kv I] M'_1^-1/2 that turn L_u into L_p, L_v, L_f (4.58)-(4.60).
    """

    vehicle: VehicleParams
    gains: ControlGains
    gamma1: float
    gamma2: float
    a_max: tuple[float, float, float]
    cert: CertificateParams
    c1: float
    c2: float
    M1p: Array = field(repr=False)
    W1p: Array = field(repr=False)
    M21p: Array = field(repr=False)
    M22p: Array = field(repr=False)
    W2p: Array = field(repr=False)
    beta: float
    alpha_0: float
    alpha_1: float
    alpha_2: float
    V1_bar: float
    V2_bar: float
    t_m: float
    L_u: float
    L_p: float
    L_v: float
    L_f: float
    norm_p: float
    norm_v: float
    norm_f: float

    # -- the time-varying bound of Theorem 4.3.1 -------------------------------------
    def L(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """L(x, y, t) of (4.49)-(4.51): sqrt(V(t)) <= L(V1(0), V2(0), t) (4.48). Broadcasts."""
        return bound_L(x, y, t, self.alpha_0, self.alpha_1, self.alpha_2, self.beta)

    def t_m_of(self, x: ArrayLike, y: ArrayLike) -> Array:
        """t_m(x, y) of (4.57), the time at which L(x, y, .) peaks."""
        return bound_t_m(x, y, self.alpha_0, self.alpha_2, self.beta)

    def L_u_of(self, x: ArrayLike, y: ArrayLike) -> Array:
        """L_u(x, y) = max_t L(x, y, t) = L(x, y, t_m(x, y)) (4.56)."""
        return self.L(x, y, self.t_m_of(x, y))

    def V2_decay(self, y: ArrayLike, t: ArrayLike) -> Array:
        """V2(0) e^{-2 beta t}, the bound (4.47) on V2(t)."""
        return np.asarray(y, dtype=float) * np.exp(-2.0 * self.beta * np.asarray(t, dtype=float))

    def to_dict(self) -> dict[str, Any]:
        """The scalar figures (no matrices), JSON-ready."""
        return {
            "c1": self.c1,
            "c2": self.c2,
            "beta": self.beta,
            "alpha_0": self.alpha_0,
            "alpha_1": self.alpha_1,
            "alpha_2": self.alpha_2,
            "V1_bar": self.V1_bar,
            "V2_bar": self.V2_bar,
            "t_m": self.t_m,
            "L_u": self.L_u,
            "L_p": self.L_p,
            "L_v": self.L_v,
            "L_f": self.L_f,
        }


def uniform_bounds(
    vehicle: VehicleParams,
    gains: ControlGains,
    gamma1: float,
    gamma2: float,
    a_max: ArrayLike | Limits,
    cert: CertificateParams,
) -> UniformBounds:
    """Compute every quantity of Theorem 4.3.1 and Corollaries 1-3 (see the module docstring).

    Raises :class:`ParameterError` naming the cause for a gain <= 0, gamma outside
    (0, 1), Psi_bar outside (0, 2), alpha_psi outside (0, 1), a matrix of
    (4.37)-(4.40) that is not positive definite, or a non-finite result.
    """
    if not isinstance(gains, ControlGains):
        raise ParameterError("gains", f"must be ControlGains, got {type(gains).__name__}")
    for name in ("kp", "kv", "kR", "kw"):  # ControlGains validates, but be explicit about the contract
        if not getattr(gains, name) > 0.0:
            raise ParameterError(f"gains.{name}", f"must be > 0, got {getattr(gains, name)}")
    g1 = _check_gamma("gamma1", gamma1)
    g2 = _check_gamma("gamma2", gamma2)
    _check_cert(cert)
    a = _a_max_vector(a_max)

    m = vehicle.mass
    J = vehicle.J
    J_inv = np.linalg.inv(J)
    lam_min = vehicle.lambda_min_J
    kp, kv, kR, kw = gains.kp, gains.kv, gains.kR, gains.kw
    psi_bar = cert.psi_bar
    c1, c2 = c1_c2(m, lam_min, gains, g1, g2)
    if not (c1 > 0.0 and c2 > 0.0):
        raise ParameterError("c1, c2", f"must be > 0 (got c1={c1}, c2={c2}): gains too small for floating point")

    I3 = np.eye(3)
    Z3 = np.zeros((3, 3))
    # (4.37)-(4.40)
    M1p = 0.5 * np.block([[kp * I3, c1 * I3], [c1 * I3, m * I3]])
    W1p = np.block([[c1 * kp / m * I3, c1 * kv / (2 * m) * I3], [c1 * kv / (2 * m) * I3, (kv - c1) * I3]])
    M21p = 0.5 * np.block([[kR * I3, c2 * I3], [c2 * I3, J]])
    M22p = 0.5 * np.block([[2 * kR / (2 - psi_bar) * I3, c2 * I3], [c2 * I3, J]])
    W2p = np.block([[c2 * kR * J_inv, c2 * kw / 2 * J_inv], [c2 * kw / 2 * J_inv, (kw - c2) * I3]])
    # Theorem 4.3.1 asserts these are positive definite under (4.41)-(4.42); check it
    # numerically so that a gain choice on the edge of floating point is refused.
    M1_is = _inv_sqrt_spd("M'_1 (4.37)", M1p)
    _check_pd("W'_1 (4.38)", W1p)
    M21_is = _inv_sqrt_spd("M'_2,1 (4.39)", M21p)
    M22_is = _inv_sqrt_spd("M'_2,2 (4.39)", M22p)
    _check_pd("W'_2 (4.40)", W2p)

    def spec(a_: Array) -> float:
        return float(np.linalg.norm(a_, 2))

    beta = 0.5 * float(np.linalg.eigvalsh(M22_is @ W2p @ M22_is).min())  # (4.52), seed-facts
    alpha_0 = min(float(np.linalg.eigvalsh(M1_is @ W1p @ M1_is).min()), 2.0 * beta)  # (4.53)
    s = math.sqrt(2.0 / (2.0 - psi_bar))
    n_c = spec(np.hstack([c1 / m * I3, I3]) @ M1_is)
    n_f = spec(np.hstack([kp * I3, kv * I3]) @ M1_is)
    n_R = spec(np.hstack([I3, Z3]) @ M21_is)
    alpha_1 = n_c * n_f * n_R * s  # (4.54)
    alpha_2 = m * float(np.linalg.norm(a)) * n_c * n_R * s  # (4.55), ||a_max|| Euclidean (seed-facts)
    n_p = spec(np.hstack([I3, Z3]) @ M1_is)
    n_v = spec(np.hstack([Z3, I3]) @ M1_is)

    V1b = cert.V1_bar
    V2b = v2_bar(kR, c2, lam_min, cert)  # (4.61)
    t_m = float(bound_t_m(V1b, V2b, alpha_0, alpha_2, beta))  # (4.57)
    L_u = float(bound_L(V1b, V2b, t_m, alpha_0, alpha_1, alpha_2, beta))  # (4.56)
    figures = {
        "beta": beta,
        "alpha_0": alpha_0,
        "alpha_1": alpha_1,
        "alpha_2": alpha_2,
        "V2_bar": V2b,
        "t_m": t_m,
        "L_u": L_u,
        "L_p": n_p * L_u,
        "L_v": n_v * L_u,
        "L_f": n_f * L_u,
    }
    for name, value in figures.items():
        if not math.isfinite(value):
            raise ParameterError(name, f"is not finite ({value}) for gains {gains.to_dict()}, gamma1={g1}, gamma2={g2}")
    if not (beta > 0.0 and alpha_0 > 0.0):
        raise ParameterError("beta, alpha_0", f"must be > 0, got beta={beta}, alpha_0={alpha_0}")

    return UniformBounds(
        vehicle=vehicle,
        gains=gains,
        gamma1=g1,
        gamma2=g2,
        a_max=(float(a[0]), float(a[1]), float(a[2])),
        cert=cert,
        c1=c1,
        c2=c2,
        M1p=_frozen(M1p),
        W1p=_frozen(W1p),
        M21p=_frozen(M21p),
        M22p=_frozen(M22p),
        W2p=_frozen(W2p),
        beta=beta,
        alpha_0=alpha_0,
        alpha_1=alpha_1,
        alpha_2=alpha_2,
        V1_bar=V1b,
        V2_bar=V2b,
        t_m=t_m,
        L_u=L_u,
        L_p=n_p * L_u,
        L_v=n_v * L_u,
        L_f=n_f * L_u,
        norm_p=n_p,
        norm_v=n_v,
        norm_f=n_f,
    )


# ---------------------------------------------------------------------------
# The closed-form, vectorised implementation (for the autotuner)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class BoundProblem:
    """The fixed data of (4.63): everything but the six decision variables.

    ``j_eigs`` are the eigenvalues of J: in J's eigenbasis the attitude blocks of
    (4.39)-(4.40) split into three independent 2x2 blocks, one per eigenvalue.
    """

    mass: float
    j_eigs: tuple[float, float, float]
    a_max_norm: float
    psi_bar: float
    alpha_psi: float
    V1_bar: float

    @classmethod
    def from_inputs(cls, vehicle: VehicleParams, a_max: ArrayLike | Limits, cert: CertificateParams) -> BoundProblem:
        _check_cert(cert)
        a = _a_max_vector(a_max)
        j = np.linalg.eigvalsh(vehicle.J)
        return cls(
            mass=vehicle.mass,
            j_eigs=(float(j[0]), float(j[1]), float(j[2])),
            a_max_norm=float(np.linalg.norm(a)),
            psi_bar=cert.psi_bar,
            alpha_psi=cert.alpha_psi,
            V1_bar=cert.V1_bar,
        )

    @property
    def lambda_min_J(self) -> float:
        return min(self.j_eigs)


@dataclass(frozen=True)
class ClosedFormBounds:
    """Arrays (one entry per candidate) of the figures of :class:`UniformBounds`.

    ``log_L_u`` is finite even where ``L_u`` overflows; ``valid`` is False where a
    candidate is outside the domain (a variable out of range, or a non-finite figure).
    """

    c1: Array
    c2: Array
    beta: Array
    alpha_0: Array
    alpha_1: Array
    alpha_2: Array
    V2_bar: Array
    t_m: Array
    log_L_u: Array
    norm_p: Array
    norm_v: Array
    norm_f: Array
    valid: NDArray[np.bool_]

    @property
    def L_u(self) -> Array:
        with np.errstate(over="ignore"):
            return np.exp(self.log_L_u)

    @property
    def L_p(self) -> Array:
        return self.norm_p * self.L_u

    @property
    def L_v(self) -> Array:
        return self.norm_v * self.L_u

    @property
    def L_f(self) -> Array:
        return self.norm_f * self.L_u

    def log_objective(self, weights: Sequence[float]) -> Array:
        """log(w1 L_p + w2 L_v + w3 L_f) (4.63), +inf where invalid."""
        w1, w2, w3 = (float(w) for w in weights)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = self.log_L_u + np.log(w1 * self.norm_p + w2 * self.norm_v + w3 * self.norm_f)
        return np.where(self.valid & np.isfinite(out), out, np.inf)


def _gen_eig_min_2x2(
    w11: Array | float,
    w12: Array | float,
    w22: Array | float,
    m11: Array | float,
    m12: Array | float,
    m22: Array | float,
) -> Array:
    """Smallest lambda with det(W - lambda M) = 0 for symmetric 2x2 W and SPD M.

    These are the eigenvalues of M^-1/2 W M^-1/2. The quadratic is
    det(M) l^2 - (w11 m22 + w22 m11 - 2 w12 m12) l + det(W) = 0; the smaller root is
    taken as 2 c / (b + sqrt(b^2 - 4 a c)) to avoid cancellation.
    """
    a = m11 * m22 - m12 * m12
    b = w11 * m22 + w22 * m11 - 2.0 * w12 * m12
    c = w11 * w22 - w12 * w12
    disc = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(2.0 * c / (b + disc), dtype=float)


def closed_form_bounds(
    problem: BoundProblem,
    kp: ArrayLike,
    kv: ArrayLike,
    kR: ArrayLike,
    kw: ArrayLike,
    gamma1: ArrayLike,
    gamma2: ArrayLike,
) -> ClosedFormBounds:
    """The figures of :func:`uniform_bounds` for many candidates at once (broadcast arrays).

    Translational part, with A = (1/2) [[kp, c1], [c1, m]] (M'_1 = A (x) I3):
    ||u^T (x) I3 M'_1^-1/2|| = sqrt(u^T A^-1 u), and lambda_min(M'_1^-1/2 W'_1 M'_1^-1/2)
    is the smaller generalised eigenvalue of the 2x2 pencil. Note
    ||[c1/m I, I] M'_1^-1/2|| = sqrt(2/m) whatever the gains.

    Attitude part, in J's eigenbasis (eigenvalue j_i): M'_22 and W'_2 are three 2x2
    blocks (1/2)[[2 kR/(2-Psi_bar), c2], [c2, j_i]] and [[c2 kR/j_i, c2 kw/(2 j_i)],
    [c2 kw/(2 j_i), kw - c2]], so beta is half the smallest of their generalised
    eigenvalues; ||[I 0] M'_21^-1/2||^2 = max_i 2 j_i / (kR j_i - c2^2).

    Invalid candidates (a gain <= 0, gamma outside (0, 1)) are flagged, not raised:
    the optimiser treats them as +inf.
    """
    arrs = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (kp, kv, kR, kw, gamma1, gamma2)))
    kp_, kv_, kR_, kw_, g1, g2 = arrs
    m = problem.mass
    lam = problem.lambda_min_J
    pb = problem.psi_bar
    ap = problem.alpha_psi
    valid = (kp_ > 0) & (kv_ > 0) & (kR_ > 0) & (kw_ > 0) & (g1 > 0) & (g1 < 1) & (g2 > 0) & (g2 < 1)
    if not np.all(valid):
        # Evaluate invalid entries at a harmless point so no warning fires; they stay flagged.
        kp_ = np.where(valid, kp_, 1.0)
        kv_ = np.where(valid, kv_, 1.0)
        kR_ = np.where(valid, kR_, 1.0)
        kw_ = np.where(valid, kw_, 1.0)
        g1 = np.where(valid, g1, 0.5)
        g2 = np.where(valid, g2, 0.5)

    c1 = g1 * np.minimum(np.sqrt(kp_ * m), 4.0 * m * kp_ * kv_ / (kv_**2 + 4.0 * m * kp_))
    c2 = g2 * np.minimum(np.sqrt(kR_ * lam), 4.0 * lam * kR_ * kw_ / (kw_**2 + 4.0 * lam * kR_))

    # Translational blocks.
    det_A = 0.25 * (kp_ * m - c1 * c1)
    lam_W1 = _gen_eig_min_2x2(c1 * kp_ / m, c1 * kv_ / (2.0 * m), kv_ - c1, 0.5 * kp_, 0.5 * c1, 0.5 * m)
    # ||u^T M'_1^-1/2||^2 = u^T A^-1 u, and A^-1 = 2 / (kp m - c1^2) [[m, -c1], [-c1, kp]].
    two_over_detB = 0.5 / det_A
    norm_p = np.sqrt(two_over_detB * m)
    norm_v = np.sqrt(two_over_detB * kp_)
    norm_f = np.sqrt(two_over_detB * (m * kp_ * kp_ - 2.0 * c1 * kp_ * kv_ + kp_ * kv_ * kv_))
    norm_c = math.sqrt(2.0 / m)

    # Attitude blocks, one per eigenvalue of J.
    # (Repeated eigenvalues, as a symmetric airframe's J_xx = J_yy, give identical blocks.)
    beta2: Array | None = None
    m22_11 = kR_ / (2.0 - pb)
    for j in sorted(set(problem.j_eigs)):
        lam_i = _gen_eig_min_2x2(c2 * kR_ / j, c2 * kw_ / (2.0 * j), kw_ - c2, m22_11, 0.5 * c2, 0.5 * j)
        beta2 = lam_i if beta2 is None else np.minimum(beta2, lam_i)
    assert beta2 is not None
    # 2 j / (kR j - c2^2) decreases in j: the largest is at lambda_min(J).
    nR2 = 2.0 * lam / (kR_ * lam - c2 * c2)
    beta = 0.5 * beta2  # (4.52)
    alpha_0 = np.minimum(lam_W1, 2.0 * beta)  # (4.53)
    s = math.sqrt(2.0 / (2.0 - pb))
    norm_R = np.sqrt(nR2)
    alpha_1 = norm_c * norm_f * norm_R * s  # (4.54)
    alpha_2 = m * problem.a_max_norm * norm_c * norm_R * s  # (4.55)
    V2b = (kR_ + 2.0 * c2 * np.sqrt(kR_ * ap * (1.0 - ap) / lam)) * pb  # (4.61)
    V1b = problem.V1_bar
    t_m = bound_t_m(V1b, V2b, alpha_0, alpha_2, beta)
    log_L_u = _log_L(V1b, V2b, t_m, alpha_0, alpha_1, alpha_2, beta)
    valid = (
        valid
        & (det_A > 0)
        & (lam_W1 > 0)
        & (beta > 0)
        & np.isfinite(log_L_u)
        & np.isfinite(norm_p)
        & np.isfinite(norm_f)
    )
    return ClosedFormBounds(
        c1=c1,
        c2=c2,
        beta=beta,
        alpha_0=alpha_0,
        alpha_1=alpha_1,
        alpha_2=alpha_2,
        V2_bar=V2b,
        t_m=t_m,
        log_L_u=np.where(valid, log_L_u, np.inf),
        norm_p=norm_p,
        norm_v=norm_v,
        norm_f=norm_f,
        valid=valid,
    )


# ---------------------------------------------------------------------------
# The older bound of Theorem 4.2.1, for comparison
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Theorem421Bound:
    """||e_p||_max <= sqrt(V(0) / lambda_min(M_1)) (4.14), and whether the theorem applies.

    ``conditions_hold`` is False when one of the theorem's requirements (M_1..M_4,
    W_1, W_3 positive definite and (4.10)) fails; ``failed`` names them. The bound
    is only a guarantee when the conditions hold.
    """

    e_p_max: float
    conditions_hold: bool
    failed: tuple[str, ...]
    alpha: float
    lambda_min_W: float


def theorem_421_bound(
    vehicle: VehicleParams,
    gains: ControlGains,
    c1: float,
    c2: float,
    *,
    V0: float,
    B: float,
    psi_bar: float,
) -> Theorem421Bound:
    """The position-error bound of Theorem 4.2.1 (4.14) with the matrices of 4.2.3.

    ``V0`` is V(0) of (4.15) (for example V1_bar + V2_bar), ``B`` bounds
    ||m g e3 + m p_dd|| (4.7; m ||a_max|| under (4.34)), ``psi_bar`` in (0, 1].
    The typos of 4.2.3 are read as in its derivation: W_3's lower-right entry is
    kw - c2, M_4's is lambda_max(J)/2 and alpha = sqrt(Psi_bar (2 - Psi_bar)) (4.11).
    """
    if not 0.0 < psi_bar <= 1.0:
        raise ParameterError("psi_bar", f"must be in (0, 1] for Theorem 4.2.1, got {psi_bar}")
    for name, val in (("c1", c1), ("c2", c2), ("B", B), ("V0", V0)):
        if not math.isfinite(val) or val < 0.0 or (name in ("c1", "c2") and val == 0.0):
            raise ParameterError(name, f"must be finite and {'> 0' if name in ('c1', 'c2') else '>= 0'}, got {val}")
    m = vehicle.mass
    lmin, lmax = vehicle.lambda_min_J, vehicle.lambda_max_J
    kp, kv, kR, kw = gains.kp, gains.kv, gains.kR, gains.kw
    alpha = math.sqrt(psi_bar * (2.0 - psi_bar))  # (4.11)
    M1 = 0.5 * np.array([[kp, -c1], [-c1, m]])  # (4.16)
    M2 = 0.5 * np.array([[kR, -c2], [-c2, lmin]])
    M3 = 0.5 * np.array([[kp, c1], [c1, m]])
    M4 = 0.5 * np.array([[2 * kR / (2 - psi_bar), c2], [c2, lmax]])
    off = -0.5 * (c1 / m * kv + c1 / m * alpha * kv + alpha * kp)
    W1 = np.array([[(1 - alpha) * c1 / m * kp, off], [off, (1 - alpha) * kv - c1]])  # (4.12)
    W2 = np.array([[c1 / m * B, 0.0], [B, 0.0]])  # (4.13)
    W3 = np.array([[c2 * kR / lmax, -c2 * kw / (2 * lmin)], [-c2 * kw / (2 * lmin), kw - c2]])
    failed: list[str] = []
    for name, mat in (("M_1", M1), ("M_2", M2), ("M_3", M3), ("M_4", M4), ("W_1", W1), ("W_3", W3)):
        if float(np.linalg.eigvalsh(mat).min()) <= 0.0:
            failed.append(f"{name} positive definite")
    lw1 = float(np.linalg.eigvalsh(W1).min())
    lw3 = float(np.linalg.eigvalsh(W3).min())
    nw2 = float(np.linalg.norm(W2, 2))
    lam_W = float(np.linalg.eigvalsh(np.array([[lw1, -0.5 * nw2], [-0.5 * nw2, lw3]])).min())
    if not lw1 * lw3 > 0.25 * nw2 * nw2 or lw1 <= 0.0:  # (4.10)
        failed.append("(4.10) lambda_min(W_1) > ||W_2||^2 / (4 lambda_min(W_3))")
    lam_M1 = float(np.linalg.eigvalsh(M1).min())
    e_p_max = math.sqrt(V0 / lam_M1) if lam_M1 > 0.0 else math.inf  # (4.14)
    return Theorem421Bound(
        e_p_max=e_p_max, conditions_hold=not failed, failed=tuple(failed), alpha=alpha, lambda_min_W=lam_W
    )
