"""quadsafe.launch.py's trust-on-the-wire arguments, resolved with launch's own API (skips without launch).

``backend:=sim`` runs every node with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless
``discovery_range:=`` is given; ``backend:=mocap`` keeps the environment's; ``enclaves:=P``
gives each node ``--ros-args --enclave P/<node>``, which our argv handling keeps.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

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


def resolve(**arguments: str) -> dict[str, tuple[str | None, dict[str, str]]]:
    """{node: (its --enclave, its additional environment)} for ``ros2 launch ... <arguments>``."""
    spec = importlib.util.spec_from_file_location("quadsafe_launch_wire", LAUNCH_FILE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    context = LaunchContext()
    context.launch_configurations.update({f"{n}_params": str(CONFIG / f"{n}.yaml") for n in NODES})
    context.launch_configurations.update(arguments)
    nodes: list[Node] = []
    for entity in module.generate_launch_description().entities:
        nodes += [e for e in entity.visit(context) or [] if isinstance(e, Node)]
    out = {}
    for node in nodes:
        node._perform_substitutions(context)
        name = node.node_name.rsplit("/", 1)[-1]
        context.extend_locals({"ros_specific_arguments": {"ns": "__ns:=/cf1", "name": f"__node:={name}"}})
        argv = ["node", *(perform_substitutions(context, part) for part in node.process_description.cmd[1:])]
        extra = node.process_description.additional_env or []
        env = {perform_substitutions(context, k): perform_substitutions(context, v) for k, v in extra}
        out[name] = (parse_ros_args(argv).enclave, env)
    return out


def test_sim_runs_localhost_unless_told() -> None:
    got = resolve(backend="sim")
    assert set(got) == {"planner", "sim", "controller", "monitor"}
    assert all(env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"} for _, env in got.values())
    assert all(enclave is None for enclave, _ in got.values())
    wide = resolve(backend="sim", discovery_range="SUBNET")
    assert all(env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" for _, env in wide.values())


def test_mocap_keeps_the_environments_range() -> None:
    got = resolve(backend="mocap")
    assert set(got) == {"planner", "mocap_bridge", "crazyflie_link", "controller", "monitor"}
    assert all(env == {} for _, env in got.values())


def test_enclaves_give_each_node_its_own() -> None:
    got = resolve(backend="sim", enclaves="/quadsafe/")
    assert {name: enclave for name, (enclave, _) in got.items()} == {n: f"/quadsafe/{n}" for n in got}


def test_a_bad_range_is_refused_naming_the_argument() -> None:
    with pytest.raises(ValueError, match="discovery_range"):
        resolve(backend="sim", discovery_range="LAN")
