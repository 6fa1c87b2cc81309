"""The array alias and the one validator of numbers and vectors that every layer uses.

One rule for what a number is, everywhere a value arrives from outside (a scenario,
a GAINS.json or PLAN.json, a constructor argument, a node parameter): an ``int``,
a ``float`` or a numpy real scalar, finite. ``bool`` is *not* a number (YAML's
``yes`` and JSON's ``true`` must not silently become 1.0), and neither is a string
(``"0.03"`` is a typo in a file, not a mass). Each refusal names the field.

``error`` lets a caller raise its own subclass of :class:`~quadsafe_ros.errors.ParameterError`
(a plan's :class:`~quadsafe_ros.files.plan_file.PlanError`, a scenario's error that also
names the file) with the same wording.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.errors import ParameterError

Array = NDArray[np.float64]
"""A float64 numpy array: the one alias for arrays of reals in the project."""

ErrorFactory = Callable[[str, str], Exception]
"""``error(field, problem)`` -> the exception to raise."""

__all__ = ["Array", "ErrorFactory", "is_number", "finite_number", "integer", "vec3", "finite_array"]


def is_number(value: Any) -> bool:
    """True for an int, float or numpy real scalar; False for bool, str and everything else."""
    if isinstance(value, (bool, np.bool_)):
        return False
    return isinstance(value, (int, float, np.integer, np.floating))


def finite_number(
    field: str,
    value: Any,
    *,
    positive: bool = False,
    nonneg: bool = False,
    error: ErrorFactory = ParameterError,
) -> float:
    """``value`` as a finite float (> 0 with ``positive``, >= 0 with ``nonneg``), else ``error(field, ...)``."""
    if not is_number(value):
        raise error(field, f"must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise error(field, f"must be finite, got {v}")
    if positive and v <= 0.0:
        raise error(field, f"must be > 0, got {v}")
    if nonneg and v < 0.0:
        raise error(field, f"must be >= 0, got {v}")
    return v


def integer(field: str, value: Any, *, minimum: int | None = None, error: ErrorFactory = ParameterError) -> int:
    """``value`` as an int (not a bool, not a float such as 3.0), at least ``minimum`` if given."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise error(field, f"must be an integer, got {value!r}")
    n = int(value)
    if minimum is not None and n < minimum:
        raise error(field, f"must be >= {minimum}, got {n}")
    return n


def vec3(field: str, value: Any, *, error: ErrorFactory = ParameterError) -> tuple[float, float, float]:
    """A sequence (or 1-D array) of 3 finite numbers as a tuple of floats; ``field[i]`` names a bad entry."""
    if isinstance(value, np.ndarray):
        if value.shape != (3,):
            raise error(field, f"must be 3 numbers, got shape {value.shape}")
        value = value.tolist()
    if not isinstance(value, Sequence) or isinstance(value, (str, bytes)) or len(value) != 3:
        raise error(field, f"must be a list of 3 numbers, got {value!r}")
    a, b, c = (finite_number(f"{field}[{i}]", x, error=error) for i, x in enumerate(value))
    return (a, b, c)


def finite_array(
    field: str, value: Any, shape: tuple[int | None, ...], *, error: ErrorFactory = ParameterError
) -> Array:
    """``value`` as a float64 array of ``shape`` (``None`` = any length on that axis), all finite.

    Booleans and strings are refused like everywhere else (numpy would turn them into 1.0 or fail late).
    """
    desc = "(" + ", ".join("N" if n is None else str(n) for n in shape) + ("," if len(shape) == 1 else "") + ")"
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise error(field, f"must be numbers shaped {desc}") from None
    if raw.dtype.kind not in "iuf":
        raise error(field, f"must be numbers shaped {desc}, got {raw.dtype.name} values")
    a = raw.astype(np.float64)
    if a.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, a.shape, strict=True)):
        raise error(field, f"must be shaped {desc}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise error(field, "contains a non-finite value")
    return a
