"""Child processes of ``quadsafe sil`` (and the graph benchmark): the nodes, their logs, their end.

- :func:`loopback_environment`: the environment a private graph runs in: Cyclone DDS
  pinned to 127.0.0.1 (no multicast, unicast peer 127.0.0.1: the tests' and benchmarks'
  configuration of ros2-wire-facts.md), a ROS_DOMAIN_ID, the DDS backend forced;
- :func:`node_command`: ``python -m quadsafe_ros node <name> --ros-args -r __ns:=... -p k:=v``,
  the same command line ``ros2 run quadsafe_ros <name>_node`` takes;
- :class:`NodeProcess`: one node as a child process, stdout and stderr into a log file,
  stopped with SIGTERM (every node's ``spin()`` shuts down cleanly on it; the controller
  then publishes its stop command), waited for, killed only if it does not leave.

The children share one new process group (the first child leads it): a Ctrl-C in the
terminal reaches only ``quadsafe sil``, which then stops them in order and closes the
bag last.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport.loopback import CYCLONE_LOOPBACK_XML, loopback_environment

__all__ = [
    "CYCLONE_LOOPBACK_XML",
    "NodeProcess",
    "format_param",
    "loopback_environment",
    "node_command",
    "stop_all",
]


def format_param(value: Any) -> str:
    """A ``-p name:=VALUE`` value typed as rcl types it: bool, int, float, quoted string, arrays."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        text = repr(value)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"  # YAML single quotes: always a string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_param(v) for v in value) + "]"
    raise ParameterError("param", f"cannot pass a {type(value).__name__} on the command line: {value!r}")


def node_command(
    name: str, namespace: str, params: Mapping[str, Any] | None = None, extra: Sequence[str] = ()
) -> list[str]:
    """The command line of one node: ``python -m quadsafe_ros node NAME --ros-args ...``."""
    cmd = [sys.executable, "-m", "quadsafe_ros", "node", name, "--ros-args", "-r", f"__ns:={namespace}"]
    for key, value in (params or {}).items():
        cmd += ["-p", f"{key}:={format_param(value)}"]
    return cmd + list(extra)


class NodeProcess:
    """One node in a child process, its output in ``log_path``; ``env``: its own environment
    (a node under another interpreter: cli/sil_rclpy.py), used instead of the one :meth:`start` is given."""

    def __init__(
        self,
        name: str,
        command: Sequence[str],
        log_path: str | os.PathLike[str],
        env: Mapping[str, str] | None = None,
    ) -> None:
        self.name = name
        self.command = list(command)
        self.env = None if env is None else dict(env)
        self.log_path = Path(log_path)
        self.proc: subprocess.Popen[bytes] | None = None
        self.started_at = 0.0
        self.stopped_by_us = False

    def start(self, env: Mapping[str, str], *, cwd: str | None = None, process_group: int = 0) -> None:
        """Start it; ``process_group`` 0 makes it the leader of a new group, else it joins that group."""
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "wb") as log:
            self.proc = subprocess.Popen(
                self.command,
                env=dict(env if self.env is None else self.env),
                cwd=cwd,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                process_group=process_group,
            )
        self.started_at = time.monotonic()

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def poll(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int = signal.SIGTERM) -> None:
        if self.running:
            assert self.proc is not None
            self.stopped_by_us = True
            self.proc.send_signal(sig)

    def wait(self, timeout: float) -> int | None:
        if self.proc is None:
            return None
        try:
            return self.proc.wait(timeout=max(0.0, timeout))
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGTERM, wait up to ``timeout`` s, then SIGKILL; returns the exit code."""
        self.signal(signal.SIGTERM)
        code = self.wait(timeout)
        if code is None and self.running:
            assert self.proc is not None
            self.proc.kill()
            code = self.wait(10.0)
        return code

    def tail(self, lines: int = 15) -> list[str]:
        """The last lines of its log."""
        try:
            with open(self.log_path, "rb") as fh:
                last = deque(fh, maxlen=lines)
        except OSError:
            return []
        return [ln.decode("utf-8", "replace").rstrip("\n") for ln in last]


def stop_all(processes: Sequence[NodeProcess], timeout: float = 10.0) -> dict[str, int | None]:
    """SIGTERM to all at once, wait for each up to ``timeout`` s in total, kill stragglers."""
    for p in processes:
        p.signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout
    codes: dict[str, int | None] = {}
    for p in processes:
        codes[p.name] = p.wait(deadline - time.monotonic())
    for p in processes:
        if codes[p.name] is None and p.running:
            assert p.proc is not None
            p.proc.kill()
            codes[p.name] = p.wait(10.0)
    return codes
