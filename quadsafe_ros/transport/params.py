"""ROS 2 command-line arguments and parameters, parsed the way rcl parses them.

Supported, as ``ros2 run pkg node --ros-args ...`` accepts them:

- ``-p name:=value`` / ``--param name:=value``: the value is YAML, typed as
  rcl_yaml_param_parser types it (``true``/``yes``/``on``... -> bool, ``strtol`` base 0
  -> integer, ``strtod`` -> double, ``.inf``/``.nan``, anything else or quoted -> string,
  ``[..]`` -> a homogeneous array);
- ``--params-file FILE.yaml`` in ROS's format: node keys (``controller``,
  ``/cf1/controller``, nested ``cf1: controller:``, wildcards ``/**`` and ``*``) holding
  ``ros__parameters:``; nested maps below it are ``.``-separated parameter names;
- ``-r __ns:=/cf1``, ``-r __node:=name`` (optionally ``node:__ns:=...``) and topic remaps
  ``-r from:=to``;
- ``--log-level [name:=]LEVEL``; ``-e/--enclave ENCLAVE`` (the SROS2 enclave: kept in
  ``RosArgs.enclave``, the DDS participant's USER_DATA names it as rmw_cyclonedds does);
  the other logging flags are accepted and ignored.

Later arguments override earlier ones; within one file an exact node key overrides a
wildcard key. Parameters are typed by their default; an override of another type, or
one naming a parameter the node never declares, is a ParameterError naming both.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from quadsafe_ros.errors import FileError, ParameterError
from quadsafe_ros.files.bounded import MAX_YAML_BYTES, compose_yaml, read_text
from quadsafe_ros.transport.names import (
    fully_qualified_node_name,
    normalize_namespace,
    resolve_topic,
    validate_node_name,
)

__all__ = [
    "ParameterRejectedError",
    "ParameterStore",
    "RosArgs",
    "load_params_file",
    "param_type",
    "parse_param_value",
    "parse_ros_args",
    "remove_ros_args",
]

ParamValue = bool | int | float | str | list[bool] | list[int] | list[float] | list[str]

_TRUE = {"Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"}
_FALSE = {"N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"}
_YAML_SPECIAL_FLOATS = {
    ".nan": math.nan,
    ".NaN": math.nan,
    ".NAN": math.nan,
    ".inf": math.inf,
    ".Inf": math.inf,
    ".INF": math.inf,
    "+.inf": math.inf,
    "+.Inf": math.inf,
    "+.INF": math.inf,
    "-.inf": -math.inf,
    "-.Inf": -math.inf,
    "-.INF": -math.inf,
}
# strtol(base 0): decimal, 0x hex, leading-0 octal.
_C_INT = re.compile(r"^\s*[+-]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)$")
# strtod: decimal with optional exponent, inf/infinity/nan, hex floats.
_C_FLOAT = re.compile(
    r"^\s*[+-]?(([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?|inf(inity)?|nan|0[xX]([0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)([pP][+-]?[0-9]+)?)$",
    re.IGNORECASE,
)
_INT64_MAX = 2**63 - 1

_IGNORED_FLAGS_WITH_VALUE = {"--log-config-file", "--log-file-name"}
_IGNORED_FLAGS = {
    "--enable-rosout-logs",
    "--disable-rosout-logs",
    "--enable-stdout-logs",
    "--disable-stdout-logs",
    "--enable-external-lib-logs",
    "--disable-external-lib-logs",
}
LOG_LEVELS = ("debug", "info", "warn", "error", "fatal")


class ParameterRejectedError(ParameterError):
    """A parameter value breaks its constraints (choices, range, length; parameter_rules.py)."""


# ------------------------------------------------------------------ value typing


def parse_scalar(text: str, *, quoted: bool = False) -> bool | int | float | str:
    """Type one YAML scalar as rcl_yaml_param_parser's get_value() does (quoted -> string)."""
    if quoted:
        return text
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    if _C_INT.match(text):
        t = text.strip()
        sign = -1 if t.startswith("-") else 1
        digits = t.lstrip("+-")
        if digits.lower().startswith("0x"):
            v = int(digits, 16)
        elif len(digits) > 1 and digits.startswith("0"):
            v = int(digits, 8)
        else:
            v = int(digits)
        v *= sign
        if -_INT64_MAX - 1 <= v <= _INT64_MAX:
            return v
        # strtol overflows (ERANGE): rcl falls through to strtod.
        return float(v)
    if text in _YAML_SPECIAL_FLOATS:
        return _YAML_SPECIAL_FLOATS[text]
    if _C_FLOAT.match(text):
        t = text.strip()
        if "x" in t.lower() and not t.lower().lstrip("+-").startswith("inf"):
            sign = -1.0 if t.startswith("-") else 1.0
            body = t.lstrip("+-")
            if "p" not in body.lower():
                body += "p0"
            return sign * float.fromhex(body)
        return float(t)
    return text


def _typed_from_node(node: yaml.Node, where: str) -> ParamValue:
    if isinstance(node, yaml.ScalarNode):
        if node.style is None and node.value == "":
            raise ParameterError(where, "no value given")
        return parse_scalar(node.value, quoted=node.style in ("'", '"'))
    if isinstance(node, yaml.SequenceNode):
        items = []
        for i, item in enumerate(node.value):
            if not isinstance(item, yaml.ScalarNode):
                raise ParameterError(f"{where}[{i}]", "arrays may hold scalars only")
            items.append(_typed_from_node(item, f"{where}[{i}]"))
        kinds = {_scalar_kind(x) for x in items}
        if len(kinds) > 1:
            raise ParameterError(where, f"array elements must all have one type, got {sorted(kinds)}")
        return items  # type: ignore[return-value]
    raise ParameterError(where, "a mapping is not a parameter value")


def parse_param_value(text: str, *, where: str = "value") -> ParamValue:
    """A ``-p name:=VALUE`` value, parsed as YAML and typed as rcl types it."""
    try:
        node = yaml.compose(text)
    except yaml.YAMLError as exc:
        raise ParameterError(where, f"cannot parse {text!r} as YAML: {exc}") from None
    if node is None:
        raise ParameterError(where, "no value given")
    return _typed_from_node(node, where)


def _scalar_kind(v: Any) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int):
        return "integer"
    if isinstance(v, float):
        return "double"
    if isinstance(v, str):
        return "string"
    raise TypeError(type(v).__name__)


def param_type(value: Any, *, where: str = "value") -> str:
    """ROS parameter type of a value: bool, integer, double, string or <scalar>_array."""
    if isinstance(value, (bool, int, float, str)):
        return _scalar_kind(value)
    if isinstance(value, (list, tuple)):
        if not value:
            raise ParameterError(where, "an empty list has no element type; give at least one element")
        try:
            kinds = {_scalar_kind(x) for x in value}
        except TypeError as exc:
            raise ParameterError(where, f"array elements must be bool, int, float or str, got {exc}") from None
        if len(kinds) != 1:
            raise ParameterError(where, f"array elements must all have one type, got {sorted(kinds)}")
        return kinds.pop() + "_array"
    raise ParameterError(where, f"unsupported parameter type {type(value).__name__} ({value!r})")


# ------------------------------------------------------------------ params files


def _collect_params(node: yaml.Node, prefix: str, out: dict[str, ParamValue], where: str) -> None:
    if not isinstance(node, yaml.MappingNode):
        raise ParameterError(where, "ros__parameters must be a mapping of parameter names to values")
    for key_node, value_node in node.value:
        key = str(key_node.value)
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value_node, yaml.MappingNode):
            _collect_params(value_node, name, out, where)
        else:
            out[name] = _typed_from_node(value_node, f"{where}: {name}")


def _collect_nodes(node: yaml.Node, path: list[str], out: list[tuple[str, dict[str, ParamValue]]], where: str) -> None:
    if not isinstance(node, yaml.MappingNode):
        raise ParameterError(where, f"expected a mapping under {'/'.join(path) or 'the top level'}")
    for key_node, value_node in node.value:
        key = str(key_node.value)
        if key == "ros__parameters":
            if not path:
                raise ParameterError(where, "ros__parameters must be under a node name")
            params: dict[str, ParamValue] = {}
            _collect_params(value_node, "", params, where)
            pattern = "/".join(p.strip("/") for p in path)
            out.append(("/" + pattern, params))
        else:
            _collect_nodes(value_node, [*path, key], out, where)


def load_params_file(path: str | Path) -> list[tuple[str, dict[str, ParamValue]]]:
    """Read a ROS 2 parameter file: [(node pattern '/ns/node' or with wildcards, {name: value})]."""
    p = Path(path)
    # Bounded (size, UTF-8, nesting, alias expansion): the walk below visits every expanded node.
    try:
        text = read_text(p, what=repr(str(p)), max_bytes=MAX_YAML_BYTES)
    except FileError as exc:
        raise ParameterError("--params-file", exc.problem) from None
    try:
        root = compose_yaml(text, str(p))
    except FileError as exc:
        raise ParameterError("--params-file", f"{p}: invalid YAML: {exc.key}: {exc.problem}") from None
    out: list[tuple[str, dict[str, ParamValue]]] = []
    if root is None:
        return out
    _collect_nodes(root, [], out, f"--params-file {p}")
    return out


def _pattern_regex(pattern: str) -> re.Pattern[str]:
    parts = []
    for token in pattern.strip("/").split("/"):
        if token == "**":
            parts.append("(/[^/]+)*")
        elif token == "*":
            parts.append("/[^/]+")
        else:
            parts.append("/" + re.escape(token))
    return re.compile("^" + "".join(parts) + "$")


def node_pattern_matches(pattern: str, fqn: str) -> bool:
    """Does a params-file node key ('/**', '/cf1/*', 'controller'...) select node ``fqn``?"""
    return bool(_pattern_regex(pattern).match(fqn))


# ------------------------------------------------------------------ --ros-args


@dataclass
class Remap:
    """``-r [node:]from:=to``."""

    from_: str
    to: str
    node: str | None = None


@dataclass
class RosArgs:
    """Everything a ``--ros-args`` section said, in order."""

    # ("file", path, entries) or ("param", name, value), in command-line order.
    sources: list[tuple[str, str, Any]] = field(default_factory=list)
    remaps: list[Remap] = field(default_factory=list)
    log_level: str | None = None
    enclave: str | None = None
    remaining: list[str] = field(default_factory=list)

    def node_name_and_namespace(self, name: str, namespace: str) -> tuple[str, str]:
        """Apply ``__node`` / ``__ns`` remaps to a node's default name and namespace."""
        new_name, new_ns = name, namespace
        for r in self.remaps:
            if r.node is not None and r.node != name:
                continue
            if r.from_ in ("__node", "__name"):
                new_name = validate_node_name(r.to)
            elif r.from_ == "__ns":
                new_ns = normalize_namespace(r.to)
        return new_name, normalize_namespace(new_ns)

    def remap_topic(self, fqn_topic: str, node_name: str, namespace: str) -> str:
        """Apply topic remaps: a rule's names are expanded with the node's namespace first."""
        for r in self.remaps:
            if r.from_.startswith("__") or (r.node is not None and r.node != node_name):
                continue
            if resolve_topic(r.from_, namespace, node_name) == fqn_topic:
                return resolve_topic(r.to, namespace, node_name)
        return fqn_topic

    def overrides_for(self, fqn: str) -> dict[str, tuple[ParamValue, str]]:
        """{name: (value, where it came from)} for node ``fqn``; later sources win."""
        out: dict[str, tuple[ParamValue, str]] = {}
        for kind, label, data in self.sources:
            if kind == "param":
                out[label] = (data, f"-p {label}")
                continue
            # Within a file: wildcard sections first, exact node keys override them.
            entries = [(pat, params) for pat, params in data if node_pattern_matches(pat, fqn)]
            entries.sort(key=lambda e: "*" not in e[0])
            for pat, params in entries:
                for name, value in params.items():
                    out[name] = (value, f"--params-file {label} ({pat})")
        return out


def _enclave(value: str) -> str:
    """An SROS2 enclave name: absolute, like a namespace (rcl_enclave_name_validate)."""
    if not value.startswith("/") or (value != "/" and value.endswith("/")) or "//" in value:
        raise ParameterError("--enclave", f"must be an absolute name such as /quadsafe/controller, got {value!r}")
    if not all(
        part.replace("_", "a").isalnum() and not part[0].isdigit() for part in value.strip("/").split("/") if part
    ):
        raise ParameterError("--enclave", f"only letters, digits and '_' between '/', got {value!r}")
    return value


def _split_assign(arg: str, flag: str) -> tuple[str, str]:
    if ":=" not in arg:
        raise ParameterError(flag, f"expected NAME:=VALUE, got {arg!r}")
    name, _, value = arg.partition(":=")
    if not name:
        raise ParameterError(flag, f"missing name in {arg!r}")
    return name, value


def parse_ros_args(argv: Sequence[str] | None) -> RosArgs:
    """Parse every ``--ros-args ... [--]`` section of argv; other arguments land in ``remaining``."""
    out = RosArgs()
    args = list(argv or [])
    i = 0
    in_ros = False
    while i < len(args):
        a = args[i]
        if a == "--ros-args":
            in_ros = True
            i += 1
            continue
        if not in_ros:
            out.remaining.append(a)
            i += 1
            continue
        if a == "--":
            in_ros = False
            i += 1
            continue

        def value_of(flag: str, i: int = i) -> str:
            if i + 1 >= len(args):
                raise ParameterError(flag, "missing value")
            return args[i + 1]

        if a in ("-p", "--param"):
            name, text = _split_assign(value_of(a), a)
            out.sources.append(("param", name, parse_param_value(text, where=f"-p {name}")))
            i += 2
        elif a == "--params-file":
            path = value_of(a)
            out.sources.append(("file", path, load_params_file(path)))
            i += 2
        elif a in ("-r", "--remap"):
            lhs, rhs = _split_assign(value_of(a), a)
            node, _, from_ = lhs.rpartition(":")
            out.remaps.append(Remap(from_, rhs, node or None))
            i += 2
        elif a == "--log-level":
            level = value_of(a)
            level = level.partition(":=")[2] if ":=" in level else level
            if level.lower() not in LOG_LEVELS:
                raise ParameterError("--log-level", f"unknown level {level!r}; use one of {', '.join(LOG_LEVELS)}")
            out.log_level = level.lower()
            i += 2
        elif a in ("-e", "--enclave"):
            out.enclave = _enclave(value_of(a))
            i += 2
        elif a in _IGNORED_FLAGS_WITH_VALUE:
            value_of(a)
            i += 2
        elif a in _IGNORED_FLAGS:
            i += 1
        else:
            raise ParameterError("--ros-args", f"unknown ROS argument {a!r}")
    return out


def remove_ros_args(argv: Sequence[str]) -> list[str]:
    """argv without its ROS arguments (like rclpy.utilities.remove_ros_args)."""
    return parse_ros_args(argv).remaining


# ------------------------------------------------------------------ the store


@dataclass
class _Declared:
    value: ParamValue
    type: str
    description: str


class ParameterStore:
    """The declared parameters of one node, with the command-line overrides applied."""

    def __init__(self, fqn: str, overrides: dict[str, tuple[ParamValue, str]]) -> None:
        self.fqn = fqn
        self._overrides = dict(overrides)
        self._declared: dict[str, _Declared] = {}

    def declare(
        self,
        name: str,
        default: Any,
        description: str = "",
        *,
        ignore_override: bool = False,
        validate: Callable[[Any], str | None] | None = None,
    ) -> ParamValue:
        """Declare ``name`` typed by ``default``; returns the override if given (and not
        ``ignore_override``, as in rclpy), else the default.

        ``validate(value)`` names a problem with an override (its constraints): the
        override is then refused with ParameterRejectedError and nothing is declared, as rclpy
        refuses an override its descriptor or on-set callback rejects.
        """
        if not isinstance(name, str) or not name:
            raise ParameterError(f"parameter of {self.fqn}", f"name must be a non-empty string, got {name!r}")
        where = f"parameter '{name}' of {self.fqn}"
        if name in self._declared:
            raise ParameterError(where, "declared twice")
        kind = param_type(default, where=where)
        value: Any = list(default) if isinstance(default, (list, tuple)) else default
        if name in self._overrides and not ignore_override:
            given, source = self._overrides[name]
            given_kind = param_type(given, where=f"{where} ({source})")
            if given_kind != kind:
                raise ParameterError(
                    where,
                    f"expects type {kind} but {source} gives {given!r} of type {given_kind}"
                    + (
                        " (write it with a decimal point, e.g. 1.0)"
                        if kind == "double" and given_kind == "integer"
                        else ""
                    ),
                )
            problem = validate(given) if validate is not None else None
            if problem is not None:
                raise ParameterRejectedError(name, f"{problem} ({source})")
            value = given
        self._declared[name] = _Declared(value, kind, description)
        return value

    def set(self, name: str, value: ParamValue) -> None:
        """Store a new value of a declared parameter (the caller checked it: LiveParameters.check)."""
        self.get(name)
        self._declared[name].value = value

    def has(self, name: str) -> bool:
        return name in self._declared

    def get(self, name: str) -> ParamValue:
        if name not in self._declared:
            raise ParameterError(
                f"parameter '{name}' of {self.fqn}", f"not declared; declared: {', '.join(sorted(self._declared))}"
            )
        return self._declared[name].value

    def describe(self) -> dict[str, tuple[ParamValue, str, str]]:
        """{name: (value, type, description)} of every declared parameter."""
        return {k: (d.value, d.type, d.description) for k, d in self._declared.items()}

    def unknown_overrides(self) -> list[tuple[str, str]]:
        """[(name, source)] of overrides naming parameters this node never declared."""
        return [(n, src) for n, (_, src) in self._overrides.items() if n not in self._declared]

    def check_unknown(self) -> None:
        """Raise ParameterError if an override names an undeclared parameter (a typo)."""
        unknown = self.unknown_overrides()
        if unknown:
            name, source = unknown[0]
            raise ParameterError(
                f"parameter '{name}' ({source})",
                f"node {self.fqn} has no such parameter; it declares: {', '.join(sorted(self._declared))}",
            )


def node_identity(name: str, namespace: str, ros_args: RosArgs) -> tuple[str, str, str]:
    """(name, namespace, fully qualified name) after ``__node``/``__ns`` remaps."""
    n, ns = ros_args.node_name_and_namespace(validate_node_name(name), namespace)
    return n, ns, fully_qualified_node_name(ns, n)


def iter_param_names(entries: Iterable[tuple[str, dict[str, ParamValue]]]) -> list[str]:
    """All parameter names in parsed file entries (for diagnostics)."""
    return sorted({n for _, params in entries for n in params})
