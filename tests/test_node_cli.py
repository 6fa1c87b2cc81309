"""A node's command line outside ``--ros-args``: ``--help`` prints the usage, anything else is refused (exit 2).

Also: a transport that cannot be used here (cyclonedds or rclpy missing) is a one-line
"cannot start" with what to install, exit 2; an override naming no parameter, found at the
first spin, is the same; ``python -m quadsafe_ros.cli`` works like ``quadsafe``.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
from collections.abc import Iterator

import pytest
from backend_harness import BACKENDS, NodeProcess, backend_env, node_command
from dds_helpers import REPO_ROOT

from quadsafe_ros.cli import node as cli_node
from quadsafe_ros.transport import factory
from quadsafe_ros.transport.params import parse_ros_args

pytestmark = [pytest.mark.timeout(120)]


def python(code: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code], cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=60
    )


@pytest.fixture
def no_node(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail if a node would be created: --help and refused arguments must not start one."""

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a node was created")

    monkeypatch.setattr(factory, "create_node", refuse)


@pytest.mark.parametrize("module", sorted(cli_node.NODES.values()))
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_help_prints_the_usage_and_starts_no_node(
    module: str, flag: str, no_node: None, capsys: pytest.CaptureFixture[str]
) -> None:
    main = importlib.import_module(module).main
    assert main([f"/opt/ros/lib/quadsafe_ros/{module.split('.')[0]}", flag]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: {module.split('.')[0]} [-h] [--ros-args [-p NAME:=VALUE]")
    assert "config/" in out and "ros2 param describe" in out


def test_arguments_outside_ros_args_are_refused(no_node: None, capsys: pytest.CaptureFixture[str]) -> None:
    from controller_node.node import main

    assert main(["controller_node", "--bogus", "--ros-args", "-p", "scenario:=lab"]) == 2
    err = capsys.readouterr().err
    assert "unexpected argument(s) ['--bogus']" in err and "go after --ros-args" in err
    assert main(["controller_node", "--ros-args", "--bad-flag"]) == 2
    assert "cannot start: --ros-args: unknown ROS argument '--bad-flag'" in capsys.readouterr().err
    # What launch_ros and ros2 run pass is all ROS arguments: nothing is left over.
    assert parse_ros_args(
        [
            "x",
            "--ros-args",
            "-r",
            "__node:=c",
            "-r",
            "__ns:=/cf1",
            "--params-file",
            str(REPO_ROOT / "config" / "controller.yaml"),
        ]
    ).remaining == ["x"]


def test_quadsafe_node_help_reaches_the_node(no_node: None, capsys: pytest.CaptureFixture[str]) -> None:
    from quadsafe_ros.cli import main

    assert main(["node", "monitor", "--help"]) == 0
    assert capsys.readouterr().out.startswith("usage: quadsafe-node-monitor")


def test_python_dash_m_quadsafe_ros_cli_runs() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "quadsafe_ros.cli", "node", "planner", "--help"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0 and done.stdout.startswith("usage: quadsafe-node-planner"), done.stderr


@pytest.mark.parametrize(
    ("transport", "module", "words"),
    [
        ("dds", "cyclonedds", "the DDS transport needs the cyclonedds Python package: pip install 'quadsafe-ros[dds]'"),
        ("rclpy", "rclpy", "the rclpy transport needs ROS 2: source /opt/ros/jazzy/setup.bash"),
    ],
)
def test_a_transport_that_is_not_installed_is_a_clear_refusal(transport: str, module: str, words: str) -> None:
    import os

    env = dict(os.environ, QUADSAFE_TRANSPORT=transport, PYTHONPATH=str(REPO_ROOT))
    code = f"import sys; sys.modules[{module!r}] = None; from monitor_node.node import main; sys.exit(main(['monitor_node']))"
    done = python(code, env)
    assert done.returncode == 2, done.stderr
    assert f"[ERROR] [monitor]: cannot start: {words}" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.fixture(params=BACKENDS)
def env(request: pytest.FixtureRequest) -> Iterator[dict[str, str]]:
    with backend_env(request.param) as e:
        yield e


def test_an_override_naming_no_parameter_is_a_refusal_not_a_traceback(env: dict[str, str]) -> None:
    proc = NodeProcess(node_command("monitor", "-r", "__ns:=/cli", "-p", "violation_tolerence:=0.1"), env)
    try:
        rc, _ = proc.wait(60)
    finally:
        proc.kill()
    assert rc == 2, proc.output
    assert "cannot start: parameter 'violation_tolerence' (-p violation_tolerence)" in proc.output
    assert "Traceback" not in proc.output
