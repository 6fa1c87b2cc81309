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
     "c1": ..., "L_p": 0.2121, ..., "method": "multistart", "seed": 0, "wall_time_s": 0.2,
     "loop": {"control_rate": 100.0, ..., "rate_source": "gyro", "mode": "onboard", ...},
     "delay_margin_s": 0.3286, "margin_factor": 1.5,
     "gain_box": {"kp": [0.001, 0.05], ..., "kw": [0.0001, 0.05]}, "objective_bounds": "ideal"}

The loop section (:class:`~quadsafe_ros.parameters.LoopParams`) is the loop the gains were
tuned for, ``delay_margin_s`` the largest pose-to-command latency at which that loop, with
these gains, is still stable (the lifted linearisation of
:mod:`quadsafe_ros.bounds.delay_margin`), ``margin_factor`` the margin asked of the tuner as a
multiple of ``loop.latency``. Files written before the loop was recorded have none of these
keys and still load: their margin is computed on load, for the loop passed to the loader or
else the default loop ``LoopParams()``.

The stored figures are there for people and other tools to read; nothing trusts
them. :func:`load_gains` recomputes the bounds (and the delay margin) from the gains and
refuses, with the cause named, a file whose vehicle is not the vehicle at hand, whose stored
figures disagree with the recomputation (a hand-edited gain, a different formula version),
that holds a non-finite number, or whose gains' delay margin for the loop in force is below
that loop's latency (``loop.latency``: the gains would not keep that loop stable).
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
from quadsafe_ros.parameters import InitialSetParams, LoopParams, from_section, to_dict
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
# The margin is found by scan and bisection to 1e-6 s; another LAPACK may move a bisection step.
MARGIN_ATOL = 1e-5
# LoopParams fields the delay margin depends on (not the latency it is compared with, nor the noise).
_MARGIN_FIELDS = ("control_rate", "pose_rate", "rate_source", "mode", "firmware_rate")


@dataclass(frozen=True)
class GainsFile:
    """A loaded (and re-verified) gains file."""

    bounds: UniformBounds
    method: str
    seed: int | None
    wall_time_s: float | None
    evaluations: int | None = None
    weights: tuple[float, float, float] | None = None
    loop: LoopParams | None = None  # the loop in force: the loader's, else the file's, else LoopParams()
    delay_margin_s: float | None = None  # these gains' delay margin for ``loop`` (recomputed on load)
    margin_factor: float | None = None  # the margin the tuner asked for, x loop.latency (None: not recorded)
    gain_box: dict[str, list[float]] | None = None  # the box the tuner searched (for people; not checked)
    objective_bounds: str | None = None  # whose bounds the tuner minimised: "ideal" or "loop"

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
    loop: LoopParams | None = None,
    delay_margin_s: float | None = None,
    margin_factor: float | None = None,
    gain_box: dict[str, list[float]] | None = None,
    objective_bounds: str | None = None,
) -> dict[str, Any]:
    """The JSON document of a gains file (see the module docstring); the loop keys only when ``loop`` is given."""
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
    if loop is not None:
        doc["loop"] = to_dict(loop)
        doc["delay_margin_s"] = delay_margin_s
        doc["margin_factor"] = margin_factor
    if gain_box is not None:
        doc["gain_box"] = {k: [float(a), float(b)] for k, (a, b) in gain_box.items()}
    if objective_bounds is not None:
        doc["objective_bounds"] = objective_bounds
    return doc


def save_gains(path: str | os.PathLike[str], result: Any) -> Path:
    """Write ``result`` (a :class:`~quadsafe_ros.bounds.autotune.TuneResult` or a :class:`GainsFile`) to ``path`` atomically."""
    weights = result.weights
    box = getattr(result, "box", None)
    doc = gains_document(
        result.bounds,
        method=result.method,
        seed=result.seed,
        wall_time_s=result.wall_time_s,
        evaluations=result.evaluations,
        weights=None if weights is None else tuple(weights),
        loop=getattr(result, "loop", None),
        delay_margin_s=getattr(result, "delay_margin_s", None),
        margin_factor=getattr(result, "margin_factor", None),
        gain_box=box.to_dict() if box is not None else getattr(result, "gain_box", None),
        objective_bounds=getattr(result, "objective_bounds", None),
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


def gains_from_document(doc: Any, vehicle: VehicleParams | None = None, loop: LoopParams | None = None) -> GainsFile:
    """Validate a parsed gains document and recompute its bounds and delay margin (see :func:`load_gains`)."""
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
    in_force, margin, factor = _loop_margin(doc, bounds, loop)
    box = doc.get("gain_box")
    if box is not None and not isinstance(box, Mapping):
        raise ParameterError("gain_box", f"must be a mapping or null, got {type(box).__name__}")
    objective_bounds = doc.get("objective_bounds")
    if objective_bounds is not None and not isinstance(objective_bounds, str):
        raise ParameterError("objective_bounds", f"must be a string or null, got {objective_bounds!r}")
    return GainsFile(
        bounds=bounds,
        method=method,
        seed=seed,
        wall_time_s=wall_f,
        evaluations=ev,
        weights=weights,
        loop=in_force,
        delay_margin_s=margin,
        margin_factor=factor,
        gain_box=None if box is None else {str(k): list(v) for k, v in box.items()},
        objective_bounds=objective_bounds,
    )


def _same_dynamics(a: LoopParams, b: LoopParams) -> bool:
    return all(getattr(a, f) == getattr(b, f) for f in _MARGIN_FIELDS)


def _loop_margin(
    doc: Mapping[str, Any], bounds: UniformBounds, loop: LoopParams | None
) -> tuple[LoopParams, float, float | None]:
    """(the loop in force, the gains' delay margin for it, the recorded margin factor); refusals name the field."""
    from quadsafe_ros.bounds.delay_margin import delay_margin
    from quadsafe_ros.bounds.hover_loop import describe_loop

    raw = doc.get("loop")
    stored = doc.get("delay_margin_s")
    factor_raw = doc.get("margin_factor")
    if raw is None and (stored is not None or factor_raw is not None):
        raise ParameterError("loop", "is missing: the file gives a delay margin but not the loop it is for")
    file_loop = None if raw is None else from_section(LoopParams, raw, "loop")
    factor = None if factor_raw is None else _number(doc, "margin_factor", "")
    if factor is not None and factor < 1.0:
        raise ParameterError("margin_factor", f"must be >= 1, got {factor}")
    file_margin = None
    if file_loop is not None:
        file_margin = delay_margin(bounds.gains, bounds.vehicle, file_loop)
        if stored is not None:
            s = _number(doc, "delay_margin_s", "")
            if abs(s - file_margin) > MARGIN_ATOL:
                raise QuadsafeError(
                    f"delay_margin_s: the file says {s!r} s but the gains give {file_margin!r} s for its loop; "
                    "the file was edited or written by a different version: re-run `quadsafe tune`"
                )
    in_force = loop if loop is not None else file_loop if file_loop is not None else LoopParams()
    if file_loop is not None and file_margin is not None and _same_dynamics(in_force, file_loop):
        margin = file_margin
    else:
        margin = delay_margin(bounds.gains, bounds.vehicle, in_force)
    if in_force.latency > margin:
        g = bounds.gains
        raise QuadsafeError(
            f"loop.latency: {in_force.latency:g} s is more than the delay margin of these gains "
            f"(kp={g.kp:.4g} kv={g.kv:.4g} kR={g.kR:.4g} kw={g.kw:.4g}) for this loop ({describe_loop(in_force)}), "
            f"{margin:.4g} s: the loop would not be stable; re-run `quadsafe tune` for this loop"
        )
    return in_force, margin, factor


def load_gains(
    path: str | os.PathLike[str], vehicle: VehicleParams | None = None, loop: LoopParams | None = None
) -> GainsFile:
    """Read a gains file, recompute its bounds and delay margin and check them (see the module docstring).

    With ``vehicle`` given, the file must have been tuned for that vehicle (mass
    and inertia); without it, the file's own vehicle is used. With ``loop`` given (a
    scenario's ``loop``), the gains' delay margin for that loop must be at least its
    latency; without it, the file's loop (or ``LoopParams()``) is the one checked. Every refusal raises
    :class:`QuadsafeError` (or its subclass :class:`ParameterError`) whose message
    starts with the file name and names the field.
    """
    p = Path(path)
    try:
        doc = load_json(p, what="the gains file")  # bounded: size, UTF-8, nesting, NaN
        return gains_from_document(doc, vehicle, loop)
    except FileError as exc:
        raise ParameterError(f"{p}: {exc.key}", exc.problem) from None
    except ParameterError as exc:
        raise ParameterError(f"{p}: {exc.field}", exc.problem) from None
    except QuadsafeError as exc:
        raise QuadsafeError(f"{p}: {exc}") from None
