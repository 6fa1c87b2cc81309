"""launch/quadsafe.launch.py, resolved with launch's own API: which value of each parameter a node starts with.

Where ROS 2's ``launch`` and ``launch_ros`` are importable (a sourced Jazzy), the launch
description is visited as ``ros2 launch`` visits it (its arguments set first, as
``name:=value`` sets them), each launch_ros Node performs its substitutions (writing its
parameter dictionaries to temporary params files, as it does before starting the
process), and the resulting command line is read with the same rcl-compatible parser
the nodes use (``--params-file`` and ``-p`` in order, later ones win). So this checks
what the node would be given, not how the launch file is written. Without launch the
tests skip (CI); tests/test_nodes_launch.py checks the file's structure there.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("launch.actions", reason="ROS 2 launch is not installed (source a Jazzy environment)")
pytest.importorskip("launch_ros.actions", reason="ROS 2 launch_ros is not installed (source a Jazzy environment)")

from launch.launch_context import LaunchContext
from launch.utilities import perform_substitutions
from launch_ros.actions import Node

from quadsafe_ros.transport.params import parse_ros_args

REPO = Path(__file__).resolve().parents[1]
LAUNCH_FILE = REPO / "launch" / "quadsafe.launch.py"
CONFIG = REPO / "config"
NODES = ("planner", "sim", "controller", "monitor", "mocap_bridge", "crazyflie_link")
DEFAULT_URI = "radio://0/80/2M/E7E7E7E7E7"


def resolve(**arguments: str) -> dict[str, dict[str, Any]]:
    """{node name: {parameter: value}} that ``ros2 launch quadsafe_ros quadsafe.launch.py <arguments>`` gives."""
    spec = importlib.util.spec_from_file_location("quadsafe_launch_under_test", LAUNCH_FILE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    context = LaunchContext()
    # The package's share directory need not be installed here: the params files are the repository's.
    given = {f"{name}_params": str(CONFIG / f"{name}.yaml") for name in NODES}
    given.update(arguments)
    context.launch_configurations.update(given)
    nodes: list[Node] = []
    for entity in description.entities:
        produced = entity.visit(context)  # arguments take their defaults; the OpaqueFunction makes the nodes
        nodes += [e for e in produced or [] if isinstance(e, Node)]
    out: dict[str, dict[str, Any]] = {}
    for node in nodes:
        node._perform_substitutions(context)  # what Node.execute() does first (params dicts -> files)
        name = node.node_name.rsplit("/", 1)[-1]
        namespace = node.expanded_node_namespace
        context.extend_locals({"ros_specific_arguments": {"ns": f"__ns:={namespace}", "name": f"__node:={name}"}})
        argv = ["node", *(perform_substitutions(context, part) for part in node.process_description.cmd[1:])]
        ros_args = parse_ros_args(argv)
        out[name] = {k: v for k, (v, _) in ros_args.overrides_for(f"{namespace}/{name}").items()}
        for kind, path, _ in ros_args.sources:
            if kind == "file" and Path(path).name.startswith("launch_params_"):
                os.unlink(path)  # launch_ros's temporary file of a parameter dictionary
    return out


@pytest.fixture
def lab_params(tmp_path: Path) -> Path:
    """A lab's params file for every node (hardware_example.yaml) with its own radio address and a scenario."""
    text = (CONFIG / "hardware_example.yaml").read_text()
    text = text.replace(f"uri: {DEFAULT_URI}", "uri: radio://0/90/2M/E7E7E7E701")
    path = tmp_path / "our_lab.yaml"
    path.write_text(text)
    return path


def test_a_params_file_uri_survives_when_uri_is_not_given(lab_params: Path) -> None:
    got = resolve(backend="mocap", crazyflie_link_params=str(lab_params), controller_params=str(lab_params))
    assert got["crazyflie_link"]["uri"] == "radio://0/90/2M/E7E7E7E701"
    assert got["controller"]["pose_timeout_s"] == 0.1 and got["controller"]["scenario"] == "lab"
    assert got["crazyflie_link"]["use_sim_time"] is False  # wall-clock time on hardware
    assert set(got) == {"planner", "mocap_bridge", "crazyflie_link", "controller", "monitor"}


def test_an_explicit_uri_wins_over_the_params_file(lab_params: Path) -> None:
    got = resolve(backend="mocap", crazyflie_link_params=str(lab_params), uri="radio://0/42/2M/E7E7E7E742")
    assert got["crazyflie_link"]["uri"] == "radio://0/42/2M/E7E7E7E742"


def test_the_shipped_params_files_give_the_defaults() -> None:
    got = resolve(backend="mocap")
    assert got["crazyflie_link"]["uri"] == DEFAULT_URI
    for name in ("planner", "controller", "monitor", "crazyflie_link"):
        assert got[name]["scenario"] == "lab"


def test_scenario_comes_from_each_params_file_unless_given(tmp_path: Path) -> None:
    mine = tmp_path / "controller.yaml"
    mine.write_text((CONFIG / "controller.yaml").read_text().replace("scenario: lab", "scenario: seed_5m"))
    got = resolve(controller_params=str(mine))
    assert got["controller"]["scenario"] == "seed_5m" and got["planner"]["scenario"] == "lab"
    got = resolve(controller_params=str(mine), scenario="lab")
    assert all(got[n]["scenario"] == "lab" for n in ("planner", "controller", "monitor"))
    got = resolve(scenario="123")  # a file name that YAML would read as a number stays a string
    assert got["planner"]["scenario"] == "123"


def test_real_time_factor_and_use_sim_time_in_the_sil(tmp_path: Path) -> None:
    got = resolve()
    assert set(got) == {"planner", "sim", "controller", "monitor"}
    assert got["sim"]["real_time_factor"] == 1.0  # config/sim.yaml's
    assert all(got[n]["use_sim_time"] is True for n in ("planner", "controller", "monitor"))
    slow = tmp_path / "sim.yaml"
    slow.write_text((CONFIG / "sim.yaml").read_text().replace("real_time_factor: 1.0", "real_time_factor: 0.5"))
    assert resolve(sim_params=str(slow))["sim"]["real_time_factor"] == 0.5
    fast = resolve(sim_params=str(slow), real_time_factor="2")["sim"]["real_time_factor"]
    assert fast == 2.0 and isinstance(fast, float)


def test_go_is_automatic_in_simulation_only_and_never_on_a_real_vehicle(tmp_path: Path) -> None:
    """issue 12: nothing takes off without the operator's go on hardware, whatever a params file says."""
    assert resolve()["controller"]["auto_go"] is True  # backend:=sim: the demo flies unattended
    assert resolve(manual_go="true")["controller"]["auto_go"] is False
    careless = tmp_path / "controller.yaml"
    careless.write_text((CONFIG / "controller.yaml").read_text() + "    auto_go: true\n")
    got = resolve(backend="mocap", controller_params=str(careless))
    assert got["controller"]["auto_go"] is False
    assert resolve(real_time_factor="0.5")["controller"]["real_time_factor"] == 0.5


@pytest.mark.parametrize(
    ("layout", "pose_source"), [("motion_capture_tracking", "named_pose_array"), ("server_pose", "pose")]
)
def test_backend_crazyswarm2_starts_only_the_client_nodes_in_client_mode(layout: str, pose_source: str) -> None:
    """Next to a running crazyflie_server: no sim, no mocap_bridge, no crazyflie_link; the controller in
    client mode (onboard, server:=crazyswarm2) with the layout's poses; wall time and the operator's go."""
    got = resolve(backend="crazyswarm2", lab_layout=layout)
    assert set(got) == {"planner", "controller", "monitor"}
    c = got["controller"]
    assert (c["server"], c["mode"], c["pose_source"]) == ("crazyswarm2", "onboard", pose_source)
    assert c["auto_go"] is False and c["use_sim_time"] is False
    sim_time = resolve(backend="crazyswarm2", use_sim_time="true")  # beside a simulated server's /clock
    assert all(p["use_sim_time"] is True for p in sim_time.values())
