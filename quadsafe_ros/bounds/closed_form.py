"""The uniform bounds in closed form, vectorised over many candidates (for the autotuner, 4.63).

:func:`closed_form_bounds` evaluates the figures of
:func:`~quadsafe_ros.bounds.uniform_bounds.uniform_bounds` (Theorem 4.3.1, Corollaries
1-3) for many gain vectors at once. Every block of (4.37)-(4.40) is I3 (x) 2x2, or
decouples along the eigenvectors of J into three 2x2 blocks, so eigenvalues and spectral
norms are 2x2 closed forms. The autotuner (4.63) calls it tens of thousands of times;
the tests check that both implementations agree. :class:`BoundProblem` holds the fixed
data of (4.63), everything but the six decision variables.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.bounds.reference import _a_max_vector, _check_cert, _log_L, bound_t_m
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits
from quadsafe_ros.values import Array

__all__ = ["BoundProblem", "ClosedFormBounds", "closed_form_bounds"]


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
    def from_inputs(cls, vehicle: VehicleParams, a_max: ArrayLike | Limits, cert: InitialSetParams) -> BoundProblem:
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
    """Arrays (one entry per candidate) of the figures of :class:`~quadsafe_ros.bounds.uniform_bounds.UniformBounds`.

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
    """The figures of :func:`~quadsafe_ros.bounds.uniform_bounds.uniform_bounds` for many candidates at once.

    The arguments are broadcast arrays.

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
