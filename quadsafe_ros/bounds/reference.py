"""The scalar formulas of the uniform bounds (thesis 4.3, 4.4.1), as the thesis writes them.

Both implementations of the bounds (:func:`~quadsafe_ros.bounds.uniform_bounds.uniform_bounds`,
the explicit reference, and :func:`~quadsafe_ros.bounds.closed_form.closed_form_bounds`,
the vectorised one of the autotuner) evaluate these:

- c1, c2 (4.41)-(4.42) through gamma1, gamma2 (thesis 4.4.1): :func:`c1_c2`;
- V2_bar (4.61): :func:`v2_bar`;
- the time-varying bound L(x, y, t) (4.49)-(4.51): :func:`bound_L` (and its log);
- its maximiser t_m (4.57): :func:`bound_t_m`.

The formulas the text garbles follow ``shared/reference/seed-facts.md``: V2_bar uses
lambda_min(J), and the first case of (4.57) has its prefactor's sign flipped
(t_m = ln(X/Y) / (beta - alpha_0/2)).

Also here, the domain both implementations check before evaluating them: gamma in (0, 1),
a_max > 0 componentwise (4.34), and the certificate's Psi_bar in (0, 2), alpha_psi in
(0, 1), V1_bar > 0.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.parameters import InitialSetParams, Limits
from quadsafe_ros.values import Array

__all__ = ["c1_c2", "v2_bar", "bound_L", "bound_t_m"]


# Relative gap under which alpha_0 / 2 and beta count as equal in (4.57) / (4.51).
# The formulas below are written so that both cases are continuous in that gap
# (log1p / expm1), so the switch only avoids a 0/0, it does not move the result.
_EQUAL_RATE_RTOL = 1e-12


# ---------------------------------------------------------------------------
# Input validation (shared by both implementations)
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


def _check_cert(cert: InitialSetParams) -> None:
    # InitialSetParams validates itself, but it is a plain dataclass that a
    # caller may have built with object.__setattr__ or from a stale file.
    if not 0.0 < cert.psi_bar < 2.0:
        raise ParameterError("initial_set.psi_bar", f"must be in (0, 2), got {cert.psi_bar}")
    if not 0.0 < cert.alpha_psi < 1.0:
        raise ParameterError("initial_set.alpha_psi", f"must be in (0, 1), got {cert.alpha_psi}")
    if not (math.isfinite(cert.V1_bar) and cert.V1_bar > 0.0):
        raise ParameterError("initial_set.V1_bar", f"must be finite and > 0, got {cert.V1_bar}")


# ---------------------------------------------------------------------------
# Scalar pieces shared by both implementations
# ---------------------------------------------------------------------------


def c1_c2(mass: float, lambda_min_J: float, gains: ControlGains, gamma1: float, gamma2: float) -> tuple[float, float]:
    """c1, c2 from gamma1, gamma2 (thesis 4.4.1); they satisfy (4.41) and (4.42) strictly."""
    kp, kv, kR, kw = gains.kp, gains.kv, gains.kR, gains.kw
    c1 = gamma1 * min(math.sqrt(kp * mass), 4.0 * mass * kp * kv / (kv**2 + 4.0 * mass * kp))
    c2 = gamma2 * min(math.sqrt(kR * lambda_min_J), 4.0 * lambda_min_J * kR * kw / (kw**2 + 4.0 * lambda_min_J * kR))
    return c1, c2


def v2_bar(kR: float, c2: float, lambda_min_J: float, cert: InitialSetParams) -> float:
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
