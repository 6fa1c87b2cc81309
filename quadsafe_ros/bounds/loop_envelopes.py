"""The vocabulary of the loop bounds: envelopes, input-error bounds, the Lyapunov norms (``docs/loop_bounds.md``).

- :class:`Env` (L3): a bound c + (s - c) e^{-mu t}, t >= 0, with persistent part c and sup s;
  sums and products of such bounds are componentwise.
- :class:`InputErrorBounds` (L2, L4): the public result, delta_f and delta_tau term by term, and
  :class:`ErrorEnvelopes`, the envelopes behind it.
- :class:`LyapunovNorms` (:func:`lyapunov_norms`, L5, L10, L19b): the spectral norms of Theorem
  4.3.1's matrices that turn error vectors into multiples of sqrt(V1) and sqrt(V2), and the joint
  norms over the level sets of V2.
- :class:`Inadmissible`: the internal signal of a failed condition (L9, L11, L17, L23), turned into
  :class:`~quadsafe_ros.bounds.loop_bounds.LoopNotAdmissible` by the public functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.values import Array

__all__ = [
    "Env",
    "ErrorEnvelopes",
    "Inadmissible",
    "InputErrorBounds",
    "LyapunovNorms",
    "lyapunov_norms",
]


class Inadmissible(Exception):  # noqa: N818 (internal signal, turned into LoopNotAdmissible)
    """The loop cannot be covered; ``quantity`` names what fails (a condition of L9, L11 or L17)."""

    def __init__(self, quantity: str, message: str) -> None:
        super().__init__(message)
        self.quantity = quantity


# ---------------------------------------------------------------------------
# Envelopes (L3)
# ---------------------------------------------------------------------------


class Env:
    """The bound c + (s - c) e^{-mu t}, t >= 0 (L3): ``c`` persistent, ``s`` its sup (at t = 0).

    Sums and products of non-negative bounds are componentwise: (c1 + q1 E)(c2 + q2 E) <=
    c1 c2 + (c1 q2 + q1 c2 + q1 q2) E because E = e^{-mu t} <= 1, i.e. (c1 c2, s1 s2).
    """

    __slots__ = ("c", "s")

    def __init__(self, c: float, s: float | None = None) -> None:
        self.c = c
        self.s = c if s is None else s

    @property
    def q(self) -> float:
        """The transient amplitude s - c."""
        return self.s - self.c

    def __add__(self, other: Env | float) -> Env:
        if isinstance(other, Env):
            return Env(self.c + other.c, self.s + other.s)
        return Env(self.c + other, self.s + other)

    __radd__ = __add__

    def __mul__(self, other: Env | float) -> Env:
        if isinstance(other, Env):
            return Env(self.c * other.c, self.s * other.s)
        return Env(self.c * other, self.s * other)

    __rmul__ = __mul__

    def __truediv__(self, k: float) -> Env:
        return Env(self.c / k, self.s / k)

    def shift(self, factor: float) -> Env:
        """The bound over a look-back window: the transient part times ``factor`` = e^{nu a} (L3)."""
        return Env(self.c, self.c + (self.s - self.c) * factor)

    def scaled(self, factor: float) -> Env:
        return Env(self.c * factor, self.s * factor)

    def __repr__(self) -> str:
        return f"Env(c={self.c:.4g}, s={self.s:.4g})"


# ---------------------------------------------------------------------------
# The Lyapunov norms of Theorem 4.3.1 the loop bounds need (L5, L10)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class LyapunovNorms:
    """Spectral norms that turn error vectors into multiples of sqrt(V1), sqrt(V2) (L5, L10).

    With M'_1, M'_2,1 of (4.37), (4.39): ``n_c`` = ||[c1/m I, I] M'_1^-1/2|| (a_f of L10),
    ``n_R`` = ||[I 0] M'_2,1^-1/2||, ``n_w`` = ||[0 I] M'_2,1^-1/2||, ``b_tau`` =
    ||[c2 J^-1, I] M'_2,1^-1/2|| (L5), ``b_omega`` = kR n_R + c2 n_w (L4), ``lambda_W1`` =
    lambda_min(M'_1^-1/2 W'_1 M'_1^-1/2) (alpha_0 before the cap 2 beta of 4.53).

    Joint norms over the level sets of V2 (L19b): (e_R, e_w) lie in one ellipse, so a linear
    combination is bounded by its own norm, much below the sum of the separate worst cases:
    ``g_tau`` = ||[kw kR J^-1, kw^2 J^-1 - kR I] M'_2,1^-1/2|| (the feedback part of d tau*/dt),
    ``g_w`` = ||[kR J^-1, kw J^-1] M'_2,1^-1/2|| (of omega_dot), and ``p_RW`` = max ||e_R|| ||e_w||
    over {z2^T M'_2,1 z2 <= 1}.
    """

    n_c: float
    n_R: float
    n_w: float
    b_tau: float
    b_omega: float
    g_tau: float
    g_w: float
    p_RW: float
    lambda_W1: float
    lam_min: float
    lam_max: float
    J_inv_norm: float
    j_eigs: tuple[float, ...]


def _inv_sqrt(a: Array) -> Array:
    w, v = np.linalg.eigh(0.5 * (a + a.T))
    return np.asarray((v / np.sqrt(w)) @ v.T, dtype=float)


def _product_norm(M_is: Array) -> float:
    """max ||x|| ||y|| over {(x, y): (x, y)^T M (x, y) <= 1} (L19b), from M^-1/2.

    ||x|| ||y|| <= (s ||x||^2 + ||y||^2 / s) / 2 for every s > 0, and the max of the right side
    over the ellipse is lambda_max(M^-1/2 diag(s I, I/s) M^-1/2) / 2: minimised over s (it is
    quasi-convex in log s) by golden section.
    """
    n = M_is.shape[0] // 2

    def f(log_s: float) -> float:
        d = np.concatenate([np.full(n, math.exp(log_s)), np.full(n, math.exp(-log_s))])
        return 0.5 * float(np.linalg.eigvalsh(M_is @ (d[:, None] * M_is)).max())

    a, b = -30.0, 30.0
    g = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(120):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return min(fc, fd)


@lru_cache(maxsize=256)
def lyapunov_norms(bounds: UniformBounds) -> LyapunovNorms:
    """The norms of :class:`LyapunovNorms` from the matrices of ``bounds`` (any symmetric J)."""
    m = bounds.vehicle.mass
    J = bounds.vehicle.J
    J_inv = np.linalg.inv(J)
    I3 = np.eye(3)
    Z3 = np.zeros((3, 3))
    M1_is = _inv_sqrt(bounds.M1p)
    M21_is = _inv_sqrt(bounds.M21p)
    spec = lambda a: float(np.linalg.norm(a, 2))  # noqa: E731
    n_c = spec(np.hstack([bounds.c1 / m * I3, I3]) @ M1_is)
    n_R = spec(np.hstack([I3, Z3]) @ M21_is)
    n_w = spec(np.hstack([Z3, I3]) @ M21_is)
    b_tau = spec(np.hstack([bounds.c2 * J_inv, I3]) @ M21_is)
    lam_W1 = float(np.linalg.eigvalsh(M1_is @ bounds.W1p @ M1_is).min())
    eig_J = np.linalg.eigvalsh(J)
    kR, kw = bounds.gains.kR, bounds.gains.kw
    g_tau = spec(np.hstack([kw * kR * J_inv, kw * kw * J_inv - kR * I3]) @ M21_is)
    g_w = spec(np.hstack([kR * J_inv, kw * J_inv]) @ M21_is)
    return LyapunovNorms(
        n_c=n_c,
        n_R=n_R,
        n_w=n_w,
        b_tau=b_tau,
        b_omega=kR * n_R + bounds.c2 * n_w,
        g_tau=g_tau,
        g_w=g_w,
        p_RW=_product_norm(M21_is),
        lambda_W1=lam_W1,
        lam_min=float(eig_J[0]),
        lam_max=float(eig_J[-1]),
        J_inv_norm=float(1.0 / eig_J[0]),
        j_eigs=tuple(sorted({float(v) for v in eig_J})),
    )


# ---------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class InputErrorBounds:
    """Bounds on the loop's input errors (L2, L4): |d_f(t)| <= delta_f (N), equivalent torque <= delta_tau (N m).

    ``delta_tau`` is the *equivalent* torque error of (L4): the torque error itself plus the
    mismatch terms of (L3b) expressed as torques, so that dV2/dt <= -2 beta V2 + b_tau delta_tau
    sqrt(V2) (L5). ``terms`` holds every contribution's sup, keyed ``f.<name>`` or ``tau.<name>``
    (they add up to delta_f, delta_tau). ``delta_f_persistent`` and ``delta_tau_persistent`` are
    the parts that persist once the initial attitude transient has decayed; the rest decays at
    least like e^{-decay_rate t} (L3). None means the error is not known to decay (persistent =
    sup).
    """

    delta_f: float
    delta_tau: float
    terms: dict[str, float]
    delta_f_persistent: float | None = None
    delta_tau_persistent: float | None = None
    decay_rate: float | None = None
    envelopes: ErrorEnvelopes | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("delta_f", "delta_tau"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ParameterError(f"errors.{name}", f"must be a finite number >= 0, got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "delta_f": self.delta_f,
            "delta_tau": self.delta_tau,
            "delta_f_persistent": self.delta_f_persistent,
            "delta_tau_persistent": self.delta_tau_persistent,
            "decay_rate": self.decay_rate,
            "terms": dict(self.terms),
        }


@dataclass(frozen=True)
class ErrorEnvelopes:
    """The envelopes behind an :class:`InputErrorBounds` (what the loop bounds iterate on).

    ``df`` = |d_f|, ``dtau`` = ||d_tau|| (the torque error itself), ``eps_w`` = ||Delta_1||
    and ``delta2`` = ||Delta_2|| (the mismatch terms of L3b), ``dtau_eq`` the equivalent torque
    error of (L4).
    """

    df: Env
    dtau: Env
    eps_w: Env
    delta2: Env
    dtau_eq: Env
    mu: float
