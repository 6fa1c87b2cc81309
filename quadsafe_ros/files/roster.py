"""Rosters: several vehicles flying one room (issue 13 item 5).

A roster file is YAML::

    name: lab_pair                       # optional, default: the file's stem
    scenario: lab                        # the room and the task parameters, shared by every vehicle
                                         # (a file, relative to the roster, or a shipped name);
                                         # optional when every vehicle names its own
    clearance: 0.05                      # optional [m], default 0: extra distance kept between any
                                         # two vehicles beyond their summed margins (bodies, downwash)
    vehicles:                            # required, 1..MAX_VEHICLES entries
      - name: cf1                        # required: a ROS namespace token, unique in the roster
        uri: radio://0/80/2M/E7E7E7E701  # required: the Crazyflie's cflib URI, unique in the roster
        start: [-0.6, -0.6, 1.0]         # optional: replaces the scenario's start
        target: {lower: [...], upper: [...]}   # optional: replaces the scenario's target
        region: {lower: [...], upper: [...]}   # optional: the part of the room this vehicle may use
                                               # (replaces the domain; inside the room's domain)
        scenario: cf1.yaml               # optional: this vehicle's own scenario (vehicle, loop, ...)

Every vehicle flies the same room: the scenarios of a roster must have the same ``domain``
and ``obstacles`` (a difference is refused by name). Each vehicle's scenario is its own
:class:`~quadsafe_ros.files.scenario.Scenario`, validated as a scenario file is (start in the
domain and in no obstacle, target inside the domain), with ``source`` ``ROSTER#NAME``:
:func:`~quadsafe_ros.files.scenario.load_scenario` reads that reference (this module
registers it), so a node given ``scenario:=/path/lab_pair.yaml#cf2`` and a plan naming it
re-check against exactly that vehicle's scenario.

Every error is a :class:`RosterError` reading ``<file>: <key>: <problem>`` with the key a
dotted path (``vehicles[1].uri``); problems of a vehicle's scenario are named under the
vehicle (``vehicles[1].start: ... is inside obstacles[0] ...``).
"""

from __future__ import annotations

import difflib
import importlib.resources
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadsafe_ros.errors import FileError, ParameterError
from quadsafe_ros.files.bounded import MAX_YAML_BYTES, load_yaml, read_text
from quadsafe_ros.files.scenario import (
    Scenario,
    ScenarioError,
    _ScenarioLoader,
    load_scenario,
    register_reference_loader,
    scenario_from_mapping,
)
from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.values import finite_number

__all__ = [
    "MAX_VEHICLES",
    "Roster",
    "RosterError",
    "RosterVehicle",
    "load_roster",
    "resolve_roster",
    "roster_reference",
    "shipped_rosters",
    "split_reference",
]

MAX_VEHICLES = 64
"""Most vehicles in one roster (a Crazyradio serves a handful; the fleet planner is quadratic in them)."""
MAX_CLEARANCE_M = 10.0
TOP_KEYS = ("name", "scenario", "clearance", "vehicles")
VEHICLE_KEYS = ("name", "uri", "start", "target", "region", "scenario")
_DOC = "(document)"
# A ROS 2 namespace token (rmw validate_namespace): letters, digits, '_', not starting with a digit;
# also no '__' (reserved by rcl) and at most 64 characters here.
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
MAX_NAME_CHARS = 64
# cflib's radio URI: radio://<dongle>/<channel 0..125>/<250K|1M|2M>[/<address, 10 hex digits>][?options]
_RADIO = re.compile(
    r"^radio://(?P<dongle>\d{1,3})/(?P<channel>\d{1,3})/(?P<rate>250K|1M|2M)(?:/(?P<address>[0-9A-Fa-f]{10}))?"
    r"(?:\?[A-Za-z0-9_=&]*)?$"
)
_USB = re.compile(r"^usb://\d{1,3}$")
MAX_RADIO_CHANNEL = 125
REFERENCE_SEPARATOR = "#"


class RosterError(FileError):
    """A bad roster; the message reads ``<file>: <key>: <problem>``."""


@dataclass(frozen=True)
class RosterVehicle:
    """One vehicle of a roster: its namespace token, cflib URI and own scenario (source ``ROSTER#name``)."""

    name: str
    uri: str
    scenario: Scenario

    @property
    def namespace(self) -> str:
        """The vehicle's ROS namespace, ``/<name>``."""
        return f"/{self.name}"


@dataclass(frozen=True)
class Roster:
    """A validated roster: vehicles (unique names and URIs) sharing one room, and the extra clearance."""

    name: str
    source: str
    vehicles: tuple[RosterVehicle, ...]
    clearance: float = 0.0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.vehicles)

    def vehicle(self, name: str) -> RosterVehicle:
        """The vehicle called ``name``; a RosterError naming the roster's vehicles otherwise."""
        for v in self.vehicles:
            if v.name == name:
                return v
        raise RosterError(
            self.source, "vehicles", f"no vehicle named {name!r} (the roster has {', '.join(self.names)})"
        )


def roster_reference(roster_file: str, name: str) -> str:
    """The scenario reference ``ROSTER#NAME`` that :func:`~quadsafe_ros.files.scenario.load_scenario` reads."""
    return f"{roster_file}{REFERENCE_SEPARATOR}{name}"


def split_reference(reference: str) -> tuple[str, str] | None:
    """(roster file, vehicle name) of ``ROSTER#NAME`` when ROSTER is an existing file or a shipped
    roster's name (``lab_pair#cf1``, as plans record it: :func:`~quadsafe_ros.files.scenario.portable_source`), else None."""
    text = str(reference)
    file, sep, name = text.rpartition(REFERENCE_SEPARATOR)
    if not sep or not file:
        return None
    if not Path(file).is_file():
        if Path(file).parent != Path(".") or file not in shipped_rosters():
            return None
        file = str(resolve_roster(file))
    return file, name


def _fail(file: str, key: str, problem: str) -> RosterError:
    return RosterError(file, key, problem)


def _unknown(file: str, where: str, key: Any, allowed: tuple[str, ...]) -> RosterError:
    hint = difflib.get_close_matches(str(key), allowed, n=1)
    mean = f"did you mean {hint[0]!r}? " if hint else ""
    return _fail(file, f"{where}{key}", f"unknown key ({mean}allowed: {', '.join(allowed)})")


def check_vehicle_name(file: str, key: str, name: Any) -> str:
    """A vehicle name: a valid ROS namespace token (it becomes ``/<name>``)."""
    if not isinstance(name, str) or not name:
        raise _fail(file, key, f"must be a non-empty string, got {name!r}")
    if len(name) > MAX_NAME_CHARS:
        raise _fail(file, key, f"{name[:20]!r}... is longer than {MAX_NAME_CHARS} characters")
    if not _NAME.match(name) or "__" in name:
        raise _fail(
            file,
            key,
            f"{name!r} is not a valid ROS namespace token: letters, digits and '_' only, "
            "not starting with a digit, no '__'",
        )
    return name


def check_uri(file: str, key: str, uri: Any) -> str:
    """A cflib URI: ``radio://<dongle>/<channel 0..125>/<250K|1M|2M>[/<10 hex digits>]`` or ``usb://<n>``."""
    if not isinstance(uri, str):
        raise _fail(file, key, f"must be a string such as radio://0/80/2M/E7E7E7E7E7, got {uri!r}")
    if _USB.match(uri):
        return uri
    m = _RADIO.match(uri)
    if m is None:
        raise _fail(
            file,
            key,
            f"{uri[:80]!r} is not a Crazyflie URI: expected radio://<dongle>/<channel>/<250K|1M|2M>[/<address: "
            "10 hex digits>] (e.g. radio://0/80/2M/E7E7E7E7E7) or usb://<n>",
        )
    if int(m["channel"]) > MAX_RADIO_CHANNEL:
        raise _fail(file, key, f"{uri!r}: radio channel {int(m['channel'])} is outside 0..{MAX_RADIO_CHANNEL}")
    return uri


def _same_room(file: str, key: str, first: tuple[str, Scenario], other: Scenario) -> None:
    name, sc = first
    if other.domain != sc.domain:
        raise _fail(
            file,
            key,
            f"its domain {other.domain.to_dict()} differs from {name}'s {sc.domain.to_dict()}: the vehicles of a "
            "roster fly one room (give a vehicle a region: to keep it to a part of the room)",
        )
    if other.obstacles != sc.obstacles:
        raise _fail(
            file,
            key,
            f"its obstacles ({len(other.obstacles)} boxes) differ from {name}'s ({len(sc.obstacles)} boxes): "
            "the vehicles of a roster fly one room",
        )


def _scenario_file(file: str, key: str, value: Any) -> Scenario:
    """A scenario named in the roster: a path relative to the roster's folder, or a shipped name."""
    if not isinstance(value, str) or not value.strip():
        raise _fail(file, key, f"must be a scenario file or shipped name (a string), got {value!r}")
    candidate = Path(value)
    if not candidate.is_absolute() and (Path(file).parent / candidate).is_file():
        value = str(Path(file).parent / candidate)
    if split_reference(value) is not None:
        raise _fail(file, key, f"{value!r}: a roster's scenario must be a scenario file, not a roster reference")
    try:
        return load_scenario(value)
    except ScenarioError as exc:
        raise _fail(file, key, f"{exc.file}: {exc.key}: {exc.problem}") from None


def _box(file: str, key: str, value: Any) -> Box:
    try:
        return Box.from_mapping(value, key)
    except ParameterError as exc:
        raise _fail(file, exc.field, exc.problem) from None


def _vehicle(file: str, i: int, data: Any, shared: Scenario | None) -> tuple[str, str, Scenario, Scenario]:
    """(name, uri, the room's scenario, the vehicle's scenario) of ``vehicles[i]``."""
    where = f"vehicles[{i}]"
    if not isinstance(data, Mapping):
        raise _fail(file, where, f"must be a mapping with keys name, uri, ..., got {type(data).__name__}")
    for key in data:
        if key not in VEHICLE_KEYS:
            raise _unknown(file, f"{where}.", key, VEHICLE_KEYS)
    for key in ("name", "uri"):
        if key not in data:
            raise _fail(file, f"{where}.{key}", "missing (required keys of a vehicle: name, uri)")
    name = check_vehicle_name(file, f"{where}.name", data["name"])
    uri = check_uri(file, f"{where}.uri", data["uri"])
    if "scenario" in data:
        base = _scenario_file(file, f"{where}.scenario", data["scenario"])
    elif shared is not None:
        base = shared
    else:
        raise _fail(file, f"{where}.scenario", "missing: give the roster a scenario: or each vehicle its own")
    mapping = base.to_dict()
    mapping["name"] = f"{base.name}/{name}"
    for key in ("start", "target"):
        if key in data:
            mapping[key] = data[key]
    if "region" in data:
        region = _box(file, f"{where}.region", data["region"])
        if not base.domain.contains_box(region):
            raise _fail(
                file,
                f"{where}.region",
                f"{region.to_dict()} is not inside the room's domain {base.domain.to_dict()}",
            )
        mapping["domain"] = region.to_dict()
    try:
        own = scenario_from_mapping(mapping, roster_reference(file, name))
    except ScenarioError as exc:
        key = "region" if exc.key == "domain" and "region" in data else exc.key
        raise _fail(file, f"{where}.{key}", exc.problem) from None
    return name, uri, base, own


def roster_from_mapping(data: Any, source: str) -> Roster:
    """Validate a parsed roster (see the module docstring); errors are prefixed by ``source``."""
    file = str(source)
    if not isinstance(data, Mapping):
        got = "an empty file" if data is None else type(data).__name__
        raise _fail(file, _DOC, f"must be a mapping with a vehicles: list, got {got}")
    for key in data:
        if key not in TOP_KEYS:
            raise _unknown(file, "", key, TOP_KEYS)
    name = data.get("name", Path(file).stem or "roster")
    if not isinstance(name, str) or not name.strip():
        raise _fail(file, "name", f"must be a non-empty string, got {name!r}")
    clearance = finite_number(
        "clearance",
        data.get("clearance", 0.0),
        nonneg=True,
        error=lambda field, problem: _fail(file, field, problem),
    )
    if clearance > MAX_CLEARANCE_M:
        raise _fail(file, "clearance", f"{clearance:g} m is more than {MAX_CLEARANCE_M:g} m (a room, not a field)")
    shared = _scenario_file(file, "scenario", data["scenario"]) if "scenario" in data else None
    raw = data.get("vehicles")
    if not isinstance(raw, list) or not raw:
        got = "missing" if "vehicles" not in data else f"got {raw!r}"[:80]
        raise _fail(file, "vehicles", f"must be a non-empty list of vehicles ({got})")
    if len(raw) > MAX_VEHICLES:
        raise _fail(file, "vehicles", f"{len(raw)} vehicles, more than the limit of {MAX_VEHICLES}")
    vehicles: list[RosterVehicle] = []
    seen_names: dict[str, int] = {}
    seen_uris: dict[str, int] = {}
    room: tuple[str, Scenario] | None = None
    for i, entry in enumerate(raw):
        vname, uri, base, own = _vehicle(file, i, entry, shared)
        if vname in seen_names:
            raise _fail(file, f"vehicles[{i}].name", f"{vname!r} is also vehicles[{seen_names[vname]}]'s name")
        if uri in seen_uris:
            raise _fail(
                file, f"vehicles[{i}].uri", f"{uri!r} is also vehicles[{seen_uris[uri]}]'s URI (one URI, one vehicle)"
            )
        seen_names[vname], seen_uris[uri] = i, i
        if room is None:
            room = (vname, base)
        else:
            _same_room(file, f"vehicles[{i}].scenario", room, base)
        vehicles.append(RosterVehicle(name=vname, uri=uri, scenario=own))
    return Roster(name=name, source=file, vehicles=tuple(vehicles), clearance=clearance)


def shipped_rosters() -> list[str]:
    """Names of the rosters shipped in ``quadsafe_ros/scenarios/rosters`` (e.g. ``lab_pair``)."""
    folder = importlib.resources.files("quadsafe_ros") / "scenarios" / "rosters"
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def resolve_roster(path: str | Path) -> Path:
    """The absolute path of a roster file, or of a shipped roster by name (``lab_pair``); a file wins.

    Nodes and plans name a vehicle's scenario ``<this path>#<vehicle>``, readable from any folder.
    """
    p = Path(path)
    if p.is_file():
        return p.resolve()
    name = p.name[: -len(".yaml")] if p.name.endswith(".yaml") else p.name
    resource = importlib.resources.files("quadsafe_ros") / "scenarios" / "rosters" / f"{name}.yaml"
    if p.parent == Path(".") and resource.is_file():
        return Path(str(resource)).resolve()
    problem = "no such file" if not p.exists() else "not a regular file"
    raise RosterError(str(path), "(file)", f"{problem}, and not a shipped roster name ({', '.join(shipped_rosters())})")


def load_roster(path: str | Path) -> Roster:
    """Read and validate a roster file, or a shipped roster by name (module docstring). Raises :class:`RosterError`.

    A shipped name is read from its absolute path (:func:`resolve_roster`), a file as given.
    """
    if not Path(path).is_file():
        path = resolve_roster(path)
    label = str(path)
    try:
        text = read_text(path, what="the roster", max_bytes=MAX_YAML_BYTES)
        data = load_yaml(text, label, _ScenarioLoader)
    except FileError as exc:
        raise RosterError(exc.file, exc.key, exc.problem) from None
    return roster_from_mapping(data, label)


def _scenario_of_reference(reference: str) -> Scenario | None:
    """The scenario of ``ROSTER#NAME`` (None: not a roster reference); errors read as scenario errors."""
    split = split_reference(reference)
    if split is None:
        return None
    file, name = split
    try:
        return load_roster(file).vehicle(name).scenario
    except RosterError as exc:
        raise ScenarioError(exc.file, exc.key, exc.problem) from None


register_reference_loader(_scenario_of_reference)
