"""Helpers for the node-level tests: real DDS nodes in this process, taps on their publishers.

- ``in_process_domain()``: loopback Cyclone config and a private ROS_DOMAIN_ID (claimed as
  in dds_helpers) set in *this* process's environment, so DdsNodes created here talk only
  to each other (and to child processes given ``env``).
- ``Tap``: wraps a node's real publisher; every message still goes out over DDS, and the
  ones actually sent (not refused as non-finite) are kept for the test to inspect.
- ``line_trajectory`` / ``trajectory_msg``: a short straight-line piecewise Bezier with the
  seed's gains and the bounds of the test scenario ``SCENARIO_FILE`` (tests/data/lab_line.yaml:
  the lab's vehicle and loop, a target next to the start, so that these lines are verified plans,
  as the controller and the monitor require), the input every node test starts from. Every node
  of SCENARIO_NODES made by ``make_node`` is started with ``scenario:=SCENARIO_FILE``.
- ``spin(nodes, until, timeout)``: run the nodes' callbacks until a condition holds.
"""

from __future__ import annotations

import contextlib
import gc
import os
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from dds_helpers import dds_domain

from quadsafe_ros.bounds.uniform_bounds import UniformBounds, uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.transport import create_node, messages
from quadsafe_ros.transport.guards import finite_check

SEED_GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)  # thesis 5.1.2
SEED_GAMMAS = (0.5468, 0.6124)
SCENARIO_FILE = str(Path(__file__).resolve().parent / "data" / "lab_line.yaml")
LAB = load_scenario(SCENARIO_FILE)
SCENARIO_NODES = ("controller", "monitor", "sim", "crazyflie_link")  # the nodes that declare ``scenario``
ENV_KEYS = ("CYCLONEDDS_URI", "ROS_DOMAIN_ID", "QUADSAFE_TRANSPORT")
# The vehicle namespace of the tests: unique per test process, so that even a foreign graph on
# the same domain id (a process that did not claim it) cannot cross-talk on our topics.
NS = f"/cf{os.getpid()}"


# Domains whose lock this process keeps until it exits (see in_process_domain).
_KEPT_DOMAINS = contextlib.ExitStack()


def _participants_alive() -> bool:
    from cyclonedds.core import Entity
    from cyclonedds.domain import DomainParticipant

    gc.collect()
    # A participant's wrapper may outlive its deletion; only registered entities still speak.
    return any(isinstance(e, DomainParticipant) for e in list(Entity._entities.values()))


@contextlib.contextmanager
def in_process_domain() -> Iterator[dict[str, str]]:
    """A private domain for DdsNodes made in this process.

    A participant is freed when Python collects it, which may be after the test that made it.
    Releasing the domain's lock while one still speaks let a concurrent test run claim the
    domain and see our topics, so the lock is released only once no participant is alive;
    otherwise it is kept until this process exits (its descriptor closes then).
    """
    stack = contextlib.ExitStack()
    env = stack.enter_context(dds_domain())
    old = {k: os.environ.get(k) for k in ENV_KEYS}
    os.environ.update({k: env[k] for k in ENV_KEYS})
    try:
        yield env
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        if _participants_alive():
            _KEPT_DOMAINS.push(stack.pop_all())
        else:
            stack.close()


def make_node(name: str, *ros_args: str, namespace: str = NS) -> Any:
    scenario = ["-p", f"scenario:={SCENARIO_FILE}"] if name in SCENARIO_NODES else []
    args = ["test", "--ros-args", "-r", f"__ns:={namespace}", *scenario, *ros_args]
    return create_node(name, argv=args, backend="dds")


class Tap:
    """A node's publisher, passed through: publishes for real and records what was sent."""

    def __init__(self, pub: Any) -> None:
        self.pub = pub
        self.sent: list[Any] = []

    def publish(self, msg: Any) -> bool:
        ok = bool(self.pub.publish(msg))
        if ok:
            self.sent.append(msg)
        return ok

    def __getattr__(self, name: str) -> Any:
        return getattr(self.pub, name)


def tap(obj: Any, *names: str) -> dict[str, Tap]:
    """Replace ``obj.<name>`` publishers by Taps; returns them by name."""
    out = {}
    for n in names:
        t = Tap(getattr(obj, n))
        setattr(obj, n, t)
        out[n] = t
    return out


def all_finite(msgs: Sequence[Any]) -> bool:
    return all(finite_check(m) is None for m in msgs)


def lab_bounds(gains: ControlGains = SEED_GAINS) -> UniformBounds:
    return uniform_bounds(LAB.vehicle, gains, *SEED_GAMMAS, LAB.limits.a_max, LAB.initial_set)


def line_trajectory(
    p0: Sequence[float] = LAB.start, p1: Sequence[float] = (-0.3, -0.5, 1.0), duration: float = 3.0, psi: float = 0.0
) -> PiecewiseBezier:
    """One degree-9 segment from p0 to p1, at rest at both ends (snap-free start: 5 equal points)."""
    a, b = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    cp = np.array([a] * 5 + [b] * 5)[None]
    return PiecewiseBezier(cp, [duration], psi=psi)


def trajectory_msg(node: Any, curve: PiecewiseBezier | None = None, bounds: UniformBounds | None = None) -> Any:
    return messages.trajectory_msg(
        node, curve or line_trajectory(), bounds or lab_bounds(), stamp=node.now(), start_time=0.0, frame_id="world"
    )


def spin(nodes: Sequence[Any], until: Callable[[], bool] | None = None, timeout: float = 5.0) -> bool:
    """Spin every node until ``until()`` holds (True) or ``timeout`` wall seconds pass (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for n in nodes:
            n.spin_once(0.005)
        if until is not None and until():
            return True
    return until is None


class LogCapture:
    """What the nodes log (ROS-style lines on sys.stderr), read through pytest's ``capsys``.

    pytest re-installs its own sys.stderr between the setup and call phases, so the
    capture goes through its fixture rather than swapping sys.stderr here.
    """

    def __init__(self, capsys: Any) -> None:
        self._capsys = capsys
        self._text = ""

    @property
    def text(self) -> str:
        self._text += self._capsys.readouterr().err
        return self._text

    def lines(self, level: str) -> list[str]:
        return [ln for ln in self.text.splitlines() if ln.startswith(f"[{level}]")]
