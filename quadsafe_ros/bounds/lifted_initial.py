"""The certified initial set (4.62) in the lifted loop's coordinates, exactly (``docs/loop_bounds.md`` (L58)-(L61)).

The free response (L40) maps the thesis's errors at t = 0 (e_p, e_v, e_R, e_w; errors against the
geometric controller's R_d(0) (2.28, attitude "minimal") and omega_d(0) (2.26)) into the lifted
coordinates (b3_xy, the body-rate pair (w_y, -w_x)) through the *linearised* map
theta = e_R + theta_d, theta_d = -(kp e_p + kv e_v)_xy/(m g), omega = e_w - kp e_v,xy/(m g) - (kv/m) theta.
For a hover (A11) this module bounds the exact map's difference from it, over the whole certified set:

    ||b3_xy(0) - theta_lin|| <= D_theta,   ||(w_y, -w_x)(0) - omega_lin|| <= D_omega             (L58), (L59)

and the yaw loop's initial state (L57.1): |psi(0)| <= Psi0 (the twist of R(0), L60) and
|w_z(0)| <= W_z0 (L61). Each bound is a function of the certified set's radii only: ||F_fb|| <= F
(F_fb = kp e_p + kv e_v), ||e_v|| <= V, the rotation angle a = |log(R_d^T R)| <= A (Psi = 1 - cos a) and
||e_w,xy|| <= EWxy, |e_w,z| <= EWz; the test checks each against the exact map (hypothesis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsafe_ros.bounds.lifted_remainder import swing_product_twist_bound
from quadsafe_ros.bounds.loop_envelopes import Inadmissible
from quadsafe_ros.bounds.uniform_bounds import UniformBounds

__all__ = ["InitialMap", "initial_map_bounds", "certified_set_radii"]


@dataclass(frozen=True)
class InitialMap:
    """(L58)-(L61): ``theta`` and ``omega`` bound the exact lifted initial state's distance from the linear map
    (x-y pair, norms), ``psi`` and ``w_z`` the yaw loop's initial state; ``tilt`` bounds ||b3_xy(0)||, ``rates``
    the thesis's ||omega_d(0)||."""

    theta: float
    omega: float
    psi: float
    w_z: float
    tilt: float
    rates: float


def initial_map_bounds(
    F: float, V: float, A: float, EWz: float, kp: float, kv: float, m: float, g: float
) -> InitialMap:
    """The bounds (L58)-(L61) from the radii: ||F_fb|| <= F, ||e_v|| <= V, |phi| <= A, |e_w,z| <= EWz (hover, A11).

    With F_d = m g e3 - F_fb (2.23), u = b3d = F_d/||F_d||, alpha_d = angle(e3, u) (sin alpha_d <= s_d =
    F/(m g - F)), E = R_d^T R = exp(hat(phi)), a = |phi|, b3 = R_d E e3:

    (L58) b3_xy - theta_lin = (u_xy - theta_d) + ((E e3 - e3)_xy - e_R pair) + ((R_d - I)(E e3 - e3))_xy, so
          D_theta = F^2/(m g (m g - F)) + (1 - cos A)/2 + 4 sin(alpha_d/2) sin(A/2)   (L50, L48, L47).
    (L59) with F_dot = -kp e_v - kv e_v', m e_v' = -(I - b3 b3^T) F_d - F_fb (so ||F_dot|| <= F1 =
          kp V + kv ((m g + F) sin A + F)/m), u_dot = (I - u u^T) F_dot/||F_d|| (||u_dot|| <= U1 = F1/(m g - F)),
          omega_d = (-b2d . u_dot, b1d . u_dot, w3), |w3| <= tan(alpha_d/2) U1, w = e_w + E^T omega_d:
          D_omega = (kv/m) D_theta + kv |f - m g| sin(alpha_d + A)/(m^2 g) + F1 F/(m g (m g - F))
                    + F1 s_d/(m g - F) + 2 sin(alpha_d/2) U1 + 2 sin(A/2) U1/cos(alpha_d/2),
          |f - m g| <= m g (1 - cos(alpha_d + A)) + F (f = F_d . b3).
    (L60) R = S(u) S_E Rz(psi_E) (R_d = S(u) is twist-free, the minimal rotation), |psi_E| <= A (the quaternion's
          2 atan(tan(a/2) k_z)), S(u) S_E = S' Rz(chi) with |chi| by (L55): Psi0 = A + chi(alpha_d, A).
    (L61) w_z = e_w,z + omega_d,z + ((E^T - I) omega_d)_z: W_z0 = EWz + tan(alpha_d/2) U1 + 2 sin(A/2) U1/cos(alpha_d/2).
    """
    mg = m * g
    if not mg > F:
        raise Inadmissible("initial_set", f"the certified set's force feedback ||kp e_p + kv e_v|| <= {F:.4g} N "
                           f"reaches m g = {mg:.4g} N: the desired thrust direction (2.28) is undefined")  # fmt: skip
    if not 0.5 * math.pi > A:
        raise Inadmissible("initial_set", f"the certified set's attitude error angle {A:.4g} rad is not below pi/2")
    s_d = F / (mg - F)
    if not s_d < 1.0:
        raise Inadmissible("initial_set", f"the certified set's desired tilt sin alpha_d <= {s_d:.4g} is not below 1")
    ad = math.asin(s_d)
    D_th = F * F / (mg * (mg - F)) + 0.5 * (1.0 - math.cos(A)) + 4.0 * math.sin(0.5 * ad) * math.sin(0.5 * A)
    tilt_angle = min(ad + A, 0.5 * math.pi)
    F1 = kp * V + kv * ((mg + F) * math.sin(A) + F) / m
    U1 = F1 / (mg - F)
    f_dev = mg * (1.0 - math.cos(tilt_angle)) + F
    rates = U1 / math.cos(0.5 * ad)
    D_w = (
        (kv / m) * D_th + kv * f_dev * math.sin(tilt_angle) / (m * m * g) + F1 * F / (mg * (mg - F))
        + F1 * s_d / (mg - F) + 2.0 * math.sin(0.5 * ad) * U1 + 2.0 * math.sin(0.5 * A) * rates
    )  # fmt: skip
    psi0 = A + swing_product_twist_bound(ad, A)
    wz0 = EWz + math.tan(0.5 * ad) * U1 + 2.0 * math.sin(0.5 * A) * rates
    return InitialMap(D_th, D_w, psi0, wz0, math.sin(tilt_angle), rates)


def certified_set_radii(ub: UniformBounds) -> tuple[float, float, float, float, float]:
    """(F, V, A, EWxy, EWz) of the certified set (4.62): sup ||kp e_p + kv e_v||, sup ||e_v|| over V1(0) <= V1_bar
    (sqrt(V1_bar) ||M2^-1/2 a||, as L40), the angle A = arccos(1 - alpha_psi Psi_bar) (Psi = 1 - cos a, 2.39) and the
    rate error's radii EW0/sqrt(J_xx), EW0/sqrt(J_zz) (e_w^T J e_w <= EW0^2 = 2 kR (1 - alpha_psi) Psi_bar)."""
    M2 = np.asarray(ub.M1p, dtype=float)[np.ix_([0, 3], [0, 3])]
    w, Vm = np.linalg.eigh(0.5 * (M2 + M2.T))
    Mis = (Vm / np.sqrt(w)) @ Vm.T
    sx = math.sqrt(ub.V1_bar)
    F = sx * float(np.linalg.norm(Mis @ [ub.gains.kp, ub.gains.kv]))
    V = sx * float(np.linalg.norm(Mis @ [0.0, 1.0]))
    iset = ub.initial_set
    s0 = iset.alpha_psi * iset.psi_bar
    if not s0 < 1.0:
        raise Inadmissible("initial_set.psi_bar", f"alpha_psi Psi_bar = {s0:.4g} must be below 1")
    A = math.acos(1.0 - s0)
    EW0 = math.sqrt(2.0 * ub.gains.kR * (1.0 - iset.alpha_psi) * iset.psi_bar)
    J = np.asarray(ub.vehicle.J, dtype=float)
    return F, V, A, EW0 / math.sqrt(float(J[0, 0])), EW0 / math.sqrt(float(J[2, 2]))
