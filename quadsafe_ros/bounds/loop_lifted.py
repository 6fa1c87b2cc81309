"""The lifted sampled loop: hold, latency, estimator and the firmware inside the linear dynamics (``docs/loop_bounds.md`` section 11).

Sections 4-10 treat the hold, the latency and the noise as bounded input errors of the continuous
error dynamics; their worst cases compound into a loop gain above 1 for the lab loop. Here they are
part of the dynamics instead. Per axis, the loop as flown (``mode: onboard``: the firmware's Lee at
``firmware_rate`` from full-state setpoints, the pose-fed Kalman filter run on arrival and
extrapolated to each tick, the setpoint and the pose ``latency`` old) is, about hover, a *linear
periodic* discrete system on the firmware's tick grid t_i = i delta (L34)-(L36):

    z_{i+1} = A_q z_i + sum_k B_{q,k} u_{i,k},        q = i mod N,  N = h / delta

with the continuous plant between ticks integrated exactly (matrix exponentials), the register of
the poses under way, and the inputs u_k: the noise sequences (position per pose, attitude, gyro per
tick), the exogenous terms of the moving reference (the held, stale setpoint, the extrapolated
estimate against the held position setpoint, the filter's response to the reference's acceleration,
the missing rate feed-forward), and the remainder of the linearisation (section 11, (L38)).

Every output y (e_p, e_v, the tilt, the body rate, the torque, the force feedback) is then
y_i = sum over inputs of a convolution with the periodic impulse response, so its peak over all
bounded inputs is the l1 norm of that impulse response (exact: the sign-matched input attains it)
(L37). :func:`lifted_gains` computes those norms per output phase, on a horizon of ``periods``
hold periods and a rigorous geometric tail beyond (L39), and the free responses of unit initial
states (for the certified initial set, L40).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from quadsafe_ros.bounds.hover_loop import kalman_gain
from quadsafe_ros.bounds.loop_envelopes import Inadmissible
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.values import Array

__all__ = [
    "LIFT_MARGIN",
    "LiftedTiming",
    "LiftedAxis",
    "LiftedGains",
    "lifted_timing",
    "lifted_axes",
    "lifted_gains",
    "INPUTS",
    "OUTPUTS",
    "SYMBOLS",
    "SETPOINT_QUANTUM",
    "REMAINDER_SYMBOLS",
    "lifted_radius",
    "initial_columns",
]

LIFT_MARGIN = 1e-2
"""Relative margin on every l1 norm and free response (L39): float rounding of ~1e5 matrix products and the tail."""

_TOL = 1e-9
INPUTS = ("n_pos", "w_ref", "n_att", "n_gyro", "q_set", "da", "vsaw", "jd", "aref", "f_rem", "t_rem", "r_rem")
"""Input kinds (L36): position noise (per pose), the reference's acceleration integrals over a pose period
(its Kalman response), attitude noise, gyro error, the setpoint's quantisation (per tick), the stale setpoint's acceleration, the
extrapolated estimate against the held position setpoint, the reference's jerk (horizontal) or the
stale acceleration within a tick (vertical), and the remainders: force, torque, attitude rate (L38)."""
OUTPUTS = ("p", "v", "f", "th", "w", "tau", "fb")
"""Outputs (L37): e_p, e_v, kp e_p + kv e_v, the tilt error e_theta, the body rate, the firmware's torque, the force
feedback fb (acceleration units; the firmware's F_d minus the setpoint's acceleration and gravity)."""


@dataclass(frozen=True)
class LiftedTiming:
    """The tick grid of one loop (L34): tick ``delta``, hold ``h`` = N delta, latency ``L``.

    Per phase q (tick i = n N + q): ``reg[q]`` = J(i) - j(i), how many poses after the active one
    (the latest that has arrived, j(i) = floor((t_i - L)/h)) have been taken (J(i) = floor(t_i/h));
    ``ext[q]`` = t_i - c_j - L, how far the firmware extrapolates that pose's estimate; ``age[q]`` =
    t_i - c_j, the age of the setpoint in force. ``D`` is the register's depth (max reg).
    """

    h: float
    delta: float
    N: int
    L: float
    reg: tuple[int, ...]
    ext: tuple[float, ...]
    age: tuple[float, ...]
    D: int


def lifted_timing(loop: LoopParams) -> LiftedTiming:
    """The timing of ``loop`` (L34); refuses loops the lifted model does not describe, naming the field."""
    if loop.mode != "onboard":
        raise ParameterError("loop.mode", "the lifted bound models the onboard loop (the firmware's Lee) only")
    if abs(loop.pose_rate - loop.control_rate) > 1e-9 * loop.control_rate:
        raise ParameterError("loop.pose_rate", "the lifted bound needs pose_rate == control_rate")
    ratio = loop.firmware_rate / loop.control_rate
    N = round(ratio)
    if abs(ratio - N) > 1e-9 * ratio or N < 1:
        raise ParameterError("loop.firmware_rate", "must be a whole multiple of control_rate for the lifted bound")
    h = 1.0 / loop.control_rate
    delta = h / N
    L = loop.latency
    reg, ext, age = [], [], []
    for q in range(N):
        t = q * delta
        j = math.floor((t - L) / h + _TOL)
        reg.append(-j)  # J(i) = 0 for the phases of period 0
        e = max(t - j * h - L, 0.0)
        ext.append(e)
        age.append(e + L)
    return LiftedTiming(h, delta, N, L, tuple(reg), tuple(ext), tuple(age), max(reg))


def _zoh(A: Array, b: Array, s: float) -> tuple[Array, Array]:
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * s
    M[:n, n] = b * s
    E = expm(M)
    return E[:n, :n], E[:n, n]


def _split_continuous(A: Array, b: Array, d: float, samples: int = 2001) -> tuple[Array, Array]:
    """A continuous input u(s), |u| <= U, over one tick (L35): int_0^d e^{A (d-s)} b u(s) ds = Gamma u_bar + kick.

    u_bar is u's mean over the tick (|u_bar| <= U) and Gamma = int e^{A (d-s)} b ds; the kick's
    component k is int (P_k(s) - mean P_k) u(s) ds with P_k(s) = [e^{A (d-s)} b]_k, so |kick_k| <=
    U int |P_k - mean P_k| ds: returned (per unit U) on a fine grid raised by LIFT_MARGIN and an
    explicit bound of the trapezoid rule's error (P_k is a polynomial of degree < 4 here).
    """
    n = A.shape[0]
    if np.any(np.linalg.matrix_power(A, n)):
        raise ValueError("the plant's A must be nilpotent (chains of integrators)")
    s = np.linspace(0.0, d, samples)
    terms = [b.astype(float)]
    for k in range(1, n):
        terms.append(A @ terms[-1] / k)  # A^k b / k!
    r = d - s
    P = sum(np.outer(r**k, t) for k, t in enumerate(terms))  # e^{A (d - s)} b, exactly (A^n = 0)
    G = _zoh(A, b, d)[1]
    dev = np.abs(P - G / d)
    ds = d / (samples - 1)
    integral = ds * (dev.sum(axis=0) - 0.5 * (dev[0] + dev[-1]))
    # |trapezoid error| on |g| <= (ds^2 / 8) sum of jumps of g' at the kinks + (d ds^2/12) max |g''|
    slope = np.abs(np.diff(P, axis=0)).max(axis=0) / ds
    integral = integral + ds * slope * d  # crude, dominating: every cell mis-integrated by slope * ds
    return G, integral * (1.0 + LIFT_MARGIN)


@dataclass(frozen=True, eq=False)
class LiftedAxis:
    """One axis's lifted loop on the tick grid (L36): per phase q the map A[q] and input columns B[q][kind].

    ``out[q][name]`` = (C, D): the output at tick i of phase q is C z_i + sum D[kind] u_{i,kind}
    (feedthrough for the torque and the force feedback). ``n_plant`` plant states lead z.
    ``bounds_scale[q][kind]``: the input's bound at phase q per unit of the quantity it is
    measured in (e.g. the stale acceleration (a_d(t_i) - a_d(c_j))/g <= jerk age / g: scale age / g).
    """

    name: str
    n_plant: int
    A: tuple[Array, ...]
    B: tuple[dict[str, Array], ...]
    out: tuple[dict[str, tuple[Array, dict[str, Array]]], ...]
    kick: dict[str, Array] = field(default_factory=dict)


def _axis(
    name: str, gains: ControlGains, vehicle: VehicleParams, tm: LiftedTiming, est: VelocityEstimatorParams
) -> LiftedAxis:
    """The horizontal (x-pitch: (e_p, e_v, e_theta, w)) or vertical (z: (e_p, e_v)) axis (L35)-(L36)."""
    m, g = vehicle.mass, vehicle.gravity
    Kp, Kd = gains.kp / m, gains.kv / m
    kR, kw = gains.kR, gains.kw
    horizontal = name != "z"
    npl = 4 if horizontal else 2
    nreg = tm.D + 1
    n = npl + 4 * nreg
    d = tm.delta
    if horizontal:
        J = float(vehicle.J[1, 1])
        Ac = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, g, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
        b_tau = np.array([0.0, 0.0, 0.0, 1.0 / J])
        b_force = np.array([0.0, 1.0 / m, 0.0, 0.0])  # a force remainder (N) into e_v_dot
        b_rate = np.array([0.0, 0.0, 1.0, 0.0])  # a rate (rad/s) into e_theta_dot
        b_jd = -b_rate  # e_theta_dot = w - j_d/g
    else:
        Ac = np.array([[0.0, 1.0], [0.0, 0.0]])
        b_acc = np.array([0.0, 1.0])
        b_force = b_acc / m
    Ad = expm(Ac * d)
    kal = kalman_gain(tm.h, est)
    Kk = np.asarray(kal).reshape(2)
    F = np.array([[1.0, tm.h], [0.0, 1.0]])
    IKH = np.eye(2) - np.outer(Kk, [1.0, 0.0])
    Mk = IKH @ F
    kick: dict[str, Array] = {}
    if horizontal:
        G_tau = _zoh(Ac, b_tau, d)[1]
        G_f, kick["f_rem"] = _split_continuous(Ac, b_force, d)
        G_r, kick["r_rem"] = _split_continuous(Ac, b_rate, d)
        G_t, kick["t_rem"] = _split_continuous(Ac, b_tau, d)
        G_j, kick["jd"] = _split_continuous(Ac, b_jd, d)
    else:
        G_a, kick["aref"] = _split_continuous(Ac, b_acc, d)
        G_f, kick["f_rem"] = _split_continuous(Ac, b_force, d)
    A_list, B_list, O_list = [], [], []
    for q in range(tm.N):
        # (1) pose taking at phase 0: shift the register, the new entry is the filter's update (early, L34)
        S = np.eye(n)
        Bs: dict[str, Array] = {}
        if q == 0:
            S = np.zeros((n, n))
            S[:npl, :npl] = np.eye(npl)
            for r in range(nreg - 1, 0, -1):
                S[npl + 4 * r : npl + 4 * r + 4, npl + 4 * (r - 1) : npl + 4 * r] = np.eye(4)
            # new entry 0 from the previous posterior (old entry 0): e_hat = Mk e_hat + K e_p(c_j); eps = Mk eps - IKH w
            S[npl : npl + 2, npl : npl + 2] = Mk
            S[npl : npl + 2, 0] += Kk
            S[npl + 2 : npl + 4, npl + 2 : npl + 4] = Mk
            Bs["n_pos"] = np.zeros((n, 1))
            Bs["n_pos"][npl : npl + 2, 0] = Kk
            Bs["w_ref"] = np.zeros((n, 2))
            Bs["w_ref"][npl + 2 : npl + 4, :] = -IKH
        # (2) the force feedback from the active entry: fb = -Kd (e_v^ + eps_v) - Kp (e_p^ + eps_p + (e_v^ + eps_v) ext) - Kp vsaw
        r = tm.reg[q]
        base = npl + 4 * r
        ext = tm.ext[q]
        C_fb = np.zeros(n)
        C_fb[base] = C_fb[base + 2] = -Kp
        C_fb[base + 1] = C_fb[base + 3] = -Kd - Kp * ext
        # the setpoint's quantisation (the radio's int16 units, A6'): p_d, v_d, a_d rounded by at most Q/2 each,
        # so fb gains Kp dp + Kd dv + da: one input of bound Q/2 per axis scaled by (Kp + Kd + 1)
        D_fb = {"vsaw": np.array([-Kp]), "q_set": np.array([Kp + Kd + 1.0])}
        # (3) plant over the tick
        P = np.eye(n)
        Bp: dict[str, Array] = {}
        if horizontal:
            # tau = -kR (e_theta + n_att + da - fb/g) - kw (w + n_gyro)   (linearised firmware Lee, L35)
            C_tau = np.zeros(n)
            C_tau[2] = -kR
            C_tau[3] = -kw
            C_tau += (kR / g) * C_fb
            D_tau = {"n_att": np.array([-kR]), "da": np.array([-kR]), "n_gyro": np.array([-kw]),
                     "vsaw": (kR / g) * D_fb["vsaw"], "q_set": (kR / g) * D_fb["q_set"]}  # fmt: skip
            P[:npl, :] = 0.0
            P[:npl, :npl] = Ad
            P[:npl, :] += np.outer(G_tau, C_tau)
            for k, Dk in D_tau.items():
                Bp[k] = np.outer(G_tau, Dk)
            Bp["jd"] = G_j[:, None]
            Bp["f_rem"] = G_f[:, None]
            Bp["r_rem"] = G_r[:, None]
            Bp["t_rem"] = G_t[:, None]
            outs = {"tau": (C_tau, D_tau), "fb": (C_fb, D_fb)}
        else:
            # e_v_dot = fb + (a_d(c_j) - a_d(t))  (thrust = m F_d . b3, held over the tick)
            P[:npl, :] = 0.0
            P[:npl, :npl] = Ad
            P[:npl, :] += np.outer(G_a, C_fb)
            Bp["vsaw"] = np.outer(G_a, D_fb["vsaw"])
            Bp["q_set"] = np.outer(G_a, D_fb["q_set"])
            Bp["aref"] = G_a[:, None]
            Bp["f_rem"] = G_f[:, None]
            outs = {"fb": (C_fb, D_fb)}
        Bp = {k: v if v.shape[0] == n else _pad(v, n) for k, v in Bp.items()}
        A_q = P @ S
        B_q = {k: P @ v for k, v in Bs.items()}
        B_q.update(Bp)
        # outputs: plant states at t_i (before the tick), the torque and feedback after the pose is taken
        o: dict[str, tuple[Array, dict[str, Array]]] = {}
        for i, nm in enumerate(("p", "v", "th", "w")[:npl]):
            e = np.zeros(n)
            e[i] = 1.0
            o[nm] = (e, {})
        e = np.zeros(n)
        e[0], e[1] = gains.kp, gains.kv
        o["f"] = (e, {})  # kp e_p + kv e_v (L_f', 4.60)
        for nm, (C, D) in outs.items():
            Dq = {k: v.copy() for k, v in D.items()}
            if q == 0:
                for k, Bk in Bs.items():
                    Dq[k] = (C @ Bk).ravel()
            o[nm] = (C @ S, Dq)
        A_list.append(A_q)
        B_list.append(B_q)
        O_list.append(o)
    return LiftedAxis(name, npl, tuple(A_list), tuple(B_list), tuple(O_list), kick)


def _pad(v: Array, n: int) -> Array:
    out = np.zeros((n, v.shape[1]))
    out[: v.shape[0]] = v
    return out


def lifted_axes(
    gains: ControlGains, vehicle: VehicleParams, loop: LoopParams, estimator: VelocityEstimatorParams | None = None
) -> tuple[LiftedAxis, LiftedAxis]:
    """The horizontal (x-pitch; y-roll is the same where J_xx = J_yy) and vertical lifted axes (L36)."""
    if not math.isclose(float(vehicle.J[0, 0]), float(vehicle.J[1, 1]), rel_tol=1e-12):
        raise ParameterError("vehicle.J", "the lifted bound needs J_xx == J_yy (the x-pitch and y-roll loops equal)")
    if np.any(np.abs(vehicle.J - np.diag(np.diag(vehicle.J))) > 0.0):
        raise ParameterError("vehicle.J", "the lifted bound needs a diagonal J")
    tm = lifted_timing(loop)
    est = estimator or VelocityEstimatorParams()
    return _axis("x-pitch", gains, vehicle, tm, est), _axis("z", gains, vehicle, tm, est)


SYMBOLS = (
    "eta_p", "eta_R", "eta_g", "quantum", "jerk", "jerk_ff", "jerk_kick", "speed", "accel", "F_rem", "T_rem", "R_rem",
)  # fmt: skip
REMAINDER_SYMBOLS = ("F_rem", "T_rem", "R_rem")
"""The remainder's input symbols (L38), whose per-lag kernels :class:`LiftedGains` keeps (``lag``)."""
SETPOINT_QUANTUM = 1e-3
"""The full-state setpoint's int16 units (m, m/s, m/s^2; crazyflie-facts): each value is off by at most half of it."""
"""What each input's bound is a multiple of (L36, L38): the noise bounds, the motion limits, the remainders' bounds."""

# kind -> (symbol, per-phase weight function of the timing); the kicks of _split_continuous separately
_KIND_SYMBOL = {
    "n_pos": "eta_p", "n_att": "eta_R", "n_gyro": "eta_g", "da": "jerk", "aref": "jerk", "jd": "jerk_ff",
    "vsaw": "speed", "w_ref": "accel", "q_set": "quantum", "f_rem": "F_rem", "t_rem": "T_rem", "r_rem": "R_rem",
}  # fmt: skip


def _weight(kind: str, q: int, tm: LiftedTiming, g: float) -> float:
    """The bound of input ``kind`` at phase q per unit of its symbol (L36)."""
    if kind == "da":  # (a_d(t_i) - a_d(c_j)) / g, |.| <= jerk age / g
        return tm.age[q] / g
    if kind == "aref":  # the tick's mean of a_d(c_j) - a_d(t), |.| <= jerk (age + delta/2)
        return tm.age[q] + 0.5 * tm.delta
    if kind == "jd":  # the tick's mean of j_d / g
        return 1.0 / g
    if kind == "vsaw":  # v_d(c_j) ext, |.| <= speed ext
        return tm.ext[q]
    return 1.0


@dataclass(frozen=True, eq=False)
class LiftedGains:
    """Weighted l1 norms of the lifted loop's impulse responses (L37) with their tails (L39), and free responses (L40).

    ``cum[axis][out][symbol]`` (H + 1, N): at row n, phase p, the sum over every input slot at most n
    periods before the output of |impulse response| times the slot's bound per unit of ``symbol``
    (SYMBOLS), raised by LIFT_MARGIN; the last row includes the geometric tail, so it bounds the sum
    over all past slots: the l1 gain ``l1(axis, out, symbol)`` = max over p of that row. A bound at
    t = n h + p delta for inputs that start at t = 0 is the row n (the time-varying bound).
    ``free[axis][out]`` (H + 1, N, k): the responses to the k unit initial states of the axis
    (columns: e_p(0), e_v(0), and horizontally e_theta(0), w(0); the register as A10 says, L40), and
    ``free_tail`` a bound on their modulus beyond the horizon. ``radius``: the period map's spectral
    radius per axis; ``contraction``: (kappa, n0) of the verified tail.
    """

    timing: LiftedTiming
    periods: dict[str, int]
    cum: dict[str, dict[str, dict[str, Array]]]
    free: dict[str, dict[str, Array]]
    free_tail: dict[str, dict[str, float]]
    radius: dict[str, float]
    contraction: dict[str, tuple[float, int]]
    lag: dict[str, dict[str, dict[str, Array]]] = field(default_factory=dict)
    """``lag[axis][out][symbol]`` (H + 1, N) for the remainder symbols (REMAINDER_SYMBOLS): row r the part of
    ``cum`` from the input period r periods before the output alone (the rows' differences; row 0 holds only
    the inputs at earlier phases of the output's period, by causality); the last row includes the tail."""

    def l1(self, axis: str, out: str, symbol: str) -> float:
        """sup over the output phases of the weighted l1 norm (L37)."""
        c = self.cum[axis][out].get(symbol)
        return 0.0 if c is None else float(np.max(c[-1]))


def _contraction(Phi: Array, C_rows: Array) -> tuple[float, int, Array]:
    """A verified geometric tail (L39): n0 with kappa = ||Phi^n0||_2 <= 1/2, and G_r = sum_{m < n0} ||C_r Phi^m||.

    Then sum_{n >= 0} |C_r Phi^n s| <= G_r / (1 - kappa) ||s||_2 for every s (split n = k n0 + m,
    |C Phi^{k n0 + m} s| <= ||C Phi^m|| kappa^k ||s||).
    """
    P = np.eye(Phi.shape[0])
    G = np.zeros(C_rows.shape[0])
    for n0 in range(1, 400001):
        G += np.linalg.norm(C_rows @ P, axis=1)
        P = Phi @ P
        if n0 % 16 == 0:
            kappa = float(np.linalg.norm(P, 2))
            if kappa <= 0.5:
                return kappa, n0, G
            if not np.all(np.isfinite(P)):
                break
    raise Inadmissible("stability", "the lifted loop is not stable (no contraction of its period map)")


def _slots(ax: LiftedAxis, tm: LiftedTiming) -> list[tuple[str, int, int]]:
    """(kind, phase, column) of every input slot of period 0, the kicks as kind 'kick'."""
    out = []
    for q in range(tm.N):
        for k in sorted(ax.B[q]):
            for c in range(ax.B[q][k].shape[1]):
                out.append((k, q, c))
        for c in range(ax.n_plant):
            out.append(("kick", q, c))
    return out


def initial_columns(ax: LiftedAxis, tm: LiftedTiming) -> Array:
    """z_0 per unit initial plant state (L40): the register holds the poses -1, -2, ... of a vehicle that moved at v(0).

    (A10 and the simulator's warm start: the filter has converged on the vehicle; pose -(r+1) at
    c = -(r+1) h saw e_p(0) - (r+1) h e_v(0); the reference's filter error is zero, A11.)
    """
    n = ax.A[0].shape[0]
    Z0 = np.zeros((n, ax.n_plant))
    Z0[: ax.n_plant, :] = np.eye(ax.n_plant)
    for r in range(tm.D + 1):
        base = ax.n_plant + 4 * r
        Z0[base, 0] = 1.0
        Z0[base, 1] = -(r + 1) * tm.h
        Z0[base + 1, 1] = 1.0
    return Z0


def _abs_lin(a: Array, b: Array, h: float) -> Array:
    """int_0^h |a s + b| ds elementwise (the response to the reference's acceleration over a pose period)."""
    from quadsafe_ros.bounds.loop_measurements import _abs_linear_integral

    return _abs_linear_integral(a, b, h)


def _radius(ax: LiftedAxis, tm: LiftedTiming) -> float:
    """The spectral radius of the axis's period map (< 1: the lifted loop is stable, as delay_margin's)."""
    P = np.eye(ax.A[0].shape[0])
    for q in range(tm.N):
        P = ax.A[q] @ P
    return float(np.max(np.abs(np.linalg.eigvals(P))))


def _axis_gains(
    ax: LiftedAxis, tm: LiftedTiming, g: float, periods: int, chunk: int = 256
) -> tuple[
    dict[str, dict[str, Array]], dict[str, dict[str, Array]], dict[str, Array], dict[str, float], float,
    tuple[float, int], int,
]:  # fmt: skip
    """(cum, lag, free, free_tail, radius, (kappa, n0), horizon) of one axis (L37, L39, L40); see :class:`LiftedGains`."""
    N = tm.N
    n = ax.A[0].shape[0]
    slots = _slots(ax, tm)
    S = len(slots)
    Z0 = initial_columns(ax, tm)
    k0 = Z0.shape[1]
    Z = np.zeros((n, S + k0))
    Z[:, S:] = Z0
    names = list(ax.out[0].keys())
    Y0 = {nm: np.zeros((N, S + k0)) for nm in names}
    for q in range(N):
        for nm in names:
            C, D = ax.out[q][nm]
            y = C @ Z
            for si, (k, qq, c) in enumerate(slots):
                if qq == q and k in D:
                    y[si] += D[k][c]
            Y0[nm][q] = y
        Zn = ax.A[q] @ Z
        for si, (k, qq, c) in enumerate(slots):
            if qq == q:
                if k == "kick":
                    Zn[c, si] += 1.0
                else:
                    Zn[:, si] += ax.B[q][k][:, c]
        Z = Zn
    prefix = np.eye(n)
    Cp = {nm: np.zeros((N, n)) for nm in names}
    for q in range(N):
        for nm in names:
            Cp[nm][q] = ax.out[q][nm][0] @ prefix
        prefix = ax.A[q] @ prefix
    Phi = prefix
    rho = float(np.max(np.abs(np.linalg.eigvals(Phi))))
    if not rho < 1.0:
        raise Inadmissible("stability", f"the lifted {ax.name} loop is not stable (period-map radius {rho:.6f})")
    H = periods
    # slot weights per symbol (S,) and the reference acceleration pairs
    wsym = {s: np.zeros(S) for s in SYMBOLS}
    kick_w = {s: np.zeros(ax.n_plant) for s in SYMBOLS}
    for kind, vec in ax.kick.items():
        sym = _KIND_SYMBOL[kind]
        # the kick's bound (L35): int |P_k - mean P_k| times sup |u - c| for any constant c (the kick of a
        # constant is zero): the rate feed-forward j_d / g, |.| <= jerk / g; the vertical stale acceleration
        # a_d(c_j) - a_d(t) varies by at most jerk delta over the tick: sup |u - c| <= jerk delta / 2
        if sym in ("jerk", "jerk_ff"):
            sym = "jerk_kick"
            vec = vec * (1.0 / g if kind == "jd" else 0.5 * tm.delta)
        kick_w[sym] = kick_w[sym] + vec[: ax.n_plant]
    w_pairs = []
    for si, (k, q, c) in enumerate(slots):
        if k == "kick":
            for s in SYMBOLS:
                wsym[s][si] = kick_w[s][c]
        elif k == "w_ref":
            if c == 0:
                w_pairs.append(si)
        else:
            wsym[_KIND_SYMBOL[k]][si] = _weight(k, q, tm, g)
    w_pairs_a = np.array(w_pairs, dtype=int)
    Wmat = np.stack([wsym[s] for s in SYMBOLS], axis=1)  # (S, nsym)
    cum = {nm: np.zeros((H + 1, N, len(SYMBOLS))) for nm in names}
    free = {nm: np.zeros((H + 1, N, k0)) for nm in names}
    # signed responses to the reference's stale-acceleration and feed-forward inputs, per input phase (L37b)
    sbp_kinds = [k for k in ("jd",) if any(k in Bq for Bq in ax.B)]
    sbp_idx = {
        k: np.array([next(i for i, sl in enumerate(slots) if sl == (k, q, 0)) for q in range(N)]) for k in sbp_kinds
    }
    sbp_outs = [nm for nm in ("p", "v", "f") if nm in names]
    signed = {(nm, k): np.zeros((H + 1, N, N)) for nm in sbp_outs for k in sbp_kinds}

    def absorb(row: int, Yblk: dict[str, Array]) -> None:
        for nm in names:
            Yn = Yblk[nm]  # (B, N, S + k0)
            A = np.abs(Yn[..., :S]) @ Wmat  # (B, N, nsym)
            if w_pairs_a.size:
                acc = _abs_lin(Yn[..., w_pairs_a], Yn[..., w_pairs_a + 1], tm.h).sum(axis=-1)
                A[..., SYMBOLS.index("accel")] += acc
            cum[nm][row : row + A.shape[0]] = A
            free[nm][row : row + A.shape[0]] = Yn[..., S:]
            if nm in sbp_outs:
                for k in sbp_kinds:
                    signed[(nm, k)][row : row + A.shape[0]] = Yn[..., sbp_idx[k]]

    absorb(0, {nm: Y0[nm][None] for nm in names})
    powers = np.empty((chunk, n, n))
    powers[0] = np.eye(n)
    for j in range(1, chunk):
        powers[j] = Phi @ powers[j - 1]
    PB = Phi @ powers[-1]
    row = 1
    while row <= H:
        b = min(chunk, H + 1 - row)
        Zs = powers[:b] @ Z  # (b, n, cols)
        absorb(row, {nm: np.einsum("qn,bnc->bqc", Cp[nm], Zs) for nm in names})
        Z = PB @ Z
        row += b
    # Z is now the state at period H + 1: the tail from there on (L39)
    C_rows = np.concatenate([Cp[nm] for nm in names])
    kappa, n0, G = _contraction(Phi, C_rows)
    G = G / (1.0 - kappa)
    tails = np.linalg.norm(Z, axis=0)
    tail_sym = np.abs(tails[:S]) @ Wmat
    if w_pairs_a.size:
        tail_sym[SYMBOLS.index("accel")] += float(
            np.sum(tails[w_pairs_a] * tm.h**2 / 2.0 + tails[w_pairs_a + 1] * tm.h)
        )
    out_cum: dict[str, dict[str, Array]] = {}
    out_lag: dict[str, dict[str, Array]] = {}
    out_free: dict[str, Array] = {}
    out_ftail: dict[str, float] = {}
    for a, nm in enumerate(names):
        Ga = G[a * N : (a + 1) * N]
        c = np.cumsum(cum[nm], axis=0)
        c[-1] += Ga[:, None] * tail_sym[None, :]
        c *= 1.0 + LIFT_MARGIN
        out_cum[nm] = {s: c[:, :, i] for i, s in enumerate(SYMBOLS) if np.any(c[-1, :, i])}
        out_lag[nm] = {s: np.diff(out_cum[nm][s], axis=0, prepend=0.0) for s in REMAINDER_SYMBOLS if s in out_cum[nm]}
        if nm in sbp_outs and sbp_kinds:
            tail_k = {k: float(tails[sbp_idx[k]].sum()) for k in sbp_kinds}
            acc = _summation_by_parts(signed[(nm, "jd")], tm, g, H, Ga, tail_k["jd"])
            out_cum[nm]["sbp_accel"] = np.broadcast_to(acc * (1.0 + LIFT_MARGIN), (H + 1, N))
        out_free[nm] = free[nm]
        out_ftail[nm] = float(np.max(Ga)) * float(np.max(tails[S:]))
    return out_cum, out_lag, out_free, out_ftail, rho, (kappa, n0), H


def _summation_by_parts(signed: Array, tm: LiftedTiming, g: float, H: int, Ga: Array, tail: float) -> Array:
    """(L37b) The missing rate feed-forward through the acceleration: its l1 factor per output phase.

    The input is the tick's mean of j_d/g, exactly (a_{i+1} - a_i)/(delta g) with a_m = a_d(t_m) (a_m = 0 for
    t_m <= 0, A11), so its response sum_i k_i (a_{i+1} - a_i)/(delta g) = sum_m a_m (k_{m-1} - k_m)/(delta g)
    is at most accel sum_m |k_{m-1} - k_m|/(delta g): the kernel's total variation instead of its l1 norm
    (for an output after the whole horizon; a shorter history is a part of the same sum; beyond the horizon
    each k appears twice). ``signed`` (H + 1, N_out, N_in) are the signed responses by lag in periods.
    (The stale setpoint acceleration a_i - a_{pose(i)} does not telescope so: a_{pose(i)} is held over the
    pose's N ticks; its jerk bound stays.)
    """
    N = tm.N
    acc = np.zeros(N)
    for p in range(N):
        T_out = H * N + p
        i = np.arange(T_out + 1)
        k = signed[H - i // N, p, i % N] / (tm.delta * g)
        c = np.zeros(T_out + 2)
        c[i + 1] += k
        c[i] -= k
        c[0] = 0.0  # a_0 = a_d(0) = 0 (A11)
        acc[p] = float(np.abs(c).sum()) + 2.0 * Ga[p] * tail / (tm.delta * g)
    return acc


@lru_cache(maxsize=16)
def lifted_gains(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    estimator: VelocityEstimatorParams | None = None,
    periods: int | None = None,
) -> LiftedGains:
    """The weighted l1 norms (L37) with tails (L39) and the free responses (L40) of the lifted loop of ``loop``."""
    tm = lifted_timing(loop)
    axes = lifted_axes(gains, vehicle, loop, estimator)
    cum, lag, free, ftail, radius, contr, per = {}, {}, {}, {}, {}, {}, {}
    if periods is None:  # one horizon for every axis: the slowest period map's mode decayed by e^-32
        rho = max(_radius(ax, tm) for ax in axes)
        if not rho < 1.0:
            raise Inadmissible("stability", f"the lifted loop is not stable (period-map radius {rho:.6f})")
        periods = int(min(60000, max(400, math.ceil(32.0 / -math.log(rho)))))
    for ax in axes:
        c, lg, f, ft, rho, k, H = _axis_gains(ax, tm, vehicle.gravity, periods)
        cum[ax.name], lag[ax.name], free[ax.name], ftail[ax.name] = c, lg, f, ft
        radius[ax.name], contr[ax.name], per[ax.name] = rho, k, H
    return LiftedGains(tm, per, cum, free, ftail, radius, contr, lag)


def lifted_radius(
    gains: ControlGains, vehicle: VehicleParams, loop: LoopParams, estimator: VelocityEstimatorParams | None = None
) -> float:
    """The largest spectral radius of the axes' period maps (L36): < 1 iff the lifted loop is stable."""
    tm = lifted_timing(loop)
    return max(_radius(ax, tm) for ax in lifted_axes(gains, vehicle, loop, estimator))
