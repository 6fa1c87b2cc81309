"""Declaring a node's parameters with validation (:class:`ParameterReader`), and the vehicle's default frame name.

Backend-neutral: it uses only ``node.declare_parameter`` and ``node.logger`` of
:class:`~quadsafe_ros.transport.interface.Node`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from quadsafe_ros.errors import ParameterError

__all__ = ["ParameterReader", "default_child_frame"]


def default_child_frame(namespace: str) -> str:
    """The vehicle's frame name: the namespace's last token ('/cf1' -> 'cf1'), else REP 105's ``base_link``."""
    token = namespace.strip("/").split("/")[-1]
    return token or "base_link"


class ParameterReader:
    """Declare a node's parameters with their defaults (ros2/examples style), validating values.

    ``reader(name, default, description, ...)`` declares ``name`` typed by ``default`` and
    returns its value. A value outside its ``choices`` or range is rejected with an error
    log naming the parameter, and the default is used instead (the node keeps running).
    An override of the wrong type is rejected by the transport (ParameterError naming it);
    it is logged here and the default is used when the backend can ignore the override
    (``ignore_override``), otherwise the error propagates and the node refuses to start:
    a misconfigured controller must fail closed rather than fly on a value nobody chose.
    """

    def __init__(self, node: Any) -> None:
        self.node = node
        self.rejected: list[str] = []

    def _reject(self, name: str, problem: str, default: Any) -> Any:
        line = f"rejected parameter '{name}': {problem}; using the default {default!r}"
        self.rejected.append(line)
        self.node.logger.error(line)
        return default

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
        try:
            value = self.node.declare_parameter(name, default, description)
        except ParameterError as exc:
            line = f"rejected parameter override: {exc}"
            self.node.logger.error(line)
            self.rejected.append(line)
            try:
                return self.node.declare_parameter(name, default, description, ignore_override=True)
            except TypeError:
                raise exc from None
        if choices is not None and value not in choices:
            return self._reject(name, f"must be one of {list(choices)}, got {value!r}", default)
        items = value if isinstance(value, list) else [value]
        if length is not None and len(items) != length:
            return self._reject(name, f"must have {length} elements, got {len(items)}", default)
        for x in items:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                continue
            if isinstance(x, float) and math.isnan(x):
                return self._reject(name, "must not be NaN", default)
            if minimum is not None and not x >= minimum:
                return self._reject(name, f"must be >= {minimum}, got {value!r}", default)
            if exclusive_minimum is not None and not x > exclusive_minimum:
                return self._reject(name, f"must be > {exclusive_minimum}, got {value!r}", default)
            if maximum is not None and not x <= maximum:
                return self._reject(name, f"must be <= {maximum}, got {value!r}", default)
        return value
