"""Scenario files (issue 4): the shipped scenarios, the defaults, and an error for every bad input.

Every error must read ``<file>: <key>: <problem>``.
"""

from __future__ import annotations

import pickle
import textwrap
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.files.scenario import (
    Scenario,
    ScenarioError,
    check_margin,
    load_scenario,
    scenario_from_mapping,
    shipped_scenarios,
)
from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams, Limits, LoopParams, PlannerParams, TrajectoryParams, TuningParams

# The obstacle list of ../shared/reference/seed-facts.md, as (lower, upper).
SEED_OBSTACLES = [
    ((4, 5, 0), (4, 5, 3)),
    ((4.5, 3.5, 0), (5, 4, 4.5)),
    ((1.5, 0, 3), (2.5, 1, 5)),
    ((0, 4, 0), (2, 5, 3)),
    ((2, 3, 2), (4, 4, 5)),
    ((3, 4, 0), (3.5, 5, 5)),
    ((3.5, 0, 0.5), (4, 2.5, 3)),
    ((2.5, 1, 1.5), (3, 1.5, 5)),
    ((2.5, 2.5, 2), (3, 3, 5)),
    ((1, 1, 0), (1.5, 1.5, 5)),
    ((1, 2, 0), (2, 3, 2)),
]

MINIMAL = """\
domain: {lower: [0, 0, 0], upper: [5, 5, 5]}
start: [0.5, 0.5, 1.0]
target: {lower: [4, 4, 4], upper: [5, 5, 5]}
obstacles:
  - {lower: [1, 1, 0], upper: [1.5, 1.5, 5]}
"""


def _write(tmp_path: Path, text: str, name: str = "bad.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


# ------------------------------------------------------------------------------- shipped files


def test_seed_scenario_is_the_seed():
    s = load_scenario("seed_5m")
    assert s.name == "seed_5m"
    assert s.domain == Box((0, 0, 0), (5, 5, 5))
    assert s.start == (0.5, 0.5, 1.0)
    assert s.target == Box((4, 4, 4), (5, 5, 5))
    assert [(o.lower, o.upper) for o in s.obstacles] == [
        (tuple(map(float, lo)), tuple(map(float, hi))) for lo, hi in SEED_OBSTACLES
    ]
    # The zero-width pole is kept: it only matters once inflated.
    assert s.obstacles[0].radius.tolist() == [0.0, 0.0, 1.5]


def test_seed_values_are_the_defaults():
    """Every optional section of seed_5m.yaml repeats the built-in default (the seed's values)."""
    s = load_scenario("seed_5m")
    assert s.vehicle == VehicleParams()
    assert s.limits == Limits()
    assert s.initial_set == InitialSetParams()
    assert s.tuning == TuningParams()
    assert s.planner == PlannerParams()
    assert s.trajectory == TrajectoryParams()
    minimal = scenario_from_mapping(yaml.safe_load(MINIMAL), "minimal.yaml")
    assert (minimal.vehicle, minimal.limits, minimal.initial_set) == (s.vehicle, s.limits, s.initial_set)
    assert (minimal.tuning, minimal.planner, minimal.trajectory) == (s.tuning, s.planner, s.trajectory)
    assert minimal.name == "minimal"


def test_lab_scenario_is_thesis_5_3_1():
    s = load_scenario("lab")
    assert s.domain == Box((-1, -1, 0), (1, 1, 1.5))
    assert s.start == (-0.5, -0.5, 1.0)
    assert s.obstacles == (Box((-0.2, -0.2, 0), (0, 0, 1.5)),)
    assert s.target == Box((0.2, 0.2, 0.9), (0.8, 0.8, 1.5))
    assert s.limits == Limits() and s.initial_set == InitialSetParams()  # "same parameters as 5.1.2"


def test_names_paths_and_listing_resolve_to_the_same_scenario(tmp_path, monkeypatch):
    assert {"seed_5m", "lab"} <= set(shipped_scenarios())
    by_name = load_scenario("seed_5m")
    assert load_scenario("seed_5m.yaml") == by_name
    assert load_scenario(Path(by_name.source)) == by_name
    # An existing file wins over the shipped file of the same name; a bare name is the shipped one.
    monkeypatch.chdir(tmp_path)
    _write(tmp_path, MINIMAL.replace("0.5, 0.5, 1.0", "0.6, 0.5, 1.0"), "lab.yaml")
    assert load_scenario("lab.yaml").start == (0.6, 0.5, 1.0)
    assert load_scenario("lab").start == (-0.5, -0.5, 1.0)


@pytest.mark.parametrize("name", ["seed_5m", "lab"])
def test_to_dict_round_trips(name):
    s = load_scenario(name)
    back = scenario_from_mapping(s.to_dict(), s.source)
    assert back == s
    assert scenario_from_mapping(yaml.safe_load(yaml.safe_dump(s.to_dict())), s.source) == s


def test_yaml_1_2_floats_and_3x3_inertia(tmp_path):
    path = _write(
        tmp_path,
        MINIMAL
        + "initial_set: {V1_bar: 1e-4, psi_bar: 5E-3}\n"
        + "vehicle: {inertia: [[2.31e-5, 0, 0], [0, 2.31e-5, 0], [0, 0, 4.125e-5]]}\n",
    )
    s = load_scenario(path)
    assert s.initial_set.V1_bar == 1e-4 and s.initial_set.psi_bar == 5e-3
    assert s.vehicle == VehicleParams()


def test_scenario_error_is_a_parameter_error_and_pickles(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, MINIMAL.replace("start: [0.5, 0.5, 1.0]", "start: [9, 9, 9]")))
    exc = info.value
    assert isinstance(exc, ParameterError) and isinstance(exc, QuadsafeError) and isinstance(exc, ValueError)
    assert (exc.key, exc.field) == ("start", "start")
    again = pickle.loads(pickle.dumps(exc))
    assert str(again) == str(exc) and again.file == exc.file


# ------------------------------------------------------------------------------- bad input

# (replace this, with that) in MINIMAL -> (key, problem fragment)
BAD_EDITS = [
    ("obstacles:", "obstacle:", "obstacle", "unknown key (did you mean 'obstacles'?"),
    ("start:", "begin: [0.5, 0.5, 1.0]\nstart:", "begin", "unknown key"),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 1.0]\nplanner: {alpah: 0.5}", "planner.alpah", "unknown key"),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 1.0]\nvehicle: {mas: 0.03}", "vehicle.mas", "unknown key"),
    ("start: [0.5, 0.5, 1.0]", "start: here", "start", "must be a list of 3 numbers"),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5]", "start", "must be a list of 3 numbers"),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, true, 1.0]", "start[1]", "must be a number"),
    ("start: [0.5, 0.5, 1.0]", "start: [.nan, 0.5, 1.0]", "start[0]", "must be finite"),
    ("upper: [5, 5, 5]}\nstart", "upper: [5, .inf, 5]}\nstart", "domain", "finite"),
    (
        "start: [0.5, 0.5, 1.0]",
        "start: [0.5, 0.5, 1.0]\nplanner: {max_vertices: 4.5}",
        "planner.max_vertices",
        "integer",
    ),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 1.0]\nplanner: 5", "planner", "must be a mapping"),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 1.0]\nlimits: {v_max: 1}", "limits.v_max", "list of 3 numbers"),
    (
        "start: [0.5, 0.5, 1.0]",
        "start: [0.5, 0.5, 1.0]\ncertificate: {alpha_psi: 1.5}",
        "initial_set.alpha_psi",
        "(0, 1)",
    ),
    (
        "start: [0.5, 0.5, 1.0]",
        "start: [0.5, 0.5, 1.0]\ntuning: {gain_upper: 0.0001}",
        "tuning.gain_upper",
        "gain_lower",
    ),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 1.0]\ntrajectory: {T0: -1}", "trajectory.T0", "> 0"),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 1.0]\nvehicle: {mass: heavy}", "vehicle.mass", "must be a number"),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 1.0]\nvehicle: {mass: -1}", "vehicle.mass", "> 0"),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 1.0]\nvehicle: {inertia: [1, 2]}", "vehicle.inertia", "3x3"),
    (
        "start: [0.5, 0.5, 1.0]",
        "start: [0.5, 0.5, 1.0]\nvehicle: {inertia: [1, -2, 3]}",
        "vehicle.inertia",
        "positive definite",
    ),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 1.0]\nvehicle: []", "vehicle", "must be a mapping"),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 1.0]\nname: 5", "name", "string"),
    ("target: {lower: [4, 4, 4], upper: [5, 5, 5]}\n", "", "target", "missing"),
    ("start: [0.5, 0.5, 1.0]\n", "", "start", "missing"),
    ("upper: [1.5, 1.5, 5]}", "upper: [1.5, 1.5]}", "obstacles[0].upper", "list of 3 numbers"),
    ("upper: [1.5, 1.5, 5]}", "uper: [1.5, 1.5, 5]}", "obstacles[0].uper", "unknown key"),
    ("  - {lower: [1, 1, 0], upper: [1.5, 1.5, 5]}", "  - {lower: [1, 1, 0]}", "obstacles[0].upper", "missing"),
    ("  - {lower: [1, 1, 0], upper: [1.5, 1.5, 5]}", "  - [1, 1, 0, 2, 2, 2]", "obstacles[0]", "must be a mapping"),
    (
        "obstacles:\n  - {lower: [1, 1, 0], upper: [1.5, 1.5, 5]}",
        "obstacles: {lower: [1, 1, 0]}",
        "obstacles",
        "must be a list",
    ),
    ("obstacles:\n  - {lower: [1, 1, 0], upper: [1.5, 1.5, 5]}", "obstacles:", "obstacles", "use [] for none"),
    ("target: {lower: [4, 4, 4]", "target: {lower: [4, 6, 4]", "target.lower", "lower > upper on axis y (6.0 > 5.0)"),
    ("start: [0.5, 0.5, 1.0]", "start: [0.5, 0.5, 6.0]", "start", "outside the domain"),
    ("start: [0.5, 0.5, 1.0]", "start: [1.2, 1.2, 1.0]", "start", "inside obstacles[0]"),
    ("start: [0.5, 0.5, 1.0]", "start: [1.0, 1.5, 5.0]", "start", "inside obstacles[0]"),  # on a corner edge
    ("upper: [5, 5, 5]}\nobstacles", "upper: [5, 5.5, 5]}\nobstacles", "target", "not inside the domain"),
]


@pytest.mark.parametrize(("old", "new", "key", "problem"), BAD_EDITS)
def test_bad_file_names_file_key_and_problem(tmp_path, old, new, key, problem):
    assert old in MINIMAL
    path = _write(tmp_path, MINIMAL.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}: "), message
    assert problem in message, message
    assert info.value.file == str(path) and info.value.key == key


def test_lower_above_upper_in_an_obstacle_reads_as_specified(tmp_path):
    text = MINIMAL + "  - {lower: [0, 0, 0], upper: [1, 1, 1]}\n  - {lower: [2, 2, 1.5], upper: [3, 3, 1.0]}\n"
    path = _write(tmp_path, text, "lab.yaml")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: obstacles[2].lower: lower > upper on axis z (1.5 > 1.0)"


@pytest.mark.parametrize(
    ("text", "key", "problem"),
    [
        ("", "(document)", "empty file"),
        ("# only a comment\n\n", "(document)", "empty file"),
        ("- 1\n- 2\n", "(document)", "must be a mapping"),
        ("just a string\n", "(document)", "must be a mapping"),
        (
            MINIMAL + "start: [1, 1, 1]\n",
            "line 6, column 1",
            "YAML error: duplicate key 'start' (first given on line 2)",
        ),
        (MINIMAL + "planner: {alpha: 0.5\n", "line 7, column 1", "YAML syntax error"),
        ("domain: {lower: [0, 0, 0]\nstart: [1, 2, 3]\n", "line 2, column 1", "YAML syntax error"),
        ("domain:\n  - a\n b: 1\n", "line 3, column 2", "YAML syntax error"),
        ("domain: !!python/object:os.system {}\n", "line 1, column 9", "YAML error: could not determine a constructor"),
    ],
)
def test_bad_documents(tmp_path, text, key, problem):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}: "), message
    assert problem in message, message


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(ScenarioError, match=r"nowhere\.yaml: \(file\): no such file, and not a shipped scenario"):
        load_scenario(tmp_path / "nowhere.yaml")
    with pytest.raises(ScenarioError, match=r"not a regular file"):
        load_scenario(tmp_path)
    path = tmp_path / "latin1.yaml"
    path.write_bytes(MINIMAL.encode() + b"name: caf\xe9\n")
    with pytest.raises(ScenarioError, match=r"latin1\.yaml: \(file\): not UTF-8"):
        load_scenario(path)


def test_mapping_errors_name_the_source():
    data = yaml.safe_load(MINIMAL)
    data["obstacles"][0]["lower"] = [1, 1, 6]
    with pytest.raises(ScenarioError) as info:
        scenario_from_mapping(data, "from-code")
    assert str(info.value) == "from-code: obstacles[0].lower: lower > upper on axis z (6.0 > 5.0)"


# ------------------------------------------------------------------------------- margins


def test_seed_margins_up_to_half_a_metre_fit():
    """With the seed, the target's half-width, the start's distance to the domain face and to
    the pillar [1, 1.5]^2 are all 0.5 m: every margin <= 0.5 fits and nothing above does."""
    s = load_scenario("seed_5m")
    for m in (0.0, 0.212, 0.2589, 0.5):
        check_margin(s, m)
    with pytest.raises(ScenarioError, match="margin 0.500001"):
        check_margin(s, 0.500001)


@given(margin=st.floats(min_value=0.0, max_value=3.0, allow_nan=False))
@settings(max_examples=200, deadline=None)
def test_check_margin_agrees_with_the_geometry(margin):
    """check_margin passes exactly when the shrunk sets are non-empty and the start is free (3.1)-(3.4)."""
    s = load_scenario("lab")
    dom = s.domain.shrink(margin)
    ok = (
        dom is not None
        and s.target.shrink(margin) is not None
        and bool(dom.contains(s.start))
        and not any(all(o.lower[k] - margin < s.start[k] < o.upper[k] + margin for k in range(3)) for o in s.obstacles)
    )
    if ok:
        check_margin(s, margin)
    else:
        with pytest.raises(ScenarioError, match="margin"):
            check_margin(s, margin)


@pytest.mark.parametrize(
    ("edit", "margin", "key", "problem"),
    [
        ({}, 0.31, "target", "empty once shrunk by the margin 0.31 m"),
        (
            {"domain": {"lower": [-1, -1, 0], "upper": [1, 1, 0.5]}, "start": [-0.5, -0.5, 0.3], "target": None},
            0.26,
            "domain",
            "empty once shrunk by the margin 0.26 m",
        ),
        ({"start": [-0.9, -0.5, 1.0]}, 0.2, "start", "outside the domain shrunk by the margin 0.2 m"),
        (
            {"start": [-0.3, -0.1, 1.0]},
            0.2,
            "start",
            "inside obstacles[0] [-0.2, -0.2, 0]-[0, 0, 1.5] inflated by the margin 0.2 m",
        ),
        ({}, -0.1, "margin", "must be >= 0"),
        ({}, float("nan"), "margin", "must be finite"),
        ({}, "0.2", "margin", "must be a number"),
    ],
)
def test_check_margin_errors(edit, margin, key, problem):
    data = load_scenario("lab").to_dict()
    data.update(edit)
    if data["target"] is None:
        data["target"] = {"lower": [0.2, 0.2, 0.0], "upper": [0.8, 0.8, 0.5]}
    s = scenario_from_mapping(data, "lab.yaml")
    with pytest.raises(ScenarioError) as info:
        check_margin(s, margin)
    assert str(info.value).startswith(f"lab.yaml: {key}: "), str(info.value)
    assert problem in str(info.value), str(info.value)


def test_scenario_is_frozen_plain_data():
    s = load_scenario("lab")
    with pytest.raises(AttributeError):
        s.name = "other"  # type: ignore[misc]
    assert isinstance(s, Scenario)
    lo, hi = s.obstacle_bounds()
    assert lo.shape == hi.shape == (1, 3)


def test_the_former_section_name_certificate_still_reads(tmp_path):
    """Scenarios written before the initial set had its own name keep loading, with the same values."""
    old = load_scenario(_write(tmp_path, MINIMAL + "certificate: {psi_bar: 0.004, alpha_psi: 0.3, V1_bar: 2e-4}\n"))
    new = load_scenario(_write(tmp_path, MINIMAL + "initial_set: {psi_bar: 0.004, alpha_psi: 0.3, V1_bar: 2e-4}\n"))
    assert old.initial_set == new.initial_set == InitialSetParams(psi_bar=0.004, alpha_psi=0.3, V1_bar=2e-4)
    assert "certificate" not in old.to_dict() and old.to_dict()["initial_set"]["psi_bar"] == 0.004


def test_both_names_of_the_initial_set_at_once_are_refused(tmp_path):
    path = _write(tmp_path, MINIMAL + "certificate: {psi_bar: 0.004}\ninitial_set: {psi_bar: 0.004}\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.key == "certificate" and "former name of 'initial_set'" in info.value.problem


def test_the_loop_section_describes_a_crazyflie_lab_by_default(tmp_path):
    s = load_scenario(_write(tmp_path, MINIMAL))
    assert s.loop == LoopParams()
    assert (s.loop.control_rate, s.loop.latency, s.loop.rate_source, s.loop.mode) == (100.0, 0.02, "gyro", "onboard")
    assert load_scenario("lab").loop == LoopParams()
    custom = load_scenario(_write(tmp_path, MINIMAL + "loop: {latency: 0.01, rate_source: mocap, mode: offboard}\n"))
    assert (custom.loop.latency, custom.loop.rate_source, custom.loop.mode) == (0.01, "mocap", "offboard")
    assert scenario_from_mapping(custom.to_dict(), "round trip").loop == custom.loop


@pytest.mark.parametrize(
    ("section", "key", "problem"),
    [
        ("loop: {latency: -0.01}", "loop.latency", "must be >= 0"),
        ("loop: {control_rate: 0}", "loop.control_rate", "must be > 0"),
        ("loop: {rate_source: imu}", "loop.rate_source", "must be one of gyro, mocap"),
        ("loop: {rate_source: mocap}", "loop.rate_source", "'mocap' with mode 'onboard': the firmware's attitude"),
        ("loop: {rate_source: mocap, mode: onboard}", "loop.rate_source", "declare rate_source: gyro"),
        ("loop: {mode: manual}", "loop.mode", "must be one of onboard, offboard"),
        ("loop: {position_noise: true}", "loop.position_noise", "must be a number"),
        ("loop: {pose_rate: 200, mode: offboard}", "loop.pose_rate", "must be <= control_rate"),
        ("loop: {lag: 0.01}", "loop.lag", "unknown key"),
    ],
)
def test_a_bad_loop_section_names_the_key(tmp_path, section, key, problem):
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, MINIMAL + section + "\n"))
    assert info.value.key == key and problem in info.value.problem, str(info.value)
