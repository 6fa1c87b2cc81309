"""Controller gains of the geometric controller (2.23)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from quadsafe_ros.errors import ParameterError

__all__ = ["ControlGains"]


@dataclass(frozen=True)
class ControlGains:
    """kp, kv (N/m, N s/m) and kR, kw (N m, N m s) of (2.23); all SI, all > 0."""

    kp: float
    kv: float
    kR: float
    kw: float

    def __post_init__(self) -> None:
        for name in ("kp", "kv", "kR", "kw"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ParameterError(f"gains.{name}", f"must be a finite number, got {v!r}")
            if v <= 0.0:
                raise ParameterError(f"gains.{name}", f"must be > 0, got {v}")
            object.__setattr__(self, name, float(v))

    def to_dict(self) -> dict[str, float]:
        return asdict(self)
