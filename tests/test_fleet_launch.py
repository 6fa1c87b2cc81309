"""launch/quadsafe.launch.py with ``roster:=``: which nodes start where, with which parameters (a sourced Jazzy).

Resolved with launch's own API as tests/test_launch_parameters.py does (skips without launch),
keyed by each node's fully qualified name, since every vehicle has a controller and a monitor.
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

from quadsafe_ros.files.roster import load_roster, resolve_roster
from quadsafe_ros.transport.params import parse_ros_args

REPO = Path(__file__).resolve().parents[1]
LAUNCH_FILE = REPO / "launch" / "quadsafe.launch.py"
CONFIG = REPO / "config"
NODES = ("planner", "sim", "controller", "monitor", "mocap_bridge", "crazyflie_link")


def resolve(**arguments: str) -> dict[str, dict[str, Any]]:
    """{fully qualified node name: {parameter: value}} that ``ros2 launch ... <arguments>`` gives."""
    spec = importlib.util.spec_from_file_location("quadsafe_fleet_launch_under_test", LAUNCH_FILE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    context = LaunchContext()
    given = {f"{name}_params": str(CONFIG / f"{name}.yaml") for name in NODES}
    given.update(arguments)
    context.launch_configurations.update(given)
    nodes: list[Node] = []
    for entity in description.entities:
        nodes += [e for e in entity.visit(context) or [] if isinstance(e, Node)]
    out: dict[str, dict[str, Any]] = {}
    for node in nodes:
        node._perform_substitutions(context)
        name = node.node_name.rsplit("/", 1)[-1]
        namespace = node.expanded_node_namespace
        fqn = f"{namespace.rstrip('/')}/{name}"
        context.extend_locals({"ros_specific_arguments": {"ns": f"__ns:={namespace}", "name": f"__node:={name}"}})
        argv = ["node", *(perform_substitutions(context, part) for part in node.process_description.cmd[1:])]
        ros_args = parse_ros_args(argv)
        out[fqn] = {k: v for k, (v, _) in ros_args.overrides_for(fqn).items()}
        for kind, path, _ in ros_args.sources:
            if kind == "file" and Path(path).name.startswith("launch_params_"):
                os.unlink(path)
    return out


def test_a_roster_in_simulation_starts_one_planner_one_sim_and_each_vehicles_controller_and_monitor() -> None:
    got = resolve(backend="sim", roster="lab_pair")
    path = str(resolve_roster("lab_pair"))
    assert sorted(got) == [
        "/cf1/controller",
        "/cf1/monitor",
        "/cf2/controller",
        "/cf2/monitor",
        "/planner",
        "/sim",
    ]
    assert got["/planner"]["roster"] == path and got["/planner"]["use_sim_time"] is True
    assert got["/sim"]["roster"] == path and got["/sim"]["publish_clock"] is True
    for name in ("cf1", "cf2"):
        for role in ("controller", "monitor"):
            params = got[f"/{name}/{role}"]
            assert params["scenario"] == f"{path}#{name}" and params["use_sim_time"] is True
        assert got[f"/{name}/controller"]["auto_go"] is True


def test_a_roster_on_real_vehicles_gives_each_link_its_uri_and_never_sends_go() -> None:
    got = resolve(backend="mocap", roster="lab_pair")
    roster = load_roster("lab_pair")
    assert "/sim" not in got
    for v in roster.vehicles:
        assert got[f"/{v.name}/crazyflie_link"]["uri"] == v.uri
        assert got[f"/{v.name}/controller"]["auto_go"] is False
        assert f"/{v.name}/mocap_bridge" in got


def test_without_a_roster_the_single_vehicle_launch_is_unchanged() -> None:
    got = resolve(backend="sim")
    assert sorted(got) == ["/cf1/controller", "/cf1/monitor", "/cf1/planner", "/cf1/sim"]
    assert got["/cf1/sim"].get("roster", "") == "" and got["/cf1/planner"].get("roster", "") == ""
