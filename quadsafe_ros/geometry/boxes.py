"""Axis-aligned boxes [[a, b]] = {x : a <= x <= b} (thesis 3.1.2, eqs 3.1-3.6)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.values import Array

__all__ = ["Box"]


@dataclass(frozen=True)
class Box:
    """A closed box with ``lower <= upper`` componentwise (a zero width is allowed)."""

    lower: tuple[float, float, float]
    upper: tuple[float, float, float]

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=float)
        hi = np.asarray(self.upper, dtype=float)
        if lo.shape != (3,) or hi.shape != (3,):
            raise ParameterError("box", f"lower and upper must have 3 values, got {lo.shape} and {hi.shape}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ParameterError("box", "lower and upper must be finite")
        if np.any(lo > hi):
            axis = int(np.argmax(lo > hi))
            raise ParameterError("box", f"lower > upper on axis {'xyz'[axis]} ({lo[axis]} > {hi[axis]})")
        object.__setattr__(self, "lower", tuple(float(x) for x in lo))
        object.__setattr__(self, "upper", tuple(float(x) for x in hi))

    @classmethod
    def from_center_radius(cls, center: ArrayLike, radius: ArrayLike) -> Box:
        c = np.asarray(center, dtype=float)
        r = np.asarray(radius, dtype=float)
        if np.any(r < 0):
            raise ParameterError("box.radius", "must be >= 0")
        return cls(tuple(c - r), tuple(c + r))  # type: ignore[arg-type]

    @classmethod
    def from_mapping(cls, data: Any, where: str) -> Box:
        """From ``{lower: [x, y, z], upper: [x, y, z]}``; errors name ``where``."""
        if not isinstance(data, dict):
            raise ParameterError(where, f"must be a mapping with 'lower' and 'upper', got {type(data).__name__}")
        unknown = set(data) - {"lower", "upper"}
        if unknown:
            raise ParameterError(f"{where}.{sorted(unknown)[0]}", "unknown key (allowed: lower, upper)")
        for key in ("lower", "upper"):
            if key not in data:
                raise ParameterError(f"{where}.{key}", "missing")
            v = data[key]
            if not isinstance(v, Sequence) or isinstance(v, str) or len(v) != 3:
                raise ParameterError(f"{where}.{key}", f"must be a list of 3 numbers, got {v!r}")
            if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
                raise ParameterError(f"{where}.{key}", f"must be a list of 3 numbers, got {v!r}")
        try:
            return cls(tuple(data["lower"]), tuple(data["upper"]))
        except ParameterError as exc:
            raise ParameterError(where, exc.problem) from None

    @property
    def lo(self) -> Array:
        return np.asarray(self.lower, dtype=float)

    @property
    def hi(self) -> Array:
        return np.asarray(self.upper, dtype=float)

    @property
    def center(self) -> Array:
        """center([[a, b]]) = (a + b) / 2 (3.5)."""
        return 0.5 * (self.lo + self.hi)

    @property
    def radius(self) -> Array:
        """radius([[a, b]]) = (b - a) / 2 (3.6)."""
        return 0.5 * (self.hi - self.lo)

    def inflate(self, margin: float) -> Box:
        """[[a, b]] + margin B_inf (3.2): grow by ``margin`` on every side."""
        return Box(tuple(self.lo - margin), tuple(self.hi + margin))  # type: ignore[arg-type]

    def shrink(self, margin: float) -> Box | None:
        """[[a, b]] - margin B_inf (3.1, 3.4); None when the result is empty."""
        lo, hi = self.lo + margin, self.hi - margin
        if np.any(lo > hi):
            return None
        return Box(tuple(lo), tuple(hi))  # type: ignore[arg-type]

    def contains(self, x: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_]:
        """Whether point(s) x (shape (..., 3)) lie in the box, within ``tol``."""
        xa = np.asarray(x, dtype=float)
        return np.asarray(np.all((xa >= self.lo - tol) & (xa <= self.hi + tol), axis=-1))

    def contains_box(self, other: Box, tol: float = 0.0) -> bool:
        return bool(np.all(other.lo >= self.lo - tol) and np.all(other.hi <= self.hi + tol))

    def intersects_interior(self, other: Box, tol: float = 0.0) -> bool:
        """True when the open interiors overlap by more than ``tol`` on every axis
        (boxes that only touch on a face do not intersect)."""
        return bool(np.all(np.minimum(self.hi, other.hi) - np.maximum(self.lo, other.lo) > tol))

    def distance_inf(self, x: ArrayLike) -> Array:
        """Infinity-norm distance from point(s) x to the box (0 inside)."""
        xa = np.asarray(x, dtype=float)
        gap = np.maximum(np.maximum(self.lo - xa, xa - self.hi), 0.0)
        return np.asarray(np.max(gap, axis=-1))

    def to_dict(self) -> dict[str, list[float]]:
        return {"lower": list(self.lower), "upper": list(self.upper)}
