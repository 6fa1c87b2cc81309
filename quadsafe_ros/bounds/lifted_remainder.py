"""The nonlinear remainder of the lifted loop in a hover: its exact form and its lemmas (``docs/loop_bounds.md`` (L43)-(L52)).

The lifted model of :mod:`quadsafe_ros.bounds.loop_lifted` is linear; the loop as flown differs from
it by the remainder (L38). For a hover reference (p_d, yaw_d constant; the world frame turned so that
yaw_d = 0, which changes nothing: gravity is along e3 and every x-y input bound of the lifted bound is
a ball) with the lifted coordinates *taken as the true quantities* (x-pitch: theta = b3_x, omega = w_y;
y-roll: theta = b3_y, omega = -w_x, torque -tau_x), the remainder is exactly (L43):

    force (N):      r_F,xy = m (F_d . b3^ - g) b3_xy,   r_F,z = m ((F_d . b3^) b3_z - g - fb_z)
    rate (rad/s):   r_R    = (b3'_x - w_y, b3'_y + w_x),        b3' = R (w x e3)
    torque (N m):   r_T    = -kR (e_R,y - b3^_x + fb_x/g, -e_R,x - b3^_y + fb_y/g) + (c_y, -c_x)

with F_d = g e3 + fb the firmware's desired acceleration (fb the force feedback of the lifted model),
b3^ = R exp(hat(n)) e3 the firmware's thrust axis (the attitude estimate: the true attitude times the
last pose's attitude error, A6'), e_R the firmware's attitude error against its R_d, and
c = w^ x J w^ - w x J w the gyro error's part of the gyroscopic term (the firmware adds w^ x J w^,
the plant subtracts w x J w). The attitude noise enters the lifted model exactly as
n_att = b3^_xy - b3_xy (a ball of radius 2 sin(|n|/2) <= eta_R, L44).

The functions here are the lemmas' bounds, each checked against brute force in
``tests/test_lifted_remainder.py``; :func:`exact_remainders` is the decomposition itself (the test
checks it against the firmware's Lee law and the rigid body). The closure of the remainder (the
time-varying small-gain fixed point) is :mod:`quadsafe_ros.bounds.lifted_closure` (L58)-(L66).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.bounds.loop_lifted import LiftedGains
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.values import Array

__all__ = [
    "exact_remainders",
    "firmware_desired_attitude",
    "twist_angle",
    "noise_tilt_bound",
    "one_minus_cos_tilt",
    "force_remainder_bound",
    "rate_remainder_bound",
    "rate_remainder_split",
    "attitude_error_remainder",
    "desired_twist",
    "desired_direction_error",
    "gyro_cross_bound",
    "torque_remainder_bound",
    "twist_rate_remainder_bound",
    "yaw_error_remainder",
    "swing_product_twist_bound",
    "twist_lipschitz_bound",
    "causal_response",
    "YawGains",
    "yaw_gains",
]

E3 = np.array([0.0, 0.0, 1.0])

Num = Any
"""A float or an array of them: the bounds below are elementwise (numpy), so a whole tube is bounded at once."""


def firmware_desired_attitude(F_d: ArrayLike) -> Array:
    """R_d of ``controller_lee.c`` for yaw_d = 0: z = F_d/||F_d||, y = z x e1 / ||z x e1||, x = y x z."""
    z = np.asarray(F_d, dtype=float) / float(np.linalg.norm(F_d))
    y = np.cross(z, [1.0, 0.0, 0.0])
    y = y / float(np.linalg.norm(y))
    return np.stack([np.cross(y, z), y, z], axis=1)


def _swing(b: Array) -> Array:
    """The rotation about e3 x b by angle(e3, b): the least rotation taking e3 to the unit vector b (b_z > -1)."""
    k = np.array([-b[1], b[0], 0.0])
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + b[2])


def twist_angle(R: ArrayLike) -> float:
    """The twist psi of the swing-twist decomposition R = S(b3) Rz(psi) (L49), in (-pi, pi]."""
    Ra = np.asarray(R, dtype=float)
    T = _swing(Ra[:, 2]).T @ Ra
    return float(math.atan2(T[1, 0], T[0, 0]))


def exact_remainders(
    R: ArrayLike, w: ArrayLike, n_R: ArrayLike, n_g: ArrayLike, fb: ArrayLike, J: ArrayLike, g: float, m: float,
    kR: float, kw: float,
) -> dict[str, Array]:  # fmt: skip
    """The remainder (L43) of the hover loop at one instant, in the lifted coordinates; also the linear torque.

    ``R``, ``w`` the true attitude and body rates, ``n_R`` the attitude estimate's error (R^ = R exp(hat(n_R))),
    ``n_g`` the gyro's (w^ = w + n_g), ``fb`` the firmware's F_d - g e3. Returns ``F`` (3,) N, ``rate`` (2,)
    rad/s, ``T`` (2,) N m, ``tau_lin`` (2,) (the lifted model's torque pair), ``n_att`` (2,) (b3^_xy - b3_xy).
    """
    Ra, wa, fba = (np.asarray(a, dtype=float) for a in (R, w, fb))
    Ja = np.asarray(J, dtype=float)
    wh = wa + np.asarray(n_g, dtype=float)
    Rh = Ra @ exp_so3(np.asarray(n_R, dtype=float))
    b3, b3h = Ra[:, 2], Rh[:, 2]
    F_d = g * E3 + fba
    Rd = firmware_desired_attitude(F_d)
    E = Rd.T @ Rh - Rh.T @ Rd
    eR = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
    c = np.cross(wh, Ja @ wh) - np.cross(wa, Ja @ wa)
    fdot = float(F_d @ b3h)
    F = m * np.array([(fdot - g) * b3[0], (fdot - g) * b3[1], fdot * b3[2] - g - fba[2]])
    b3dot = Ra @ np.cross(wa, E3)
    rate = np.array([b3dot[0] - wa[1], b3dot[1] + wa[0]])
    T = -kR * np.array([eR[1] - b3h[0] + fba[0] / g, -eR[0] - b3h[1] + fba[1] / g]) + np.array([c[1], -c[0]])
    tau_lin = np.array([-kR * (b3h[0] - fba[0] / g) - kw * wh[1], -kR * (b3h[1] - fba[1] / g) - kw * (-wh[0])])
    return {"F": F, "rate": rate, "T": T, "tau_lin": tau_lin, "n_att": b3h[:2] - b3[:2], "eR": eR}


def noise_tilt_bound(eta: float) -> float:
    """(L44) ||b3^ - b3|| = ||(exp(hat(n)) - I) e3|| <= 2 sin(|n|/2) <= eta for |n| <= eta <= pi."""
    return 2.0 * math.sin(0.5 * min(eta, math.pi))


def one_minus_cos_tilt(s: Num) -> Num:
    """(L45) 1 - b3_z = s^2 / (1 + sqrt(1 - s^2)) for s = ||b3_xy|| <= 1 and b3_z >= 0 (exact)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s / (1.0 + np.sqrt(1.0 - s * s))


def force_remainder_bound(s: Num, s_hat: Num, fb_xy: Num, fb_z: Num, g: Num, m: Num) -> tuple[Num, Num]:
    """(L46) (||r_F,xy||, |r_F,z|) given ||b3_xy|| <= s, ||b3^_xy|| <= s_hat, ||fb_xy||, |fb_z| (b3_z, b3^_z >= 0).

    F_d . b3^ - g = fb_z b3^_z + fb_xy . b3^_xy - g (1 - b3^_z); (F_d . b3^) b3_z - g - fb_z =
    (g + fb_z)(b3^_z b3_z - 1) + (fb_xy . b3^_xy) b3_z, and 1 - b3^_z b3_z <= (1 - b3^_z) + (1 - b3_z).
    """
    c, ch = one_minus_cos_tilt(s), one_minus_cos_tilt(s_hat)
    mag = abs(fb_z) + fb_xy * s_hat + g * ch
    return m * mag * s, m * ((g + abs(fb_z)) * (c + ch) + fb_xy * s_hat)


def rate_remainder_bound(angle_R: float, w_xy: float) -> float:
    """(L47) ||r_R|| <= ||(R - I)(w_y, -w_x, 0)|| <= 2 sin(angle(R)/2) ||w_xy||."""
    return 2.0 * math.sin(0.5 * min(angle_R, math.pi)) * w_xy


def rate_remainder_split(alpha: Num, psi: Num, w_xy: Num) -> Num:
    """(L47b) With R = S Rz(psi) (L49): ||r_R|| <= (2 sin(|psi|/2) + 1 - cos(alpha)) ||w_xy||, alpha = arccos(b3_z).

    (R - I) v = S (Rz v - v) + (S - I) v for the horizontal v = w x e3; ||Rz v - v|| = 2 sin(|psi|/2) ||v||, and S
    (a rotation by alpha about a horizontal axis k) keeps a horizontal v's horizontal part at
    cos(alpha) v + (1 - cos alpha)(k . v) k: the tilt enters at second order, only the twist at first.
    """
    return (2.0 * np.sin(0.5 * np.minimum(np.abs(psi), math.pi)) + 1.0 - np.cos(alpha)) * w_xy


def attitude_error_remainder(phi: Num) -> Num:
    """(L48) For E = exp(hat(phi)), e = vee(E - E^T)/2, u = E e3 - e3: ||(e_y - u_x, e_x + u_y)|| <= (1 - cos|phi|)/2.

    Exactly (1 - cos|phi|) |phi_z| ||phi_xy|| / |phi|^2 (the symmetric part of E's off-diagonal), and
    |phi_z| ||phi_xy|| <= |phi|^2 / 2.
    """
    return 0.5 * (1.0 - np.cos(np.minimum(phi, math.pi)))


def desired_twist(s_d: Num) -> Num:
    """(L49b) The twist of the firmware's R_d (yaw_d = 0) for a desired axis z with ||z_xy|| <= s_d < 1, z_z > 0.

    Exactly sin psi_d = -z_x z_y / (sqrt(1 - z_x^2)(1 + z_z)) with cos psi_d > 0; |z_x z_y| <= s_d^2/2 and
    sqrt(1 - z_x^2) >= z_z give |psi_d| <= arcsin(s_d^2 / (2 z_z (1 + z_z))).
    """
    zz = np.sqrt(np.maximum(1.0 - s_d * s_d, 0.0))
    with np.errstate(divide="ignore"):
        return np.arcsin(np.minimum(1.0, s_d * s_d / (2.0 * zz * (1.0 + zz))))


def desired_direction_error(fb_xy: Num, fb: Num, g: Num) -> Num:
    """(L50) ||F_d,xy/||F_d|| - fb_xy/g|| = ||fb_xy|| |g - ||F_d||| / (g ||F_d||) <= ||fb_xy|| |fb| / (g (g - |fb|))."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(fb < g, fb_xy * fb / (g * (g - fb)), math.inf)


def gyro_cross_bound(J_xy: Num, J_z: Num, w_z: Num, w_xy: Num, eta_g: Num) -> Num:
    """(L51) J = diag(a, a, c): w x J w = (c - a) w_z (w_y, -w_x, 0), so the gyro error's part is at most
    |c - a| (|w^_z| ||n_xy|| + |n_z| ||w_xy||) <= |c - a| eta_g (sqrt(2) (|w_z| + eta_g) + ||w_xy||) (n per axis <= eta_g)."""
    return abs(J_z - J_xy) * eta_g * (math.sqrt(2.0) * (np.abs(w_z) + eta_g) + w_xy)


def torque_remainder_bound(kR: Num, s: Num, psi: Num, eta_R: Num, fb_xy: Num, fb: Num, g: Num, gyro: Num) -> Num:
    """(L52) ||r_T|| from the tube: ||b3_xy|| <= s, the twist |psi(R)| <= psi, ||fb_xy||, ||fb|| (< g), |n_R| <= eta_R.

    ||r_T|| <= kR [(1 - cos phi)/2 + 2 sin(theta_d/2) ||b3^ - b3d|| + (L50)] + gyro, with
    phi = angle(R_d, R^) <= theta_d + angle(R) + eta_R, angle(R) <= arcsin(s) + psi (swing-twist, L49),
    theta_d = angle(R_d) <= arcsin(s_d) + psi_d (L49b), s_d = ||b3d_xy|| <= fb_xy / (g - fb),
    ||b3^ - b3d|| <= noise (L44) + ||b3 - e3|| + ||e3 - b3d|| (chords 2 sin(angle/2)). (L52b) The first term is
    exactly |e_z| ||e_xy|| / (1 + cos phi) (L48 with e = sin|phi| k); |e_z| <= |psi_E| <= psi + eta_R + |psi_d| +
    |chi| + |chi_2| (L54, L55) and ||e_xy|| <= ||v|| + (1 - cos phi)/2: the smaller of the two holds.
    """
    ok = fb < g
    with np.errstate(divide="ignore", invalid="ignore"):
        s_d = np.where(ok, np.minimum(fb_xy / np.where(ok, g - fb, 1.0), 1.0), 1.0)
    a_R = np.arcsin(np.minimum(s, 1.0)) + psi
    a_d = np.arcsin(s_d)
    theta_d = a_d + desired_twist(s_d)
    phi = np.minimum(theta_d + a_R + eta_R, math.pi)
    v = noise_tilt_bound(eta_R) + 2.0 * np.sin(0.5 * np.arcsin(np.minimum(s, 1.0))) + 2.0 * np.sin(0.5 * a_d)
    crude = attitude_error_remainder(phi)
    # (L52b) exactly |e_z| ||e_xy|| / (1 + cos|phi|): the yaw error (L54, L55) times the tilt error
    a_tilt = np.arcsin(np.minimum(s, 1.0))
    a_hat = np.arcsin(np.minimum(s + noise_tilt_bound(eta_R), 1.0))
    yaw_err = (
        psi + eta_R + desired_twist(s_d) + swing_product_twist_bound(a_d, a_hat)
        + swing_product_twist_bound(a_tilt, eta_R)
    )  # fmt: skip
    fine = yaw_err * (v + crude) / (1.0 + np.cos(phi))
    d = np.minimum(crude, fine) + 2.0 * np.sin(0.5 * np.minimum(theta_d, math.pi)) * v
    return np.where(ok, kR * (d + desired_direction_error(fb_xy, fb, g)) + gyro, math.inf)


# ---------------------------------------------------------------- the yaw axis (L53)-(L56)


def twist_rate_remainder_bound(alpha: Num, w_xy: Num) -> Num:
    """(L53) The twist's kinematics: psi' = w_z + rho, |rho| <= tan(alpha/2) ||w_xy||, alpha = arccos(b3_z) < pi.

    With q = (q_w, q_x, q_y, q_z) the attitude's unit quaternion (q' = q (0, w)/2), psi = 2 atan2(q_z, q_w) and
    psi' - w_z = [(q_z q_x - q_w q_y) w_x + (q_w q_x + q_z q_y) w_y] / (q_w^2 + q_z^2); the coefficient vector has
    the norm sqrt(q_x^2 + q_y^2) / sqrt(q_w^2 + q_z^2) = tan(alpha/2).
    """
    return np.tan(0.5 * np.minimum(alpha, math.pi - 1e-12)) * w_xy


def yaw_error_remainder(alpha_E: Num, psi_E: Num) -> Num:
    """(L54) For E = S Rz(psi_E) (swing angle alpha_E): e_R,z = (E_21 - E_12)/2 = cos^2(alpha_E/2) sin(psi_E) exactly,
    so |e_R,z - psi_E| <= (|psi_E| - sin|psi_E|) + sin^2(alpha_E/2) |psi_E| (|psi_E| <= pi)."""
    a = np.abs(psi_E)
    return (a - np.sin(a)) + np.sin(0.5 * alpha_E) ** 2 * a


def swing_product_twist_bound(alpha_1: Num, alpha_2: Num) -> Num:
    """(L55) The twist chi of S_1^T S_2 for swings of angles alpha_1, alpha_2 (< pi): with s_k = sin(alpha_k/2),
    c_k = cos(alpha_k/2), tan(chi/2) = -(a x b)_z / (c_1 c_2 + a . b) (a, b the quaternions' horizontal parts,
    |a| = s_1, |b| = s_2), so |chi| <= 2 atan(s_1 s_2 / (c_1 c_2 - s_1 s_2)) while s_1 s_2 < c_1 c_2."""
    s1, s2 = np.sin(0.5 * np.asarray(alpha_1)), np.sin(0.5 * np.asarray(alpha_2))
    c1, c2 = np.cos(0.5 * np.asarray(alpha_1)), np.cos(0.5 * np.asarray(alpha_2))
    den = c1 * c2 - s1 * s2
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0.0, 2.0 * np.arctan(s1 * s2 / np.where(den > 0.0, den, 1.0)), math.inf)


def twist_lipschitz_bound(angle: float, alpha_max: float) -> float:
    """(L56) |psi(R exp(hat(phi))) - psi(R)| <= |phi| / cos(alpha_max/2), alpha_max the largest swing angle on the path
    R exp(t hat(phi)), t in [0, 1] (at most alpha(R) + |phi|): integrate (L53) with the constant body rate phi
    (|phi_z| + tan(alpha/2) |phi_xy| <= |phi| / cos(alpha/2), Cauchy-Schwarz)."""
    return math.inf if alpha_max >= math.pi else angle / math.cos(0.5 * alpha_max)


# ---------------------------------------------------------------- (L57.2) time-varying remainder envelopes


def causal_response(G: LiftedGains, axis: str, out: str, symbol: str, R: ArrayLike) -> Array:
    """(L57.2) A bound of ``out``'s response, per tick, to a remainder ``symbol`` of time-varying size.

    ``R`` (n, N): a bound of the remainder on each tick interval [t_i, t_i + delta) of the periods 0 .. n - 1
    (n at most the horizon H; the remainder zero before t = 0). With K = ``G.lag[axis][out][symbol]`` the bound at
    tick (k, p) is sum_{r >= 1} K[r, p] max_q R[k - r, q] + K[0, p] max_{q < p} R[k, q]: the triangle inequality
    slot by slot (each slot's |impulse response| times its bound, L37), the slots of one input period
    bounded by that period's largest R, and row 0 holding only the earlier phases (causality). So the bound
    at a tick uses R on the intervals before it only: what the first-exit argument needs. Direct convolution
    (no FFT); K carries LIFT_MARGIN.
    """
    K = G.lag[axis][out][symbol]
    Ra = np.asarray(R, dtype=float)
    n, N = Ra.shape
    if K.shape[1] != N or not 1 <= n <= K.shape[0] - 1:
        raise ValueError(f"R must have shape (n, {K.shape[1]}) with 1 <= n <= {K.shape[0] - 1}")
    if np.any(Ra < 0.0) or not np.all(np.isfinite(Ra)):
        raise ValueError("R must be finite and nonnegative")
    run = np.zeros_like(Ra)
    run[:, 1:] = np.maximum.accumulate(Ra, axis=1)[:, :-1]
    resp = K[0][None, :] * run
    Rmax = Ra.max(axis=1)
    for p in range(N):
        resp[1:, p] += np.convolve(K[1:n, p], Rmax[: n - 1])[: n - 1]
    return resp


# ---------------------------------------------------------------- (L57.1) the yaw loop on the tick grid


@dataclass(frozen=True, eq=False)
class YawGains:
    """The yaw loop lifted on the firmware's tick grid (L57.1): psi' = w_z + rho, J_zz w_z' = tau_z held per tick,
    tau_z = -kR (psi + nu + e) - kw (w_z + n_g,z) (the attitude estimate is current: no latency, A6').

    ``kernel[out][symbol]`` (n,) the |impulse response| of ``out`` ("psi", "wz") at lag k ticks per unit of the
    input (symbols "nu" yaw noise, "n_g" gyro z, "t_rem" torque remainder N m, "r_rem" rate remainder rad/s with
    its kick), raised by LIFT_MARGIN; ``tail[out][symbol]`` bounds the sum beyond the grid; ``free[out]``
    (n, 2) the response to unit (psi(0), w_z(0)); ``radius`` the tick map's spectral radius.
    """

    kernel: dict[str, dict[str, Array]]
    tail: dict[str, dict[str, float]]
    free: dict[str, Array]
    radius: float
    free_tail: dict[str, float] = field(default_factory=dict)
    """``free_tail[out]`` bounds ||e_out^T A^k|| for every k >= the grid's length (the free response beyond it)."""

    def l1(self, out: str, symbol: str) -> float:
        """The whole l1 gain (L37): the grid's sum plus its tail."""
        return float(self.kernel[out][symbol].sum()) + self.tail[out][symbol]


def yaw_gains(kR: float, kw: float, J_zz: float, delta: float, ticks: int = 4096) -> YawGains:
    """The yaw loop's kernels (L57.1) on ``ticks`` ticks of ``delta`` and a verified geometric tail (as L39)."""
    from scipy.linalg import expm

    from quadsafe_ros.bounds.loop_lifted import LIFT_MARGIN, _split_continuous, _zoh

    Ac = np.array([[0.0, 1.0], [0.0, 0.0]])
    Ad = expm(Ac * delta)
    G_tau = _zoh(Ac, np.array([0.0, 1.0 / J_zz]), delta)[1]
    G_r, kick = _split_continuous(Ac, np.array([1.0, 0.0]), delta)
    A = Ad + np.outer(G_tau, [-kR, -kw])
    radius = float(np.max(np.abs(np.linalg.eigvals(A))))
    if not radius < 1.0:
        raise ValueError(f"the yaw loop is not stable on the tick grid (radius {radius:.6f})")
    cols = {"nu": [-kR * G_tau], "n_g": [-kw * G_tau], "t_rem": [G_tau], "r_rem": [G_r, kick[0] * np.eye(2)[0]]}
    cols["r_rem"].append(kick[1] * np.eye(2)[1])
    P = np.empty((ticks, 2, 2))
    P[0] = np.eye(2)
    for k in range(1, ticks):
        P[k] = A @ P[k - 1]
    kappa = float(np.linalg.norm(A @ P[-1], 2))  # ||A^ticks||
    if not kappa < 1.0:
        raise ValueError("the yaw loop's tail does not contract on the grid: use more ticks")
    kernel: dict[str, dict[str, Array]] = {}
    tail: dict[str, dict[str, float]] = {}
    for o, row in (("psi", 0), ("wz", 1)):
        kernel[o], tail[o] = {}, {}
        for sym, cl in cols.items():
            # the input at tick m acts on z_{m+1}: the response at lag k >= 1 is [A^(k-1) b]_row
            kern = np.zeros(ticks + 1)
            for b in cl:
                kern[1:] += np.abs(P[:, row, :] @ b)
            kernel[o][sym] = kern * (1.0 + LIFT_MARGIN)
            G_sum = float(np.sum(np.linalg.norm(P[:, row, :], axis=1)))
            tail[o][sym] = (
                (1.0 + LIFT_MARGIN) * kappa / (1.0 - kappa) * G_sum * sum(float(np.linalg.norm(b)) for b in cl)
            )
    free = {o: P[:, row, :].copy() for o, row in (("psi", 0), ("wz", 1))}
    # beyond the grid: e_row^T A^(m T + j) = (e_row^T A^j) (A^T)^m, so its norm is at most kappa max_j ||e_row^T A^j||
    free_tail = {o: kappa * float(np.max(np.linalg.norm(P[:, row, :], axis=1))) for o, row in (("psi", 0), ("wz", 1))}
    return YawGains(kernel, tail, free, radius, free_tail)
