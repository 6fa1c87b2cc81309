"""The older position-error bound of Theorem 4.2.1 (thesis 4.2), for comparison.

:func:`theorem_421_bound` evaluates (4.14), ||e_p||_max <= sqrt(V(0) / lambda_min(M_1)),
with the matrices of 4.2.3 ((4.12), (4.13), (4.16)), and reports which of the theorem's
conditions (M_1..M_4, W_1, W_3 positive definite and (4.10)) fail. The benchmarks set it
against the uniform bounds of Theorem 4.3.1 (:mod:`quadsafe_ros.bounds.uniform_bounds`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.vehicle import VehicleParams

__all__ = ["Theorem421Bound", "theorem_421_bound"]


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
