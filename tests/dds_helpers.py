"""Helpers for tests over real Cyclone DDS between processes on loopback.

- ``dds_env()``: an environment for child processes with Cyclone pinned to 127.0.0.1
  (multicast off, unicast peer 127.0.0.1, participant index auto) through
  CYCLONEDDS_URI, and a ROS_DOMAIN_ID no other test (or concurrent test run on this
  machine) holds: domains are claimed with an exclusive lock file, so two runs never
  share one. Use it as a context manager (``with dds_domain() as env:``) or via the
  ``dds_env`` pytest fixture in test modules.
- ``Peer``: a child process running ``tests/dds_peer.py`` whose stdout lines are JSON
  events, with ``wait_for(pred, timeout)`` that waits for an event instead of sleeping.
- ``GOLDEN_DIR``: the real-Jazzy ground truth vendored under tests/data/ros2_golden.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

TESTS_DIR = Path(__file__).resolve().parent
REPO_ROOT = TESTS_DIR.parent
GOLDEN_DIR = TESTS_DIR / "data" / "ros2_golden"
PEER_SCRIPT = TESTS_DIR / "dds_peer.py"

# Linux ephemeral ports start at 32768: Cyclone's ports for domain d are 7400 + 250 d + ...,
# so domains up to ~100 stay clear of them. The low ones are left to users' ROS graphs.
DOMAIN_RANGE = range(30, 100)

from quadsafe_ros.transport.loopback import CYCLONE_LOOPBACK_XML  # noqa: E402 - one configuration for every local graph


@contextlib.contextmanager
def claim_domain() -> Iterator[int]:
    """Hold an exclusive lock on a free domain id from DOMAIN_RANGE for the duration."""
    lock_dir = Path(tempfile.gettempdir()) / "quadsafe-dds-domains"
    lock_dir.mkdir(exist_ok=True)
    start = (os.getpid() * 7 + int(time.monotonic() * 1000)) % len(DOMAIN_RANGE)
    for k in range(len(DOMAIN_RANGE)):
        domain = DOMAIN_RANGE[(start + k) % len(DOMAIN_RANGE)]
        fh = open(lock_dir / f"{domain}.lock", "w")  # noqa: SIM115 - held open as the lock
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        try:
            yield domain
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
        return
    raise RuntimeError(f"no free DDS domain id in {DOMAIN_RANGE}")


@contextlib.contextmanager
def dds_domain() -> Iterator[dict[str, str]]:
    """Environment for child processes: loopback Cyclone config and a private domain id."""
    with claim_domain() as domain, tempfile.TemporaryDirectory(prefix="quadsafe-dds-") as tmp:
        cfg = Path(tmp) / "cyclonedds.xml"
        cfg.write_text(CYCLONE_LOOPBACK_XML)
        env = dict(os.environ)
        env["CYCLONEDDS_URI"] = cfg.as_uri()
        env["ROS_DOMAIN_ID"] = str(domain)
        env["QUADSAFE_TRANSPORT"] = "dds"
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        env["QUADSAFE_TEST_TMP"] = tmp
        yield env


@pytest.fixture
def dds_env() -> Iterator[dict[str, str]]:
    """Pytest fixture: ``from dds_helpers import dds_env`` in a test module, then take ``dds_env``."""
    with dds_domain() as env:
        yield env


class Peer:
    """A ``tests/dds_peer.py`` child process; its stdout lines are JSON events."""

    def __init__(self, env: dict[str, str], *args: str, name: str = "peer", prefix: tuple[str, ...] = ()) -> None:
        """``prefix``: a command the peer runs under, e.g. ``("ip", "netns", "exec", NS)``."""
        self.name = name
        self.args = list(args)
        self.proc = subprocess.Popen(
            [*prefix, sys.executable, str(PEER_SCRIPT), *args],
            env=env,
            cwd=str(REPO_ROOT),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        self.events: list[dict[str, Any]] = []
        self.stderr_lines: list[str] = []
        self._queue: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self._out = threading.Thread(target=self._read_stdout, daemon=True)
        self._err = threading.Thread(target=self._read_stderr, daemon=True)
        self._out.start()
        self._err.start()

    def _read_stdout(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.strip()
            if not line:
                continue
            try:
                event = json.loads(line)
            except json.JSONDecodeError:
                event = {"event": "text", "text": line}
            self._queue.put(event)
        self._queue.put(None)

    def _read_stderr(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr_lines.append(line.rstrip("\n"))

    def _drain(self, block_s: float) -> bool:
        """Move queued events to self.events; False once stdout is closed."""
        try:
            item = self._queue.get(timeout=block_s)
        except queue.Empty:
            return True
        while True:
            if item is None:
                return False
            self.events.append(item)
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return True

    def wait_for(self, pred: Callable[[dict[str, Any]], bool], timeout: float = 60.0) -> dict[str, Any]:
        """The first event satisfying pred (already seen or arriving within timeout)."""
        deadline = time.monotonic() + timeout
        seen = 0
        open_ = True
        while True:
            for ev in self.events[seen:]:
                if pred(ev):
                    return ev
            seen = len(self.events)
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not open_:
                raise AssertionError(
                    f"{self.name}: no matching event within {timeout} s (exit code {self.proc.poll()});"
                    f" events: {self.events[-10:]}; stderr tail: {self.stderr_lines[-15:]}"
                )
            open_ = self._drain(min(remaining, 0.5))

    def wait_event(self, name: str, timeout: float = 60.0) -> dict[str, Any]:
        return self.wait_for(lambda e: e.get("event") == name, timeout)

    def all(self, name: str) -> list[dict[str, Any]]:
        self._drain(0.0)
        return [e for e in self.events if e.get("event") == name]

    def finish(self, timeout: float = 60.0) -> int:
        """Wait for the process to exit by itself; returns its exit code."""
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(
                f"{self.name} did not exit within {timeout} s; stderr: {self.stderr_lines[-15:]}"
            ) from None
        self._out.join(timeout=10)
        self._err.join(timeout=10)
        while self._drain(0.0):
            if self._queue.empty():
                break
        return code

    def terminate(self, timeout: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
        return self.finish(timeout)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=30)


@contextlib.contextmanager
def peers() -> Iterator[list[Peer]]:
    """Collects Peers started in a test and kills whatever is still running at the end."""
    started: list[Peer] = []
    try:
        yield started
    finally:
        for p in started:
            p.kill()
