"""The linear comparison of the loop bounds (``docs/loop_bounds.md`` section 10, L25-L33).

The translational error system of (L1) is *exactly* linear with a force input,

    e_p_dot = e_v,   m e_v_dot = -kp e_p - kv e_v + w,   w = Delta_f + d_f b3,                  (L25)

identical on the three axes, so e_p(t) is the free response from (e_p(0), e_v(0)) plus the
convolution of the scalar impulse response h_p with the vector w: ||e_p(t)|| <= sqrt(V1(0))
a_p(t) + int_0^t |h_p(t - s)| ||w(s)|| ds (L26), with a_p(t) = ||[I 0] e^{A t} M'_1^-1/2|| the
exact worst free response over the ellipse V1(0) <= x. Delta_f is orthogonal to b3
(Delta_f = -(I - b3 b3^T) F_d), so ||w|| = sqrt(||Delta_f||^2 + d_f^2) <= sqrt((F_hi ||e_R||)^2 + d_f^2) (L27).

The attitude error system of (L1) is linear up to C(R, R_d) - I and the mismatch terms:

    e_R_dot = e_w + r,  J e_w_dot = -kR e_R - kw e_w + d,  r = (C - I) e_w + C Delta_1,  d = d_tau + J Delta_2   (L28)

decoupled per eigen-axis of J, so ||e_R(t)|| <= sqrt(V2(0)) g_R(t) + int |k_Rd| ||d|| + int |k_Rr| ||r||
(L29) with the kernels' largest modulus over the axes, ||C - I|| <= c_dev(Psi_hat), ||r|| <=
c_dev ||e_w|| + ||Delta_1|| (a small-gain loop closed by the fixed point), and Psi <= Psi_hat =
1 - sqrt(1 - sup ||e_R||^2) (L30). These replace the Lyapunov comparisons (L5)-(L13), whose gains
from disturbance to error are several times the linear loops' (section 9).

Numerics (L33): kernels and free responses on a uniform grid (exact matrix exponentials), the
convolutions by the trapezoid rule (FFT), every result raised by ``QUAD_MARGIN``; beyond the grid
the modal tail bounds of :class:`Modal` hold. The tests check the quadrature against a finer grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.linalg import expm

from quadsafe_ros.bounds.loop_envelopes import Env, Inadmissible, lyapunov_norms
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.values import Array

__all__ = ["LinearKernels", "linear_kernels", "Modal", "conv", "env_curve", "fit_env", "QUAD_MARGIN"]

QUAD_MARGIN = 1e-2
"""Relative margin on every quadrature and grid supremum (L33); the tests bound the quadrature error by 1e-3."""
_MAX_POINTS = 1 << 17
_DECAYS = 30.0  # the grid spans this many time constants of the slowest mode


@dataclass(frozen=True)
class Modal:
    """A bound |c^T e^{A t} b| <= sum_i k_i e^{-l_i t} from the modal decomposition of a 2x2 A (L33)."""

    k: tuple[float, ...]
    rate: tuple[float, ...]

    def at(self, t: float) -> float:
        return sum(k * math.exp(-r * t) for k, r in zip(self.k, self.rate, strict=True))

    def tail_l1(self, t: float) -> float:
        """int_t^inf of the bound."""
        return sum(k * math.exp(-r * t) / r for k, r in zip(self.k, self.rate, strict=True))


def _modal(A: Array, c: Array, b: Array) -> Modal:
    lam, V = np.linalg.eig(A)
    if not np.all(lam.real < 0.0):
        raise Inadmissible("gains", "the linearised error dynamics are not stable")
    if np.linalg.cond(V) > 1e8:  # (near-)repeated pole: split it slightly, a bound for the true one follows below
        A = A + np.diag([0.0, -1e-6 * float(np.abs(lam).max())])
        lam, V = np.linalg.eig(A)
    Vi = np.linalg.inv(V)
    k = np.abs((c @ V) * (Vi @ b))
    # a repeated pole's split costs a factor; the bound is raised by 10 % against it
    return Modal(tuple(float(1.1 * x) for x in k), tuple(float(-x) for x in lam.real))


def _powers(P: Array, n: int) -> Array:
    """P^0 .. P^(n-1), batched by doubling."""
    d = P.shape[0]
    out = np.empty((n, d, d))
    out[0] = np.eye(d)
    m = 1
    Pm = P.copy()
    while m < n:
        k = min(m, n - m)
        out[m : m + k] = out[:k] @ Pm
        m += k
        Pm = Pm @ Pm
    return out


def _spec_rows(X: Array) -> Array:
    """Spectral norms of a batch of small matrices (N, r, c)."""
    G = X @ np.swapaxes(X, 1, 2)
    return np.asarray(np.sqrt(np.maximum(np.linalg.eigvalsh(G)[:, -1], 0.0)), dtype=float)


def _inv_sqrt(a: Array) -> Array:
    w, v = np.linalg.eigh(0.5 * (a + a.T))
    return np.asarray((v / np.sqrt(w)) @ v.T, dtype=float)


@dataclass(frozen=True, eq=False)
class LinearKernels:
    """Free responses and |impulse responses| of (L25) and (L28) on a grid t_k = k dt (L26, L29).

    Translation (per unit force, per unit sqrt(V1(0))): ``a_p``, ``a_v``, ``a_f`` the free responses
    of e_p, e_v, kp e_p + kv e_v over the ellipse; ``h_p``, ``h_v``, ``h_f`` |impulse responses|.
    Attitude: ``g_R``, ``g_W`` bounds on ||e_R||, ||e_w|| of the free response from every state of
    the certified initial set (4.62) (L29a); ``k_Rd``, ``k_Wd`` (torque input), ``k_Rr``, ``k_Wr`` (rate
    input r) the largest |impulse response| over J's eigen-axes. ``l1`` their L1 norms over
    [0, inf) (grid part raised by QUAD_MARGIN, plus the modal tail); ``tail`` the modal bounds;
    ``decay_att`` the slowest attitude mode's rate. ``g_Rt``, ``k_Rd_t``, ``k_Rr_t``: the same for the
    tilt part of e_R (the x-y eigen-axes of J, L27b), which alone turns the thrust.
    """

    dt: float
    t: Array
    a_p: Array
    a_v: Array
    a_f: Array
    h_p: Array
    h_v: Array
    h_f: Array
    g_R: Array
    g_W: Array
    g_Rt: Array
    k_Rd_t: Array
    k_Rr_t: Array
    k_Rd: Array
    k_Wd: Array
    k_Rr: Array
    k_Wr: Array
    free: dict[str, Array]
    h: dict[str, Array]
    feed: dict[str, float]
    l1: dict[str, float]
    tail: dict[str, list[Modal]]
    free_tail: dict[str, float]
    decay_att: float
    decay_trans: float
    _att: dict[str, Array] = field(default_factory=dict, repr=False)
    _cache: dict[object, tuple[Array, Array]] = field(default_factory=dict, repr=False)
    _fft: dict[tuple[str, ...], tuple[int, np.ndarray[Any, np.dtype[np.complex128]]]] = field(
        default_factory=dict, repr=False
    )

    def env_conv(self, name: str, u: Env, mu: float) -> Array:
        """(|k| * u)(t) for the envelope u(s) = c + q e^{-mu s}: the trapezoid rule of :func:`conv`, in O(n).

        c times the cumulative integral of |k|, plus q times sum_i k_i e^{-mu (t - t_i)} (a first-order
        recursion), with the same end corrections and margin as :func:`conv`.
        """
        key = (name, float(mu))
        cache = self._cache
        if key not in cache:
            k = self.kernel(name)
            dt = self.dt
            cum = dt * (np.cumsum(k) - 0.5 * (k + k[0]))
            S = _fft_conv(k, np.exp(-mu * self.t))  # sum_i k_i e^{-mu (t_k - t_i)}
            G = dt * (S - 0.5 * (k + k[0] * np.exp(-mu * self.t)))
            cum[0] = G[0] = 0.0
            cache[key] = (np.maximum(cum, 0.0), np.maximum(G, 0.0))
        cum, G = cache[key]
        return np.asarray((u.c * cum + u.q * G) * (1.0 + QUAD_MARGIN), dtype=float)

    def kernel(self, name: str) -> Array:
        """The |impulse response| ``name`` (p, v, f, a, F: translation; Rd, Wd, Rr, Wr, Rd_t, Rr_t: attitude)."""
        return self.h[name] if name in self.h else self._att[name]

    def conv_many(self, names: tuple[str, ...], u: Array) -> dict[str, Array]:
        """:func:`conv` of several kernels with one input, sharing the input's FFT."""
        n = u.shape[0]
        if names not in self._fft:
            nfft = 1 << math.ceil(math.log2(2 * n))
            self._fft[names] = (nfft, np.fft.rfft(np.stack([self.kernel(k) for k in names]), nfft, axis=1))
        nfft, H = self._fft[names]
        U = np.fft.rfft(u, nfft)
        full = np.fft.irfft(H * U[None, :], nfft, axis=1)[:, :n]
        out = {}
        for i, k in enumerate(names):
            kern = self.kernel(k)
            o = self.dt * (full[i] - 0.5 * (kern[0] * u + kern * u[0]))
            o[0] = 0.0
            out[k] = np.asarray(np.maximum(o, 0.0) * (1.0 + QUAD_MARGIN), dtype=float)
        return out

    def tail_sup(self, name: str, t: float) -> float:
        """sup over s >= t of the kernel ``name`` (the modal bounds, summed over J's axes)."""
        return sum(m.at(t) for m in self.tail[name])

    @property
    def T(self) -> float:
        """The grid's end."""
        return float(self.t[-1])

    def conv_tail(self, name: str, u: Env, mu: float) -> float:
        """sup over t >= T of int_0^t |k(r)| u(t - r) dr for u(s) <= c + q e^{-mu s} (L33).

        Split at r = t/2: e^{-mu (t - r)} <= e^{-mu t/2} on [0, t/2], and |k(r)| <= its modal
        bound at T/2 on [t/2, t], where int e^{-mu (t - r)} dr <= 1/mu.
        """
        T = self.T
        return u.c * self.l1[name] + u.q * (self.tail_sup(name, T / 2.0) / mu + math.exp(-mu * T / 2.0) * self.l1[name])


def _trapz_l1(h: Array, dt: float) -> float:
    return float(dt * (h.sum() - 0.5 * (h[0] + h[-1])))


@lru_cache(maxsize=64)
def linear_kernels(ub: UniformBounds, dt: float = 1e-3) -> LinearKernels:
    """The kernels of (L26) and (L29) for the gains and vehicle of ``ub``."""
    m = ub.vehicle.mass
    J = ub.vehicle.J
    kp, kv, kR, kw = ub.gains.kp, ub.gains.kv, ub.gains.kR, ub.gains.kw
    norms = lyapunov_norms(ub)
    A2 = np.array([[0.0, 1.0], [-kp / m, -kv / m]])
    Bf = np.array([0.0, 1.0 / m])
    lam_t = np.linalg.eigvals(A2)
    if not np.all(lam_t.real < 0.0):
        raise Inadmissible("gains", "the translational error dynamics are not stable")
    decay_trans = float(-lam_t.real.max())
    att = []
    # the tilt axes (L27b): where e3 is an eigenvector of J, the x-y block's eigen-axes carry the
    # part of e_R that tilts the thrust; otherwise every axis
    e3_eigen = bool(np.allclose(J[:2, 2], 0.0, atol=1e-15 * float(np.abs(J).max())))
    tilt_eigs = tuple(sorted({float(v) for v in np.linalg.eigvalsh(J[:2, :2])})) if e3_eigen else norms.j_eigs
    for j in norms.j_eigs:
        Aa = np.array([[0.0, 1.0], [-kR / j, -kw / j]])
        att.append((j, Aa))
    decay_att = float(min(-np.linalg.eigvals(Aa).real.max() for _, Aa in att))
    T = _DECAYS / decay_trans
    n = int(min(_MAX_POINTS, math.ceil(T / dt) + 1))
    dt = max(dt, T / (n - 1))
    t = np.asarray(np.arange(n) * dt, dtype=float)
    # translation (L26): per axis, then over the 6-dimensional ellipse V1 = z1^T M'_1 z1
    Pt = _powers(expm(A2 * dt), n)
    rows_p = np.array([1.0, 0.0])
    rows_v = np.array([0.0, 1.0])
    rows_f = np.array([kp, kv])
    # (L26b) e_v_dot = c_a^T x + w/m and d/dt (kp e_p + kv e_v) = c_F^T x + (kv/m) w: outputs with a feedthrough
    rows_a = np.array([-kp / m, -kv / m])
    rows_F = kp * rows_v + kv * rows_a
    feed = {"a": 1.0 / m, "F": kv / m}
    h = {}
    tail: dict[str, list[Modal]] = {}
    outputs = (("p", rows_p), ("v", rows_v), ("f", rows_f), ("a", rows_a), ("F", rows_F))
    for name, c in outputs:
        h[name] = np.abs(Pt @ Bf @ c)  # c^T e^{A r} B (Pt @ Bf gives e^{A r} B)
        tail[name] = [_modal(A2, c, Bf)]
    # V1 = z1^T M'_1 z1 with M'_1 = M2 (x) I3 (4.43): the worst free response over the ellipse
    # V1(0) <= 1 is ||M2^-1/2 (c^T e^{A t})^T|| (the axes share A)
    M2 = np.asarray(ub.M1p, dtype=float)[np.ix_([0, 3], [0, 3])]
    if not np.allclose(np.kron(M2, np.eye(3)), ub.M1p, rtol=1e-12, atol=0.0):
        raise Inadmissible("gains", "M'_1 is not of the form M2 (x) I3")
    M1_is = _inv_sqrt(M2)
    free = {}
    for name, c in outputs:
        rowvec = np.einsum("i,nij->nj", c, Pt)  # c^T e^{A t}
        free[name] = np.asarray(np.linalg.norm(rowvec @ M1_is, axis=1), dtype=float)
    # attitude (L29): in J's eigenbasis the system decouples per axis. The certified initial set
    # (4.62): ||e_R(0)|| <= ER0 = sqrt(s (2 - s)), s = alpha_psi Psi_bar (4.35, ||e_R||^2 = Psi (2 - Psi)),
    # e_w(0)^T J e_w(0) <= EW0^2 = 2 kR (1 - alpha_psi) Psi_bar (4.36); per axis
    # e_R,i(t) = phi11 e_R,i(0) + phi12 e_w,i(0), so ||e_R(t)|| <= max|phi11| ER0 + max|phi12|/sqrt(J_i) EW0 (L29a)
    iset = ub.initial_set
    s0 = iset.alpha_psi * iset.psi_bar
    ER0 = math.sqrt(s0 * (2.0 - s0))
    EW0 = math.sqrt(2.0 * kR * (1.0 - iset.alpha_psi) * iset.psi_bar)
    k_Rd = np.zeros(n)
    k_Wd = np.zeros(n)
    k_Rr = np.zeros(n)
    k_Wr = np.zeros(n)
    fR = [np.zeros(n), np.zeros(n)]
    fW = [np.zeros(n), np.zeros(n)]
    Bd_unit = np.array([0.0, 1.0])
    Br = np.array([1.0, 0.0])
    for name in ("Rd", "Wd", "Rr", "Wr"):
        tail[name] = []
    k_Rd_t = np.zeros(n)
    k_Rr_t = np.zeros(n)
    fR_t = [np.zeros(n), np.zeros(n)]
    tail["Rd_t"], tail["Rr_t"] = [], []
    for j, Aa in att:
        Pa = _powers(expm(Aa * dt), n)
        if any(math.isclose(j, jt, rel_tol=1e-12) for jt in tilt_eigs):
            k_Rd_t = np.maximum(k_Rd_t, np.abs(Pa[:, 0, :] @ (Bd_unit / j)))
            k_Rr_t = np.maximum(k_Rr_t, np.abs(Pa[:, 0, :] @ Br))
            tail["Rd_t"].append(_modal(Aa, rows_p, Bd_unit / j))
            tail["Rr_t"].append(_modal(Aa, rows_p, Br))
            fR_t = [np.maximum(fR_t[0], np.abs(Pa[:, 0, 0])), np.maximum(fR_t[1], np.abs(Pa[:, 0, 1]) / math.sqrt(j))]
        Bd = Bd_unit / j
        k_Rd = np.maximum(k_Rd, np.abs(Pa[:, 0, :] @ Bd))
        k_Wd = np.maximum(k_Wd, np.abs(Pa[:, 1, :] @ Bd))
        k_Rr = np.maximum(k_Rr, np.abs(Pa[:, 0, :] @ Br))
        k_Wr = np.maximum(k_Wr, np.abs(Pa[:, 1, :] @ Br))
        tail["Rd"].append(_modal(Aa, rows_p, Bd))
        tail["Wd"].append(_modal(Aa, rows_v, Bd))
        tail["Rr"].append(_modal(Aa, rows_p, Br))
        tail["Wr"].append(_modal(Aa, rows_v, Br))
        sj = 1.0 / math.sqrt(j)
        fR = [np.maximum(fR[0], np.abs(Pa[:, 0, 0])), np.maximum(fR[1], sj * np.abs(Pa[:, 0, 1]))]
        fW = [np.maximum(fW[0], np.abs(Pa[:, 1, 0])), np.maximum(fW[1], sj * np.abs(Pa[:, 1, 1]))]
    g_R = np.asarray(fR[0] * ER0 + fR[1] * EW0, dtype=float)
    g_W = np.asarray(fW[0] * ER0 + fW[1] * EW0, dtype=float)
    g_Rt = np.asarray(fR_t[0] * ER0 + fR_t[1] * EW0, dtype=float)
    tilt_att = [(j, Aa) for j, Aa in att if any(math.isclose(j, jt, rel_tol=1e-12) for jt in tilt_eigs)]
    tail_T = t[-1]
    sM = float(np.linalg.norm(M1_is, 2))

    # (L33) beyond the grid the free responses are below the modal bounds of their per-axis systems:
    # ||c^T e^{A t} M^-1/2|| <= (|c^T e^{A t} e1| + |c^T e^{A t} e2|) ||M^-1/2||, decreasing in t
    def row_tail(A: Array, c: Array) -> float:
        return _modal(A, c, rows_p).at(tail_T) + _modal(A, c, rows_v).at(tail_T)

    free_tail = {
        "p": sM * row_tail(A2, rows_p),
        "v": sM * row_tail(A2, rows_v),
        "f": sM * row_tail(A2, rows_f),
        "a": sM * row_tail(A2, rows_a),
        "F": sM * row_tail(A2, rows_F),
        "R": max(row_tail(Aa, rows_p) for _, Aa in att) * (ER0 + EW0 / math.sqrt(min(norms.j_eigs))),
        "W": max(row_tail(Aa, rows_v) for _, Aa in att) * (ER0 + EW0 / math.sqrt(min(norms.j_eigs))),
        "R_t": max(row_tail(Aa, rows_p) for _, Aa in tilt_att) * (ER0 + EW0 / math.sqrt(min(tilt_eigs))),
    }
    kern = {
        "p": h["p"],
        "v": h["v"],
        "f": h["f"],
        "a": h["a"],
        "F": h["F"],
        "Rd": k_Rd,
        "Wd": k_Wd,
        "Rr": k_Rr,
        "Wr": k_Wr,
        "Rd_t": k_Rd_t,
        "Rr_t": k_Rr_t,
    }
    l1 = {
        k: _trapz_l1(v, dt) * (1.0 + QUAD_MARGIN) + max(mo.tail_l1(tail_T) for mo in tail[k]) * len(tail[k])
        for k, v in kern.items()
    }
    for a in (*kern.values(), *free.values(), g_R, g_W, g_Rt):
        a.setflags(write=False)
    return LinearKernels(
        dt=dt, t=t, a_p=free["p"], a_v=free["v"], a_f=free["f"], h_p=h["p"], h_v=h["v"], h_f=h["f"],
        free=free, h=h, feed=feed,
        g_R=g_R, g_W=g_W, g_Rt=g_Rt, k_Rd_t=k_Rd_t, k_Rr_t=k_Rr_t, k_Rd=k_Rd, k_Wd=k_Wd, k_Rr=k_Rr, k_Wr=k_Wr, l1=l1, tail=tail, free_tail=free_tail,
        decay_att=decay_att, decay_trans=decay_trans,
        _att={k: v for k, v in kern.items() if k not in h},
    )  # fmt: skip


def _fft_conv(a: Array, b: Array) -> Array:
    """sum_{i <= k} a_i b_{k-i} for k < len(a), by numpy's FFT (scipy.signal would load scipy.optimize)."""
    n = a.shape[0]
    nfft = 1 << math.ceil(math.log2(2 * n))
    return np.asarray(np.fft.irfft(np.fft.rfft(a, nfft) * np.fft.rfft(b, nfft), nfft)[:n], dtype=float)


def conv(kernel: Array, u: Array, dt: float) -> Array:
    """(|kernel| * u)(t_k) = int_0^t_k kernel(t_k - s) u(s) ds by the trapezoid rule, raised by QUAD_MARGIN (L33)."""
    full = _fft_conv(kernel, u)
    out = dt * (full - 0.5 * (kernel[0] * u + kernel * u[0]))
    out[0] = 0.0
    return np.asarray(np.maximum(out, 0.0) * (1.0 + QUAD_MARGIN), dtype=float)


def env_curve(e: Env, mu: float, t: Array) -> Array:
    """The envelope c + (s - c) e^{-mu t} of (L3) on the grid."""
    return np.asarray(e.c + e.q * np.exp(-mu * t), dtype=float)


def fit_env(curve: Array, persistent: float, mu: float, t: Array, horizon: float | None = None) -> Env:
    """The least envelope c + Q e^{-mu t} above ``curve`` on the grid with c >= ``persistent`` (L31).

    ``persistent`` bounds the curve beyond the grid. The transient is fitted over [0, horizon]
    (default 40 / mu), where e^{mu t} stays moderate: c = max(persistent, max of the curve after
    the horizon), Q = max over [0, horizon] of (curve - c)^+ e^{mu t}.
    """
    h = 40.0 / mu if horizon is None else horizon
    late = t > h
    c = max(persistent, float(np.max(curve[late])) if np.any(late) else 0.0)
    early = ~late
    with np.errstate(over="ignore", invalid="ignore"):
        Q = float(np.max(np.maximum(curve[early] - c, 0.0) * np.exp(mu * t[early])))
    if not math.isfinite(Q):
        raise Inadmissible("decay", f"the transient does not decay at rate {mu:.3g}/s")
    return Env(c, c + Q)
