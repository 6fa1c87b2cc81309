"""The closed form of the loop bounds (``docs/loop_bounds.md``, L9, L12, L13).

- the attitude constants beta, alpha_0..2 of (4.52)-(4.55) at the invariant level Psi_hat >= Psi_bar (L9),
  and rho(Psi_hat), the level of V2 below which Psi stays under Psi_hat (L7);
- L'(t) = e^K [(S + B' int_0^t e^{(a0'/2 - mu) s} ds) e^{-a0' t/2} + C (1 - e^{-a0' t/2})] (L12), and
  its sup over t >= 0 with the time t_m' where it is reached (L13, possibly t = inf).

At K = alpha_1 sqrt(y) / (2 beta), B' = alpha_2 sqrt(y) / 2, C = 0, mu = beta these are the thesis's
(4.49)-(4.51) and (4.57) (L15).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from quadsafe_ros.bounds.loop_envelopes import LyapunovNorms
from quadsafe_ros.bounds.reference import _integral, _rate_gap
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.values import Array

__all__ = ["Attitude", "attitude_constants", "rho_level", "L_closed", "L_scalar", "sup_L"]

# ---------------------------------------------------------------------------
# Attitude constants at Psi_hat (L9): (4.52)-(4.55) with Psi_bar -> Psi_hat
# ---------------------------------------------------------------------------


def _gen_eig_min(w11: float, w12: float, w22: float, m11: float, m12: float, m22: float) -> float:
    """Smallest lambda with det(W - lambda M) = 0 (2x2, M SPD), as in closed_form_bounds."""
    a = m11 * m22 - m12 * m12
    b = w11 * m22 + w22 * m11 - 2.0 * w12 * m12
    c = w11 * w22 - w12 * w12
    disc = math.sqrt(max(b * b - 4.0 * a * c, 0.0))
    return 2.0 * c / (b + disc)


def _beta_closed(ub: UniformBounds, j_eigs: tuple[float, ...], psi: float) -> float:
    """beta (4.52) with Psi_bar = psi, in J's eigenbasis (three 2x2 pencils)."""
    kR, kw, c2 = ub.gains.kR, ub.gains.kw, ub.c2
    return 0.5 * min(
        _gen_eig_min(c2 * kR / j, c2 * kw / (2.0 * j), kw - c2, kR / (2.0 - psi), 0.5 * c2, 0.5 * j) for j in j_eigs
    )


@lru_cache(maxsize=256)
def _beta_closed_at_bar(ub: UniformBounds, j_eigs: tuple[float, ...]) -> float:
    return _beta_closed(ub, j_eigs, ub.initial_set.psi_bar)


class Attitude(NamedTuple):
    beta: float
    alpha_0: float
    alpha_1: float
    alpha_2: float


def attitude_constants(ub: UniformBounds, norms: LyapunovNorms, psi_hat: float) -> Attitude:
    """beta, alpha_0..2 of (4.52)-(4.55) at Psi_hat >= Psi_bar, as ratios to the thesis's at Psi_bar.

    The ratios keep them bit-identical to ``ub``'s at Psi_hat = Psi_bar (L15).
    """
    pb = ub.initial_set.psi_bar
    if psi_hat == pb:
        return Attitude(ub.beta, ub.alpha_0, ub.alpha_1, ub.alpha_2)
    beta = ub.beta * (_beta_closed(ub, norms.j_eigs, psi_hat) / _beta_closed_at_bar(ub, norms.j_eigs))
    s_ratio = math.sqrt((2.0 - pb) / (2.0 - psi_hat))
    alpha_0 = min(norms.lambda_W1, 2.0 * beta) if ub.alpha_0 >= 2.0 * ub.beta else min(ub.alpha_0, 2.0 * beta)
    return Attitude(beta, alpha_0, ub.alpha_1 * s_ratio, ub.alpha_2 * s_ratio)


def rho_level(ub: UniformBounds, lam_min: float, psi: float) -> float:
    """rho(Psi) = Psi (kR - c2^2 (2 - Psi) / (2 lambda_min(J))) <= min {V2 : Psi(R, R_d) = Psi} (L7)."""
    return psi * (ub.gains.kR - ub.c2**2 * (2.0 - psi) / (2.0 * lam_min))


# ---------------------------------------------------------------------------
# The closed form (L12)-(L13)
# ---------------------------------------------------------------------------


def _phi(z: float) -> float:
    """log1p(z) / z, continuous at 0."""
    if abs(z) < 1e-8:
        return 1.0 - 0.5 * z
    return math.log1p(z) / z


def L_closed(S: Any, K: Any, Bp: Any, C: float, a0p: float, mu: float, t: Any) -> Array:
    """L'(t) = e^K [(S + B' int_0^t e^{(a0'/2 - mu) s} ds) e^{-a0' t/2} + C (1 - e^{-a0' t/2})] (L12)."""
    ta = np.asarray(t, dtype=float)
    D = float(_rate_gap(a0p, mu))
    decay = np.exp(-0.5 * a0p * ta)
    with np.errstate(over="ignore", invalid="ignore"):
        if D > 0.0:
            # e^{-a0' t/2} (e^{D t} - 1)/D = (e^{-mu t} - e^{-a0' t/2}) / D: no overflow
            tr = np.where(D * ta > 1.0, (np.exp(-mu * ta) - decay) / D, decay * _integral(np.asarray(D), ta))
        else:
            tr = decay * _integral(np.asarray(D), ta)
        out = np.exp(K) * (np.asarray(S) * decay + np.asarray(Bp) * tr + C * -np.expm1(-0.5 * a0p * ta))
    return np.asarray(out, dtype=float)


def sup_L(S: float, K: float, Bp: float, C: float, a0p: float, mu: float) -> tuple[float, float]:
    """(t_m', L_u') = argmax and max of L' over t >= 0 (L13); t_m' may be inf (then L_u' = e^K C)."""
    h0 = Bp + 0.5 * a0p * (C - S)  # dL'/dt at 0, over e^K
    if h0 <= 0.0:
        return 0.0, math.exp(K) * S
    if Bp == 0.0:
        return math.inf, math.exp(K) * C
    D = 0.5 * a0p - mu
    if D < 0.0 and 0.5 * a0p * (C - S) + a0p * Bp / (2.0 * D) >= 0.0:
        return math.inf, math.exp(K) * C
    r = (C - S) / Bp
    t_m = max(0.0, _phi(D / mu) / mu + r * _phi(D * r))
    return t_m, L_scalar(S, K, Bp, C, a0p, mu, t_m)


def L_scalar(S: float, K: float, Bp: float, C: float, a0p: float, mu: float, t: float) -> float:
    """:func:`L_closed` at one time, in floats (the fixed point evaluates it once per step)."""
    D = 0.5 * a0p - mu
    decay = math.exp(-0.5 * a0p * t)
    if abs(D) <= 1e-12 * mu:
        tr = decay * t
    elif D > 0.0 and D * t > 1.0:
        tr = (math.exp(-mu * t) - decay) / D
    else:
        tr = decay * math.expm1(D * t) / D
    return math.exp(K) * (S * decay + Bp * tr - C * math.expm1(-0.5 * a0p * t))
