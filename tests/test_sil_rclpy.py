"""``quadsafe sil --rclpy NODES``: the mixed graph's command construction and its refusals.

Everywhere (no ROS 2 needed): ``--rclpy`` is parsed and checked naming the option; the setup
scripts are sourced in bash and the environment read back whatever they print; the rclpy
nodes' environment carries the graph's domain and discovery, the rclpy transport,
rmw_cyclonedds and the DDS side's loopback pin, and runs this checkout; only the named roles
(``controller``, ``controller_cf2``...) get that interpreter and environment; an interpreter
that cannot import rclpy, or no interpreter at all, is refused before any folder is made
(``quadsafe sil`` and the benchmark exit 2). Under ROS 2 (rclpy importable) the probe of this
interpreter succeeds; a mixed flight runs when QUADSAFE_RCLPY_SETUP names the setup scripts
(``:``-separated), else it skips.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from dds_helpers import REPO_ROOT, dds_domain

from quadsafe_ros.cli import main as cli_main
from quadsafe_ros.cli._processes import NodeProcess, node_command
from quadsafe_ros.cli.sil_rclpy import (
    RclpyEnvironment,
    _parse_env_dump,
    parse_rclpy_nodes,
    probe_rclpy,
    rclpy_environment_for,
    sourcing_command,
    use_rclpy,
)
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.transport.factory import rclpy_available

NODES = ("sim", "controller", "monitor", "planner")


def test_the_rclpy_nodes_are_parsed_and_checked() -> None:
    assert parse_rclpy_nodes(None, NODES) == ()
    assert parse_rclpy_nodes("controller, monitor", NODES) == ("controller", "monitor")
    for bad in ("", "controller,", "radio", "controller,controller"):
        with pytest.raises(ParameterError, match="--rclpy"):
            parse_rclpy_nodes(bad, NODES)


def test_sourced_scripts_give_their_environment_whatever_they_print(tmp_path: Path) -> None:
    import subprocess

    a = tmp_path / "a b.sh"  # a space in the path: quoted
    a.write_text("echo 'sourcing a'; printf 'X=1\\0'; export QS_A=from_a\nexport QS_B=a\n")
    b = tmp_path / "b.sh"
    b.write_text("echo sourcing b >&2\nexport QS_B=\"$QS_B then b\"\nexport QS_MULTI='line1\nline2'\n")
    cmd = sourcing_command([str(a), str(b)])
    out = subprocess.run(cmd, capture_output=True, check=True, env={"PATH": os.environ["PATH"]}).stdout
    env = _parse_env_dump(out)
    assert env["QS_A"] == "from_a" and env["QS_B"] == "a then b" and env["QS_MULTI"] == "line1\nline2"
    assert "X" not in env  # printed by a script, not exported
    with pytest.raises(QuadsafeError, match="--rclpy-setup"):
        _parse_env_dump(b"no marker here")


def test_an_rclpy_node_gets_the_graphs_discovery_the_rclpy_transport_and_this_checkout() -> None:
    graph = {"ROS_DOMAIN_ID": "81", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "QUADSAFE_TRANSPORT": "dds"}
    sourced = {"ROS_DOMAIN_ID": "0", "ROS_LOCALHOST_ONLY": "1", "PYTHONPATH": "/ws/site", "ROS_DISTRO": "jazzy"}
    env = rclpy_environment_for(graph, sourced)
    assert env["ROS_DOMAIN_ID"] == "81" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["QUADSAFE_TRANSPORT"] == "rclpy" and env["RMW_IMPLEMENTATION"] == "rmw_cyclonedds_cpp"
    assert "ROS_LOCALHOST_ONLY" not in env and env["ROS_DISTRO"] == "jazzy"
    assert env["PYTHONPATH"].split(os.pathsep) == [str(REPO_ROOT), "/ws/site"]  # this checkout first
    # The DDS side's loopback pin, after which rmw puts nothing: both run one configuration.
    assert env["CYCLONEDDS_URI"].startswith("<CycloneDDS>") and 'address="127.0.0.1"' in env["CYCLONEDDS_URI"]
    # A user's CYCLONEDDS_URI, an RMW named, a wider range: theirs.
    mine = rclpy_environment_for(graph, {**sourced, "CYCLONEDDS_URI": "file:///my.xml", "RMW_IMPLEMENTATION": "x"})
    assert mine["CYCLONEDDS_URI"] == "file:///my.xml" and mine["RMW_IMPLEMENTATION"] == "x"
    wide = rclpy_environment_for({**graph, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, sourced)
    assert "CYCLONEDDS_URI" not in wide


def test_only_the_named_roles_run_under_rclpy(tmp_path: Path) -> None:
    procs = {
        key: NodeProcess(key, node_command(key.partition("_")[0], "/cf1", {"use_sim_time": True}), tmp_path / key)
        for key in ("sim", "controller_cf1", "controller_cf2", "monitor_cf1", "planner")
    }
    rcl = RclpyEnvironment("/opt/py/python3", {"ROS_DISTRO": "jazzy"}, "/x/quadsafe_ros/__init__.py")
    use_rclpy(procs, ("controller",), rcl, {"ROS_DOMAIN_ID": "82"})
    for key, p in procs.items():
        if key.startswith("controller"):
            assert p.command[:5] == ["/opt/py/python3", "-m", "quadsafe_ros", "node", "controller"]
            assert p.env is not None and p.env["ROS_DOMAIN_ID"] == "82" and p.env["QUADSAFE_TRANSPORT"] == "rclpy"
        else:
            assert p.command[0] == sys.executable and p.env is None
    assert rcl.describe(("controller", "monitor")).startswith("controller, monitor under rclpy (/opt/py/python3, ")


def test_a_node_process_with_its_own_environment_runs_in_it(tmp_path: Path) -> None:
    code = "import os; print(os.environ.get('QS_WHO'))"
    p = NodeProcess("x", [sys.executable, "-c", code], tmp_path / "x.log", env={**os.environ, "QS_WHO": "own"})
    p.start({**os.environ, "QS_WHO": "graph"})
    assert p.wait(60) == 0 and p.tail() == ["own"]


def _fake_python(tmp_path: Path) -> Path:
    """An 'interpreter' that fails as one without rclpy does."""
    fake = tmp_path / "python-without-rclpy"
    fake.write_text("#!/bin/sh\necho \"ModuleNotFoundError: No module named 'rclpy'\" >&2\nexit 1\n")
    fake.chmod(0o755)
    return fake


def test_an_interpreter_that_cannot_import_rclpy_is_refused_saying_so(tmp_path: Path) -> None:
    with pytest.raises(QuadsafeError, match=r"cannot import rclpy.*No module named 'rclpy'.*--rclpy-setup"):
        probe_rclpy((), str(_fake_python(tmp_path)))
    with pytest.raises(QuadsafeError, match="--rclpy-python: no interpreter"):
        probe_rclpy((), str(tmp_path / "no_such_python"))
    with pytest.raises(ParameterError, match="--rclpy-setup"):
        probe_rclpy((str(tmp_path / "no_such_setup.bash"),))
    failing = tmp_path / "failing.sh"
    failing.write_text("echo 'not a ROS install' >&2; return 3\n")
    with pytest.raises(QuadsafeError, match=r"sourcing .*failing.sh failed \(exit 3\): not a ROS install"):
        probe_rclpy((str(failing),))


@pytest.mark.skipif(rclpy_available(), reason="this interpreter has rclpy")
def test_this_interpreter_without_rclpy_is_refused() -> None:
    with pytest.raises(QuadsafeError, match="cannot import rclpy"):
        probe_rclpy()


@pytest.mark.skipif(not rclpy_available(), reason="needs rclpy (a sourced ROS 2 Jazzy)")
def test_under_ros2_this_interpreter_runs_rclpy_nodes_of_this_checkout() -> None:
    rcl = probe_rclpy()
    assert rcl.python == sys.executable
    assert Path(rcl.quadsafe_from).resolve() == (REPO_ROOT / "quadsafe_ros" / "__init__.py").resolve()


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        (["--rclpy", "radio"], "--rclpy"),
        (["--rclpy-setup", "/no/such/setup.bash"], "--rclpy"),  # without --rclpy
        (["--rclpy", "controller", "--rclpy-python", "/no/such/python3"], "--rclpy-python"),
        (["--rclpy", "controller,monitor", "--rclpy-python", "FAKE"], "cannot import rclpy"),
    ],
)
def test_quadsafe_sil_refuses_a_bad_rclpy_side_before_making_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], field: str
) -> None:
    extra = [str(_fake_python(tmp_path)) if x == "FAKE" else x for x in extra]
    logs = tmp_path / "logs"
    assert cli_main(["sil", "lab", "--bag", str(tmp_path / "bag"), "--log-dir", str(logs), *extra]) == 2
    assert field in capsys.readouterr().err
    assert not (tmp_path / "bag").exists() and not logs.exists()


def test_the_benchmark_refuses_a_python_without_rclpy_before_planning(tmp_path: Path) -> None:
    import subprocess

    fake = str(_fake_python(tmp_path))
    cmd = [sys.executable, "-m", "benchmarks.bench_sil_runs", "--quick", "--keep", str(tmp_path / "k")]
    proc = subprocess.run(
        [*cmd, "--rclpy", "controller", "--rclpy-python", fake],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2 and "cannot import rclpy" in proc.stderr, proc.stdout + proc.stderr
    assert not (tmp_path / "k").exists()  # refused before planning or flying anything


@pytest.mark.dds
@pytest.mark.slow
@pytest.mark.timeout(400)
@pytest.mark.skipif(not os.environ.get("QUADSAFE_RCLPY_SETUP"), reason="QUADSAFE_RCLPY_SETUP names no ROS 2 setup")
def test_a_mixed_graph_flies_the_lab_mission(tmp_path: Path) -> None:
    """Controller and monitor under rclpy, planner and sim on the DDS backend, lockstep: the mission holds."""
    import subprocess

    setup = [s for s in os.environ["QUADSAFE_RCLPY_SETUP"].split(":") if s]
    with dds_domain() as env:
        cmd = [sys.executable, "-m", "quadsafe_ros", "sil", "lab", "--bag", str(tmp_path / "bag")]
        cmd += ["--rclpy", "controller,monitor", *[a for s in setup for a in ("--rclpy-setup", s)]]
        proc = subprocess.run(cmd, env=env, cwd=REPO_ROOT, capture_output=True, text=True, timeout=360, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "controller, monitor under rclpy" in proc.stdout and "mission lab: OK" in proc.stdout
