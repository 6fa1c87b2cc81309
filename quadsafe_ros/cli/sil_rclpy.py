"""``quadsafe sil --rclpy NODES``: run some of the SIL graph's nodes under real rclpy (a mixed graph).

    quadsafe sil lab --bag DIR --rclpy controller,monitor
                 [--rclpy-setup /opt/ros/jazzy/setup.bash ...] [--rclpy-python PYTHON]

The other nodes, the bag recorder and the status listener stay on the DDS backend (Cyclone DDS
from the ``cyclonedds`` package); the named ones run as ``PYTHON -m quadsafe_ros node NAME
--ros-args ...`` with ``QUADSAFE_TRANSPORT=rclpy`` in the environment that sourcing the
``--rclpy-setup`` scripts (in order, in bash) gives: rclpy, rmw_cyclonedds_cpp and the
quadsafe_msgs interfaces. Both sides then talk ROS 2 over Cyclone DDS on the one
ROS_DOMAIN_ID: what a lab gets when some nodes come from a ROS 2 install and others not.

The rclpy nodes run the same code as the rest: when this quadsafe_ros is a source checkout, its
folder goes first on their PYTHONPATH (a sourced workspace may hold another copy). The rclpy
side is given the graph's discovery (ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE),
RMW_IMPLEMENTATION=rmw_cyclonedds_cpp unless the sourced environment names an RMW, and, for
LOCALHOST without a CYCLONEDDS_URI or static peers, the DDS backend's loopback pin as its
CYCLONEDDS_URI (:func:`quadsafe_ros.transport.discovery_options.rmw_loopback_uri`): rmw puts its
own fragment first, so both sides run the same Cyclone configuration.

Before any process starts, ``PYTHON`` is asked to import rclpy and quadsafe_ros in that
environment; if it cannot, the run is refused with what failed (:func:`probe_rclpy`).
``PYTHON`` is ``python3`` from the sourced PATH when setup scripts are given, else this
interpreter (run from an activated venv of another Python, give ``--rclpy-python
/usr/bin/python3``: the venv's python3 stays first on PATH).
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from quadsafe_ros.cli._processes import NodeProcess
from quadsafe_ros.errors import ParameterError, QuadsafeError

__all__ = [
    "RclpyEnvironment",
    "add_arguments",
    "parse_rclpy_nodes",
    "prepare_rclpy",
    "probe_rclpy",
    "rclpy_environment_for",
    "sourcing_command",
    "use_rclpy",
]

_MARK = "QUADSAFE_SOURCED_ENV"  # between NULs: after what the scripts print, before ``env -0``
_PROBE = "import rclpy, quadsafe_ros, quadsafe_msgs.msg; print(quadsafe_ros.__file__)"
# The graph's variables: the DDS side's values win over what the setup scripts say.
_GRAPH_VARS = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "PYTHONUNBUFFERED")
_SETUP_TIMEOUT_S = 60.0  # wall: sourcing a workspace and importing rclpy on a loaded machine


@dataclass(frozen=True)
class RclpyEnvironment:
    """How to start a node under rclpy: the interpreter, the sourced environment, what it imports."""

    python: str
    sourced: dict[str, str]
    quadsafe_from: str  # the quadsafe_ros/__init__.py that interpreter imports

    def node_env(self, graph_env: Mapping[str, str]) -> dict[str, str]:
        """An rclpy node's environment in the graph whose DDS side runs in ``graph_env``."""
        return rclpy_environment_for(graph_env, self.sourced)

    def describe(self, nodes: Sequence[str]) -> str:
        rmw = self.sourced.get("RMW_IMPLEMENTATION") or "rmw_cyclonedds_cpp"
        where = os.path.dirname(os.path.dirname(self.quadsafe_from))
        return f"{', '.join(nodes)} under rclpy ({self.python}, {rmw}, quadsafe_ros from {where})"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--rclpy``, ``--rclpy-setup``, ``--rclpy-python`` (``quadsafe sil``)."""
    parser.add_argument(
        "--rclpy",
        default=None,
        metavar="NODE[,NODE...]",
        help="run these nodes under real rclpy (e.g. controller,monitor), the rest on the DDS backend",
    )
    parser.add_argument(
        "--rclpy-setup",
        action="append",
        default=[],
        metavar="SCRIPT",
        help="a script to source (bash, in order) for the rclpy nodes, e.g. /opt/ros/jazzy/setup.bash (repeatable)",
    )
    parser.add_argument(
        "--rclpy-python",
        default=None,
        metavar="PYTHON",
        help="the rclpy nodes' interpreter (default: python3 of the sourced PATH with --rclpy-setup, else this one)",
    )


def parse_rclpy_nodes(text: str | None, allowed: Sequence[str]) -> tuple[str, ...]:
    """``--rclpy`` as a tuple of node names (comma-separated, each in ``allowed``, no repeats)."""
    if text is None:
        return ()
    names = tuple(n.strip() for n in text.split(","))
    if not names or any(not n for n in names):
        raise ParameterError("--rclpy", f"expected NODE[,NODE...] with NODE in {', '.join(allowed)}, got {text!r}")
    wrong = [n for n in names if n not in allowed]
    if wrong:
        raise ParameterError("--rclpy", f"no node {wrong[0]!r} in the graph (nodes: {', '.join(allowed)})")
    if len(set(names)) != len(names):
        raise ParameterError("--rclpy", f"a node is named twice: {text!r}")
    return names


def sourcing_command(scripts: Sequence[str]) -> list[str]:
    """The bash command that sources ``scripts`` in order and prints the environment after a marker."""
    steps = " && ".join(f". {shlex.quote(s)}" for s in scripts)
    body = (steps + " && " if steps else "") + f"printf '\\0%s\\0' {_MARK} && exec env -0"
    return ["bash", "-c", body]


def _parse_env_dump(out: bytes) -> dict[str, str]:
    text = out.decode("utf-8", "replace")
    _, sep, dump = text.rpartition(f"\0{_MARK}\0")
    if not sep:
        raise QuadsafeError("--rclpy-setup: the setup scripts did not let the environment be read")
    env: dict[str, str] = {}
    for item in dump.split("\0"):
        key, eq, value = item.partition("=")
        if eq and key:
            env[key] = value
    return env


def _sourced(scripts: Sequence[str], base: Mapping[str, str]) -> dict[str, str]:
    for s in scripts:
        if not os.path.isfile(s):
            raise ParameterError("--rclpy-setup", f"{s}: no such file")
    proc = subprocess.run(
        sourcing_command(scripts),
        env=dict(base),
        stdin=subprocess.DEVNULL,
        capture_output=True,
        timeout=_SETUP_TIMEOUT_S,
        check=False,
    )
    if proc.returncode != 0:
        last = proc.stderr.decode("utf-8", "replace").strip().splitlines()[-1:] or ["(no output)"]
        raise QuadsafeError(f"--rclpy-setup: sourcing {' '.join(scripts)} failed (exit {proc.returncode}): {last[0]}")
    return _parse_env_dump(proc.stdout)


def _checkout_root() -> str | None:
    """The source checkout this quadsafe_ros comes from (pure Python: any interpreter can import it),
    or None for an installed package (its site-packages are this interpreter's only)."""
    import quadsafe_ros

    root = os.path.dirname(os.path.dirname(os.path.abspath(quadsafe_ros.__file__)))
    return root if os.path.isfile(os.path.join(root, "pyproject.toml")) else None


def rclpy_environment_for(graph_env: Mapping[str, str], sourced: Mapping[str, str]) -> dict[str, str]:
    """The environment of an rclpy node: the sourced one, with the graph's discovery, the rclpy
    transport, rmw_cyclonedds (unless an RMW is named) and the loopback pin of the DDS side."""
    from quadsafe_ros.transport.discovery_options import rmw_loopback_uri

    env = dict(sourced)
    env.pop("ROS_LOCALHOST_ONLY", None)
    for key in _GRAPH_VARS:
        if key in graph_env:
            env[key] = graph_env[key]
    env["QUADSAFE_TRANSPORT"] = "rclpy"
    root = _checkout_root()
    if root is not None:  # the rclpy nodes run this checkout, not a ROS workspace's copy of the package
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
    if not env.get("CYCLONEDDS_URI"):
        pin = rmw_loopback_uri(env)
        if pin:
            env["CYCLONEDDS_URI"] = pin
    return env


def probe_rclpy(setup: Sequence[str] = (), python: str | None = None) -> RclpyEnvironment:
    """Source ``setup`` and check that ``python`` imports rclpy, quadsafe_ros and quadsafe_msgs
    there (nothing started yet); a QuadsafeError naming what failed otherwise."""
    sourced = _sourced(setup, os.environ) if setup else dict(os.environ)
    exe = python or ("python3" if setup else sys.executable)
    where = f"after sourcing {', '.join(setup)}" if setup else "in this environment"
    try:
        proc = subprocess.run(
            [exe, "-c", _PROBE],
            env=rclpy_environment_for(os.environ, sourced),
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            timeout=_SETUP_TIMEOUT_S,
            check=False,
        )
    except (FileNotFoundError, PermissionError):
        raise QuadsafeError(f"--rclpy-python: no interpreter {exe!r} {where}") from None
    except subprocess.TimeoutExpired:
        raise QuadsafeError(f"--rclpy-python: {exe} did not import rclpy within {_SETUP_TIMEOUT_S:g} s") from None
    if proc.returncode != 0:
        last = proc.stderr.strip().splitlines()[-1:] or [f"exit {proc.returncode}"]
        raise QuadsafeError(
            f"--rclpy: {exe} {where} cannot import rclpy, quadsafe_ros and quadsafe_msgs ({last[0]}): "
            "give --rclpy-setup /opt/ros/jazzy/setup.bash (and the workspace with quadsafe_msgs), "
            "or --rclpy-python an interpreter that has them"
        )
    return RclpyEnvironment(exe, sourced, proc.stdout.strip().splitlines()[-1])


def prepare_rclpy(args: argparse.Namespace, allowed: Sequence[str]) -> tuple[tuple[str, ...], RclpyEnvironment | None]:
    """``--rclpy``, ``--rclpy-setup``, ``--rclpy-python`` checked: (the nodes, how to start them)."""
    nodes = parse_rclpy_nodes(args.rclpy, allowed)
    if not nodes:
        if args.rclpy_setup or args.rclpy_python:
            raise ParameterError("--rclpy", "--rclpy-setup / --rclpy-python need --rclpy NODE[,NODE...]")
        return nodes, None
    return nodes, probe_rclpy(args.rclpy_setup, args.rclpy_python)


def use_rclpy(
    procs: Mapping[str, NodeProcess], nodes: Sequence[str], rcl: RclpyEnvironment | None, graph_env: Mapping[str, str]
) -> None:
    """Start the processes of the ``nodes`` roles (``controller``, ``controller_cf2``...) under rclpy."""
    if rcl is None:
        return
    env = rcl.node_env(graph_env)
    for key, p in procs.items():
        if key.partition("_")[0] in nodes:
            p.command[0] = rcl.python
            p.env = dict(env)
