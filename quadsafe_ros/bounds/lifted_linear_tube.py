"""The linear tube of the lifted loop (``docs/loop_bounds.md`` (L40), (L41)): free responses of the certified set and input sums.

Shared by the lifted bound (:mod:`quadsafe_ros.bounds.loop_lifted_bounds`) and the hover closure
(:mod:`quadsafe_ros.bounds.lifted_closure`): the worst free response of an output over the certified
initial set (4.62) through the linearised map (L40), and the sums over the input symbols of their
bound times the weighted l1 norms (L37), per axis.
"""

from __future__ import annotations

import math

import numpy as np

from quadsafe_ros.bounds.loop_envelopes import Inadmissible
from quadsafe_ros.bounds.loop_lifted import LIFT_MARGIN, SETPOINT_QUANTUM, LiftedGains
from quadsafe_ros.bounds.loop_measurements import MotionLimits
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.values import Array

__all__ = ["COMPONENT_SYMBOLS", "input_bounds", "free_maps", "free_response", "input_sums"]

COMPONENT_SYMBOLS = ("eta_p", "eta_g", "quantum")
"""Input symbols bounded per component (LoopParams: position_noise, gyro_noise per axis; the setpoint's rounding);
the others are balls."""


def input_bounds(loop: LoopParams, motion: MotionLimits) -> dict[str, float]:
    """The bound of each input symbol (L36): the loop's noise bounds and the motion limits (A8, A12)."""
    if motion.speed is None:
        raise Inadmissible("motion.speed", "the lifted bound needs a bound on the reference's speed (motion.speed)")
    return {
        "eta_p": loop.position_noise,
        "eta_R": loop.attitude_noise,
        "eta_g": loop.gyro_noise,
        "quantum": 0.5 * SETPOINT_QUANTUM,
        "jerk": motion.jerk,
        "jerk_ff": motion.jerk,
        "jerk_kick": motion.jerk,
        "speed": float(motion.speed),
        "accel": motion.accel,
    }


def free_maps(ub: UniformBounds) -> tuple[Array, Array, float, float, float]:
    """(T, M2^-1/2, ER0, EW0 / sqrt(J_xx), sqrt(V1_bar)): the certified set (4.62) in the lifted axis's coordinates (L40).

    Columns of T: (e_p, e_v, e_R, e_w) -> (e_p, e_v, e_theta, w) per horizontal axis, linearised about
    hover (A11: the reference at rest at t = 0): theta = e_R + theta_d, theta_d = -(kp e_p + kv e_v)/(m g)
    (2.28), w = e_w + theta_d' with the model's e_v' = g theta (2.26).
    """
    veh = ub.vehicle
    m, g = veh.mass, veh.gravity
    kp, kv = ub.gains.kp, ub.gains.kv
    T = np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [-kp / (m * g), -kv / (m * g), 1.0, 0.0],
            [(kv / m) * kp / (m * g), -kp / (m * g) + (kv / m) * kv / (m * g), -kv / m, 1.0],
        ]
    )
    M2 = np.asarray(ub.M1p, dtype=float)[np.ix_([0, 3], [0, 3])]
    w, V = np.linalg.eigh(0.5 * (M2 + M2.T))
    Mis = (V / np.sqrt(w)) @ V.T
    iset = ub.initial_set
    s0 = iset.alpha_psi * iset.psi_bar
    ER0 = math.sqrt(s0 * (2.0 - s0))
    EW0 = math.sqrt(2.0 * ub.gains.kR * (1.0 - iset.alpha_psi) * iset.psi_bar)
    return T, Mis, ER0, EW0 / math.sqrt(float(veh.J[0, 0])), math.sqrt(ub.V1_bar)


def free_response(G: LiftedGains, ub: UniformBounds, out: str) -> tuple[Array, Array]:
    """(per unit sqrt(V1(0)) part, attitude part) of the worst free response of ``out`` (L40), (H + 1, N) each.

    V1 part: sup over sum_i z_i^T M2 z_i <= 1 of ||(a_x . z_x, a_y . z_y, a_z . z_z)|| = max over the
    axes of ||M2^-1/2 a||; attitude part (x-y only): |coefficient of e_R| ER0 + |of e_w| EW0 / sqrt(J_xx).
    """
    T, Mis, ER0, EW0, _ = free_maps(ub)
    fx = G.free["x-pitch"][out] @ T
    v1 = np.linalg.norm(fx[..., :2] @ Mis, axis=-1)
    if out in G.free["z"]:
        v1 = np.maximum(v1, np.linalg.norm(G.free["z"][out][..., :2] @ Mis, axis=-1))
    att = np.abs(fx[..., 2]) * ER0 + np.abs(fx[..., 3]) * EW0
    # beyond the horizon (L39): every unit column's response is below free_tail, so each coefficient is
    # below free_tail times the column sums of |T| (at most 1 + sum |T|)
    tail = max(G.free_tail["x-pitch"][out], G.free_tail["z"].get(out, 0.0)) * (1.0 + float(np.abs(T).sum()))
    v1[-1] = np.maximum(v1[-1], tail * float(np.linalg.norm(Mis, 2)) * 2.0)
    att[-1] = np.maximum(att[-1], tail * (ER0 + EW0))
    return v1 * (1.0 + LIFT_MARGIN), att * (1.0 + LIFT_MARGIN)


def input_sums(
    G: LiftedGains, out: str, U: dict[str, float], axes: tuple[str, ...] = ("x-pitch", "z")
) -> tuple[Array, Array, dict[str, float]]:
    """(P_xy, P_z) (H + 1, N) of (L41) and each symbol's share of sup P_xy (its l1 gain times its bound)."""
    Pxy = np.zeros(1)
    Pz = np.zeros(1)
    share: dict[str, float] = {}
    for sym, u in U.items():
        for axis, prefix in (("x-pitch", ""), ("z", "z.")):
            # the x-y pair: a ball input as it is, a per-component bound times sqrt(2); the vertical axis alone
            k = math.sqrt(2.0) if sym in COMPONENT_SYMBOLS and axis == "x-pitch" else 1.0
            cum = G.cum[axis].get(out, {})
            cx = cum.get(sym)
            if cx is None or u <= 0.0 or axis not in axes:
                continue
            term = k * u * cx
            if sym == "jerk_ff" and "sbp_accel" in cum:
                # (L37b) the same input bounded through the acceleration (summation by parts): the smaller holds
                term = np.minimum(term, U["accel"] * cum["sbp_accel"])
            if axis == "z":
                Pz = Pz + term
            else:
                Pxy = Pxy + term
            share[prefix + sym] = float(np.max(term[-1]))
    return np.broadcast_to(Pxy, _shape(G)), np.broadcast_to(Pz, _shape(G)), share


def _shape(G: LiftedGains) -> tuple[int, int]:
    return G.free["x-pitch"]["p"].shape[:2]
