"""The lifted bound of the loop as flown: free response plus l1 gains times input bounds (``docs/loop_bounds.md`` section 11).

For the lifted linear loop of :mod:`quadsafe_ros.bounds.loop_lifted` (hold, latency, the Kalman
filter, the firmware's attitude loop *inside* the dynamics), every output at a tick is the free
response of the initial state plus convolutions of the bounded inputs with the periodic impulse
responses. So, with the inputs' bounds (the loop's noise bounds, the trajectory's motion limits):

    ||e_p(t_i)|| <= F_p(V1(0), t_i) + sqrt(P_xy(t_i)^2 + P_z(t_i)^2)                           (L41)

F_p the worst free response over the certified initial set (4.62) (L40), P_xy and P_z the sums over
the input symbols of their bound times the weighted l1 norm of the responses to inputs in [0, t_i]
(L37): per symbol the x-y pair takes ||.|| of a 2-vector input (a ball: the attitude noise's angle,
the motion limits) or sqrt(2) times a per-component bound (position noise, gyro); the vertical axis
adds in quadrature. Between ticks (L42): the larger neighbour plus delta/2 times a bound on the
derivative, itself from the dynamics (e_p' = e_v, e_v' = g e_theta or the vertical force, ...).

What is proven, and what is not (:attr:`LiftedLoopBounds.proven`): (L41)-(L42) bound the errors of
the *linearised* lifted loop exactly (up to the numerical margins of L39). The nonlinear loop's
errors differ from it by the response to the linearisation's remainder (L38). For a hover reference
that remainder is closed (:mod:`quadsafe_ros.bounds.lifted_closure`, (L58)-(L66)): the bound returned is
then the closed one and ``proven`` is True (or, where the closure refuses, the linearised one with
``refused`` naming the quantity). For a moving reference it is not closed (first-order terms of relative
size accel/g): the bound is reported beside the proven ones, never used as the planner's margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.bounds.lifted_closure import close_hover
from quadsafe_ros.bounds.lifted_linear_tube import COMPONENT_SYMBOLS, free_maps, free_response, input_bounds, input_sums
from quadsafe_ros.bounds.loop_envelopes import Inadmissible
from quadsafe_ros.bounds.loop_lifted import LIFT_MARGIN, LiftedGains, lifted_gains, lifted_radius
from quadsafe_ros.bounds.loop_measurements import MotionLimits
from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.velocity_estimator import VelocityEstimatorParams
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.values import Array

__all__ = ["LiftedLoopBounds", "lifted_loop_bounds", "lifted_delay_margin", "COMPONENT_SYMBOLS", "input_bounds"]


NOT_CLOSED_HOVER = (
    "the linearisation's remainder (L38) is not closed: its exact form and lemmas for a hover are proven (L43-L56), "
    "the closure is not (L57: the yaw loop lifted, the time-varying kernels, the first-exit fixed point); a bound for "
    "the linearised lifted loop, not a proof for the nonlinear one"
)
NOT_CLOSED_MOVING = (
    "the linearisation's remainder (L38) is not closed: a moving reference leaves first-order terms (relative size "
    "accel/g) that need the linearisation about the reference; a bound for the linearised lifted loop, not a proof "
)
CLOSED_HOVER = (
    "the hover remainder (L38) is closed (L58-L66): the exact initial map, the remainder lemmas (L43-L56) on the "
    "tube's interval sups, the window, its echo and the tail, and a strict post-fixed point (1 + eps) Phi(X) <= X "
    "(eps = 1e-3); assumes (A6'), the firmware's error clamps inactive within L_p', L_v' (lee_firmware_gains checks "
    "them, and gravity and J, when given these bounds)"
)
NOT_CLOSED_REFUSED = "the hover remainder's closure (L62-L65) refused; a bound for the linearised lifted loop only"
NOT_CLOSED = (
    "the linearisation's remainder (L38) is not closed: a bound for the linearised lifted loop, not a proof "
    "for the nonlinear one"
)


@dataclass(frozen=True, eq=False)
class LiftedLoopBounds:
    """The lifted bound (L41)-(L42) of the loop as flown, beside the thesis's (``ideal``).

    ``L_p``, ``L_v``, ``L_f`` bound ||e_p||, ||e_v||, ||kp e_p + kv e_v|| of the linearised lifted loop
    for every start in the certified set (4.62), every t >= 0 (ticks and between), every noise
    sequence within the loop's bounds and every reference within ``motion``; ``terms`` each input's
    share of L_p (and ``free`` the free response's sup); ``proven`` True for a hover whose remainder closes
    (L58-L66; then L_p etc. are the closed bound's), False otherwise (``remainder`` says why).
    :meth:`position_bound` is the time-varying bound L_p'(V1(0), t).
    """

    ideal: UniformBounds
    loop: LoopParams
    motion: MotionLimits
    L_p: float
    L_v: float
    L_f: float
    t_m: float
    L_inf: float
    free: float
    terms: dict[str, float]
    gains: LiftedGains = field(repr=False)
    proven: bool = False
    remainder: str = NOT_CLOSED
    structure: str = "lifted"
    closure: Any = field(default=None, repr=False)
    """The closed hover tube (:class:`~quadsafe_ros.bounds.lifted_closure.HoverClosure`) where ``proven``."""
    refused: str = ""
    """Where the hover closure refused: the tube quantity ("closure.S", ... or "initial_set") that failed."""
    _curves: dict[str, Array] = field(default_factory=dict, repr=False)
    _isc: dict[str, float] = field(default_factory=dict, repr=False)

    def _bound(self, name: str, x: ArrayLike, t: ArrayLike) -> Array:
        xa = np.sqrt(np.maximum(np.asarray(x, dtype=float), 0.0))
        ta = np.asarray(t, dtype=float)
        d = self.gains.timing.delta
        v1 = self._curves[f"{name}_v1"].ravel()
        rest = self._curves[f"{name}_rest"].ravel()
        n = v1.size
        i = np.clip(np.floor(ta / d + 1e-9).astype(np.int64), 0, n - 1)
        j = np.minimum(i + 1, n - 1)
        inside = np.maximum(xa * v1[i] + rest[i], xa * v1[j] + rest[j])
        late = ta >= (n - 1) * d
        tail = xa * v1[-1] + rest[-1]  # the last row holds the whole past (L39)
        out = np.where(late, np.maximum(inside, tail), inside) + self._isc[name]
        return np.asarray(out, dtype=float)

    def position_bound(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """||e_p(t)|| <= sqrt(V1(0)) F_p,V1(t) + F_p,att(t) + inputs(t) (L41), between ticks (L42). Broadcasts.

        ``y`` (V2(0)) is accepted for the interface: the attitude part is that of the whole certified set.
        """
        np.asarray(y, dtype=float)
        return self._bound("p", x, t)

    def velocity_bound(self, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
        """||e_v(t)|| bounded as :meth:`position_bound` (L41, L42)."""
        return self._bound("v", x, t)

    def to_dict(self) -> dict[str, Any]:
        from quadsafe_ros.parameters import to_dict as params_dict

        G = self.gains
        return {
            "L_p": self.L_p,
            "L_v": self.L_v,
            "L_f": self.L_f,
            "L_inf": self.L_inf,
            "t_m": self.t_m,
            "free": self.free,
            "terms": dict(self.terms),
            "structure": self.structure,
            "proven": self.proven,
            "remainder": self.remainder,
            "spectral_radius": dict(G.radius),
            "contraction": {k: {"kappa": v[0], "periods": v[1]} for k, v in G.contraction.items()},
            "horizon_periods": dict(G.periods),
            "loop": params_dict(self.loop),
            "motion": self.motion.to_dict(),
            "ideal": self.ideal.to_dict(),
        }


def lifted_loop_bounds(
    ub: UniformBounds,
    loop: LoopParams,
    motion: MotionLimits,
    estimator: VelocityEstimatorParams | None = None,
    *,
    close: bool = True,
) -> LiftedLoopBounds:
    """The lifted bound (L41)-(L42) for the gains, vehicle and initial set of ``ub``; raises Inadmissible.

    For a hover (``MotionLimits.hover()``) and ``close`` the remainder is closed (L62)-(L66): the bound is then
    proven (``proven``, ``closure``), or, where the closure refuses, the linearised one with ``refused`` naming the
    tube quantity and ``remainder`` saying why. ``close=False``: the linearised bound alone (section 11).
    """
    # the gains depend on the loop's timing only: one cache entry for every noise bound
    timing_only = replace(loop, position_noise=0.0, attitude_noise=0.0, gyro_noise=0.0)
    G = lifted_gains(ub.gains, ub.vehicle, timing_only, estimator)
    U = input_bounds(loop, motion)
    sx = math.sqrt(ub.V1_bar)
    tm = G.timing
    d = tm.delta
    g = ub.vehicle.gravity
    sup: dict[str, float] = {}
    curves: dict[str, Array] = {}
    share_p: dict[str, float] = {}
    for out in ("p", "v", "f", "th", "w", "tau"):
        v1, att = free_response(G, ub, out)
        axes = ("x-pitch", "z") if out in ("p", "v", "f") else ("x-pitch",)
        Pxy, Pz, share = input_sums(G, out, U, axes)
        rest = att + np.sqrt(Pxy**2 + Pz**2)
        curves[f"{out}_v1"], curves[f"{out}_rest"] = v1, rest
        sup[out] = float(np.max(sx * v1 + rest))
        if out == "p":
            share_p = share
            share_p["free"] = float(np.max(sx * v1 + att))
    Pxy, Pz, _ = input_sums(G, "fb", U, ("z",))
    v1z = np.linalg.norm(G.free["z"]["fb"][..., :2] @ free_maps(ub)[1], axis=-1) * (1.0 + LIFT_MARGIN)
    fb_z = float(np.max(sx * v1z + Pz))
    # (L42) between ticks: |f| <= max of the neighbours + (delta/2) sup |f'| on the tick, f' from the dynamics
    J = float(ub.vehicle.J[0, 0])
    W_tick = sup["w"] + d * sup["tau"] / J  # ||w_xy|| within a tick (the torque is held)
    TH_tick = sup["th"] + 0.5 * d * (W_tick + motion.jerk / g)  # e_theta' = w - j_d / g
    A_xy = g * TH_tick  # e_v' = g e_theta (x-y)
    A_z = fb_z + motion.jerk * (max(tm.age) + d)  # e_v' = fb + a_d(c_j) - a_d(t) (z)
    A = math.hypot(A_xy, A_z)
    V_tick = sup["v"] + 0.5 * d * A
    isc = {"p": 0.5 * d * V_tick, "v": 0.5 * d * A}
    L_p = sup["p"] + isc["p"]
    L_v = V_tick
    L_f = sup["f"] + 0.5 * d * (ub.gains.kp * V_tick + ub.gains.kv * A)
    total = sx * curves["p_v1"] + curves["p_rest"]
    k = int(np.argmax(total))
    n_rows, N = total.shape
    t_m = (k // N * N + k % N) * d if k // N < n_rows - 1 else math.inf
    L_inf = float(np.max(curves["p_rest"][-1] - free_response(G, ub, "p")[1][-1]))
    linear = LiftedLoopBounds(
        ideal=ub, loop=loop, motion=motion, L_p=L_p, L_v=L_v, L_f=L_f, t_m=t_m, L_inf=L_inf,
        free=share_p.pop("free"), terms=share_p, gains=G, _curves=curves, _isc=isc,
        remainder=NOT_CLOSED_HOVER if _is_hover(motion) else NOT_CLOSED_MOVING,
    )  # fmt: skip
    if not (close and _is_hover(motion)):
        return linear
    key = (ub.gains, ub.vehicle, ub.initial_set, ub.V1_bar, np.asarray(ub.M1p).tobytes(), loop, estimator)
    if key not in _CLOSURES:
        if len(_CLOSURES) >= 16:
            _CLOSURES.pop(next(iter(_CLOSURES)))
        _CLOSURES[key] = _closure_or_refusal(ub, loop, G)
    return _closed(linear, ub, G, _CLOSURES[key])


_CLOSURES: dict[tuple[Any, ...], Any] = {}
"""The hover closures computed (a closure costs seconds; the bound is asked for again by plan, tune and certify)."""


def _closure_or_refusal(ub: UniformBounds, loop: LoopParams, G: LiftedGains) -> Any:
    try:
        return close_hover(ub, loop, G)
    except Inadmissible as exc:
        return exc


def _closed(linear: LiftedLoopBounds, ub: UniformBounds, G: LiftedGains, c: Any) -> LiftedLoopBounds:
    """The hover closure (L62)-(L66): the proven bound, or the linearised one with the refusal (naming the quantity)."""
    if isinstance(c, Inadmissible):
        return replace(linear, remainder=f"{NOT_CLOSED_REFUSED} [{c.quantity}]: {c}", refused=c.quantity)
    n = c.window
    curves = dict(linear._curves)
    for o in ("p", "v"):
        v1 = np.array(curves[f"{o}_v1"], dtype=float)
        rest = np.empty_like(v1)
        rest[:n] = c.tube[o] - math.sqrt(ub.V1_bar) * v1[:n]  # the closed tube less its V1(0) part (L66)
        v1[n:], rest[n:] = 0.0, c.late[o]
        curves[f"{o}_v1"], curves[f"{o}_rest"] = v1, rest
    k = int(np.argmax(c.tube["p"]))
    t_m = k * G.timing.delta if float(np.max(c.tube["p"])) >= c.late["p"] else math.inf
    return replace(
        linear, L_p=c.L_p, L_v=c.L_v, L_f=c.L_f, t_m=t_m, L_inf=c.late["p"], proven=True,
        remainder=CLOSED_HOVER, closure=c, _curves=curves, _isc=dict(c.isc),
    )  # fmt: skip


def _is_hover(motion: MotionLimits) -> bool:
    """A hover reference (p_d, yaw_d constant): no speed, acceleration, jerk or snap (``MotionLimits.hover()``)."""
    return motion.speed == 0.0 and motion.accel == motion.jerk == motion.snap == motion.crackle == 0.0


def lifted_delay_margin(
    gains: ControlGains,
    vehicle: VehicleParams,
    loop: LoopParams,
    estimator: VelocityEstimatorParams | None = None,
    *,
    max_latency: float = 1.0,
    resolution: float = 1e-4,
) -> float:
    """The largest latency (s, at most ``max_latency``) up to which the lifted loop of ``loop`` is stable (L36).

    A scan in steps of a tenth of the hold, then bisection of the first unstable step to ``resolution``.
    """
    from dataclasses import replace

    def stable(lat: float) -> bool:
        return lifted_radius(gains, vehicle, replace(loop, latency=lat), estimator) < 1.0

    if not stable(0.0):
        return 0.0
    step = 0.1 / loop.control_rate
    lo = 0.0
    while lo < max_latency:
        hi = min(lo + step, max_latency)
        if not stable(hi):
            while hi - lo > resolution:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if stable(mid) else (lo, mid)
            return lo
        lo = hi
    return max_latency
