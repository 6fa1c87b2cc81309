"""Operator control and liveness of controller_node on the real DDS backend (issue 12, finding 5 and "operator control").

The ControllerNode runs on a DdsNode in this process (loopback, private domain), its
publishers tapped; operator commands and heartbeats come from a probe node over DDS (the
topics both backends share), and ``quadsafe go|abort|emergency`` runs as a process.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from dds_helpers import REPO_ROOT
from node_harness import LAB, NS, LogCapture, in_process_domain, make_node, spin, tap, trajectory_msg

from controller_node.node import ControllerNode
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.transport import messages, qos
from quadsafe_ros.transport.operator import ALL_OPERATOR_TOPIC, OPERATOR_QOS, HeartbeatPublisher

pytestmark = [pytest.mark.dds, pytest.mark.timeout(180)]

START = np.asarray(LAB.start)
NO_MONITOR = ("-p", "monitor_timeout_s:=0.0")


@pytest.fixture
def domain() -> Iterator[dict[str, str]]:
    with in_process_domain() as env:
        yield env


@pytest.fixture
def log(capsys: pytest.CaptureFixture[str]) -> LogCapture:
    return LogCapture(capsys)


def controller(*ros_args: str) -> tuple[ControllerNode, dict[str, Any]]:
    c = ControllerNode(make_node("controller", "-p", "failsafe_descent_s:=0.3", *ros_args))
    names = ["pub_tt", "pub_pwm", "pub_status"] + (["pub_fs"] if c.onboard else [])
    return c, tap(c, *names)


def pose(c: ControllerNode, t: float, p: Any = START) -> Any:
    return messages.pose_stamped_msg(c.node, t, p, np.eye(3), "world")


def feed(c: ControllerNode, t0: float, n: int, p: Any = START, dt: float = 0.01) -> float:
    """n poses dt apart from t0, the node's ROS clock following them as a lockstep sim's /clock
    would: a second of poses fed in a few milliseconds is neither from the future (the
    plausibility model drops those) nor stale. The steady (wall) clock runs on untouched."""
    for k in range(n):
        t = t0 + k * dt
        c.node.now = lambda t=t: t
        c.on_pose(pose(c, t, p))
    fed[id(c)] = t0 + (n - 1) * dt
    return t0 + n * dt


fed: dict[int, float] = {}  # the last stamp fed to each controller


def clock(c: ControllerNode) -> float:
    """The node's own ROS clock (feed() makes ``now`` follow the poses), never before the last pose fed."""
    return max(type(c.node).now(c.node), fed.get(id(c), -np.inf) + 0.03)


def ready(c: ControllerNode) -> float:
    c.on_trajectory(trajectory_msg(c.node))
    t = feed(c, clock(c) - 0.02, 2)
    assert c.supervisor.mode == FlightMode.READY, c.supervisor.reason
    return t


class Operator:
    """A probe node that sends operator commands like ``quadsafe go`` does."""

    def __init__(self) -> None:
        self.node = make_node("operator_probe")
        self.pubs = {
            t: self.node.create_publisher(messages.OPERATOR_COMMAND, t, OPERATOR_QOS)
            for t in ("operator", ALL_OPERATOR_TOPIC)
        }
        self.nonce = 1000

    def send(self, c: ControllerNode, command: str, topic: str = "operator") -> int:
        pub = self.pubs[topic]
        assert spin([self.node, c.node], lambda: pub.get_subscription_count() > 0, timeout=20)
        self.nonce += 1
        pub.publish(messages.operator_command_msg(self.node, self.node.now(), command, self.nonce, "test"))
        return self.nonce


def acks(taps: dict[str, Any], nonce: int) -> list[str]:
    return [str(m.detail) for m in taps["pub_status"].sent if f"(nonce {nonce})" in str(m.detail)]


def test_nothing_arms_or_commands_without_the_operators_go(domain: dict[str, str], log: LogCapture) -> None:
    """issue 12: before, a plan and a fresh pose armed and flew on their own."""
    c, taps = controller(*NO_MONITOR)
    op = Operator()
    try:
        t = ready(c)
        t = feed(c, t, 100)  # a second of fresh poses at the start: still READY, not one command
        assert c.supervisor.mode == FlightMode.READY and taps["pub_pwm"].sent == []
        assert {int(m.state) for m in taps["pub_status"].sent} <= {FlightMode.WAITING, FlightMode.READY}
        nonce = op.send(c, "go")
        assert spin([op.node, c.node], lambda: bool(acks(taps, nonce)), timeout=10)
        assert acks(taps, nonce)[0].startswith(f"operator go (nonce {nonce}): accepted")
        assert c.supervisor.mode == FlightMode.ARMED
        op.send(c, "go")  # the same command again: changes nothing
        for _ in range(100):
            t = feed(c, t, 1)
            if c.supervisor.mode == FlightMode.TRACKING:
                break
        assert c.supervisor.mode == FlightMode.TRACKING and taps["pub_pwm"].sent
        # A re-delivered command (same nonce) acts once.
        dup = op.pubs["operator"]
        dup.publish(messages.operator_command_msg(op.node, op.node.now(), "abort", nonce, "replay"))
        assert spin([op.node, c.node], lambda: c.operator.inbox.counts["duplicates"] == 1, timeout=10)
        assert c.supervisor.mode != FlightMode.ABORTING  # (without poses it may have failed safe meanwhile)
    finally:
        c.node.shutdown()
        op.node.shutdown()


def test_go_is_refused_before_a_plan_with_the_reason(domain: dict[str, str]) -> None:
    c, taps = controller(*NO_MONITOR)
    op = Operator()
    try:
        feed(c, clock(c) - 0.02, 2)
        nonce = op.send(c, "go")
        assert spin([op.node, c.node], lambda: bool(acks(taps, nonce)), timeout=10)
        assert "refused: go refused: not ready" in acks(taps, nonce)[0]
        assert c.supervisor.mode == FlightMode.WAITING
    finally:
        c.node.shutdown()
        op.node.shutdown()


def tracking(c: ControllerNode, op: Operator) -> float:
    t = ready(c)
    op.send(c, "go")
    assert spin([op.node, c.node], lambda: c.supervisor.mode == FlightMode.ARMED, timeout=10)
    for _ in range(100):
        t = feed(c, t, 1)
        if c.supervisor.mode == FlightMode.TRACKING:
            return t
    raise AssertionError(c.supervisor.reason)


def test_abort_hovers_where_it_is_then_lands_straight_down_then_idles(domain: dict[str, str]) -> None:
    c, taps = controller(*NO_MONITOR, "-p", "abort_hover_s:=0.2")
    op = Operator()
    try:
        t = tracking(c, op)
        here = START + np.array([0.02, -0.01, 0.0])  # where the vehicle is when the abort comes
        t = feed(c, t, 5, here)
        op.send(c, "abort", ALL_OPERATOR_TOPIC)  # every vehicle: all/
        assert spin([op.node, c.node], lambda: c.supervisor.mode == FlightMode.ABORTING, timeout=10)
        t0 = c.supervisor.abort_start
        assert t0 is not None
        plan = c.operator.abort_plan()
        np.testing.assert_allclose(plan.start, here, atol=5e-3)  # the estimator's position when it began
        n0 = len(taps["pub_pwm"].sent)
        s0 = len(taps["pub_fs"].sent) if c.onboard else 0
        t = feed(c, max(t, t0), round(plan.duration / 0.01) + 20, here)  # the vehicle is held: the test is the command
        assert c.supervisor.mode == FlightMode.LANDED
        assert list(taps["pub_pwm"].sent[-1].pwm) == [0, 0, 0, 0]  # landed: motors off
        assert len(taps["pub_pwm"].sent) > n0
        if c.onboard:
            sps = [messages.full_state_from_msg(m) for m in taps["pub_fs"].sent[s0:]]
            z = [sp.position[2] for _, sp in sps]
            assert all(sp.position[:2] == pytest.approx(tuple(here[:2]), abs=5e-3) for _, sp in sps)  # straight down
            assert z[0] == pytest.approx(here[2], abs=1e-3) and min(z) == 0.0 and np.all(np.diff(z) <= 1e-9)
            assert max(abs(sp.velocity[2]) for _, sp in sps) <= 0.5 + 1e-9
            assert sps[-1][1].acceleration == (0.0, 0.0, -LAB.vehicle.gravity)  # idle on the floor
        c.on_trajectory(trajectory_msg(c.node))  # a new plan after landing: ignored (latched)
        assert c.supervisor.mode == FlightMode.LANDED
    finally:
        c.node.shutdown()
        op.node.shutdown()


@pytest.mark.parametrize("when", ["ready", "tracking"])
def test_emergency_is_motors_off_from_any_state_and_latched(domain: dict[str, str], when: str) -> None:
    c, taps = controller(*NO_MONITOR)
    op = Operator()
    try:
        t = ready(c) if when == "ready" else tracking(c, op)
        nonce = op.send(c, "emergency")
        assert spin([op.node, c.node], lambda: bool(acks(taps, nonce)), timeout=10)
        assert c.supervisor.mode == FlightMode.EMERGENCY
        assert list(taps["pub_pwm"].sent[-1].pwm) == [0, 0, 0, 0]  # at once, without waiting for a pose
        feed(c, t, 20)
        assert all(list(m.pwm) == [0, 0, 0, 0] for m in taps["pub_pwm"].sent[-20:])
        op.send(c, "go")
        spin([op.node, c.node], timeout=0.3)
        assert c.supervisor.mode == FlightMode.EMERGENCY
    finally:
        c.node.shutdown()
        op.node.shutdown()


def test_a_monitor_that_falls_silent_aborts_the_flight_and_go_needs_one(
    domain: dict[str, str], log: LogCapture
) -> None:
    c, taps = controller("-p", "monitor_timeout_s:=0.3")
    op = Operator()
    try:
        ready(c)
        nonce = op.send(c, "go")
        assert spin([op.node, c.node], lambda: bool(acks(taps, nonce)), timeout=10)
        assert "monitor is silent" in acks(taps, nonce)[0] and c.supervisor.mode == FlightMode.READY
        monitor = HeartbeatPublisher(op.node, "monitor", lambda: 0)
        assert spin([op.node, c.node], lambda: c.supervisor.monitor_alive, timeout=10)
        t = tracking(c, op)
        monitor.timer.cancel()  # the monitor dies
        assert spin([op.node, c.node], lambda: c.supervisor.mode == FlightMode.ABORTING, timeout=5)
        assert "monitor silent" in c.supervisor.reason
        assert any("monitor silent: no heartbeat" in ln for ln in log.lines("ERROR"))
        feed(c, t, 3)  # and it flies the abort
    finally:
        c.node.shutdown()
        op.node.shutdown()


def test_the_wall_clock_watchdog_fails_safe_when_clock_stops(domain: dict[str, str], log: LogCapture) -> None:
    """issue 12, finding 5: with the sim (and /clock) dead, the controller's clock and watchdog froze."""
    c, taps = controller(*NO_MONITOR, "-p", "use_sim_time:=true", "-p", "auto_go:=true")
    probe = make_node("clock_probe", namespace="/")
    clock = probe.create_publisher(messages.CLOCK, "/clock", qos.CLOCK)
    beats: list[Any] = []
    probe.create_subscription(messages.HEARTBEAT, f"{NS}/heartbeat", beats.append, qos.DEFAULT)
    try:

        def clock_at(t: float) -> bool:
            clock.publish(messages.clock_msg(probe, t))
            return abs(c.node.now() - t) < 1e-6

        assert spin([probe, c.node], lambda: clock_at(100.0), timeout=20)
        c.on_trajectory(trajectory_msg(c.node))
        t = 100.0
        for _ in range(100):
            t = feed(c, t, 1)
            if c.supervisor.mode == FlightMode.TRACKING:
                break
        assert c.supervisor.mode == FlightMode.TRACKING
        # The sim dies: no pose, no /clock. ROS time stands at 100 s; wall time goes on.
        wall0 = time.monotonic()
        assert spin([probe, c.node], lambda: c.supervisor.mode == FlightMode.FAILSAFE, timeout=3.0)
        took = time.monotonic() - wall0
        assert 0.45 <= took <= 1.5  # wall_timeout(0.1 s, rtf 1, floor 0.5 s) = 0.5 s, at 50 Hz
        assert "wall time" in c.supervisor.reason and c.node.now() == pytest.approx(t - 0.01)  # ROS time stood still
        n = len(taps["pub_pwm"].sent)
        spin([probe, c.node], timeout=0.3)
        assert len(taps["pub_pwm"].sent) > n  # the failsafe command keeps flowing on the steady timer
        # Heartbeats came all along, on the steady clock, with /clock stopped.
        spin([probe, c.node], lambda: len(beats) >= 10, timeout=3)
        assert len(beats) >= 10 and {b.role for b in beats} == {"controller"}
        assert [b.sequence for b in beats] == sorted(b.sequence for b in beats)
    finally:
        c.node.shutdown()
        probe.shutdown()


def _cli(env: dict[str, str], *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "quadsafe_ros", *args],
        env=env,
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _serve(c: ControllerNode | None, proc: subprocess.Popen[str], timeout: float = 60.0) -> tuple[int, str]:
    """Spin the controller with fresh poses while the CLI runs; its exit status and output."""
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        if c is None:
            time.sleep(0.05)
            continue
        c.on_pose(pose(c, c.node.now()))
        spin([c.node], timeout=0.02)
    if proc.poll() is None:
        proc.kill()
    out, err = proc.communicate()
    return int(proc.returncode), out + err


def test_the_cli_go_is_acknowledged_and_a_refusal_exits_1(domain: dict[str, str]) -> None:
    c, _taps = controller(*NO_MONITOR)
    try:
        code, out = _serve(c, _cli(domain, "go", "--namespace", NS, "--timeout", "30"))
        assert code == 1 and "refused" in out and "not ready" in out, out  # no plan yet
        c.on_trajectory(trajectory_msg(c.node))
        code, out = _serve(c, _cli(domain, "go", "--namespace", NS, "--timeout", "30"))
        assert code == 0 and f"{NS}: accepted: go accepted" in out, out
        assert c.supervisor.mode in (FlightMode.ARMED, FlightMode.TRACKING)
        code, out = _serve(c, _cli(domain, "emergency", "--all", "--namespace", NS, "--timeout", "30"))
        assert code == 0 and "emergency" in out and c.supervisor.mode == FlightMode.EMERGENCY, out
    finally:
        c.node.shutdown()
    code, out = _serve(None, _cli(domain, "abort", "--namespace", "/nobody", "--timeout", "1"), timeout=30)
    assert code == 1 and "no controller subscribes /nobody/operator" in out, out
