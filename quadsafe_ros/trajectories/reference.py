"""Simple desired trajectories (flat outputs, thesis 2.5) for tests, demos and benchmarks.

Each class implements :class:`~quadsafe_ros.trajectories.flat_output.DesiredTrajectory`: a
``duration`` and a vectorised ``flat_output(t)`` returning p_d with its first
four derivatives (the controller's omega_d_dot needs snap, 2.26-2.27) and the
yaw psi_d with two derivatives. Times outside [0, duration] hold the endpoint
at rest (every derivative zero), so a trajectory that does not itself start and
end at rest has a jump there; the rest-to-rest constructors below do not.

- :class:`Hover`: a fixed point and yaw.
- :class:`Circle`: a horizontal circle, optionally with a smooth C^4 ramp of the
  angular rate at both ends so it starts and ends at rest.
- :class:`Polynomial`: any numpy polynomial per axis (and for yaw), e.g.
  :meth:`Polynomial.rest_to_rest` (degree 9: velocity to snap vanish at both ends).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.polynomial import Polynomial as _NpPoly
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.values import Array, finite_number, vec3

__all__ = ["Hover", "Circle", "Polynomial", "smoothstep9"]


def _times(t: ArrayLike) -> Array:
    ta = np.atleast_1d(np.asarray(t, dtype=float))
    if ta.ndim != 1:
        raise ParameterError("t", f"must be a scalar or a 1-D array, got shape {ta.shape}")
    if not np.all(np.isfinite(ta)):
        raise ParameterError("t", "contains a non-finite time")
    return ta


def _hold_at_rest(out: FlatOutput, outside: NDArray[np.bool_]) -> FlatOutput:
    """Zero every derivative where the (clipped) time was outside [0, duration]."""
    if outside.any():
        for arr in (out.v, out.a, out.j, out.s):
            arr[outside] = 0.0
        out.psi_dot[outside] = 0.0
        out.psi_ddot[outside] = 0.0
    return out


class Hover:
    """Hold position ``p`` and yaw ``psi`` for ``duration`` seconds."""

    def __init__(self, p: ArrayLike, psi: float = 0.0, duration: float = 10.0) -> None:
        self.p = np.array(vec3("hover.p", p))
        self.psi = finite_number("hover.psi", psi)
        self._duration = finite_number("hover.duration", duration, nonneg=True)

    @property
    def duration(self) -> float:
        return self._duration

    def flat_output(self, t: ArrayLike) -> FlatOutput:
        return FlatOutput.constant(self.p, self.psi, k=_times(t).size)

    def __repr__(self) -> str:
        return f"Hover(p={self.p.tolist()}, psi={self.psi}, duration={self._duration})"


def smoothstep9(x: Array) -> tuple[Array, Array, Array, Array, Array]:
    """S(x) = 126x^5 - 420x^6 + 540x^7 - 315x^8 + 70x^9 on [0,1] and its derivatives 1..4 in x.

    S(0) = 0, S(1) = 1 and derivatives 1 to 4 vanish at both ends: the lowest
    degree with which a rest-to-rest motion is C^4 when held at rest outside.
    """
    x2 = x * x
    x3 = x2 * x
    x4 = x3 * x
    s0 = x4 * x * (126.0 + x * (-420.0 + x * (540.0 + x * (-315.0 + 70.0 * x))))
    s1 = x4 * (630.0 + x * (-2520.0 + x * (3780.0 + x * (-2520.0 + 630.0 * x))))
    s2 = x3 * (2520.0 + x * (-12600.0 + x * (22680.0 + x * (-17640.0 + 5040.0 * x))))
    s3 = x2 * (7560.0 + x * (-50400.0 + x * (113400.0 + x * (-105840.0 + 35280.0 * x))))
    s4 = x * (15120.0 + x * (-151200.0 + x * (453600.0 + x * (-529200.0 + 211680.0 * x))))
    return s0, s1, s2, s3, s4


class Circle:
    """A horizontal circle p = center + radius (cos th, sin th, 0) at height ``height``.

    The phase th(t) = th0 + 2 pi / period * integral of r, where the rate profile r
    rises from 0 to 1 over ``ramp`` seconds (a C^3 septic smoothstep, so p is C^4),
    stays at 1, and falls back to 0 over the last ``ramp`` seconds; ``ramp = 0``
    flies at constant speed from t = 0 (and so jumps to rest at the ends).
    ``duration = turns * period + ramp`` (each ramp covers half its time's angle).
    ``center`` is (x, y) or (x, y, z); ``height`` overrides z. Yaw is constant ``psi``.
    """

    def __init__(
        self,
        center: Sequence[float] | ArrayLike,
        radius: float,
        period: float,
        height: float | None = None,
        psi: float = 0.0,
        *,
        turns: float = 1.0,
        ramp: float = 0.0,
        phase: float = 0.0,
    ) -> None:
        c = np.asarray(center, dtype=float).reshape(-1)
        if c.shape == (2,):
            if height is None:
                raise ParameterError("circle.height", "needed when center is (x, y)")
            c = np.array([c[0], c[1], 0.0])
        self.center = np.array(vec3("circle.center", c))
        if height is not None:
            self.center[2] = finite_number("circle.height", height)
        self.radius = finite_number("circle.radius", radius, positive=True)
        self.period = finite_number("circle.period", period, positive=True)
        self.psi = finite_number("circle.psi", psi)
        self.turns = finite_number("circle.turns", turns, positive=True)
        self.ramp = finite_number("circle.ramp", ramp, nonneg=True)
        self.phase = finite_number("circle.phase", phase)
        if 2.0 * self.ramp > self.turns * self.period + self.ramp:
            raise ParameterError("circle.ramp", "the two ramps overlap: ramp must be <= turns * period")
        self._duration = self.turns * self.period + self.ramp

    @property
    def duration(self) -> float:
        return self._duration

    def _rate_integral(self, t: Array) -> tuple[Array, Array, Array, Array, Array]:
        """(integral of r, r, r', r'', r''') at times t in [0, duration]."""
        T, D = self.ramp, self._duration
        ones = np.ones_like(t)
        if T == 0.0:
            z = np.zeros_like(t)
            return t.copy(), ones, z, z.copy(), z.copy()

        # Septic smoothstep rate S7(x) = 35x^4 - 84x^5 + 70x^6 - 20x^7, with integral
        # I7(x) = 7x^5 - 14x^6 + 10x^7 - 5x^8/2 (I7(1) = 1/2).
        def s7(x: Array) -> tuple[Array, Array, Array, Array, Array]:
            i = x**5 * (7.0 + x * (-14.0 + x * (10.0 - 2.5 * x)))
            r = x**4 * (35.0 + x * (-84.0 + x * (70.0 - 20.0 * x)))
            r1 = x**3 * (140.0 + x * (-420.0 + x * (420.0 - 140.0 * x)))
            r2 = x**2 * (420.0 + x * (-1680.0 + x * (2100.0 - 840.0 * x)))
            r3 = x * (840.0 + x * (-5040.0 + x * (8400.0 - 4200.0 * x)))
            return i, r, r1, r2, r3

        I = t - 0.5 * T  # middle: full rate after the first ramp's half-angle
        r, r1, r2, r3 = ones.copy(), np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
        up = t < T
        if up.any():
            i, a, b, c, d = s7(t[up] / T)
            I[up], r[up], r1[up], r2[up], r3[up] = T * i, a, b / T, c / T**2, d / T**3
        down = t > D - T
        if down.any():
            x = (D - t[down]) / T
            i, a, b, c, d = s7(x)
            # The ramp down mirrors the ramp up: integral to the end minus the remaining part.
            I[down] = (D - T) - T * i
            r[down], r1[down], r2[down], r3[down] = a, -b / T, c / T**2, -d / T**3
        return I, r, r1, r2, r3

    def flat_output(self, t: ArrayLike) -> FlatOutput:
        ta = _times(t)
        outside = (ta < 0.0) | (ta > self._duration)
        tc = np.clip(ta, 0.0, self._duration)
        w = 2.0 * math.pi / self.period
        I, r, r1, r2, r3 = self._rate_integral(tc)
        th = self.phase + w * I
        # Derivatives of the phase: th' = w r, th'' = w r', th''' = w r'', th'''' = w r'''.
        d1, d2, d3, d4 = w * r, w * r1, w * r2, w * r3
        c, s = np.cos(th), np.sin(th)
        q0 = np.stack([c, s], axis=-1)  # (cos, sin) and its th-derivatives q1 = (-s, c), q2 = -q0, q3 = -q1
        q1 = np.stack([-s, c], axis=-1)
        a1, a2, a3, a4 = d1[:, None], d2[:, None], d3[:, None], d4[:, None]
        # Faa di Bruno for q(th(t)).
        v = q1 * a1
        a = -q0 * a1**2 + q1 * a2
        j = -q1 * a1**3 - 3.0 * q0 * a1 * a2 + q1 * a3
        sn = q0 * a1**4 - 6.0 * q1 * a1**2 * a2 - q0 * (3.0 * a2**2 + 4.0 * a1 * a3) + q1 * a4
        k = ta.size
        out = FlatOutput(
            p=np.column_stack(
                [self.center[0] + self.radius * c, self.center[1] + self.radius * s, np.full(k, self.center[2])]
            ),
            v=np.column_stack([self.radius * v, np.zeros(k)]),
            a=np.column_stack([self.radius * a, np.zeros(k)]),
            j=np.column_stack([self.radius * j, np.zeros(k)]),
            s=np.column_stack([self.radius * sn, np.zeros(k)]),
            psi=np.full(k, self.psi),
            psi_dot=np.zeros(k),
            psi_ddot=np.zeros(k),
        )
        return _hold_at_rest(out, outside)

    def __repr__(self) -> str:
        return (
            f"Circle(center={self.center.tolist()}, radius={self.radius}, period={self.period}, "
            f"psi={self.psi}, turns={self.turns}, ramp={self.ramp})"
        )


class Polynomial:
    """p_d(t) given by one numpy polynomial in t per axis (seconds from 0), yaw likewise.

    ``axes`` are three :class:`numpy.polynomial.Polynomial` objects or coefficient
    sequences (lowest degree first); ``yaw`` the same for psi_d (default 0).
    """

    def __init__(
        self,
        axes: Sequence[_NpPoly | ArrayLike],
        duration: float,
        yaw: _NpPoly | ArrayLike | None = None,
    ) -> None:
        if len(axes) != 3:
            raise ParameterError("polynomial.axes", f"needs one polynomial per axis (3), got {len(axes)}")
        self.axes = [self._poly(f"polynomial.axes[{i}]", a) for i, a in enumerate(axes)]
        self.yaw = self._poly("polynomial.yaw", [0.0] if yaw is None else yaw)
        self._duration = finite_number("polynomial.duration", duration, nonneg=True)
        # Derivatives once: p, v, a, j, s per axis; psi, psi_dot, psi_ddot.
        self._derivs = [[a.deriv(k) if k else a for k in range(5)] for a in self.axes]
        self._yaw_derivs = [self.yaw.deriv(k) if k else self.yaw for k in range(3)]

    @staticmethod
    def _poly(name: str, value: _NpPoly | ArrayLike) -> _NpPoly:
        poly = value if isinstance(value, _NpPoly) else _NpPoly(np.asarray(value, dtype=float).reshape(-1))
        if not np.all(np.isfinite(poly.coef)):
            raise ParameterError(name, "has a non-finite coefficient")
        if tuple(poly.domain) != tuple(poly.window):
            # Evaluate in plain t: fold any domain/window mapping into the coefficients.
            poly = poly.convert(domain=poly.window, window=poly.window)
        return poly

    @classmethod
    def rest_to_rest(
        cls, p0: ArrayLike, p1: ArrayLike, duration: float, psi0: float = 0.0, psi1: float | None = None
    ) -> Polynomial:
        """p0 -> p1 (and psi0 -> psi1) along p0 + (p1 - p0) S(t / duration), S = :func:`smoothstep9`."""
        a, b = np.array(vec3("polynomial.p0", p0)), np.array(vec3("polynomial.p1", p1))
        T = finite_number("polynomial.duration", duration, positive=True)
        y0 = finite_number("polynomial.psi0", psi0)
        y1 = y0 if psi1 is None else finite_number("polynomial.psi1", psi1)
        # S(t/T) as a polynomial in t.
        s = _NpPoly([0, 0, 0, 0, 0, 126.0, -420.0, 540.0, -315.0, 70.0])
        coef = np.asarray(s.coef, dtype=float)
        s_t = _NpPoly(coef / T ** np.arange(coef.size, dtype=float))
        axes = [a[i] + (b[i] - a[i]) * s_t for i in range(3)]
        return cls(axes, T, yaw=y0 + (y1 - y0) * s_t)

    @property
    def duration(self) -> float:
        return self._duration

    def flat_output(self, t: ArrayLike) -> FlatOutput:
        ta = _times(t)
        outside = (ta < 0.0) | (ta > self._duration)
        tc = np.clip(ta, 0.0, self._duration)
        cols = [np.column_stack([self._derivs[i][k](tc) for i in range(3)]) for k in range(5)]
        out = FlatOutput(*cols, *(np.asarray(self._yaw_derivs[k](tc), dtype=float) for k in range(3)))
        return _hold_at_rest(out, outside)

    def __repr__(self) -> str:
        return f"Polynomial(degree={max(a.degree() for a in self.axes)}, duration={self._duration})"
