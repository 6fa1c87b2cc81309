"""Reading a file from outside with bounded resources: size, encoding, nesting, YAML aliases.

Every file the project reads may be broken or hostile: a scenario, GAINS.json, PLAN.json, a
node's ``--params-file``, a bag's ``metadata.yaml``. Whatever it holds, reading it costs at
most a bounded amount of memory and time, and every refusal is a
:class:`~quadsafe_ros.errors.FileError` that names the file, the key (or the position) and
the problem, before anything large is built:

* only a regular file is read (not a directory, a FIFO or ``/dev/zero``), of at most
  :data:`MAX_FILE_BYTES` (JSON) or :data:`MAX_YAML_BYTES` (YAML: PyYAML parses some 20 000
  nodes a second), as UTF-8 (the byte offset of a bad byte is named);
* JSON: nesting at most :data:`MAX_DEPTH` levels (the project's documents have 6), integers
  of at most :data:`MAX_INT_DIGITS` digits (Python would otherwise refuse a 5000-digit
  number with a ValueError of its own), no NaN or Infinity (JSON has none);
* YAML (:class:`BoundedLoader`, a :class:`yaml.SafeLoader`): nesting at most
  :data:`MAX_DEPTH`, at most :data:`MAX_YAML_NODES` nodes *after alias expansion*, counted on
  the composed node graph before any Python object is built, and no recursive alias. An
  alias shares its anchor's node, so a 2 KB "billion laughs" document composes into a few
  hundred nodes but expands to 10^9: it is refused here instead of exhausting memory in
  the code that walks it (or in the error message that quotes it). Integers of at most
  :data:`MAX_INT_DIGITS` digits; a value PyYAML cannot convert (a date such as
  ``2024-02-30``) is an error at its line and column, not a traceback.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import yaml

from quadsafe_ros.errors import FileError

__all__ = [
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_INT_DIGITS",
    "MAX_YAML_BYTES",
    "MAX_YAML_NODES",
    "BoundedLoader",
    "LimitError",
    "compose_yaml",
    "load_json",
    "load_yaml",
    "read_text",
]

MAX_FILE_BYTES = 32 * 1024 * 1024
"""Largest file read (32 MiB; a plan of 1000 segments x 200 control points is about 12 MB)."""
MAX_YAML_BYTES = 1024 * 1024
"""Largest YAML file (1 MiB; a scenario with 10 000 obstacles in flow style is about 450 KB)."""
MAX_DEPTH = 64
"""Deepest nesting of lists and mappings."""
MAX_YAML_NODES = 250_000
"""Most YAML nodes after alias expansion (a scenario with 10 000 obstacles has about 110 000)."""
MAX_INT_DIGITS = 100
"""Longest integer literal."""

_FILE = "(file)"
_DOC = "(document)"


def read_text(path: str | os.PathLike[str], *, what: str = "the file", max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of the regular file ``path`` (at most ``max_bytes``), else a :class:`FileError`.

    ``what`` names the file in the message of an unreadable one ("cannot read the plan (...)").
    """
    p = Path(path)
    label = str(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise FileError(label, _FILE, f"cannot read {what} ({exc.strerror or exc})") from None
    if p.is_dir():
        raise FileError(label, _FILE, f"cannot read {what}: a directory, not a file")
    if not p.is_file():
        raise FileError(label, _FILE, f"cannot read {what}: not a regular file")
    if st.st_size > max_bytes:
        raise FileError(label, _FILE, f"{st.st_size} bytes is larger than the limit of {max_bytes} bytes")
    try:
        with p.open("rb") as fh:
            data = fh.read(max_bytes + 1)  # a file growing while read stays bounded too
    except OSError as exc:
        raise FileError(label, _FILE, f"cannot read {what} ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise FileError(label, _FILE, f"larger than the limit of {max_bytes} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileError(label, _FILE, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None


# --------------------------------------------------------------------------------------------
# JSON


def _json_depth(doc: Any) -> int:
    """Deepest nesting of lists and objects in a parsed document (iterative: no recursion)."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(doc, 1)]
    while stack:
        obj, depth = stack.pop()
        if isinstance(obj, dict):
            children = obj.values()
        elif isinstance(obj, list):
            children = obj
        else:
            continue
        deepest = max(deepest, depth)
        if deepest > MAX_DEPTH:
            break
        stack.extend((c, depth + 1) for c in children if isinstance(c, (dict, list)))
    return deepest


def load_json(path: str | os.PathLike[str], *, what: str = "the file", max_bytes: int = MAX_FILE_BYTES) -> Any:
    """Read and parse a JSON file within the limits of the module docstring."""
    label = str(path)
    text = read_text(path, what=what, max_bytes=max_bytes)

    def parse_int(s: str) -> int:
        if len(s.lstrip("-")) > MAX_INT_DIGITS:
            raise _RefusedError(f"an integer of {len(s.lstrip('-'))} digits (at most {MAX_INT_DIGITS})")
        return int(s)

    def parse_constant(name: str) -> float:
        raise _RefusedError(f"non-finite number {name} (JSON has no NaN or Infinity)")

    try:
        doc = json.loads(text, parse_int=parse_int, parse_constant=parse_constant)
    except _RefusedError as exc:
        raise FileError(label, _DOC, str(exc)) from None
    except RecursionError:
        raise FileError(label, _DOC, f"nested deeper than {MAX_DEPTH} levels") from None
    except json.JSONDecodeError as exc:
        raise FileError(label, f"line {exc.lineno}, column {exc.colno}", f"not valid JSON: {exc.msg}") from None
    except ValueError as exc:  # e.g. a number Python cannot convert
        raise FileError(label, _DOC, f"not valid JSON: {exc}") from None
    if _json_depth(doc) > MAX_DEPTH:
        raise FileError(label, _DOC, f"nested deeper than {MAX_DEPTH} levels")
    return doc


class _RefusedError(Exception):
    """A JSON value refused while parsing (json re-raises hook exceptions unchanged)."""


# --------------------------------------------------------------------------------------------
# YAML


class LimitError(yaml.composer.ComposerError):
    """A YAML document over one of the limits (well-formed YAML the loader refuses)."""


class BoundedLoader(yaml.SafeLoader):
    """:class:`yaml.SafeLoader` with bounded nesting, node count (after alias expansion) and integers.

    Subclass it to add constructors (the scenario loader adds YAML 1.2 floats and duplicate-key
    detection). The limits raise :class:`LimitError` or
    :class:`yaml.constructor.ConstructorError` with the position, which :func:`load_yaml` and
    :func:`compose_yaml` turn into a :class:`FileError`.
    """

    max_depth = MAX_DEPTH
    max_nodes = MAX_YAML_NODES

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._composed = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        self._depth += 1
        try:
            if self._depth > self.max_depth:
                raise LimitError(
                    None, None, f"nested deeper than {self.max_depth} levels", self.peek_event().start_mark
                )
            if not self.check_event(yaml.AliasEvent):
                self._composed += 1
                if self._composed > self.max_nodes:
                    raise LimitError(None, None, f"more than {self.max_nodes} nodes", self.peek_event().start_mark)
            return super().compose_node(parent, index)  # type: ignore[no-any-return]
        finally:
            self._depth -= 1

    def compose_document(self) -> yaml.Node | None:
        node = super().compose_document()
        if node is not None:
            _check_expansion(node, self.max_nodes)
        return node  # type: ignore[no-any-return]

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep=deep)
        except yaml.YAMLError:
            raise
        except (ValueError, OverflowError) as exc:  # a value PyYAML's constructors cannot convert
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read the value {node.value!r:.60}: {exc}", node.start_mark
            ) from None

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        digits = len(str(node.value).replace("_", "").lstrip("+-"))
        if digits > MAX_INT_DIGITS:
            raise yaml.constructor.ConstructorError(
                None, None, f"an integer of {digits} digits (at most {MAX_INT_DIGITS})", node.start_mark
            )
        return super().construct_yaml_int(node)  # type: ignore[no-any-return]


BoundedLoader.add_constructor("tag:yaml.org,2002:int", BoundedLoader.construct_yaml_int)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _check_expansion(root: yaml.Node, limit: int) -> None:
    """Refuse a node graph that expands to more than ``limit`` nodes, or that contains itself.

    Aliases make the composed graph a DAG (or, with an alias inside its own anchor, a cycle);
    size(n) = 1 + sum of its children's sizes counts every node as often as the document's
    expansion repeats it. Iterative post-order with memoisation: linear in the graph.
    """
    size: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if children_done:
            on_path.discard(key)
            total = 1 + sum(size[id(c)] for c in _children(node))
            if total > limit:
                raise LimitError(
                    None,
                    None,
                    f"expands to more than {limit} nodes (aliases repeat their anchor's content): refused",
                    node.start_mark,
                )
            size[key] = total
            continue
        if key in size:
            continue
        if key in on_path:
            raise LimitError(None, None, "a recursive alias (a node that contains itself)", node.start_mark)
        on_path.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)


def _yaml_error(label: str, exc: yaml.YAMLError) -> FileError:
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else _DOC
        problem = exc.problem or exc.context or "invalid YAML"
        # Constructor errors and limits are well-formed YAML the loader refuses (an unsafe tag, a
        # duplicate key, a billion laughs); the rest (scanner, parser, undefined alias) is syntax.
        refused = isinstance(exc, (yaml.constructor.ConstructorError, LimitError))
        kind = "YAML error" if refused else "YAML syntax error"
        return FileError(label, where, f"{kind}: {problem}")
    return FileError(label, _DOC, f"YAML error: {exc}")


def load_yaml(text: str, label: str, loader: type[BoundedLoader] = BoundedLoader) -> Any:
    """Parse one YAML document with ``loader`` (a :class:`BoundedLoader`); errors name ``label`` and the position."""
    try:
        return yaml.load(text, Loader=loader)
    except yaml.YAMLError as exc:
        raise _yaml_error(label, exc) from None
    except RecursionError:  # defence in depth: the depth limit is far below Python's
        raise FileError(label, _DOC, f"nested deeper than {MAX_DEPTH} levels") from None


def compose_yaml(text: str, label: str) -> yaml.Node | None:
    """The node graph of one YAML document (no Python objects built), within the limits."""
    try:
        return yaml.compose(text, Loader=BoundedLoader)
    except yaml.YAMLError as exc:
        raise _yaml_error(label, exc) from None
    except RecursionError:
        raise FileError(label, _DOC, f"nested deeper than {MAX_DEPTH} levels") from None
