"""Roster files (issue 13 item 5): vehicles, URIs, shared or own scenarios; every bad field named."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.files import load_roster, load_scenario, roster_reference
from quadsafe_ros.files.roster import RosterError, check_uri, check_vehicle_name, roster_from_mapping
from quadsafe_ros.files.scenario import ScenarioError

SHIPPED = Path(__file__).resolve().parent.parent / "quadsafe_ros" / "scenarios" / "rosters" / "lab_pair.yaml"

GOOD = """\
name: pair
scenario: lab
vehicles:
  - name: cf1
    uri: radio://0/80/2M/E7E7E7E701
    start: [-0.6, -0.6, 1.0]
  - name: cf2
    uri: radio://0/80/2M/E7E7E7E702
    start: [0.6, 0.6, 1.0]
    target: {lower: [-0.85, 0.3, 0.8], upper: [-0.3, 0.85, 1.4]}
"""


def _write(tmp_path: Path, text: str, name: str = "roster.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def test_shipped_roster_loads_and_its_references_resolve() -> None:
    roster = load_roster(SHIPPED)
    assert roster.names == ("cf1", "cf2")
    assert roster.clearance == pytest.approx(0.05)
    lab = load_scenario("lab")
    for v in roster.vehicles:
        assert v.scenario.source == roster_reference(str(SHIPPED), v.name)
        assert v.scenario.domain == lab.domain and v.scenario.obstacles == lab.obstacles
        again = load_scenario(v.scenario.source)  # what a node given scenario:=ROSTER#NAME reads
        assert again.to_dict() == v.scenario.to_dict()
    assert roster.vehicle("cf2").scenario.start == (0.6, 0.6, 1.0)
    assert roster.vehicle("cf1").namespace == "/cf1"


def test_start_and_target_replace_the_shared_ones(tmp_path: Path) -> None:
    roster = load_roster(_write(tmp_path, GOOD))
    lab = load_scenario("lab")
    cf1, cf2 = roster.vehicles
    assert cf1.scenario.start == (-0.6, -0.6, 1.0) and cf1.scenario.target == lab.target
    assert cf2.scenario.target.lower == (-0.85, 0.3, 0.8)
    assert cf1.scenario.name == "lab/cf1"


def test_own_scenario_files_relative_to_the_roster(tmp_path: Path) -> None:
    lab_text = Path(str(load_scenario("lab").source)).read_text()
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "room.yaml").write_text(lab_text)
    path = _write(
        tmp_path,
        """\
        vehicles:
          - {name: a, uri: "usb://0", scenario: sub/room.yaml}
          - {name: b, uri: "radio://0/90/1M", scenario: lab, start: [0.6, 0.6, 1.0]}
        """,
    )
    roster = load_roster(path)
    assert roster.names == ("a", "b") and roster.name == "roster"


def test_a_vehicle_reference_that_names_no_vehicle_reads_as_a_scenario_error(tmp_path: Path) -> None:
    path = _write(tmp_path, GOOD)
    with pytest.raises(ScenarioError, match="no vehicle named 'cf9'"):
        load_scenario(f"{path}#cf9")


BAD = [
    ("vehicles: []", "vehicles", "non-empty list"),
    ("scenario: lab", "vehicles", "non-empty list"),
    ("scenario: lab\nvehicle: []", "vehicle", "did you mean 'vehicles'"),
    ("scenario: lab\nclearance: -1\nvehicles: [{name: a, uri: usb://0}]", "clearance", ">= 0"),
    ("scenario: lab\nclearance: .nan\nvehicles: [{name: a, uri: usb://0}]", "clearance", "finite"),
    ("scenario: nowhere.yaml\nvehicles: [{name: a, uri: usb://0}]", "scenario", "no such file"),
    ("vehicles: [{name: a, uri: usb://0}]", "vehicles[0].scenario", "missing"),
    ("scenario: lab\nvehicles: [{uri: usb://0}]", "vehicles[0].name", "missing"),
    ("scenario: lab\nvehicles: [{name: a}]", "vehicles[0].uri", "missing"),
    ("scenario: lab\nvehicles: [{name: 1cf, uri: usb://0}]", "vehicles[0].name", "namespace token"),
    ("scenario: lab\nvehicles: [{name: cf/1, uri: usb://0}]", "vehicles[0].name", "namespace token"),
    ("scenario: lab\nvehicles: [{name: a__b, uri: usb://0}]", "vehicles[0].name", "no '__'"),
    ("scenario: lab\nvehicles: [{name: 7, uri: usb://0}]", "vehicles[0].name", "non-empty string"),
    ("scenario: lab\nvehicles: [{name: a, uri: 'http://x'}]", "vehicles[0].uri", "not a Crazyflie URI"),
    ("scenario: lab\nvehicles: [{name: a, uri: 'radio://0/200/2M'}]", "vehicles[0].uri", "channel 200"),
    ("scenario: lab\nvehicles: [{name: a, uri: 'radio://0/80/3M'}]", "vehicles[0].uri", "not a Crazyflie URI"),
    ("scenario: lab\nvehicles: [{name: a, uri: 'radio://0/80/2M/E7E7'}]", "vehicles[0].uri", "10 hex digits"),
    ("scenario: lab\nvehicles: [{name: a, uri: usb://0, colour: red}]", "vehicles[0].colour", "unknown key"),
    (
        "scenario: lab\nvehicles: [{name: a, uri: usb://0}, {name: a, uri: usb://1}]",
        "vehicles[1].name",
        "also vehicles[0]'s name",
    ),
    (
        "scenario: lab\nvehicles: [{name: a, uri: usb://0}, {name: b, uri: usb://0}]",
        "vehicles[1].uri",
        "also vehicles[0]'s URI",
    ),
    ("scenario: lab\nvehicles: [{name: a, uri: usb://0, start: [5, 0, 1]}]", "vehicles[0].start", "outside"),
    ("scenario: lab\nvehicles: [{name: a, uri: usb://0, start: [-0.1, -0.1, 1]}]", "vehicles[0].start", "inside"),
    ("scenario: lab\nvehicles: [{name: a, uri: usb://0, start: [0, 1]}]", "vehicles[0].start", "3"),
    (
        "scenario: lab\nvehicles: [{name: a, uri: usb://0, target: {lower: [0, 0, 0], upper: [2, 2, 2]}}]",
        "vehicles[0].target",
        "not inside the domain",
    ),
    (
        "scenario: lab\nvehicles: [{name: a, uri: usb://0, target: {lower: [1, 0, 0], upper: [0, 1, 1]}}]",
        "vehicles[0].target",
        "lower > upper",
    ),
    (
        "scenario: lab\nvehicles: [{name: a, uri: usb://0, region: {lower: [-2, -1, 0], upper: [0, 1, 1.5]}}]",
        "vehicles[0].region",
        "not inside the room",
    ),
    (
        "scenario: lab\nvehicles: [{name: a, uri: usb://0, region: {lower: [0.1, 0.1, 0], upper: [1, 1, 1.5]}}]",
        "vehicles[0].start",
        "outside the domain",
    ),
    (
        "scenario: lab\nvehicles: [{name: a, uri: usb://0}, {name: b, uri: usb://1, scenario: seed_5m}]",
        "vehicles[1].scenario",
        "one room",
    ),
    ("scenario: lab\nvehicles: [{name: a, uri: usb://0}]\nvehicles: []", "line", "duplicate key"),
    ("- 1\n- 2", "(document)", "mapping"),
    ("", "(document)", "empty file"),
]


@pytest.mark.parametrize(("text", "key", "problem"), BAD)
def test_bad_rosters_name_the_field(tmp_path: Path, text: str, key: str, problem: str) -> None:
    path = _write(tmp_path, text + "\n")
    with pytest.raises(RosterError) as info:
        load_roster(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg
    assert info.value.key.startswith(key), msg
    assert problem in msg, msg


def test_missing_roster_file_is_a_roster_error(tmp_path: Path) -> None:
    with pytest.raises(RosterError, match="no such file|cannot read"):
        load_roster(tmp_path / "none.yaml")


def test_a_vehicle_region_replaces_the_domain(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        """\
        scenario: lab
        vehicles:
          - {name: a, uri: usb://0, region: {lower: [-1, -1, 0], upper: [1, -0.1, 1.5]}, start: [-0.6, -0.6, 1],
             target: {lower: [0.3, -0.85, 0.8], upper: [0.85, -0.3, 1.4]}}
        """,
    )
    (a,) = load_roster(path).vehicles
    assert a.scenario.domain.upper == (1.0, -0.1, 1.5)


@settings(max_examples=60, deadline=None)
@given(st.text(max_size=30))
def test_any_name_is_a_namespace_token_or_refused_by_name(name: str) -> None:
    try:
        got = check_vehicle_name("r.yaml", "vehicles[0].name", name)
    except RosterError as exc:
        assert exc.key == "vehicles[0].name"
        return
    assert (got == name and name[0].isalpha()) or name[0] == "_"
    assert all((ch.isalnum() and ch.isascii()) or ch == "_" for ch in name) and "__" not in name


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 300),
    st.sampled_from(["250K", "1M", "2M", "2K", "2m"]),
    st.one_of(st.none(), st.text("0123456789ABCDEFabcdefXZ", min_size=0, max_size=12)),
)
def test_radio_uris_are_checked_field_by_field(channel: int, rate: str, address: str | None) -> None:
    uri = f"radio://0/{channel}/{rate}" + ("" if address is None else f"/{address}")
    valid = (
        channel <= 125
        and rate in ("250K", "1M", "2M")
        and (address is None or (len(address) == 10 and all(c in "0123456789ABCDEFabcdef" for c in address)))
    )
    if valid:
        assert check_uri("r.yaml", "k", uri) == uri
    else:
        with pytest.raises(RosterError) as info:
            check_uri("r.yaml", "k", uri)
        assert info.value.key == "k"


def test_roster_errors_are_quadsafe_errors() -> None:
    with pytest.raises(QuadsafeError):
        roster_from_mapping({"vehicles": "cf1"}, "inline")


def test_a_shipped_rosters_vehicle_is_named_portably() -> None:
    """Plans name a shipped roster's vehicle ``lab_pair#cf1`` (not this install's path), and that name loads."""
    from quadsafe_ros.files.scenario import load_scenario, portable_source

    sc = load_scenario("lab_pair#cf1")
    assert portable_source(sc.source) == "lab_pair#cf1"
    assert load_scenario("lab_pair#cf1").start == sc.start
