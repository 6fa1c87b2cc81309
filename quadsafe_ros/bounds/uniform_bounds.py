"""Uniform tracking-error bounds of Theorem 4.3.1 and Corollaries 1-3 (thesis 4.3).

Given the vehicle (m, J), the gains (kp, kv, kR, kw), gamma1, gamma2 (which fix
c1 and c2, thesis 4.4.1), a_max (4.34) and the initial-set parameters
(Psi_bar, alpha_psi, V1_bar), :func:`uniform_bounds` computes

- c1, c2 (4.41)-(4.42) through gamma1, gamma2 (thesis 4.4.1),
- the 6x6 matrices M'_1, W'_1, M'_21, M'_22, W'_2 of (4.37)-(4.40),
- beta, alpha_0, alpha_1, alpha_2 (4.52)-(4.55),
- the time-varying bound L(x, y, t) (4.49)-(4.51) and its maximiser t_m (4.57),
- V2_bar (4.61), L_u = L(V1_bar, V2_bar, t_m) (4.56) and L_p, L_v, L_f (4.58)-(4.60).

The formulas the text garbles follow ``shared/reference/seed-facts.md``:
beta = lambda_min(M'_22^-1/2 W'_2 M'_22^-1/2) / 2, alpha_0 = min(lambda_min(M'_1^-1/2
W'_1 M'_1^-1/2), 2 beta), V2_bar uses lambda_min(J), and the first case of (4.57)
has its prefactor's sign flipped (t_m = ln(X/Y) / (beta - alpha_0/2)); the scalar
formulas are in :mod:`quadsafe_ros.bounds.reference`.

Two implementations of the same mathematics exist on purpose:

- :func:`uniform_bounds` (here) builds the matrices explicitly and uses ``numpy.linalg``
  (any symmetric J). It is the readable reference and what every other module uses.
- :func:`~quadsafe_ros.bounds.closed_form.closed_form_bounds` evaluates the same numbers
  for many gain vectors at once (2x2 closed forms). The autotuner (4.63) calls it tens of
  thousands of times; the tests check that both agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.bounds.reference import _a_max_vector, _check_cert, _check_gamma, bound_L, bound_t_m, c1_c2, v2_bar
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits
from quadsafe_ros.values import Array

__all__ = ["UniformBounds", "uniform_bounds"]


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
    initial_set: InitialSetParams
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

    def position_bound(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """||e_p(t)|| <= ||[I 0] M'_1^-1/2|| L(V1(0), V2(0), t): (4.48) read through (4.58)."""
        return self.norm_p * self.L(x, y, t)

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
    cert: InitialSetParams,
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
        initial_set=cert,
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
