"""Bounds on the loop's input errors on force and torque (``docs/loop_bounds.md``, sections 5-7).

The loop flown differs from the thesis's controller (2.23) evaluated at the true state by
d_f = f_applied - f* and d_tau = tau_applied - tau* (L2). This module bounds them from the
loop (:class:`~quadsafe_ros.parameters.LoopParams`), the gains, the vehicle, the trajectory's
motion limits and a *tube*: bounds on the tracking errors along the flight, which the loop
bounds themselves certify (the fixed point of :mod:`quadsafe_ros.bounds.loop_bounds`, L23).

Every bound is an envelope :class:`Env` c + (s - c) e^{-mu t} (L3): a persistent part c
(what remains once the initial attitude transient has decayed) and a sup s (its value at
t = 0). Envelopes add and multiply componentwise (with e^{-2 mu t} <= e^{-mu t}), and a
bound that looks back over a window of length a is the envelope shifted by e^{nu a}
(nu >= mu, here nu = beta). :func:`input_error_bounds` returns the sups (and the persistent
parts) as an :class:`InputErrorBounds`, term by term.

The chain (L17)-(L22): the derivatives of F_d and of its direction u = F_d/||F_d|| along the
tube (Lemma L18 turns them into bounds on omega_d, omega_d_dot, omega_d_ddot for the minimal
desired attitude 2.28), the estimator errors (L20), the measurement and staleness terms of
the two flight modes (L21: force, L22: torque) and the mismatch terms (L3b) that appear
because the thesis's omega_d is computed from the model's e_v_dot while the vehicle follows
the held command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

from quadsafe_ros.bounds.loop_envelopes import Env, ErrorEnvelopes, Inadmissible, InputErrorBounds, lyapunov_norms
from quadsafe_ros.bounds.loop_measurements import (
    KalmanErrorGains,
    MotionLimits,
    RateFilterGains,
    command_ages,
    kalman_error_gains,
    rate_filter_gains,
)
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.parameters import LoopParams

__all__ = [
    "LoopContext",
    "loop_context",
    "Tube",
    "ideal_tube",
    "chain",
    "errors_from_chain",
    "input_error_bounds",
    "c_dev",
]

SQRT3 = math.sqrt(3.0)


# ---------------------------------------------------------------------------
# The chain (L17)-(L22)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class LoopContext:
    """Everything the chain needs that does not change during the fixed-point iteration."""

    m: float
    kp: float
    kv: float
    kR: float
    kw: float
    lam_min: float
    lam_max: float
    J_inv_norm: float
    G_hi: float
    G_lo: float
    motion: MotionLimits
    eta_p3: float
    eta_R: float
    eta_g3: float
    a_pos: float
    a_att: float
    mode: str
    rate_source: str
    kalman: KalmanErrorGains
    kalman_weighted: float
    rate_filter: RateFilterGains | None
    nu_rate: float
    b_tau: float
    b_omega: float
    g_tau: float
    g_w: float
    p_RW: float
    tau_fb_w: float = 0.0  # max_i |kw^2 / J_i - kR|: the e_w part of d/dt(-kR e_R - kw e_w) without V2 (L19b)


def loop_context(
    bounds: UniformBounds,
    loop: LoopParams,
    motion: MotionLimits,
    estimator: VelocityEstimatorParams,
) -> LoopContext:
    """The fixed data of the chain (L16, L17, L20) for one gain choice and one loop."""
    veh = bounds.vehicle
    g = veh.gravity
    norms = lyapunov_norms(bounds)
    a_max_norm = math.sqrt(sum(a * a for a in bounds.a_max))
    ages = command_ages(loop)
    kal = kalman_error_gains(estimator, loop.pose_rate)
    # onboard, the firmware's attitude loop always uses its gyro (L16)
    rate_source = "gyro" if loop.mode == "onboard" else loop.rate_source
    return LoopContext(
        m=veh.mass,
        kp=bounds.gains.kp,
        kv=bounds.gains.kv,
        kR=bounds.gains.kR,
        kw=bounds.gains.kw,
        lam_min=norms.lam_min,
        lam_max=norms.lam_max,
        J_inv_norm=norms.J_inv_norm,
        G_hi=min(a_max_norm, g + motion.accel),
        G_lo=g - motion.accel,
        motion=motion,
        eta_p3=SQRT3 * loop.position_noise,
        eta_R=loop.attitude_noise,
        eta_g3=SQRT3 * loop.gyro_noise,
        a_pos=ages.position,
        a_att=ages.attitude,
        mode=loop.mode,
        rate_source=rate_source,
        kalman=kal,
        kalman_weighted=kal.accel_weighted(bounds.beta),
        rate_filter=rate_filter_gains(estimator, loop.pose_rate) if rate_source == "mocap" else None,
        nu_rate=bounds.beta,
        b_tau=norms.b_tau,
        b_omega=norms.b_omega,
        g_tau=norms.g_tau,
        g_w=norms.g_w,
        p_RW=norms.p_RW,
        tau_fb_w=max(abs(bounds.gains.kw**2 / j - bounds.gains.kR) for j in norms.j_eigs),
    )


class Tube(NamedTuple):
    """Bounds on the tracking errors along the flight, the input of the chain (L17).

    ``Vb`` >= ||e_v||, ``Fb`` >= ||kp e_p + kv e_v|| (sups), ``sigma`` >= sqrt(V2) (L6), (None: the linear comparison, L25, bounds e_R, e_w directly) and from
    it ``ER`` >= ||e_R||, ``EW`` >= ||e_w|| (envelopes); ``ER_cap`` >= sup ||e_R|| (< 1) and
    ``C_dev`` >= ||C(R, R_d) - I|| (both from Psi <= Psi_hat); ``df``, ``dtau`` the input errors
    assumed, ``nu`` the look-back rate and ``mu`` the decay rate of the envelopes (L3). ``E1`` >= ||e_v_dot||
    and ``F1`` >= ||d/dt (kp e_p + kv e_v)|| where the linear comparison bounds them directly (L26b);
    otherwise (L19) bounds them from Vb, Fb.
    """

    Vb: float
    Fb: float
    sigma: Env | None
    ER: Env
    EW: Env
    ER_cap: float
    C_dev: float
    df: Env
    dtau: Env
    nu: float
    mu: float
    E1: Env | None = None
    F1: Env | None = None


def c_dev(psi_hat: float) -> float:
    """||C(R, R_d) - I|| <= max(Psi, sin(theta/2)) = max(Psi_hat, sqrt(Psi_hat / 2)) for Psi <= Psi_hat (L19b).

    With R^T R_d a rotation by theta about a, C - I (2.33) is -Psi along a and has singular values
    sin(theta/2) = sqrt(Psi/2) across it.
    """
    return max(psi_hat, math.sqrt(0.5 * psi_hat))


def _tilt(F_lo: float, F_hi: float) -> tuple[float, float, float, float]:
    """(kappa, h, tan(phi/2), sin phi) for the largest tilt phi of F_d: cos phi >= F_lo/F_hi (L17)."""
    cphi = min(1.0, F_lo / F_hi)
    return math.sqrt(0.5 * (1.0 + cphi)), 1.0 + cphi, math.sqrt((1.0 - cphi) / (1.0 + cphi)), math.sqrt(1.0 - cphi**2)


def direction_jet(n_lo: float, F1: float, F2: float, F3: float = 0.0) -> tuple[float, float, float]:
    """Bounds on the norms of u^(1), u^(2), u^(3) of u = F/||F|| from ||F|| >= n_lo, ||F^(k)|| <= F_k (L18a).

    With n = ||F||: u^(1) = (F^(1) - n^(1) u)/n, u^(2) = (F^(2) - n^(2) u - 2 n^(1) u^(1))/n,
    u^(3) = (F^(3) - n^(3) u - 3 n^(2) u^(1) - 3 n^(1) u^(2))/n, and |n^(1)| <= F1,
    |n^(2)| <= ||u^(1)|| F1 + F2, |n^(3)| <= ||u^(2)|| F1 + 2 ||u^(1)|| F2 + F3 (n^(1) = u.F^(1),
    n^(2) = u^(1).F^(1) + u.F^(2), ...); ||u^(1)|| = ||(I - u u^T) F^(1)||/n <= F1/n exactly.
    """
    u1 = F1 / n_lo
    u2 = (2.0 * F2 + 3.0 * u1 * F1) / n_lo
    nddot = u1 * F1 + F2
    n3 = u2 * F1 + 2.0 * u1 * F2 + F3
    u3 = (F3 + n3 + 3.0 * nddot * u1 + 3.0 * F1 * u2) / n_lo
    return u1, u2, u3


def minimal_frame_rates(
    h: float, tan2: float, u1: float, u2: float, u3: float = 0.0
) -> tuple[float, float, float, float]:
    """(|w3|, |w3_dot|, ||omega_d_dot||, ||omega_w_ddot||) of the minimal desired attitude (2.28) (L18b, L18c).

    Its world angular velocity is omega_w = u x u^(1) + w3 u with w3 = -e3.(u x u^(1))/(1 + u_3),
    and omega_d = R_d^T omega_w, omega_d_dot = R_d^T omega_w_dot. With h = 1 + u_3 >= 1 + cos(phi)
    and |e3.(u x u^(1))| <= sin(phi) ||u^(1)||: |w3| <= tan(phi/2) ||u^(1)||, so ||omega_d|| <=
    ||u^(1)|| / cos(phi/2) (L18a); differentiating w3 = -g/h (g = e3.(u x u^(1)),
    g^(1) = e3.(u x u^(2)), h^(1) = u_3^(1)) and omega_w twice gives the rest.
    """
    lam0 = tan2 * u1
    lam1 = u2 / h + u1 * u1 / (h * h)
    Wd1 = u2 + lam1 + lam0 * u1
    lam2 = (u1 * u2 + u3) / h + 3.0 * u1 * u2 / h**2 + 2.0 * u1**3 / h**3
    Ww2 = u1 * u2 + u3 + lam2 + 2.0 * lam1 * u1 + lam0 * u2
    return lam0, lam1, Wd1, Ww2


def _chord(x: float) -> float:
    """arcsin(x) / x (>= 1) for x in [0, 1): arcsin(y) <= y arcsin(x)/x for y <= x (convexity)."""
    return 1.0 if x <= 0.0 else math.asin(x) / x


def chain(x: LoopContext, t: Tube) -> dict[str, Any]:
    """The input-error envelopes of one assumed tube (L17)-(L22), term by term (all :class:`Env`).

    Envelope arithmetic is componentwise (L3), so the chain runs twice on plain floats: first
    on the sups (where a look-back window multiplies by e^{nu a}: c + (s - c) e^{nu a} <= s
    e^{nu a}, and the constants that depend on sups are fixed), then on the persistent parts
    with those constants (larger constants in the persistent part keep the envelope valid:
    c' + (s - c') E >= c + (s - c) E for c' >= c).
    """
    consts: dict[str, float] = {}
    sup_f, sup_t, sup_o = _chain_pass(x, t, True, consts)
    per_f, per_t, per_o = _chain_pass(x, t, False, consts)
    terms = {f"f.{k}": Env(per_f[k], v) for k, v in sup_f.items()}
    terms.update({f"tau.{k}": Env(per_t[k], v) for k, v in sup_t.items()})
    df = Env(sum(per_f.values()), sum(sup_f.values()))
    dtau = Env(sum(per_t.values()), sum(sup_t.values()))
    eps_w, delta2 = Env(per_o["eps_w"], sup_o["eps_w"]), Env(per_o["delta2"], sup_o["delta2"])
    # (L4) the equivalent torque error
    eq_ff = delta2 * x.lam_max
    eq_rate = eps_w * (x.b_omega / x.b_tau)
    terms["tau.mismatch_feedforward"] = eq_ff
    terms["tau.mismatch_rate"] = eq_rate
    return {
        "df": df,
        "dtau": dtau,
        "eps_w": eps_w,
        "delta2": delta2,
        "dtau_eq": dtau + eq_ff + eq_rate,
        "terms": terms,
        "eta_v": Env(per_o["eta_v"], sup_o["eta_v"]),
        "eta_w": Env(per_o["eta_w"], sup_o["eta_w"]),
    }


def _chain_pass(
    x: LoopContext, t: Tube, sup: bool, consts: dict[str, float]
) -> tuple[dict[str, float], dict[str, float], dict[str, float]]:
    """One pass of the chain: sups (``sup``) or persistent parts; see :func:`chain` for the equations' numbers.

    Returns the force terms, the torque terms and the other pieces (eps_w, delta2, eta_v, eta_w).
    """
    m, kp, kv, kR, kw = x.m, x.kp, x.kv, x.kR, x.kw
    lmin, lmax = x.lam_min, x.lam_max
    mo = x.motion
    nu = t.nu

    def val(e: Env) -> float:
        return e.s if sup else e.c

    def back(v: float, a: float) -> float:
        """The bound over the window [t - a, t] (L3)."""
        return v * math.exp(nu * a) if sup else v

    # (L17) the desired force stays in a cone around e3
    F_hi = m * x.G_hi + t.Fb
    F_lo = m * x.G_lo - t.Fb
    if not F_lo > 0.0:
        raise Inadmissible(
            "thrust",
            f"the desired force can vanish or point down: m (g - accel) = {m * x.G_lo:.4g} N <= L_f' = {t.Fb:.4g} N",
        )
    kappa, h, tan2, sphi = _tilt(F_lo, F_hi)
    c3 = 1.0 / math.cos(0.5 * math.asin(t.ER_cap))
    ER, EW = val(t.ER), val(t.EW)
    # (L19b) joint norms over the level set of V2 where sigma >= sqrt(V2) is known; the linear
    # comparison (L25-L31) bounds e_R and e_w separately, and then the separate bounds serve
    if t.sigma is not None:
        sig = val(t.sigma)
        EREW, JW, TAU_FB = sig * sig * x.p_RW, x.g_w * sig, x.g_tau * sig
    else:
        EREW = ER * EW
        JW = x.J_inv_norm * (kR * ER + kw * EW)
        TAU_FB = kw * kR * x.J_inv_norm * ER + x.tau_fb_w * EW
    df_in, dtau_in = val(t.df), val(t.dtau)
    out: dict[str, float] = {}
    fo: dict[str, float] = {}
    to: dict[str, float] = {}

    # (L19) the derivative chain along the tube
    if t.E1 is not None and t.F1 is not None:  # (L26b) the linear comparison's own bounds
        E1 = val(t.E1)  # ||e_v_dot||
        F1 = val(t.F1) + m * mo.jerk  # ||F_d_dot|| = ||-d/dt (kp e_p + kv e_v) + m p_d^(3)||
    else:
        E1 = (t.Fb + F_hi * ER + df_in) / m  # ||e_v_dot||
        F1 = kp * t.Vb + kv * E1 + m * mo.jerk  # ||F_d_dot||
    u1 = F1 / F_lo  # ||u_dot||
    Wd0 = u1 / kappa  # ||omega_d||  (L18a)
    W0 = EW + Wd0  # ||omega||
    fdot = F1 + F_hi * (EREW + ER * Wd0)  # |d/dt (F_d . b3)|
    E2 = (fdot + F_hi * W0) / m + mo.jerk  # ||e_v_ddot||
    F2 = kp * E1 + kv * E2 + m * mo.snap  # ||F_d_ddot||
    u2 = direction_jet(F_lo, F1, F2)[1]  # ||u_ddot||
    lam0, lam1, Wd1, _ = minimal_frame_rates(h, tan2, u1, u2)  # |w3|, |w3_dot|, ||omega_d_dot||  (L18b)
    W1 = JW + x.J_inv_norm * dtau_in + W0 * Wd0 + Wd1  # ||omega_dot||  (L19b)

    # (L3b) the mismatch between the model's and the flown e_v_dot
    eps_w = df_in * kv / (m * F_lo * kappa)
    gamma = 1.0 / kappa**2 + 1.0 + 1.0 / h + sphi / h**2 + tan2
    diff = df_in * (gamma * u1 * (kv / F_lo) + ((kp + kv * kv / m) / F_lo + 3.0 * kv * F1 / F_lo**2) / kappa) / m
    delta2 = diff + eps_w * Wd0
    out["eps_w"], out["delta2"] = eps_w, delta2
    # d/dt (-kR e_R - kw e_w) along the tube (L19b): the joint norm of its feedback part
    TFB = TAU_FB + kR * t.C_dev * EW + kR * eps_w + kw * x.J_inv_norm * dtau_in + kw * delta2

    # (L20a) the velocity estimate; the true acceleration is bounded by accel + ||e_v_dot||
    kal = x.kalman
    A_true = mo.accel + E1
    noise_v = kal.noise * x.eta_p3  # sqrt(3) l1_n eta_p
    w_acc = x.kalman_weighted
    if math.isfinite(w_acc):
        eta_v = noise_v + (w_acc if sup else kal.accel) * A_true
    else:  # the filter is slower than the transient: take the transient as persistent
        if sup:
            consts["A_true"] = A_true
        eta_v = noise_v + kal.accel * consts["A_true"]
    out["eta_v"] = eta_v
    # (L20b) the body rates
    eta_w = x.eta_g3 if x.rate_source == "gyro" else _mocap_rate_error(x, W0, W1, sup, consts)
    out["eta_w"] = eta_w

    # (L21) the measured desired force and thrust direction
    dF = kp * x.eta_p3 + kv * eta_v
    fo["position_noise"] = kp * x.eta_p3
    fo["velocity_estimate"] = kv * eta_v
    fo["attitude_noise"] = F_hi * (0.5 * x.eta_R**2 + c3 * x.eta_R * ER)
    to["attitude_noise"] = kR * x.eta_R
    to["rate_error"] = kw * eta_w
    gyro_cross = 0.5 * (lmax - lmin) * (2.0 * W0 + eta_w) * eta_w  # ||w~ x J w~ - w x J w||
    if x.mode == "onboard":
        stale_F = x.a_pos * back(F1, x.a_pos)
        fo["setpoint_staleness"] = stale_F
        fo["firmware_hold"] = x.a_att * back(fdot, x.a_att)
        theta_d = _desired_attitude_angle(dF + stale_F, F_lo, F_hi, sup, consts)
        tau0dot = TFB + kw * (W0 * Wd0 + Wd1) + (lmax - lmin) * W0 * W1
        to["desired_attitude"] = kR * theta_d
        to["gyro_cross"] = gyro_cross
        to["missing_feedforward"] = kw * Wd0 + lmax * (W0 * Wd0 + Wd1)
        to["firmware_hold"] = x.a_att * back(tau0dot, x.a_att)
        return fo, to, out
    fo["staleness"] = x.a_pos * back(fdot, x.a_pos)
    theta_d, dwr, dN = _offboard_feedforward_errors(
        x, sup, consts, dF, eta_v, eta_w, ER, W0, F1, F2, fdot, u1, u2, Wd0, Wd1, F_lo, F_hi, c3, lam0, lam1
    )
    to["desired_attitude"] = kR * theta_d
    to["desired_rate"] = kw * dwr
    to["feedforward_noise"] = gyro_cross + dN
    # (L22) staleness of the whole command: d tau*/dt = feedback part + d N/dt
    fddot = F2 + 2.0 * F1 * W0 + F_hi * (W0 * W0 + W1)
    E3 = (fddot + 2.0 * fdot * W0 + F_hi * (W0 * W0 + W1)) / m + mo.snap
    F3 = kp * E2 + kv * E3 + m * mo.crackle
    u3 = direction_jet(F_lo, F1, F2, F3)[2]
    Ww2 = minimal_frame_rates(h, tan2, u1, u2, u3)[3]  # ||omega_w_ddot||  (L18c)
    Ndot = (lmax - lmin) * W0 * W1 + lmax * (W1 * Wd0 + W0 * (W0 * Wd0 + Wd1)) + lmax * (W0 * Wd1 + Ww2)
    to["staleness"] = x.a_att * back(TFB + Ndot, x.a_att)
    return fo, to, out


def _desired_attitude_angle(dF: float, F_lo: float, F_hi: float, sup: bool, consts: dict[str, float]) -> float:
    """The angle between R_d of a perturbed F_d (||dF_d|| <= dF) and R_d (L18d); constants from the sup pass."""
    if sup:
        if not dF < F_lo:
            raise Inadmissible(
                "measurement", f"the error of the measured F_d ({dF:.4g} N) reaches its smallest norm ({F_lo:.4g} N)"
            )
        kappa2, _, _, _ = _tilt(F_lo - dF, F_hi + dF)
        consts["theta_scale"] = _chord(dF / F_lo) / (F_lo * kappa2)
    return dF * consts["theta_scale"]


def _mocap_rate_error(x: LoopContext, W0: float, W1: float, sup: bool, consts: dict[str, float]) -> float:
    """(L20b) the low-passed rate of differenced noisy attitudes against the true rate."""
    rf = x.rate_filter
    assert rf is not None
    dt = rf.dt
    if sup:
        theta = W0 * dt + 2.0 * x.eta_R + W1 * dt * dt / 2.0
        if not theta < math.pi:
            raise Inadmissible("loop.pose_rate", f"the attitude changes by up to {theta:.3g} rad between poses")
        consts["gfac"] = 1.0 if theta == 0.0 else (theta / 2.0) / math.sin(theta / 2.0)
        wsum, wlag = rf.weighted(x.nu_rate)
        consts["wsum"], consts["wlag"] = wsum, wlag
        if not math.isfinite(wsum):  # the filter is slower than the transient: take it as persistent
            consts["eta_w_sup"] = (2.0 * x.eta_R + W1 * dt * dt / 2.0) * consts["gfac"] / dt + W1 * rf.lag
    if not math.isfinite(consts["wsum"]):
        return consts["eta_w_sup"]
    xi = (2.0 * x.eta_R + W1 * dt * dt / 2.0) * consts["gfac"] / dt
    if sup:
        # the raw rate of pose j spans [t_{k-j} - dt, t_{k-j}]: one more period of look-back
        return xi * consts["wsum"] * math.exp(x.nu_rate * dt) + W1 * consts["wlag"]
    return xi + W1 * rf.lag


def _offboard_feedforward_errors(
    x: LoopContext,
    sup: bool,
    consts: dict[str, float],
    dF: float,
    eta_v: float,
    eta_w: float,
    ER: float,
    W0: float,
    F1: float,
    F2: float,
    fdot: float,
    u1: float,
    u2: float,
    Wd0: float,
    Wd1: float,
    F_lo: float,
    F_hi: float,
    c3: float,
    lam0: float,
    lam1: float,
) -> tuple[float, float, float]:
    """(L22) errors of R_d, omega_d, omega_d_dot and the feed-forward of (2.23) computed from the measured state.

    Returns (angle(R_d_hat, R_d), ||R_hat^T w_w_hat - R^T w_w||, ||dN|| of the J-weighted terms).
    """
    m, kp, kv = x.m, x.kp, x.kv
    lmax = x.lam_max
    eta_R = x.eta_R
    if sup:
        if not dF < F_lo:
            raise Inadmissible(
                "measurement", f"the error of the measured F_d ({dF:.4g} N) reaches its smallest norm ({F_lo:.4g} N)"
            )
        consts["n_lo"] = F_lo - dF
        consts["chord_F"] = _chord(dF / F_lo)
        consts["kappa2"], consts["h2"], consts["tan2b"], consts["sphi2"] = _tilt(F_lo - dF, F_hi + dF)
    n_lo, kappa2, h2, tan2b, sphi2 = consts["n_lo"], consts["kappa2"], consts["h2"], consts["tan2b"], consts["sphi2"]
    thetaF = dF * consts["chord_F"] / F_lo  # angle(F_hat, F)
    theta_d = thetaF / kappa2
    Df = dF + F_hi * (0.5 * eta_R**2 + c3 * eta_R * ER)  # |f_hat - f*|
    Dfb3 = Df + F_hi * eta_R  # ||f_hat b3_hat - f* b3||
    DFdot = kp * eta_v + (kv / m) * Dfb3
    dy = DFdot / n_lo + F1 * (2.0 * thetaF + dF / F_lo) / n_lo  # ||u_dot_hat - u_dot||
    Y = u1 + dy
    dww = thetaF * Y * (1.0 + 1.0 / h2 + sphi2 / h2**2 + tan2b) + dy * (1.0 + 1.0 / h2)  # ||d omega_world||
    dwr = dww + eta_R * Wd0  # ||R_hat^T w_w_hat - R^T w_w||
    gyro_J = lmax * (eta_w * (Wd0 + dwr) + W0 * dwr)  # J (w x w_r)
    # omega_d_dot from the measured state: the second derivatives
    db3dot = eta_w + eta_R * W0
    W0h = W0 + db3dot
    dfdot = DFdot + F1 * eta_R + dF * W0h + F_hi * db3dot
    dEv1 = Dfb3 / m
    dEv2 = (dfdot + fdot * eta_R + Df * W0h + F_hi * db3dot) / m
    dF2 = kp * dEv1 + kv * dEv2
    dndot = thetaF * F1 + DFdot
    nddot = u1 * F1 + F2
    dnddot = dy * (F1 + DFdot) + u1 * DFdot + thetaF * F2 + dF2
    num_u2 = F2 + nddot + 2.0 * F1 * u1
    du2 = (dF2 + dnddot + nddot * thetaF + 2.0 * (dndot * Y + F1 * dy)) / n_lo + num_u2 * dF / (F_lo * n_lo)
    U2 = u2 + du2
    dg = thetaF * Y + dy
    dgdot = thetaF * U2 + du2
    dlam = dy / h2 + thetaF * Y * (1.0 / h2 + sphi2 / h2**2)
    dlam1 = dgdot / h2 + u2 * thetaF / h2**2 + (dg * Y + Y * dy) / h2**2 + Y * Y * thetaF * 2.0 / h2**3
    dwwdot = thetaF * U2 + du2 + dlam1 + lam1 * thetaF + dlam * Y + lam0 * dy
    dJwdot = lmax * (dwwdot + eta_R * Wd1)
    return theta_d, dwr, gyro_J + dJwdot


# ---------------------------------------------------------------------------
# Public entry point
# ---------------------------------------------------------------------------


def ideal_tube(bounds: UniformBounds, nu: float | None = None) -> Tube:
    """The tube of the thesis's bounds: L_v, L_f, and sqrt(V2) <= sqrt(V2_bar) e^{-beta t} (4.47)."""
    norms = lyapunov_norms(bounds)
    sy = math.sqrt(bounds.V2_bar)
    psi = bounds.initial_set.psi_bar
    return Tube(
        Vb=bounds.L_v,
        Fb=bounds.L_f,
        sigma=Env(0.0, sy),
        ER=Env(0.0, norms.n_R * sy),
        EW=Env(0.0, norms.n_w * sy),
        ER_cap=min(norms.n_R * sy, math.sqrt(psi * (2.0 - psi))),
        C_dev=c_dev(psi),
        df=Env(0.0),
        dtau=Env(0.0),
        nu=bounds.beta if nu is None else nu,
        mu=bounds.beta,
    )


def errors_from_chain(out: dict[str, Any], mu: float) -> InputErrorBounds:
    """Package a :func:`chain` result."""
    df: Env = out["df"]
    dtau_eq: Env = out["dtau_eq"]
    env = ErrorEnvelopes(df=df, dtau=out["dtau"], eps_w=out["eps_w"], delta2=out["delta2"], dtau_eq=dtau_eq, mu=mu)
    return InputErrorBounds(
        delta_f=df.s,
        delta_tau=dtau_eq.s,
        terms={k: v.s for k, v in out["terms"].items()},
        delta_f_persistent=df.c,
        delta_tau_persistent=dtau_eq.c,
        decay_rate=mu,
        envelopes=env,
    )


def input_error_bounds(
    bounds: UniformBounds,
    loop: LoopParams,
    *,
    motion: MotionLimits,
    estimator: VelocityEstimatorParams | None = None,
    tube: Tube | None = None,
) -> InputErrorBounds:
    """delta_f, delta_tau (L21, L22, L4) of ``loop`` for the gains of ``bounds``, term by term.

    ``tube`` bounds the tracking errors along the flight; by default the thesis's ideal-loop
    bounds (the first step of the fixed point L23: the loop's own, larger, tube is what
    :func:`~quadsafe_ros.bounds.loop_bounds.loop_bounds` iterates to). ``motion`` bounds the
    trajectory's derivatives (A8); ``estimator`` defaults to the controller's velocity estimator. Raises
    :class:`ParameterError` (``LoopNotAdmissible`` from ``loop_bounds``) where the chain's own
    conditions fail (L17: the desired force must keep pointing up).
    """
    if not isinstance(bounds, UniformBounds):
        raise ParameterError("bounds", f"must be UniformBounds, got {type(bounds).__name__}")
    if not isinstance(loop, LoopParams):
        raise ParameterError("loop", f"must be LoopParams, got {type(loop).__name__}")
    if not isinstance(motion, MotionLimits):
        raise ParameterError("motion", f"must be MotionLimits, got {type(motion).__name__}")
    ctx = loop_context(bounds, loop, motion, estimator or VelocityEstimatorParams())
    tb = tube or ideal_tube(bounds)
    try:
        out = chain(ctx, tb)
    except Inadmissible as exc:
        raise ParameterError(f"loop ({exc.quantity})", str(exc)) from None
    return errors_from_chain(out, tb.mu)
