"""Controller gains of the geometric controller (2.23)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from quadsafe_ros.values import finite_number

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
            object.__setattr__(self, name, finite_number(f"gains.{name}", getattr(self, name), positive=True))

    def to_dict(self) -> dict[str, float]:
        return asdict(self)
