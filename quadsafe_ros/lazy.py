"""Lazy re-exports for a package ``__init__`` (PEP 562), so that a heavy dependency loads on first use.

``planning`` re-exports the LP (cvxpy, seconds to import) and ``bounds`` the autotuning
(scipy.optimize): a node that only checks a plan or evaluates a bound must not pay for
them. The package lists the names in ``__all__`` and under ``TYPE_CHECKING`` (so that
type checkers and readers see them) and hands the name -> module table to
:func:`lazy_exports`, which returns the module's ``__getattr__`` and ``__dir__``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, namespace: dict[str, Any], table: Mapping[str, str], public: Sequence[str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """(``__getattr__``, ``__dir__``) for ``package``: ``table`` maps a name to the module that defines it."""

    def module_getattr(name: str) -> Any:
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value  # later look-ups do not come here again
        return value

    def module_dir() -> list[str]:
        return sorted(set(namespace) | set(public))

    return module_getattr, module_dir
