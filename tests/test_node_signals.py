"""SIGINT and SIGTERM stop a node process cleanly, on both transports, idle or busy, once or twice.

A node (``run_node``) must stop on either signal, run its ``on_exit`` to the end (the
controller's stop command), exit 0 and print no traceback. Ctrl-C in the terminal running
``ros2 launch`` delivers two SIGINTs to every node (the terminal's, to the process group,
and the one launch forwards): the second must change nothing (stopping.py).

Each case runs on Cyclone DDS (CI) and on real rclpy where it is importable (a sourced
Jazzy); the other is skipped. The stop latency is printed: it must be well inside the 5 s
after which ``ros2 launch`` escalates to SIGTERM and then SIGKILL (under Jazzy on a
2-core machine it is 0.2-0.5 s); the bound asserted here is that one, not a timing.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from backend_harness import BACKENDS, NodeProcess, backend_env, node_command
from dds_helpers import REPO_ROOT
from node_harness import spin

from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.transport import create_node, messages, qos

pytestmark = [pytest.mark.dds, pytest.mark.timeout(180)]

SIGNAL_NODE = REPO_ROOT / "tests" / "signal_node.py"
ESCALATION_S = 5.0  # ros2 launch: SIGINT, then SIGTERM after 5 s, then SIGKILL
NS = "/sig"


@pytest.fixture(params=BACKENDS)
def env(request: pytest.FixtureRequest) -> Iterator[dict[str, str]]:
    with backend_env(request.param) as e:
        yield e


def stops_cleanly(proc: NodeProcess, *signals: int, gap_s: float = 0.01) -> float:
    """Send ``signals`` (``gap_s`` apart); the process must exit 0 without a traceback. Returns the latency."""
    for i, sig in enumerate(signals):
        if i:
            time.sleep(gap_s)
        proc.signal(sig)
    rc, elapsed = proc.wait(ESCALATION_S + 10.0)
    out = proc.output
    print(f"{proc.cmd[1:4]} {[signal.Signals(s).name for s in signals]}: exit {rc} after {elapsed:.2f} s")
    assert rc == 0, out
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out
    assert elapsed < ESCALATION_S, out
    return elapsed


def signal_node(env: dict[str, str], mode: str) -> NodeProcess:
    return NodeProcess([sys.executable, str(SIGNAL_NODE), mode, "--ros-args", "-r", f"__ns:={NS}"], env)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("mode", ["idle", "busy", "sleepy"])
def test_a_node_stops_on_one_signal_and_runs_its_exit(env: dict[str, str], mode: str, sig: int) -> None:
    proc = signal_node(env, mode)
    try:
        proc.wait_for("signal_node spinning" if mode != "idle" else "signal_node idle up")
        if mode == "idle":
            time.sleep(0.5)  # well into spin(): nothing will wake it but the signal
        stops_cleanly(proc, sig)
        assert "interrupted, shutting down" in proc.output and "on_exit done" in proc.output
    finally:
        proc.kill()


@pytest.mark.parametrize("mode", ["idle", "busy"])
def test_the_second_sigint_of_a_ctrl_c_in_ros2_launch_changes_nothing(env: dict[str, str], mode: str) -> None:
    proc = signal_node(env, mode)
    try:
        proc.wait_for("signal_node spinning" if mode == "busy" else "signal_node idle up")
        stops_cleanly(proc, signal.SIGINT, signal.SIGINT, signal.SIGTERM, gap_s=0.005)
        assert proc.output.count("interrupted, shutting down") == 1 and "on_exit done" in proc.output
    finally:
        proc.kill()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_never_cuts_a_callback_in_two(env: dict[str, str], sig: int) -> None:
    """The callback that runs when the signal comes finishes (the controller's thrust/torque and PWM
    commands, the sim's /clock tick and its pose, go out together): the last pair is whole."""
    from signal_node import PAIRS_QOS

    probe = create_node("probe", argv=["probe", "--ros-args", "-r", f"__ns:={NS}"])
    got: dict[str, list[float]] = {"first": [], "second": []}
    for topic in got:
        probe.create_subscription(
            messages.TRACKING_STATUS, topic, lambda m, t=topic: got[t].append(m.trajectory_time), PAIRS_QOS
        )
    proc = signal_node(env, "pairs")
    try:
        assert spin([probe], lambda: len(got["second"]) >= 5, timeout=60), proc.output
        stops_cleanly(proc, sig)
        spin([probe], None, timeout=1.0)  # what was sent before the exit arrives
    finally:
        proc.kill()
        probe.shutdown()
    assert got["first"] and got["first"] == got["second"], (got["first"][-3:], got["second"][-3:])


def test_a_signal_while_the_node_is_starting_ends_it_quietly(env: dict[str, str]) -> None:
    """The planner plans while it is built (seconds of cvxpy): a Ctrl-C then must not print a traceback."""
    proc = NodeProcess(node_command("planner", "-r", f"__ns:={NS}", "-p", "scenario:=lab"), env)
    try:
        proc.wait_for("planning scenario lab")
        stops_cleanly(proc, signal.SIGINT, signal.SIGINT)
    finally:
        proc.kill()


@pytest.mark.parametrize("mode", ["swallow", "mangle"])
def test_a_signal_swallowed_or_mangled_by_library_code_while_starting_still_stops_the_node(
    env: dict[str, str], mode: str
) -> None:
    """A C extension's import cut by Ctrl-C (the planner's solvers) may turn the KeyboardInterrupt into an
    ImportError that a solver probe catches: the node must stop anyway, at once, quietly, never spin on."""
    proc = signal_node(env, mode)
    try:
        proc.wait_for("signal_node starting")
        stops_cleanly(proc, signal.SIGINT, signal.SIGINT)
        assert "interrupted while starting, shutting down" in proc.output
        assert "on_exit done" not in proc.output and "ImportError" not in proc.output
    finally:
        proc.kill()


def _probe(env: dict[str, str]) -> tuple[Any, dict[str, list[Any]]]:
    probe = create_node("probe", argv=["probe", "--ros-args", "-r", f"__ns:={NS}"])
    got: dict[str, list[Any]] = {"pwm": [], "status": []}
    probe.create_subscription(messages.MOTOR_PWM, "cmd_pwm", got["pwm"].append, qos.DEFAULT)
    probe.create_subscription(messages.TRACKING_STATUS, "controller_status", got["status"].append, qos.DEFAULT)
    return probe, got


@pytest.mark.parametrize(
    "signals",
    [(signal.SIGINT,), (signal.SIGTERM,), (signal.SIGINT, signal.SIGINT)],
    ids=["SIGINT", "SIGTERM", "SIGINT-twice"],
)
def test_the_controller_delivers_its_stop_command_on_any_stop_signal(
    env: dict[str, str], signals: tuple[int, ...]
) -> None:
    probe, got = _probe(env)
    start = np.asarray(load_scenario("lab").start)
    pose_pub = probe.create_publisher(messages.POSE, "pose", qos.DEFAULT)
    proc = NodeProcess(node_command("controller", "-r", f"__ns:={NS}"), env)

    def answered() -> bool:  # the controller spins (it answers poses) before we signal it
        pose_pub.publish(messages.pose_stamped_msg(probe, probe.now(), start, np.eye(3), "world"))
        return bool(got["status"])

    try:
        assert spin([probe], answered, timeout=60), proc.output
        assert got["pwm"] == []
        stops_cleanly(proc, *signals)
        assert spin([probe], lambda: bool(got["pwm"]) and got["status"][-1].state == FlightMode.FAILSAFE, 15)
    finally:
        proc.kill()
        probe.shutdown()
    assert list(got["pwm"][-1].pwm) == [0, 0, 0, 0]
    assert got["status"][-1].detail == "shutdown: motors stopped"
    assert "published the stop command" in proc.output
