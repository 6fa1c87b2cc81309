"""The layer rule of DEVELOPERS.md, checked on the sources: core <- transport <- nodes <- CLI/launch.

- the core never imports the transport, the nodes, the CLI, rclpy or cyclonedds;
- only ``transport/factory.py`` knows the backends: nothing else outside ``transport/backends``
  imports them (the tests may: they test them);
- importing ``quadsafe_ros.transport`` loads none of rclpy, cyclonedds or rosbags.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
CORE = ["geometry", "trajectories", "model", "control", "bounds", "sim", "planning", "validation", "files", "crazyflie"]
NODES = ["planner_node", "controller_node", "sim_node", "monitor_node", "mocap_bridge", "crazyflie_link"]


def _imports(path: Path) -> Iterator[tuple[int, str]]:
    """(line, module) of every import in a file, top level or inside a function."""
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module
            for alias in node.names:  # 'from quadsafe_ros.transport import backends'
                yield node.lineno, f"{node.module}.{alias.name}"


def _files(*folders: str) -> list[Path]:
    return sorted(p for f in folders for p in (REPO / f).rglob("*.py"))


@pytest.mark.parametrize("package", CORE)
def test_the_core_imports_no_outer_layer(package: str) -> None:
    banned = ("quadsafe_ros.transport", "quadsafe_ros.cli", "rclpy", "cyclonedds", "rosbags", *NODES)
    bad = [
        f"{p.relative_to(REPO)}:{line} imports {mod}"
        for p in _files(f"quadsafe_ros/{package}")
        for line, mod in _imports(p)
        if any(mod == b or mod.startswith(b + ".") for b in banned)
    ]
    assert not bad, "\n".join(bad)


def test_only_the_factory_imports_the_backends() -> None:
    files = _files("quadsafe_ros", "benchmarks", *NODES)
    allowed = {REPO / "quadsafe_ros/transport/factory.py"} | set(_files("quadsafe_ros/transport/backends"))
    bad = [
        f"{p.relative_to(REPO)}:{line} imports {mod}"
        for p in files
        if p not in allowed
        for line, mod in _imports(p)
        if mod.startswith("quadsafe_ros.transport.backends")
    ]
    assert not bad, "\n".join(bad)


def test_importing_the_transport_loads_no_backend_library() -> None:
    code = (
        "import sys, quadsafe_ros.transport\n"
        "print(','.join(m for m in ('rclpy', 'cyclonedds', 'rosbags') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert out.stdout.strip() == ""
