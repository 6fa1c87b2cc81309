"""Helpers for tests that run the same check on both transports: Cyclone DDS (CI) and real rclpy (a sourced Jazzy).

- ``BACKENDS`` and ``backend_env(name)``: a context manager giving the environment of child
  processes for that backend (and setting it in this process, for in-process nodes): a
  private ROS_DOMAIN_ID claimed as in dds_helpers, QUADSAFE_TRANSPORT, PYTHONPATH. The DDS
  backend is skipped without cyclonedds, rclpy without rclpy (CI cannot install ROS 2):
  nothing about rclpy is faked.
- ``NodeProcess``: a node (or any command) in a child process; its stderr and stdout lines
  are collected by a thread, ``wait_for(pattern)`` waits for a line, ``signal()`` sends one,
  ``wait()`` returns the exit status and the seconds since the first signal.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest
from dds_helpers import REPO_ROOT, claim_domain
from node_harness import in_process_domain

BACKENDS = ("dds", "rclpy")
_ENV_KEYS = ("ROS_DOMAIN_ID", "QUADSAFE_TRANSPORT")


def skip_without(backend: str) -> None:
    if backend == "dds":
        pytest.importorskip("cyclonedds", reason="cyclonedds is not installed: pip install 'quadsafe-ros[dds]'")
    else:
        pytest.importorskip("rclpy", reason="rclpy is not installed (CI): this runs for real under a sourced Jazzy")


@contextlib.contextmanager
def backend_env(backend: str) -> Iterator[dict[str, str]]:
    """The environment of a private graph on ``backend`` (skips when the backend is not installed)."""
    skip_without(backend)
    if backend == "dds":
        with in_process_domain() as env:
            yield env
        return
    with claim_domain() as domain:
        old = {k: os.environ.get(k) for k in _ENV_KEYS}
        os.environ.update(ROS_DOMAIN_ID=str(domain), QUADSAFE_TRANSPORT="rclpy")
        env = dict(os.environ)
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        try:
            yield env
        finally:
            for k, v in old.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


class NodeProcess:
    """A child process whose output lines are collected; see the module docstring."""

    def __init__(self, cmd: Sequence[str], env: dict[str, str], cwd: Path = REPO_ROOT) -> None:
        self.cmd = list(cmd)
        self.proc = subprocess.Popen(
            self.cmd,
            env=env,
            cwd=str(cwd),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            # Ctrl-C and SIGTERM at their defaults even when this test runs as a background job
            # (a non-interactive shell starts those with SIGINT ignored, and children inherit it).
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self.first_signal: float | None = None
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._lock:
                self.lines.append(line.rstrip("\n"))

    @property
    def output(self) -> str:
        with self._lock:
            return "\n".join(self.lines)

    def wait_for(self, pattern: str, timeout: float = 60.0) -> str:
        """The first output line matching ``pattern``; fails if none comes, or the process ends first."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                for line in self.lines:
                    if regex.search(line):
                        return line
            if self.proc.poll() is not None:
                self._reader.join(2.0)
                with self._lock:
                    for line in self.lines:
                        if regex.search(line):
                            return line
                pytest.fail(f"{self.cmd[:4]} exited ({self.proc.returncode}) before {pattern!r}:\n{self.output}")
            time.sleep(0.02)
        pytest.fail(f"no {pattern!r} from {self.cmd[:4]} within {timeout} s:\n{self.output}")

    def signal(self, sig: int) -> None:
        if self.first_signal is None:
            self.first_signal = time.monotonic()
        self.proc.send_signal(sig)

    def wait(self, timeout: float) -> tuple[int, float]:
        """(exit status, seconds from the first signal to the exit); kills the process and fails on timeout."""
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            pytest.fail(f"{self.cmd[:4]} still running {timeout} s after the signal:\n{self.output}")
        elapsed = time.monotonic() - (self.first_signal or time.monotonic())
        self._reader.join(5.0)
        return rc, elapsed

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def node_command(name: str, *ros_args: str) -> list[str]:
    """``python -m quadsafe_ros node <name> --ros-args ...`` (the same main() as ``ros2 run``)."""
    return [sys.executable, "-m", "quadsafe_ros", "node", name, "--ros-args", *ros_args]
