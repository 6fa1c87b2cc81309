"""The Lyapunov functions V1, V2, V of Theorem 4.3.1 (4.43)-(4.45), batched.

    V1 = z1^T M'_1 z1 = kp |e_p|^2 / 2 + m |e_v|^2 / 2 + c1 e_p . e_v          (4.43)
    V2 = e_w^T J e_w / 2 + kR Psi + c2 e_R . e_w                               (4.44)
    V  = V1 + V2                                                              (4.45)

Every function takes any object with the attributes ``e_p``, ``e_v``, ``e_R``,
``e_w`` (shape (..., 3)) and ``Psi`` (shape (...)), such as
:class:`quadsafe_ros.control.tracking_errors.TrackingErrors` or a simulator's time series
(T, N, 3), and returns one value per leading index. The constants (m, J, kp, kR,
c1, c2) come from the :class:`~quadsafe_ros.bounds.uniform_bounds.UniformBounds` the
bounds were computed with, so the values are the ones the certificate is about.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.values import Array

__all__ = ["ErrorsLike", "V1", "V2", "V", "V1_from_arrays", "V2_from_arrays", "ew_energy"]


class ErrorsLike(Protocol):
    """What the Lyapunov functions read: the errors (2.17)-(2.20) and Psi (2.39)."""

    @property
    def e_p(self) -> Array: ...
    @property
    def e_v(self) -> Array: ...
    @property
    def e_R(self) -> Array: ...
    @property
    def e_w(self) -> Array: ...
    @property
    def Psi(self) -> Array: ...


def _dot(a: Array, b: Array) -> Array:
    return np.asarray(np.einsum("...i,...i->...", a, b), dtype=float)


def V1_from_arrays(e_p: ArrayLike, e_v: ArrayLike, kp: float, mass: float, c1: float) -> Array:
    """V1 (4.43) from e_p, e_v of shape (..., 3)."""
    ep = np.asarray(e_p, dtype=float)
    ev = np.asarray(e_v, dtype=float)
    return 0.5 * kp * _dot(ep, ep) + 0.5 * mass * _dot(ev, ev) + c1 * _dot(ep, ev)


def ew_energy(e_w: ArrayLike, J: ArrayLike) -> Array:
    """e_w^T J e_w / 2, the rotational kinetic energy of the angular-velocity error (4.36)."""
    ew = np.asarray(e_w, dtype=float)
    return 0.5 * np.asarray(np.einsum("...i,ij,...j->...", ew, np.asarray(J, dtype=float), ew), dtype=float)


def V2_from_arrays(e_R: ArrayLike, e_w: ArrayLike, Psi: ArrayLike, J: ArrayLike, kR: float, c2: float) -> Array:
    """V2 (4.44) from e_R, e_w of shape (..., 3) and Psi of shape (...)."""
    eR = np.asarray(e_R, dtype=float)
    ew = np.asarray(e_w, dtype=float)
    return ew_energy(ew, J) + kR * np.asarray(Psi, dtype=float) + c2 * _dot(eR, ew)


def V1(errors: ErrorsLike, bounds: UniformBounds) -> Array:
    """V1 (4.43) with the kp, m and c1 of ``bounds``."""
    return V1_from_arrays(errors.e_p, errors.e_v, bounds.gains.kp, bounds.vehicle.mass, bounds.c1)


def V2(errors: ErrorsLike, bounds: UniformBounds) -> Array:
    """V2 (4.44) with the J, kR and c2 of ``bounds``."""
    return V2_from_arrays(errors.e_R, errors.e_w, errors.Psi, bounds.vehicle.J, bounds.gains.kR, bounds.c2)


def V(errors: ErrorsLike, bounds: UniformBounds) -> Array:
    """V = V1 + V2 (4.45)."""
    return V1(errors, bounds) + V2(errors, bounds)
