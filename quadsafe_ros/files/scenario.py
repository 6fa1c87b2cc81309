"""Reach-avoid scenarios: the sets X_o, X_t, X_u of thesis 3.1.1 plus every parameter of the method.

A scenario file is YAML with four required keys and optional sections::

    name: seed_5m                                   # optional, default: the file's stem
    domain: {lower: [0, 0, 0], upper: [5, 5, 5]}    # operating domain X_o (3.1)
    start: [0.5, 0.5, 1.0]                          # nominal initial position p_0 (3.7)
    target: {lower: [4, 4, 4], upper: [5, 5, 5]}    # target set X_t (3.4)
    obstacles:                                      # unsafe set X_u = union of boxes (3.2)-(3.3)
      - {lower: [1, 1, 0], upper: [1.5, 1.5, 5]}
    vehicle: {mass: 0.033, inertia: [2.31e-5, 2.31e-5, 4.125e-5]}   # diagonal or 3x3
    limits: {v_max: [1, 1, 1], a_max: [0.1, 0.1, 9.9]}   # optional: jerk_max, snap_max (m/s^3, m/s^4)
    initial_set: {psi_bar: 0.005, alpha_psi: 0.4, V1_bar: 1.0e-4}
    loop: {control_rate: 100, pose_rate: 100, latency: 0.02, position_noise: 0.0005,
           attitude_noise: 0.002, rate_source: gyro, gyro_noise: 0.01, mode: onboard}
    tuning: {gain_lower: 0.001, gain_upper: 0.05, weights: [1, 0, 0], method: ..., seed: 0}
    planner: {alpha: 0.9, max_vertices: 400, c_sample: 0.9, seed: 0,
              tubes: 4, tree_extend: 1.0, time_budget_s: null}   # the last three beyond the thesis
    trajectory: {control_points: 15, T0: 100, alpha_T: 1.1}

Omitted sections take the seed's values (thesis 5.1, ``../shared/reference/seed-facts.md``),
except ``loop`` (the loop as flown, beyond the thesis: :class:`~quadsafe_ros.parameters.LoopParams`),
whose defaults describe a Crazyflie lab: 100 Hz mocap over the radio, 20 ms, the onboard Lee.
Files are read with the bounded :class:`yaml.SafeLoader` of :mod:`~quadsafe_ros.files.bounded`
(size, nesting and alias expansion limited before anything is built) plus two things: YAML 1.2
floats (``1e-4`` is a number, not the string YAML 1.1 makes of it) and an error on duplicate
keys (PyYAML silently keeps the last one). Every error is a :class:`ScenarioError` whose message
reads ``<file>: <key>: <problem>``. Sizes are physical: coordinates within
+-:data:`MAX_COORDINATE_M` m, at most :data:`MAX_OBSTACLES` obstacles (the ranges of the
parameter sections are in :mod:`quadsafe_ros.parameters`).

The margin p_safe = L_p is not part of the file: it comes from the tuned gains (chapter 4).
:func:`check_margin` validates a scenario against a margin before planning (3.1)-(3.4).
"""

from __future__ import annotations

import difflib
import importlib.resources
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from quadsafe_ros.errors import FileError, ParameterError
from quadsafe_ros.files.bounded import MAX_YAML_BYTES, BoundedLoader, load_yaml, read_text
from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import (
    InitialSetParams,
    Limits,
    LoopParams,
    PlannerParams,
    TrajectoryParams,
    TuningParams,
    from_section,
    to_dict,
)
from quadsafe_ros.values import finite_number, is_number, vec3

__all__ = [
    "Scenario",
    "ScenarioError",
    "check_margin",
    "load_scenario",
    "portable_source",
    "register_reference_loader",
    "scenario_from_mapping",
    "shipped_scenarios",
]

REQUIRED_KEYS = ("domain", "start", "target", "obstacles")
OPTIONAL_KEYS = ("name", "vehicle", "limits", "initial_set", "loop", "tuning", "planner", "trajectory")
# Former names of sections, still read: ``certificate`` was the section of the initial set (4.62)
# before "certificate" came to mean only the Monte Carlo certificate of ``quadsafe certify``.
LEGACY_KEYS = {"certificate": "initial_set"}
_SECTIONS: dict[str, type] = {
    "limits": Limits,
    "initial_set": InitialSetParams,
    "loop": LoopParams,
    "tuning": TuningParams,
    "planner": PlannerParams,
    "trajectory": TrajectoryParams,
}
_DOC = "(document)"  # the key reported for problems with the file as a whole
MAX_COORDINATE_M = 10_000.0
"""Largest |coordinate| of a box or the start (m): a flight room, a field, not a continent."""
MAX_OBSTACLES = 10_000
"""Most obstacle boxes (a lab has a handful; the RRT's cost grows with their number)."""


class ScenarioError(FileError):
    """A bad scenario (file, mapping or margin); the message reads ``<file>: <key>: <problem>``."""


@dataclass(frozen=True)
class Scenario:
    """A validated reach-avoid task (thesis 3.1.1) with the parameters of chapters 3-5.

    ``domain`` is X_o, ``target`` X_t, ``obstacles`` the boxes whose union is X_u (3.3) and
    ``start`` the nominal initial position p_0 of (3.7). Construction through
    :func:`scenario_from_mapping` guarantees: the start lies in the domain and in no obstacle,
    and the target lies inside the domain. ``source`` says where the scenario came from
    (a file path, or a label for scenarios built in code) and prefixes every error.
    """

    name: str
    source: str
    domain: Box
    start: tuple[float, float, float]
    target: Box
    obstacles: tuple[Box, ...]
    vehicle: VehicleParams
    limits: Limits
    initial_set: InitialSetParams
    loop: LoopParams
    tuning: TuningParams
    planner: PlannerParams
    trajectory: TrajectoryParams

    @property
    def start_arr(self) -> np.ndarray:
        return np.asarray(self.start, dtype=float)

    def obstacle_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners of the obstacles as (N_u, 3) arrays (N_u may be 0)."""
        lo = np.array([o.lower for o in self.obstacles], dtype=float).reshape(-1, 3)
        hi = np.array([o.upper for o in self.obstacles], dtype=float).reshape(-1, 3)
        return lo, hi

    def to_dict(self) -> dict[str, Any]:
        """A plain (JSON/YAML-ready) mapping that :func:`scenario_from_mapping` reads back unchanged."""
        vehicle = self.vehicle.to_dict()
        if self.vehicle.f_max is None:
            del vehicle["f_max"]  # keep the 2 m g default symbolic, so that the round trip is exact
        return {
            "name": self.name,
            "domain": self.domain.to_dict(),
            "start": list(self.start),
            "target": self.target.to_dict(),
            "obstacles": [o.to_dict() for o in self.obstacles],
            "vehicle": vehicle,
            "limits": self.limits.to_dict(),
            "initial_set": to_dict(self.initial_set),
            "loop": to_dict(self.loop),
            "tuning": to_dict(self.tuning),
            "planner": self.planner.to_dict(),
            "trajectory": to_dict(self.trajectory),
        }


# --------------------------------------------------------------------------------------------
# YAML loading


class _ScenarioLoader(BoundedLoader):
    """The bounded SafeLoader (:mod:`~quadsafe_ros.files.bounded`: nesting, alias expansion, integer
    sizes) with YAML 1.2 floats and duplicate-key detection (nothing else changes)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, yaml.Node] = {}
        for key_node, _value in node.value:
            if isinstance(key_node, yaml.ScalarNode):
                key = self.construct_object(key_node, deep=deep)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        "while constructing a mapping",
                        node.start_mark,
                        f"duplicate key {key!r} (first given on line {seen[key].start_mark.line + 1})",
                        key_node.start_mark,
                    )
                seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) only takes "1.0e-4" as a float; YAML 1.2 and every user also mean "1e-4".
_ScenarioLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _parse_yaml(text: str, file: str) -> Any:
    try:
        return load_yaml(text, file, _ScenarioLoader)
    except FileError as exc:
        raise ScenarioError(exc.file, exc.key, exc.problem) from None


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``quadsafe_ros/scenarios`` (e.g. ``seed_5m``, ``lab``)."""
    folder = importlib.resources.files("quadsafe_ros") / "scenarios"
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def portable_source(source: str) -> str:
    """How a plan names its scenario file so that it resolves on another machine: a shipped
    scenario (or a vehicle of a shipped roster, ``lab_pair#cf1``) by its name (the installed
    file's absolute path differs between machines and installs), any other file as given."""
    file, sep, vehicle = source.rpartition("#") if "#" in source else (source, "", "")
    p = Path(file)
    if p.name.endswith(".yaml") and p.is_absolute():
        for folder in (("scenarios",), ("scenarios", "rosters")):
            resource = importlib.resources.files("quadsafe_ros").joinpath(*folder, p.name)
            if resource.is_file() and Path(str(resource)).resolve() == p.resolve():
                return p.name[: -len(".yaml")] + sep + vehicle
    return source


def _resolve(path: str | os.PathLike[str]) -> tuple[str, str]:
    """(label for messages and ``source``, text) of a file path or of a shipped scenario name."""
    p = Path(path)
    if p.is_file():
        label = str(path)
    else:
        name = p.name[: -len(".yaml")] if p.name.endswith(".yaml") else p.name
        resource = importlib.resources.files("quadsafe_ros") / "scenarios" / f"{name}.yaml"
        bare = p.parent == Path(".")  # "lab" or "lab.yaml", not "some/dir/lab.yaml"
        if not (bare and resource.is_file()):
            shipped = ", ".join(shipped_scenarios())
            problem = "no such file" if not p.exists() else "not a regular file"
            raise ScenarioError(str(path), "(file)", f"{problem}, and not a shipped scenario name ({shipped})")
        label = str(resource)
        p = Path(str(resource))
    try:
        return label, read_text(p, max_bytes=MAX_YAML_BYTES)
    except FileError as exc:
        raise ScenarioError(label, exc.key, exc.problem) from None


_REFERENCE_LOADERS: list[Callable[[str], Scenario | None]] = []


def register_reference_loader(loader: Callable[[str], Scenario | None]) -> None:
    """Let :func:`load_scenario` read another form of scenario reference (``loader`` returns None when
    the text is not its form). :mod:`~quadsafe_ros.files.roster` registers ``ROSTER#NAME``."""
    if loader not in _REFERENCE_LOADERS:
        _REFERENCE_LOADERS.append(loader)


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario file, or a shipped scenario by name (``"seed_5m"``, ``"lab"``).

    A path to an existing file wins over a shipped name, and both over a registered reference
    (``ROSTER.yaml#cf2``: vehicle cf2's scenario in a roster, :mod:`~quadsafe_ros.files.roster`).
    Raises :class:`ScenarioError`.
    """
    if not Path(path).is_file():
        for loader in _REFERENCE_LOADERS:
            found = loader(str(path))
            if found is not None:
                return found
    label, text = _resolve(path)
    data = _parse_yaml(text, label)
    if data is None:
        raise ScenarioError(label, _DOC, f"empty file (expected a mapping with keys {', '.join(REQUIRED_KEYS)})")
    default_name = Path(label).name
    default_name = default_name[: -len(".yaml")] if default_name.endswith(".yaml") else Path(label).stem
    return _from_mapping(data, label, default_name)


# --------------------------------------------------------------------------------------------
# Validation


def _within_extent(file: str, key: str, v: Sequence[float]) -> None:
    for i, x in enumerate(v):
        if abs(x) > MAX_COORDINATE_M:
            raise ScenarioError(
                file, f"{key}[{i}]", f"{x:g} m is beyond +-{MAX_COORDINATE_M:g} m (coordinates are metres in a room)"
            )


def _vec3(file: str, key: str, value: Any) -> tuple[float, float, float]:
    v = vec3(key, value, error=lambda field, problem: ScenarioError(file, field, problem))
    _within_extent(file, key, v)
    return v


def _box(file: str, key: str, value: Any) -> Box:
    try:
        box = Box.from_mapping(value, key)
    except ParameterError as exc:
        field = exc.field
        if field == key and exc.problem.startswith("lower > upper"):
            field = f"{key}.lower"  # the offending value is the lower corner
        raise ScenarioError(file, field, exc.problem) from None
    _within_extent(file, f"{key}.lower", box.lower)
    _within_extent(file, f"{key}.upper", box.upper)
    return box


def _fmt(v: Sequence[float] | np.ndarray) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"


def _fmt_box(b: Box) -> str:
    return f"{_fmt(b.lower)}-{_fmt(b.upper)}"


_VEHICLE_NUMBERS = ("mass", "gravity", "arm_length", "torque_to_thrust", "kappa_pwm")


def _is_inertia(v: Any) -> bool:
    """3 numbers (the diagonal of J) or 3 rows of 3 numbers."""
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        return False
    if all(is_number(x) for x in v):
        return True
    return all(isinstance(r, (list, tuple)) and len(r) == 3 and all(is_number(x) for x in r) for r in v)


def _vehicle(file: str, data: Any) -> VehicleParams:
    if data is None:
        return VehicleParams()
    if not isinstance(data, Mapping):
        raise ScenarioError(file, "vehicle", f"must be a mapping, got {type(data).__name__}")
    # VehicleParams converts with float(), which would accept "0.033" or true: check types first.
    for key, value in data.items():
        k = f"vehicle.{key}"
        if key in _VEHICLE_NUMBERS or (key == "f_max" and value is not None):
            if not is_number(value):
                raise ScenarioError(file, k, f"must be a number, got {value!r}")
        elif key == "pwm_max":
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ScenarioError(file, k, f"must be a positive integer, got {value!r}")
        elif key == "name":
            if not isinstance(value, str):
                raise ScenarioError(file, k, f"must be a string, got {value!r}")
        elif key in ("inertia", "inertia_diagonal") and not _is_inertia(value):
            raise ScenarioError(file, k, f"must be 3 numbers (the diagonal) or a 3x3 matrix, got {value!r}")
    try:
        return VehicleParams.from_mapping(data, "vehicle")
    except ParameterError as exc:
        raise ScenarioError(file, exc.field, exc.problem) from None


def _unknown_key(file: str, key: Any, allowed: Sequence[str]) -> ScenarioError:
    hint = difflib.get_close_matches(str(key), allowed, n=1)
    did_you_mean = f"did you mean {hint[0]!r}? " if hint else ""
    return ScenarioError(file, str(key), f"unknown key ({did_you_mean}allowed: {', '.join(allowed)})")


def scenario_from_mapping(data: Any, source: str) -> Scenario:
    """Validate a mapping (the parsed YAML) into a :class:`Scenario`; errors are prefixed by ``source``."""
    return _from_mapping(data, source, Path(source).stem or "scenario")


def _rename_legacy_keys(data: Mapping[str, Any], file: str) -> Mapping[str, Any]:
    """A scenario written with a former section name reads as the current one (both at once is an error)."""
    if not any(old in data for old in LEGACY_KEYS):
        return data
    out = dict(data)
    for old, new in LEGACY_KEYS.items():
        if old in out:
            if new in out:
                raise ScenarioError(file, old, f"is the former name of '{new}': give one of them, not both")
            out[new] = out.pop(old)
    return out


def _from_mapping(data: Any, file: str, default_name: str) -> Scenario:
    if not isinstance(data, Mapping):
        raise ScenarioError(
            file, _DOC, f"must be a mapping with keys {', '.join(REQUIRED_KEYS)}, got {type(data).__name__}"
        )
    data = _rename_legacy_keys(data, file)
    allowed = REQUIRED_KEYS + OPTIONAL_KEYS
    for key in data:
        if key not in allowed:
            raise _unknown_key(file, key, allowed)
    for key in REQUIRED_KEYS:
        if key not in data:
            raise ScenarioError(file, key, f"missing (required keys: {', '.join(REQUIRED_KEYS)})")

    name = data.get("name", default_name)
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(file, "name", f"must be a non-empty string, got {name!r}")

    domain = _box(file, "domain", data["domain"])
    start = _vec3(file, "start", data["start"])
    target = _box(file, "target", data["target"])
    raw_obstacles = data["obstacles"]
    if not isinstance(raw_obstacles, list):
        got = "nothing" if raw_obstacles is None else type(raw_obstacles).__name__
        raise ScenarioError(file, "obstacles", f"must be a list of boxes (use [] for none), got {got}")
    if len(raw_obstacles) > MAX_OBSTACLES:
        raise ScenarioError(file, "obstacles", f"{len(raw_obstacles)} boxes, more than the limit of {MAX_OBSTACLES}")
    obstacles = tuple(_box(file, f"obstacles[{i}]", o) for i, o in enumerate(raw_obstacles))

    # Geometry of thesis 3.1.1: p_0 in X_s = X_o \ X_u, X_t inside X_o.
    if not bool(domain.contains(start)):
        raise ScenarioError(file, "start", f"{_fmt(start)} is outside the domain {_fmt_box(domain)}")
    for i, o in enumerate(obstacles):
        if bool(o.contains(start)):
            raise ScenarioError(file, "start", f"{_fmt(start)} is inside obstacles[{i}] {_fmt_box(o)}")
    if not domain.contains_box(target):
        axis = int(np.argmax(np.maximum(domain.lo - target.lo, target.hi - domain.hi)))
        raise ScenarioError(
            file,
            "target",
            f"{_fmt_box(target)} is not inside the domain {_fmt_box(domain)} (axis {'xyz'[axis]})",
        )

    vehicle = _vehicle(file, data.get("vehicle"))
    sections: dict[str, Any] = {}
    for key, cls in _SECTIONS.items():
        try:
            sections[key] = from_section(cls, data.get(key), key)
        except ParameterError as exc:
            raise ScenarioError(file, exc.field, exc.problem) from None
        except TypeError as exc:  # e.g. a list where a number belongs, caught by no validator
            raise ScenarioError(file, key, f"wrong type: {exc}") from None

    return Scenario(
        name=name,
        source=file,
        domain=domain,
        start=start,
        target=target,
        obstacles=obstacles,
        vehicle=vehicle,
        limits=sections["limits"],
        initial_set=sections["initial_set"],
        loop=sections["loop"],
        tuning=sections["tuning"],
        planner=sections["planner"],
        trajectory=sections["trajectory"],
    )


def check_margin(scenario: Scenario, margin: float) -> None:
    """Check that the scenario can be planned with safety margin p_safe = ``margin`` (3.1)-(3.4).

    Raises :class:`ScenarioError` (naming the margin) when the shrunk domain X_o - p_safe B (3.1)
    or the shrunk target X_t - p_safe B (3.4) is empty, when the start lies outside the shrunk
    domain, or when it lies in the interior of an inflated obstacle X_u^(i) + p_safe B (3.2).
    A start on the boundary of an inflated obstacle is accepted: (3.7) only needs the boxes to
    avoid the obstacles' interiors.
    """
    file = scenario.source
    m = finite_number("margin", margin, nonneg=True, error=lambda field, problem: ScenarioError(file, field, problem))
    shrunk_domain = scenario.domain.shrink(m)
    if shrunk_domain is None:
        raise ScenarioError(
            file,
            "domain",
            f"empty once shrunk by the margin {m:.6g} m: {_fmt_box(scenario.domain)} has a side "
            f"of {2 * float(scenario.domain.radius.min()):.6g} m < 2 x margin",
        )
    if scenario.target.shrink(m) is None:
        raise ScenarioError(
            file,
            "target",
            f"empty once shrunk by the margin {m:.6g} m: {_fmt_box(scenario.target)} has a side "
            f"of {2 * float(scenario.target.radius.min()):.6g} m < 2 x margin",
        )
    p0 = scenario.start_arr
    if not bool(shrunk_domain.contains(p0)):
        raise ScenarioError(
            file,
            "start",
            f"{_fmt(p0)} is outside the domain shrunk by the margin {m:.6g} m ({_fmt_box(shrunk_domain)})",
        )
    lo, hi = scenario.obstacle_bounds()
    inside = np.all((p0 > lo - m) & (p0 < hi + m), axis=1)
    if np.any(inside):
        i = int(np.argmax(inside))
        raise ScenarioError(
            file,
            "start",
            f"{_fmt(p0)} is inside obstacles[{i}] {_fmt_box(scenario.obstacles[i])} inflated by the margin {m:.6g} m",
        )
