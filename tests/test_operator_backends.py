"""Operator services and steady timers, the same check on both transports (issue 12).

Runs on Cyclone DDS (CI) and on real rclpy where it is importable (a sourced Jazzy; skipped
in CI): a steady timer fires while sim time stands still (no /clock), and the operator's
commands reach the controller's supervisor through the topic and through ``<ns>/go`` /
``<ns>/abort`` / ``<ns>/emergency`` (std_srvs/srv/Trigger, called through the transport's own
client, ``create_client``) on both backends.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from backend_harness import BACKENDS, backend_env
from node_harness import LAB, SCENARIO_FILE, trajectory_msg

from controller_node.node import ControllerNode
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.transport import create_node, messages
from quadsafe_ros.transport.operator import OPERATOR_QOS

NS = "/opcheck"
pytestmark = [pytest.mark.timeout(120)]


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> Iterator[str]:
    with backend_env(request.param):
        yield request.param


def make(backend: str, name: str, *ros_args: str) -> Any:
    return create_node(name, argv=["test", "--ros-args", "-r", f"__ns:={NS}", *ros_args], backend=backend)


def spin(nodes: list[Any], until: Any, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for n in nodes:
            n.spin_once(0.005)
        if until():
            return True
    return False


def test_a_steady_timer_fires_while_sim_time_stands_still(backend: str) -> None:
    node = make(backend, "steady", "-p", "use_sim_time:=true")  # no /clock: ROS time is 0 and stays there
    fired = {"ros": 0, "steady": 0}
    try:
        node.create_timer(0.02, lambda: fired.__setitem__("ros", fired["ros"] + 1))
        node.create_steady_timer(0.02, lambda: fired.__setitem__("steady", fired["steady"] + 1))
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.6:
            node.spin_once(0.01)
        assert fired["ros"] == 0 and node.now() == 0.0
        assert 10 <= fired["steady"] <= 40, fired  # about 30 at 50 Hz
    finally:
        node.shutdown()


def ready_controller(backend: str) -> ControllerNode:
    # The harness's scenario: the straight-line test trajectory verifies against it (not against lab).
    c = ControllerNode(make(backend, "controller", "-p", "monitor_timeout_s:=0.0", "-p", f"scenario:={SCENARIO_FILE}"))
    c.on_trajectory(trajectory_msg(c.node))
    c.on_pose(messages.pose_stamped_msg(c.node, c.node.now(), np.asarray(LAB.start), np.eye(3), "world"))
    assert c.supervisor.mode == FlightMode.READY
    return c


def test_go_over_the_topic_on_both_backends(backend: str) -> None:
    c = ready_controller(backend)
    op = make(backend, "operator")
    try:
        pub = op.create_publisher(messages.OPERATOR_COMMAND, f"{NS}/operator", OPERATOR_QOS)
        assert spin([op, c.node], lambda: pub.get_subscription_count() > 0, 20)
        pub.publish(messages.operator_command_msg(op, op.now(), "go", 77, "test"))
        assert spin([op, c.node], lambda: c.supervisor.mode == FlightMode.ARMED, 10), c.supervisor.reason
        assert c.operator.inbox.services == ["go", "abort", "emergency"]
    finally:
        c.node.shutdown()
        op.shutdown()


def test_trigger_services_on_both_backends(backend: str) -> None:
    c = ready_controller(backend)
    client_node = make(backend, "operator_client")
    request = client_node.service_types("std_srvs/srv/Trigger")[0]
    try:

        def call(name: str) -> Any:
            cli = client_node.create_client("std_srvs/srv/Trigger", f"{NS}/{name}")
            assert spin([client_node, c.node], cli.service_is_ready, 10), name
            done: list[tuple[Any, str]] = []
            cli.call_async(request(), lambda r, why: done.append((r, why)), 10.0)
            assert spin([client_node, c.node], lambda: bool(done), 10), name
            assert done[0][1] == "", done
            return done[0][0]

        r = call("go")
        assert r.success and "ARMED" in r.message and c.supervisor.mode == FlightMode.ARMED
        r = call("abort")
        assert r.success and c.supervisor.mode == FlightMode.ABORTING
        r = call("go")
        assert not r.success and "aborting" in r.message
        r = call("emergency")
        assert r.success and c.supervisor.mode == FlightMode.EMERGENCY
    finally:
        client_node.shutdown()
        c.node.shutdown()
