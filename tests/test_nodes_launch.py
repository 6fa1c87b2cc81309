"""The ROS 2 packaging of the node suite: launch files, params files, ament_python metadata.

ROS cannot be installed here, so this checks what can be checked without it: the launch
files compile and name only executables that ros/quadsafe_ros/setup.py installs, every
params file names only parameters its node declares (with the declared type), and the
package metadata is what colcon and ``ros2 run`` need. The parameters a launch gives each
node are resolved with launch's own API in tests/test_launch_parameters.py, where launch
is importable.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest

from quadsafe_ros.cli import node as cli_node
from quadsafe_ros.transport.params import load_params_file, param_type

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "ros" / "quadsafe_ros"
LAUNCH = REPO / "launch"
CONFIG = REPO / "config"
NODE_FILES = {
    "planner": REPO / "planner_node" / "node.py",
    "sim": REPO / "sim_node" / "node.py",
    "controller": REPO / "controller_node" / "node.py",
    "monitor": REPO / "monitor_node" / "node.py",
    "mocap_bridge": REPO / "mocap_bridge" / "node.py",
    "crazyflie_link": REPO / "crazyflie_link" / "node.py",
}


def console_scripts() -> dict[str, str]:
    tree = ast.parse((PKG / "setup.py").read_text())
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "setup":
            for kw in call.keywords:
                if kw.arg == "entry_points":
                    scripts = ast.literal_eval(kw.value)["console_scripts"]
                    return dict(tuple(x.strip() for x in s.split("=")) for s in scripts)
    raise AssertionError("no entry_points in setup.py")


def launch_nodes(path: Path) -> list[dict[str, Any]]:
    """The constant keywords of every launch_ros Node(...) in a launch file (module constants resolved)."""
    tree = ast.parse(path.read_text())
    consts = {
        t.id: stmt.value.value
        for stmt in tree.body
        if isinstance(stmt, ast.Assign) and isinstance(stmt.value, ast.Constant)
        for t in stmt.targets
        if isinstance(t, ast.Name)
    }
    out = []
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "Node":
            kws: dict[str, Any] = {}
            for kw in call.keywords:
                if isinstance(kw.value, ast.Constant):
                    kws[str(kw.arg)] = kw.value.value
                elif isinstance(kw.value, ast.Name) and kw.value.id in consts:
                    kws[str(kw.arg)] = consts[kw.value.id]
            out.append(kws)
    return out


def _param_calls(tree: ast.AST) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "param" and call.args:
            first = call.args[0]
            if isinstance(first, ast.Constant) and isinstance(first.value, str):
                try:
                    out[first.value] = ast.literal_eval(call.args[1])
                except ValueError:
                    out[first.value] = ...
    return out


SHARED = REPO / "quadsafe_ros" / "transport" / "shared_parameters.py"


def declared(path: Path) -> dict[str, Any]:
    """{parameter: default (or ... when not a literal)} of every param("name", default, ...) call
    in the node's module and the wiring modules it always builds (controller_node/intake.py,
    server_client.py and operator.py, sim_node/parameters.py; not mocap_bridge's natnet source, whose parameters exist only with source natnet),
    and in the functions of transport/shared_parameters.py that they call."""
    out: dict[str, Any] = {}
    wiring = [
        path.parent / w
        for w in {
            "controller_node": ("intake.py", "operator.py", "server_client.py"),
            "sim_node": ("parameters.py",),
        }.get(path.parent.name, ())
    ]
    trees = [ast.parse(m.read_text()) for m in (path, *wiring)]
    called = {getattr(c.func, "id", "") for t in trees for c in ast.walk(t) if isinstance(c, ast.Call)}
    shared = [f for f in ast.parse(SHARED.read_text()).body if isinstance(f, ast.FunctionDef) and f.name in called]
    for tree in (*trees, *shared):
        out.update(_param_calls(tree))
    if path == NODE_FILES["crazyflie_link"]:
        # The link declares one parameter per LinkParams field (read_config), with its default.
        from crazyflie_link.link import LinkParams

        defaults = LinkParams()
        out.update({name: getattr(defaults, name) for name in LinkParams.__dataclass_fields__})
    return out


@pytest.mark.parametrize("path", sorted(LAUNCH.glob("*.launch.py")), ids=lambda p: p.name)
def test_launch_files_compile_and_define_generate_launch_description(path: Path) -> None:
    tree = ast.parse(path.read_text(), filename=str(path))
    compile(tree, str(path), "exec")
    assert any(isinstance(f, ast.FunctionDef) and f.name == "generate_launch_description" for f in tree.body)


def test_the_launch_file_starts_only_installed_executables_with_their_params_files() -> None:
    scripts = console_scripts()
    # rviz2 (rviz:=true) is RViz's own executable, started with our config (tests/test_views.py).
    nodes = [n for n in launch_nodes(LAUNCH / "quadsafe.launch.py") if n["package"] != "rviz2"]
    assert {n["executable"] for n in nodes} == {
        "planner_node",
        "sim_node",
        "controller_node",
        "monitor_node",
        "mocap_bridge",
        "crazyflie_link",
    }
    for n in nodes:
        assert n["package"] == "quadsafe_ros" and n["executable"] in scripts
        assert (CONFIG / f"{n['name']}.yaml").is_file()  # config/<node name>.yaml is its default params file
    text = (LAUNCH / "quadsafe.launch.py").read_text()
    assert 'if backend == "sim":' in text and "OpaqueFunction(function=_nodes)" in text
    for wrapper, backend in (("sil.launch.py", "sim"), ("hardware.launch.py", "mocap")):
        w = (LAUNCH / wrapper).read_text()
        assert '"quadsafe.launch.py"' in w and f'{{"backend": "{backend}"}}' in w


def test_console_scripts_run_the_same_main_as_quadsafe_node() -> None:
    scripts = console_scripts()
    assert scripts.pop("quadsafe") == "quadsafe_ros.cli:main"
    targets = {name: target.split(":") for name, target in scripts.items()}
    assert sorted(m for m, _ in targets.values()) == sorted(cli_node.NODES.values())
    for module, func in targets.values():
        main = getattr(importlib.import_module(module), func)
        assert list(inspect.signature(main).parameters) == ["argv"]


def test_package_xml_is_format_3_ament_python_with_the_runtime_dependencies() -> None:
    root = ET.parse(PKG / "package.xml").getroot()
    assert root.get("format") == "3" and root.findtext("name") == "quadsafe_ros"
    deps = {e.text for e in root.findall("exec_depend")}
    for dep in (
        "rclpy",
        "quadsafe_msgs",
        "geometry_msgs",
        "nav_msgs",
        "visualization_msgs",
        "rosgraph_msgs",
        "python3-numpy",
        "python3-scipy",
        "python3-yaml",
    ):
        assert dep in deps
    assert root.find("export/build_type").text == "ament_python"
    msgs = ET.parse(REPO / "msg_defs" / "quadsafe_msgs" / "package.xml").getroot()
    assert msgs.findtext("name") == "quadsafe_msgs"  # the other colcon package


def test_ros2_run_finds_the_scripts_and_the_package_reaches_the_sources_through_symlinks() -> None:
    cfg = (PKG / "setup.cfg").read_text()
    assert "script_dir=$base/lib/quadsafe_ros" in cfg and "install_scripts=$base/lib/quadsafe_ros" in cfg
    assert (PKG / "resource" / "quadsafe_ros").is_file()
    for name in ("quadsafe_ros", "msg_defs", "launch", "config", *(p.parent.name for p in NODE_FILES.values())):
        link = PKG / name
        assert link.is_symlink() and not Path(link.readlink()).is_absolute(), name
        assert link.resolve() == (REPO / name).resolve()
    # The data_files globs of setup.py (run from ros/quadsafe_ros) find every launch and params file.
    assert len(list((PKG / "launch").glob("*.launch.py"))) == 3
    # One params file per node, plus the lab's combined example (README.md, "Flying a real Crazyflie").
    configs = sorted(p.stem for p in (PKG / "config").glob("*.yaml") if p.stem != "hardware_example")
    assert configs == sorted(NODE_FILES)
    # colcon stops at the first package.xml: the repository root must not be one.
    assert not (REPO / "package.xml").exists() and not (REPO / "setup.py").exists()


@pytest.mark.parametrize("name", sorted(NODE_FILES))
def test_params_files_name_only_declared_parameters_of_the_declared_type(name: str) -> None:
    params = declared(NODE_FILES[name])
    entries = load_params_file(CONFIG / f"{name}.yaml")
    assert [pattern for pattern, _ in entries] == ["/**"]
    values = entries[0][1]
    unknown = set(values) - set(params)
    assert not unknown, f"{name}.yaml sets parameters {name} never declares: {unknown}"
    for key, value in values.items():
        default = params[key]
        if default is not ...:
            assert param_type(value) == param_type(default), f"{name}.yaml: {key} = {value!r}"
    # Every parameter a lab would set is in the file (the file documents the node); one whose
    # default is computed (from the scenario: the vehicle, the loop as flown) is there as a
    # comment, so that the scenario's value stands unless a lab sets it.
    text = (CONFIG / f"{name}.yaml").read_text()
    for key in set(params) - set(values):
        assert params[key] is ..., f"{name}.yaml does not set {key} (default {params[key]!r})"
        assert f"# {key}:" in text, f"{name}.yaml does not document {key} (from the scenario), even as a comment"
