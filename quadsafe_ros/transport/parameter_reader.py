"""Declaring a node's parameters with validation (:class:`ParameterReader`), and the vehicle's default frame name.

Backend-neutral: it uses only ``declare_parameter``, ``set_parameter``, ``apply_live``
and ``logger`` of :class:`~quadsafe_ros.transport.interface.Node` (the rules themselves
are in ``parameter_rules.py``, enforced by both backends).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport.parameter_rules import ParameterConstraints
from quadsafe_ros.transport.params import ParameterRejectedError

__all__ = ["ParameterReader", "default_child_frame"]


def default_child_frame(namespace: str) -> str:
    """The vehicle's frame name: the namespace's last token ('/cf1' -> 'cf1'), else REP 105's ``base_link``."""
    token = namespace.strip("/").split("/")[-1]
    return token or "base_link"


class ParameterReader:
    """Declare a node's parameters with their defaults (ros2/examples style), validating values.

    ``reader(name, default, description, ...)`` declares ``name`` typed by ``default``, with
    its ``choices`` / range / ``length`` as :class:`ParameterConstraints` (in the descriptor:
    ``ros2 param describe`` shows them), and returns its value. An override outside them
    is rejected with an error log naming the parameter, and the default is used instead
    (and is what the parameter holds: ``ros2 param get`` shows the value in effect).
    An override of the wrong type is rejected by the transport (ParameterError naming it);
    it is logged here and the default is used when the backend can ignore the override
    (``ignore_override``), otherwise the error propagates and the node refuses to start:
    a misconfigured controller must fail closed rather than fly on a value nobody chose.

    ``reader.live(name, apply)`` lets a declared parameter change while the node runs
    (``ros2 param set``): a new value within its constraints is passed to ``apply``; every
    parameter not registered so before the node spins is read-only.
    """

    def __init__(self, node: Any) -> None:
        self.node = node
        self.rejected: list[str] = []

    def _log_rejection(self, name: str, problem: str, default: Any) -> None:
        line = f"rejected parameter '{name}': {problem}; using the default {default!r}"
        self.rejected.append(line)
        self.node.logger.error(line)

    def _reject(self, name: str, problem: str, default: Any) -> Any:
        """Refuse a declared parameter's value (also one that conflicts with another's): log, reset, default."""
        self._log_rejection(name, problem, default)
        reset = getattr(self.node, "set_parameter", None)
        if reset is not None:
            reset(name, default)  # the parameter server shows the value in use
        return default

    def live(self, name: str, apply: Callable[[Any], None]) -> None:
        """Apply ``name`` live: each accepted new value is passed to ``apply`` (see the class docstring)."""
        self.node.apply_live(name, apply)

    def __call__(
        self,
        name: str,
        default: Any,
        description: str = "",
        *,
        choices: Sequence[Any] | None = None,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: float | None = None,
        length: int | None = None,
    ) -> Any:
        rule = ParameterConstraints(
            choices=None if choices is None else tuple(choices),
            minimum=minimum,
            maximum=maximum,
            exclusive_minimum=exclusive_minimum,
            length=length,
        )
        try:
            value = self.node.declare_parameter(name, default, description, constraints=rule)
        except ParameterRejectedError as exc:  # the backend refused an override that breaks the rule
            self._log_rejection(name, exc.problem, default)
            return self.node.declare_parameter(name, default, description, ignore_override=True, constraints=rule)
        except ParameterError as exc:
            line = f"rejected parameter override: {exc}"
            self.node.logger.error(line)
            self.rejected.append(line)
            try:
                return self.node.declare_parameter(name, default, description, ignore_override=True, constraints=rule)
            except TypeError:
                raise exc from None
        problem = rule.problem(value)
        if problem is not None:  # a node that did not enforce the rule itself (a test double)
            return self._reject(name, problem, default)
        return value
