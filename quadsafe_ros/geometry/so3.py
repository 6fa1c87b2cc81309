"""The SO(3) toolkit: hat/vee, exp/log, projection, Psi and the conversions of appendix A.

Every function accepts a single element or a batch (leading axes), so the
simulator and the Monte Carlo certificate can call them on many runs at once.
Rotation matrices map body to world (thesis 2.2); quaternions are in ROS order
(x, y, z, w).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.values import Array

__all__ = [
    "hat",
    "vee",
    "exp_so3",
    "log_so3",
    "project_to_so3",
    "is_rotation",
    "psi",
    "orthogonality_error",
    "euler_zyx_from_rotation",
    "rotation_from_euler_zyx",
    "axis_angle_from_rotation",
    "rotation_from_axis_angle",
    "quaternion_from_rotation",
    "rotation_from_quaternion",
]


def hat(x: ArrayLike) -> Array:
    """Hat map R^3 -> so(3) (thesis 2.2, below 2.8); batched over leading axes."""
    x = np.asarray(x, dtype=float)
    out = np.zeros(x.shape[:-1] + (3, 3))
    out[..., 0, 1] = -x[..., 2]
    out[..., 0, 2] = x[..., 1]
    out[..., 1, 0] = x[..., 2]
    out[..., 1, 2] = -x[..., 0]
    out[..., 2, 0] = -x[..., 1]
    out[..., 2, 1] = x[..., 0]
    return out


def vee(m: ArrayLike) -> Array:
    """Vee map so(3) -> R^3, the inverse of :func:`hat` (thesis 2.3, below 2.20).

    Takes the skew part, so it is also the vee of ``(A - A^T) / 2`` for any A.
    """
    m = np.asarray(m, dtype=float)
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def exp_so3(w: ArrayLike) -> Array:
    """Exponential map so(3) -> SO(3) by Rodrigues' formula (appendix A.1.5).

    R = I + a hat(w) + b hat(w)^2 with a = sin(t)/t, b = (1 - cos t)/t^2, t = |w|,
    written entry by entry (hat(w)^2 = w w^T - t^2 I): the simulator calls this
    four times per step on thousands of runs. b is evaluated as 2 sin^2(t/2)/t^2,
    free of the cancellation in 1 - cos t at small t.
    """
    w = np.asarray(w, dtype=float)
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    t2 = x * x + y * y + z * z
    t = np.sqrt(t2)
    small = t < 1e-4
    safe = np.where(small, 1.0, t)
    half = np.sin(0.5 * safe) / safe
    # Taylor expansions below 1e-4 (truncation error < 1e-22) keep the map smooth and exact.
    a = np.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, 2.0 * half * half)
    out = np.empty(w.shape[:-1] + (3, 3))
    bx, by = b * x, b * y
    bxy, bxz, byz = bx * y, bx * z, by * z
    ax, ay, az = a * x, a * y, a * z
    out[..., 0, 0] = 1.0 - b * (y * y + z * z)
    out[..., 1, 1] = 1.0 - b * (x * x + z * z)
    out[..., 2, 2] = 1.0 - b * (x * x + y * y)
    out[..., 0, 1] = bxy - az
    out[..., 1, 0] = bxy + az
    out[..., 0, 2] = bxz + ay
    out[..., 2, 0] = bxz - ay
    out[..., 1, 2] = byz - ax
    out[..., 2, 1] = byz + ax
    return out


def log_so3(r: ArrayLike) -> Array:
    """Logarithm SO(3) -> R^3 (rotation vector, angle in [0, pi]); appendix A.1.5."""
    return _rotvec(np.asarray(r, dtype=float))


def _rotvec(r: Array) -> Array:
    axis, angle = axis_angle_from_rotation(r)
    return axis * angle[..., None]


def project_to_so3(m: ArrayLike) -> Array:
    """Nearest rotation in the Frobenius norm (polar decomposition through the SVD)."""
    m = np.asarray(m, dtype=float)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    d = np.where(d == 0, 1.0, d)
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def orthogonality_error(r: ArrayLike) -> Array:
    """||R^T R - I||_F, the drift of a numerically integrated attitude."""
    r = np.asarray(r, dtype=float)
    eye = np.eye(3)
    return np.linalg.norm(np.swapaxes(r, -1, -2) @ r - eye, axis=(-2, -1))


def is_rotation(r: ArrayLike, tol: float = 1e-6) -> NDArray[np.bool_]:
    """True where R^T R = I and det R = +1 within ``tol``."""
    r = np.asarray(r, dtype=float)
    ok = orthogonality_error(r) <= tol
    return np.asarray(ok & (np.abs(np.linalg.det(r) - 1.0) <= tol) & np.all(np.isfinite(r), axis=(-2, -1)))


def psi(r: ArrayLike, r_d: ArrayLike) -> Array:
    """Configuration error function Psi(R, R_d) = tr(I - R_d^T R) / 2 (eq. 2.39)."""
    r = np.asarray(r, dtype=float)
    r_d = np.asarray(r_d, dtype=float)
    # tr(R_d^T R) = sum_ij R_d[i,j] R[i,j]: no matrix product needed.
    return 0.5 * (3.0 - np.einsum("...ij,...ij->...", r_d, r))


def euler_zyx_from_rotation(r: ArrayLike) -> Array:
    """(roll phi, pitch theta, yaw psi) with R = Rz(psi) Ry(theta) Rx(phi) (A.1.4, eq. A.2)."""
    r = np.asarray(r, dtype=float)
    phi = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    theta = -np.arcsin(np.clip(r[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return np.stack([phi, theta, yaw], axis=-1)


def rotation_from_euler_zyx(euler: ArrayLike) -> Array:
    """R = Rz(psi) Ry(theta) Rx(phi) from (phi, theta, psi) (A.1.2, eq. A.1)."""
    e = np.asarray(euler, dtype=float)
    cf, sf = np.cos(e[..., 0]), np.sin(e[..., 0])
    ct, st = np.cos(e[..., 1]), np.sin(e[..., 1])
    cp, sp = np.cos(e[..., 2]), np.sin(e[..., 2])
    out = np.empty(e.shape[:-1] + (3, 3))
    out[..., 0, 0] = cp * ct
    out[..., 0, 1] = cp * st * sf - sp * cf
    out[..., 0, 2] = cp * st * cf + sp * sf
    out[..., 1, 0] = sp * ct
    out[..., 1, 1] = sp * st * sf + cp * cf
    out[..., 1, 2] = sp * st * cf - cp * sf
    out[..., 2, 0] = -st
    out[..., 2, 1] = ct * sf
    out[..., 2, 2] = ct * cf
    return out


def axis_angle_from_rotation(r: ArrayLike) -> tuple[Array, Array]:
    """Unit axis and angle in [0, pi] of R (A.1.5, eq. A.3); axis e3 for the identity."""
    r = np.asarray(r, dtype=float)
    cos_t = np.clip(0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    v = vee(r)  # = axis * sin(angle)
    sin_t = np.linalg.norm(v, axis=-1)
    # atan2 is accurate over the whole range (arccos loses half the digits near 0 and pi).
    angle = np.arctan2(sin_t, cos_t)
    axis = np.where(sin_t[..., None] > 1e-9, v / np.maximum(sin_t, 1e-300)[..., None], 0.0)
    # Near angle = pi the skew part vanishes: read the axis off the symmetric part,
    # (R + R^T)/2 - cos(t) I = (1 - cos t) a a^T, and take its sign from the skew part.
    near_pi = (sin_t <= 1e-6) & (cos_t < 0.0)
    if np.any(near_pi):
        sym = 0.5 * (r + np.swapaxes(r, -1, -2)) - cos_t[..., None, None] * np.eye(3)
        diag = np.clip(np.diagonal(sym, axis1=-2, axis2=-1), 0.0, None)
        k = np.argmax(diag, axis=-1)
        col = np.take_along_axis(sym, k[..., None, None].repeat(3, axis=-1), axis=-2)[..., 0, :]
        col = col / np.maximum(np.linalg.norm(col, axis=-1, keepdims=True), 1e-300)
        col = np.where(np.sum(col * v, axis=-1, keepdims=True) < 0.0, -col, col)
        axis = np.where(near_pi[..., None], col, axis)
    identity = (sin_t <= 1e-9) & (cos_t >= 0.0)
    axis = np.where(identity[..., None], np.array([0.0, 0.0, 1.0]), axis)
    return axis, angle


def rotation_from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> Array:
    """Rodrigues' formula R = I + sin(t) a^ + (1 - cos(t)) a^2 (A.1.5)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    return exp_so3(a * np.asarray(angle, dtype=float)[..., None])


def quaternion_from_rotation(r: ArrayLike) -> Array:
    """Unit quaternion (x, y, z, w), w >= 0, ROS order (geometry_msgs/Quaternion)."""
    r = np.asarray(r, dtype=float)
    tr = np.trace(r, axis1=-2, axis2=-1)
    # Shepperd's method: pick the largest of 4 candidates for numerical stability.
    cands = np.stack(
        [1.0 + 2.0 * r[..., 0, 0] - tr, 1.0 + 2.0 * r[..., 1, 1] - tr, 1.0 + 2.0 * r[..., 2, 2] - tr, 1.0 + tr],
        axis=-1,
    )
    k = np.argmax(cands, axis=-1)
    q = np.empty(r.shape[:-2] + (4,))
    s = 0.5 * np.sqrt(np.maximum(np.take_along_axis(cands, k[..., None], axis=-1)[..., 0], 1e-300))
    inv = 0.25 / s
    x = np.select(
        [k == 0, k == 1, k == 2, k == 3],
        [
            s,
            (r[..., 0, 1] + r[..., 1, 0]) * inv,
            (r[..., 0, 2] + r[..., 2, 0]) * inv,
            (r[..., 2, 1] - r[..., 1, 2]) * inv,
        ],
    )
    y = np.select(
        [k == 0, k == 1, k == 2, k == 3],
        [
            (r[..., 0, 1] + r[..., 1, 0]) * inv,
            s,
            (r[..., 1, 2] + r[..., 2, 1]) * inv,
            (r[..., 0, 2] - r[..., 2, 0]) * inv,
        ],
    )
    z = np.select(
        [k == 0, k == 1, k == 2, k == 3],
        [
            (r[..., 0, 2] + r[..., 2, 0]) * inv,
            (r[..., 1, 2] + r[..., 2, 1]) * inv,
            s,
            (r[..., 1, 0] - r[..., 0, 1]) * inv,
        ],
    )
    w = np.select(
        [k == 0, k == 1, k == 2, k == 3],
        [
            (r[..., 2, 1] - r[..., 1, 2]) * inv,
            (r[..., 0, 2] - r[..., 2, 0]) * inv,
            (r[..., 1, 0] - r[..., 0, 1]) * inv,
            s,
        ],
    )
    q[..., 0], q[..., 1], q[..., 2], q[..., 3] = x, y, z, w
    q *= np.where(q[..., 3:4] < 0.0, -1.0, 1.0)
    return q


def rotation_from_quaternion(q: ArrayLike, *, normalise: bool = False, tol: float = 1e-3) -> Array:
    """R from a quaternion (x, y, z, w).

    A quaternion whose norm differs from 1 by more than ``tol`` is refused with a
    ValueError unless ``normalise`` is set: a pose with a non-unit quaternion is a
    corrupted pose, and silently normalising it would hide the fault.
    """
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1)
    if not np.all(np.isfinite(q)):
        raise ValueError("quaternion: contains a non-finite value")
    if not normalise and np.any(np.abs(n - 1.0) > tol):
        raise ValueError(f"quaternion: norm {np.max(np.abs(n - 1.0)) + 1.0:.6g} is not 1 (tolerance {tol})")
    if np.any(n < 1e-12):
        raise ValueError("quaternion: zero norm")
    q = q / n[..., None]
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out
