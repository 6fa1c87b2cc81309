"""What a parameter may hold, and which ones a running node applies live: the rules both backends enforce.

- :class:`ParameterConstraints`: the choices, range and length of one parameter, as
  :class:`~quadsafe_ros.transport.parameter_reader.ParameterReader` is given them.
  ``problem(value)`` names what is wrong with a value; ``text()`` says the rule in words
  (the descriptor's ``additional_constraints``); ``numeric_range(kind)`` gives the bounds
  of rcl_interfaces' FloatingPointRange / IntegerRange (``ros2 param describe`` shows them).
- :class:`ParameterRejectedError`: a value breaks its constraints. ``declare_parameter`` raises
  it for a start-up override (the parameter is then not declared: the caller declares it
  again with ``ignore_override=True``, so the server holds the default in use).
- :class:`LiveParameters`: one node's declared parameters (type, constraints) and the
  appliers the node registered for the ones it can change while it runs. At the first
  spin it freezes: every parameter without an applier becomes read-only. ``check`` says
  why a new value cannot be set (wrong type, out of its constraints, read-only), ``apply``
  hands the accepted values to the node. The rclpy backend calls both from its
  on-set-parameters callback (``ros2 param set``), the DDS backend (no parameter services)
  from ``set_parameter``: the same answers on both.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.transport.params import ParameterRejectedError, param_type

__all__ = ["LiveParameters", "ParameterConstraints", "ParameterRejectedError", "plain_value"]

_INT64 = (-(2**63), 2**63 - 1)


class _Log(Protocol):  # interface.Logger's two levels used here (interface.py imports this module)
    def info(self, msg: str) -> None: ...
    def warning(self, msg: str) -> None: ...


def plain_value(value: Any) -> Any:
    """A parameter value as plain Python: rclpy hands arrays over as array.array (or tuples)."""
    if isinstance(value, (array.array, tuple)):
        return list(value)
    return value


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


@dataclass(frozen=True)
class ParameterConstraints:
    """The rule of one parameter: ``choices``, bounds (inclusive, or ``exclusive_minimum``), ``length``.

    Bounds apply to a number, or to every element of a number array.
    """

    choices: tuple[Any, ...] | None = None
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: float | None = None
    length: int | None = None

    def problem(self, value: Any) -> str | None:
        """What is wrong with ``value`` ("must be > 0.0, got -3.0"), or None when it satisfies the rule."""
        value = plain_value(value)
        if self.choices is not None and value not in self.choices:
            return f"must be one of {list(self.choices)}, got {value!r}"
        items = value if isinstance(value, list) else [value]
        if self.length is not None and len(items) != self.length:
            return f"must have {self.length} elements, got {len(items)}"
        for x in items:
            if not _number(x):
                continue
            if isinstance(x, float) and math.isnan(x):
                return "must not be NaN"
            if self.minimum is not None and not x >= self.minimum:
                return f"must be >= {self.minimum}, got {value!r}"
            if self.exclusive_minimum is not None and not x > self.exclusive_minimum:
                return f"must be > {self.exclusive_minimum}, got {value!r}"
            if self.maximum is not None and not x <= self.maximum:
                return f"must be <= {self.maximum}, got {value!r}"
        return None

    def text(self, *, array_value: bool = False) -> str:
        """The rule in words, e.g. "one of ['pose', 'odom']", "> 0.0", ">= 0.0 and <= 0.999; 3 elements"."""
        parts: list[str] = []
        if self.choices is not None:
            parts.append(f"one of {list(self.choices)}")
        bounds = []
        if self.minimum is not None:
            bounds.append(f">= {self.minimum}")
        if self.exclusive_minimum is not None:
            bounds.append(f"> {self.exclusive_minimum}")
        if self.maximum is not None:
            bounds.append(f"<= {self.maximum}")
        if bounds:
            parts.append(("each element " if array_value else "") + " and ".join(bounds))
        if self.length is not None:
            parts.append(f"{self.length} elements")
        return "; ".join(parts)

    def numeric_range(self, kind: str) -> tuple[float, float] | tuple[int, int] | None:
        """(from, to) for a FloatingPointRange (kind 'double') or IntegerRange (kind 'integer'), or None.

        ROS ranges are inclusive: an exclusive minimum of a double is given as its value
        (the text and ``problem`` still refuse the value itself); of an integer as the next one.
        """
        if self.minimum is None and self.maximum is None and self.exclusive_minimum is None:
            return None
        lows = [b for b in (self.minimum, self.exclusive_minimum) if b is not None]
        if kind == "double":
            return (max(lows) if lows else -math.inf, math.inf if self.maximum is None else float(self.maximum))
        if kind == "integer":
            lo = _INT64[0]
            if self.minimum is not None:
                lo = max(lo, math.ceil(self.minimum))
            if self.exclusive_minimum is not None:
                lo = max(lo, math.floor(self.exclusive_minimum) + 1)
            hi = _INT64[1] if self.maximum is None else min(_INT64[1], math.floor(self.maximum))
            return (int(lo), int(hi))
        return None


@dataclass
class _Entry:
    kind: str
    constraints: ParameterConstraints
    apply: Callable[[Any], None] | None = None


class LiveParameters:
    """One node's parameter rules, and which parameters it applies live (see the module docstring)."""

    def __init__(self, fqn: str, logger: _Log) -> None:
        self.fqn = fqn
        self._logger = logger
        self._entries: dict[str, _Entry] = {}
        self.frozen = False

    def declared(self, name: str, kind: str, constraints: ParameterConstraints | None) -> None:
        """Record a parameter being declared (again, after a rejected override: the rule stays)."""
        self._entries[name] = _Entry(kind, constraints or ParameterConstraints())

    def forget(self, name: str) -> None:
        self._entries.pop(name, None)

    def constraints(self, name: str) -> ParameterConstraints:
        entry = self._entries.get(name)
        return entry.constraints if entry is not None else ParameterConstraints()

    def register(self, name: str, apply: Callable[[Any], None]) -> None:
        """Let ``name`` change while the node runs: each accepted new value is passed to ``apply``.

        ``apply`` may raise QuadsafeError (e.g. a ParameterError from the object it
        reconfigures): the change is then refused with that reason.
        """
        where = f"parameter '{name}' of {self.fqn}"
        if name not in self._entries:
            raise ParameterError(where, "declare it before registering it as applied live")
        if self.frozen:
            raise ParameterError(where, "register live parameters before the node spins")
        self._entries[name].apply = apply

    def is_live(self, name: str) -> bool:
        entry = self._entries.get(name)
        return entry is not None and entry.apply is not None

    def freeze(self) -> list[str]:
        """The node starts spinning: returns the parameters that become read-only (no applier)."""
        self.frozen = True
        return [n for n, e in self._entries.items() if e.apply is None]

    def read_only(self, name: str) -> bool:
        return self.frozen and name in self._entries and not self.is_live(name)

    def check(self, name: str, value: Any) -> str | None:
        """Why ``value`` cannot be set for ``name`` now, or None (also for parameters not declared here)."""
        entry = self._entries.get(name)
        if entry is None:
            return None
        value = plain_value(value)
        try:
            kind = param_type(value, where=name)
        except ParameterError as exc:
            return str(exc)
        if kind != entry.kind:
            return f"{name}: expects type {entry.kind}, got {value!r} of type {kind}"
        problem = entry.constraints.problem(value)
        if problem is not None:
            return f"{name}: {problem}"
        if self.frozen and entry.apply is None:
            return f"{name} is read-only: it is read once at start-up; restart the node to change it"
        return None

    def apply(self, changes: Sequence[tuple[str, Any]]) -> str | None:
        """Hand accepted values to the node (after ``check``); the reason of the first failure, or None."""
        if not self.frozen:
            return None  # declaring: the node reads the value itself
        for name, value in changes:
            entry = self._entries.get(name)
            if entry is None or entry.apply is None:
                continue
            value = plain_value(value)
            try:
                entry.apply(value)
            except QuadsafeError as exc:
                self._logger.warning(f"refused parameter change: {name}: {exc}")
                return f"{name}: {exc}"
            self._logger.info(f"parameter '{name}' set to {value!r} (applied live)")
        return None
