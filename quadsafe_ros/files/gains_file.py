"""GAINS.json: the tuned gains and the certified bounds they were tuned for.

A gains file records the vehicle (mass, inertia), the gains of (2.23), gamma1,
gamma2, a_max, the initial-set parameters (Psi_bar, alpha_psi, V1_bar), every
figure of Theorem 4.3.1 / Corollaries 1-3 (c1, c2, V1_bar, V2_bar, beta,
alpha_0..2, t_m, L_u, L_p, L_v, L_f) and how the gains were found (method, seed,
wall time). Example (abridged)::

    {"format": "quadsafe-gains", "version": 1,
     "vehicle": {"name": "crazyflie21", "mass": 0.033, "inertia": [[2.31e-05, 0, 0], ...]},
     "gains": {"kp": 0.05, "kv": 0.0197, "kR": 0.0333, "kw": 0.00103},
     "gamma1": 0.529, "gamma2": 0.672, "a_max": [0.1, 0.1, 9.9],
     "initial_set": {"psi_bar": 0.005, "alpha_psi": 0.4, "V1_bar": 0.0001},
     "c1": ..., "L_p": 0.2121, ..., "method": "multistart", "seed": 0, "wall_time_s": 0.2}

The stored figures are there for people and other tools to read; nothing trusts
them. :func:`load_gains` recomputes the bounds from the gains and refuses, with
the cause named, a file whose vehicle is not the vehicle at hand, whose stored
figures disagree with the recomputation (a hand-edited gain, a different
formula version) or that holds a non-finite number.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadsafe_ros.bounds.uniform_bounds import UniformBounds, uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import FileError, ParameterError, QuadsafeError
from quadsafe_ros.files.atomic import write_json_atomic
from quadsafe_ros.files.bounded import load_json
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams
from quadsafe_ros.values import finite_number

__all__ = [
    "FORMAT",
    "VERSION",
    "GainsFile",
    "gains_document",
    "gains_from_document",
    "load_gains",
    "save_gains",
]

FORMAT = "quadsafe-gains"
VERSION = 1
FIGURES = ("c1", "c2", "V1_bar", "V2_bar", "beta", "alpha_0", "alpha_1", "alpha_2", "t_m", "L_u", "L_p", "L_v", "L_f")
# Stored and recomputed figures must agree to this relative tolerance. JSON keeps
# every digit of a float (repr round-trips), so the only differences are from a
# different LAPACK on another machine, many orders of magnitude below this.
FIGURE_RTOL = 1e-6
VEHICLE_RTOL = 1e-9


@dataclass(frozen=True)
class GainsFile:
    """A loaded (and re-verified) gains file."""

    bounds: UniformBounds
    method: str
    seed: int | None
    wall_time_s: float | None
    evaluations: int | None = None
    weights: tuple[float, float, float] | None = None

    @property
    def gains(self) -> ControlGains:
        return self.bounds.gains

    @property
    def vehicle(self) -> VehicleParams:
        return self.bounds.vehicle


def gains_document(
    bounds: UniformBounds,
    *,
    method: str,
    seed: int | None,
    wall_time_s: float | None,
    evaluations: int | None = None,
    weights: tuple[float, float, float] | None = None,
) -> dict[str, Any]:
    """The JSON document of a gains file (see the module docstring)."""
    v = bounds.vehicle
    doc: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "vehicle": {"name": v.name, "mass": v.mass, "inertia": [list(row) for row in v.inertia]},
        "gains": bounds.gains.to_dict(),
        "gamma1": bounds.gamma1,
        "gamma2": bounds.gamma2,
        "a_max": list(bounds.a_max),
        "initial_set": {
            "psi_bar": bounds.initial_set.psi_bar,
            "alpha_psi": bounds.initial_set.alpha_psi,
            "V1_bar": bounds.initial_set.V1_bar,
        },
    }
    doc.update(bounds.to_dict())
    doc["method"] = method
    doc["seed"] = seed
    doc["wall_time_s"] = wall_time_s
    doc["evaluations"] = evaluations
    doc["weights"] = None if weights is None else list(weights)
    return doc


def save_gains(path: str | os.PathLike[str], result: Any) -> Path:
    """Write ``result`` (a :class:`~quadsafe_ros.bounds.autotune.TuneResult` or a :class:`GainsFile`) to ``path`` atomically."""
    weights = result.weights
    doc = gains_document(
        result.bounds,
        method=result.method,
        seed=result.seed,
        wall_time_s=result.wall_time_s,
        evaluations=result.evaluations,
        weights=None if weights is None else tuple(weights),
    )
    _check_finite(doc, "")
    return write_json_atomic(path, doc)


def _check_finite(obj: Any, where: str) -> None:
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ParameterError(where or "gains file", f"is not finite ({obj})")
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            _check_finite(v, f"{where}.{k}" if where else str(k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _check_finite(v, f"{where}[{i}]")


def _number(doc: Mapping[str, Any], key: str, where: str) -> float:
    if key not in doc:
        raise ParameterError(f"{where}{key}", "is missing")
    return finite_number(f"{where}{key}", doc[key])


def _mapping(doc: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    v = doc.get(key)
    if not isinstance(v, Mapping):
        raise ParameterError(key, f"must be a mapping, got {type(v).__name__}")
    return v


def gains_from_document(doc: Any, vehicle: VehicleParams | None = None) -> GainsFile:
    """Validate a parsed gains document and recompute its bounds (see :func:`load_gains`)."""
    if not isinstance(doc, Mapping):
        raise ParameterError("gains file", f"must be a JSON object, got {type(doc).__name__}")
    if doc.get("format") != FORMAT:
        raise ParameterError("format", f"must be {FORMAT!r}, got {doc.get('format')!r}")
    if doc.get("version") != VERSION:
        raise ParameterError("version", f"unsupported version {doc.get('version')!r} (this build reads {VERSION})")
    _check_finite(dict(doc), "")

    vdoc = _mapping(doc, "vehicle")
    mass = _number(vdoc, "mass", "vehicle.")
    inertia = vdoc.get("inertia")
    try:
        J = np.asarray(inertia, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("vehicle.inertia", f"must be a 3x3 matrix, got {inertia!r}") from None
    if J.shape != (3, 3):
        raise ParameterError("vehicle.inertia", f"must be a 3x3 matrix, got shape {J.shape}")
    if vehicle is None:
        name = vdoc.get("name")
        vehicle = VehicleParams(
            mass=mass,
            inertia=tuple((float(r[0]), float(r[1]), float(r[2])) for r in J),
            name=name if isinstance(name, str) else "from-gains-file",
        )
    else:
        if not math.isclose(mass, vehicle.mass, rel_tol=VEHICLE_RTOL):
            raise QuadsafeError(
                f"vehicle.mass: the gains were tuned for a {mass} kg vehicle, this vehicle is {vehicle.mass} kg"
            )
        if not np.allclose(J, vehicle.J, rtol=VEHICLE_RTOL, atol=0.0):
            raise QuadsafeError(
                f"vehicle.inertia: the gains were tuned for inertia {J.tolist()}, this vehicle has {vehicle.J.tolist()}"
            )

    gdoc = _mapping(doc, "gains")
    gains = ControlGains(*(_number(gdoc, k, "gains.") for k in ("kp", "kv", "kR", "kw")))
    g1 = _number(doc, "gamma1", "")
    g2 = _number(doc, "gamma2", "")
    a_raw = doc.get("a_max")
    if not isinstance(a_raw, list) or len(a_raw) != 3:
        raise ParameterError("a_max", f"must be a list of 3 numbers, got {a_raw!r}")
    a_max = [_number({"a": x}, "a", f"a_max[{i}]") for i, x in enumerate(a_raw)]
    # "certificate" is the key GAINS.json files written before the initial set had its own name use.
    key = "initial_set" if "initial_set" in doc or "certificate" not in doc else "certificate"
    cdoc = _mapping(doc, key)
    cert = InitialSetParams(*(_number(cdoc, k, f"{key}.") for k in ("psi_bar", "alpha_psi", "V1_bar")))
    bounds = uniform_bounds(vehicle, gains, g1, g2, a_max, cert)

    recomputed = bounds.to_dict()
    for name in FIGURES:
        stored = _number(doc, name, "")
        if not math.isclose(stored, recomputed[name], rel_tol=FIGURE_RTOL, abs_tol=0.0):
            raise QuadsafeError(
                f"{name}: the file says {stored!r} but the gains give {recomputed[name]!r}; "
                "the file was edited or written by a different version: re-run `quadsafe tune`"
            )

    method = doc.get("method")
    if not isinstance(method, str):
        raise ParameterError("method", f"must be a string, got {method!r}")
    seed = doc.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise ParameterError("seed", f"must be an integer or null, got {seed!r}")
    wall = doc.get("wall_time_s")
    wall_f = None if wall is None else _number(doc, "wall_time_s", "")
    ev = doc.get("evaluations")
    if ev is not None and (isinstance(ev, bool) or not isinstance(ev, int)):
        raise ParameterError("evaluations", f"must be an integer or null, got {ev!r}")
    w = doc.get("weights")
    weights: tuple[float, float, float] | None = None
    if w is not None:
        if not isinstance(w, list) or len(w) != 3:
            raise ParameterError("weights", f"must be a list of 3 numbers or null, got {w!r}")
        w0, w1, w2 = (_number({"w": x}, "w", f"weights[{i}]") for i, x in enumerate(w))
        weights = (w0, w1, w2)
    return GainsFile(bounds=bounds, method=method, seed=seed, wall_time_s=wall_f, evaluations=ev, weights=weights)


def load_gains(path: str | os.PathLike[str], vehicle: VehicleParams | None = None) -> GainsFile:
    """Read a gains file, recompute its bounds and check them (see the module docstring).

    With ``vehicle`` given, the file must have been tuned for that vehicle (mass
    and inertia); without it, the file's own vehicle is used. Every refusal raises
    :class:`QuadsafeError` (or its subclass :class:`ParameterError`) whose message
    starts with the file name and names the field.
    """
    p = Path(path)
    try:
        doc = load_json(p, what="the gains file")  # bounded: size, UTF-8, nesting, NaN
        return gains_from_document(doc, vehicle)
    except FileError as exc:
        raise ParameterError(f"{p}: {exc.key}", exc.problem) from None
    except ParameterError as exc:
        raise ParameterError(f"{p}: {exc.field}", exc.problem) from None
    except QuadsafeError as exc:
        raise QuadsafeError(f"{p}: {exc}") from None
