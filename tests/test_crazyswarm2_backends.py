"""The Crazyswarm2 client mode against the stand-in server, the same check on both transports.

Runs on Cyclone DDS (CI) and on real rclpy where it is importable (a sourced Jazzy with
crazyflie_interfaces and motion_capture_tracking_interfaces; skipped in CI). The stand-in
(sim_node ``server:=crazyswarm2``, lockstep on its own /clock) runs as a child process, as
``ros2 run`` starts it; the controller in client mode runs in this process: it sets the Lee
parameters on ``/crazyflie_server`` (rcl_interfaces/SetParameters, the real parameter service
type), arms over ``<ns>/arm``, streams ``<ns>/cmd_full_state`` only then, and on a failsafe
calls ``notify_setpoints_stop`` and ``land``, which the stand-in serves and flies (it lands).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest
from backend_harness import BACKENDS, NodeProcess, backend_env, node_command
from node_harness import SCENARIO_FILE, all_finite, tap, trajectory_msg

from controller_node.node import ControllerNode
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.transport import create_node, messages, qos

NS = "/cs2check"
pytestmark = [pytest.mark.timeout(180)]


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> Iterator[dict[str, str]]:
    with backend_env(request.param) as env:
        yield env


def spin(node: Any, until: Any, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        node.spin_once(0.01)
        if until():
            return True
    return False


def test_the_client_configures_arms_streams_and_lands_through_the_stand_in(backend: dict[str, str]) -> None:
    common = ("-r", f"__ns:={NS}", "-p", f"scenario:={SCENARIO_FILE}")
    lockstep = ("-p", "publish_clock:=true", "-p", "lockstep:=true", "-p", "real_time_factor:=0.0")
    sim = NodeProcess(node_command("sim", *common, "-p", "server:=crazyswarm2", *lockstep), backend)
    client = (
        *("-p", "server:=crazyswarm2", "-p", "pose_source:=named_pose_array", "-p", "use_sim_time:=true"),
        *("-p", "auto_go:=true", "-p", "monitor_timeout_s:=0.0", "-p", "failsafe_descent_s:=0.5"),
    )
    node = create_node(
        "controller", argv=["test", "--ros-args", *common, *client], backend=backend["QUADSAFE_TRANSPORT"]
    )
    c = ControllerNode(node)
    fs = tap(c, "pub_fs")["pub_fs"]
    c.pub_fs = fs
    try:
        sim.wait_for("stand-in crazyflie_server for cs2check", 60.0)
        plan = node.create_publisher(messages.TRAJECTORY, "trajectory", qos.LATCHED)
        plan.publish(trajectory_msg(node))
        # Armed (the operator's go is automatic here): configured, armed, and the hover streamed.
        assert spin(node, lambda: len(fs.sent) >= 20, 60.0), c.supervisor.reason
        assert c.supervisor.mode == FlightMode.ARMED and c.server is not None and c.server.link.ready
        sim.wait_for(r"stand-in firmware: Lee with the ctrlLee set by the client", 10.0)
        out = sim.output
        assert out.index("param stabilizer.controller = 5") < out.index("arm(True)")
        assert "setpoint not flown" not in out and all_finite(fs.sent)
        c.supervisor.trigger_failsafe(node.now(), "test: failsafe")
        assert spin(node, lambda: "vehicle on the ground" in sim.output, 60.0), sim.output[-2000:]
        out = sim.output
        assert out.index("arm(True)") < out.index("notify_setpoints_stop(100)") < out.index("land(0.04, ")
        assert all_finite(fs.sent)
    finally:
        node.shutdown()
        sim.signal(2)
        sim.wait(20.0)
