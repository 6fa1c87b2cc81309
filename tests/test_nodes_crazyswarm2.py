"""Crazyswarm2 client mode on the real DDS backend (issue 13 items 1-2): the controller's /poses intake,
the stand-in server (sim_node server:=crazyswarm2) and the controller's server link against it.

Nodes run on DdsNodes in this process (loopback, private domain), so the names, types and QoS
are the wire's; the stand-in answers on the real server's service and parameter names.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from node_harness import LAB, NS, in_process_domain, make_node, spin

from controller_node.node import ControllerNode
from quadsafe_ros.geometry.so3 import rotation_from_euler_zyx
from quadsafe_ros.transport import messages, qos
from quadsafe_ros.transport.messages.crazyswarm2 import NAMED_POSE_ARRAY, named_pose_array_msg

pytestmark = [pytest.mark.dds, pytest.mark.timeout(120)]

NAME = NS.strip("/")
START = np.asarray(LAB.start)
BENCH = ("-p", "auto_go:=true", "-p", "monitor_timeout_s:=0.0")


@pytest.fixture
def domain() -> Iterator[dict[str, str]]:
    with in_process_domain() as env:
        yield env


class PosesPublisher:
    """motion_capture_tracking's side: NamedPoseArray frames on /poses, sensor-data QoS."""

    def __init__(self) -> None:
        self.node = make_node("mocap_tracking", namespace="/")
        messages.ensure_message_type(self.node, NAMED_POSE_ARRAY)
        self.pub = self.node.create_publisher(NAMED_POSE_ARRAY, "/poses", qos.SENSOR_DATA)

    def frame(self, t: float, bodies: list[tuple[str, Any, Any]], frame: str = "world") -> None:
        msg = named_pose_array_msg(
            self.node, t, frame, [(n, p, rotation_from_euler_zyx(np.zeros(3))) for n, p, _ in bodies]
        )
        for named, (_, _, q) in zip(msg.poses, bodies, strict=True):
            if q is not None:
                o = named.pose.orientation
                o.x, o.y, o.z, o.w = q
        self.pub.publish(msg)


def test_the_controller_takes_its_body_from_poses_and_refuses_it_position_only(domain: dict[str, str]) -> None:
    c = ControllerNode(make_node("controller", "-p", "pose_source:=named_pose_array", *BENCH))
    mocap = PosesPublisher()
    try:
        assert spin([c.node, mocap.node], lambda: mocap.pub.get_subscription_count() > 0, 10.0)
        nan = (math.nan,) * 4
        for k in range(5):  # another body's NaN (position only) never costs ours its pose
            mocap.frame(1.0 + 0.01 * k, [(NAME, START, None), ("marker_only", START + 1.0, nan)])
            spin([c.node, mocap.node], lambda k=k: c.counts["poses"] > k, 5.0)
        assert c.counts["poses"] == 5 and c.counts["invalid_poses"] == 0
        mocap.frame(1.06, [("someone_else", START, None)])  # not our body: not a pose, not an error
        mocap.frame(1.07, [(NAME, START, nan)])  # ours as position only: refused, counted
        assert spin([c.node, mocap.node], lambda: c.counts["invalid_poses"] == 1, 5.0)
        mocap.frame(1.08, [(NAME, START, None)], frame="mocap")  # another frame: refused, counted
        assert spin([c.node, mocap.node], lambda: c.counts["invalid_poses"] == 2, 5.0)
        assert c.counts["poses"] == 5
    finally:
        mocap.node.shutdown()
        c.node.shutdown()


# ---------------------------------------------------------------------- the stand-in and the link

LOCKSTEP = ("-p", "publish_clock:=true", "-p", "lockstep:=true", "-p", "real_time_factor:=0.0")
CLIENT = ("-p", "server:=crazyswarm2", "-p", "pose_source:=named_pose_array", "-p", "use_sim_time:=true")


def standin(*ros_args: str) -> Any:
    from sim_node.node import SimNode

    return SimNode(make_node("sim", "-p", "server:=crazyswarm2", *LOCKSTEP, *ros_args))


def client(*ros_args: str) -> tuple[ControllerNode, Any]:
    from node_harness import tap

    c = ControllerNode(make_node("controller", *BENCH, *CLIENT, "-p", "failsafe_descent_s:=0.5", *ros_args))
    c.pub_fs = tap(c, "pub_fs")["pub_fs"]
    return c, c.pub_fs


def give_trajectory(*nodes: Any) -> None:
    from node_harness import trajectory_msg

    for n in nodes:
        n.on_trajectory(trajectory_msg(n.node))


def test_at_go_the_client_selects_lee_sets_the_gains_arms_then_streams(domain: dict[str, str]) -> None:
    from node_harness import all_finite, lab_bounds

    from quadsafe_ros.control.supervisor import FlightMode
    from quadsafe_ros.crazyflie.firmware_gains import lee_firmware_gains
    from quadsafe_ros.crazyflie.server_parameters import lee_server_parameters

    sim = standin()
    c, fs = client()
    try:
        give_trajectory(sim, c)
        nodes = [sim.node, c.node]
        assert spin(nodes, lambda: c.supervisor.mode == FlightMode.TRACKING, 30.0), c.supervisor.reason
        server = sim.standin.server
        events = server.events
        arm = events.index("arm(True)")
        params = [e for e in events[:arm] if e.startswith("param ")]
        count = len(lee_server_parameters(NAME, lee_firmware_gains(lab_bounds().gains, LAB.vehicle)))
        assert params[-1] == "param stabilizer.controller = 5" and len(params) == count
        # Nothing was streamed before the server answered the arm request (the link's order).
        assert sim.firmware is not None and c.server is not None and c.server.link.ready
        b = lab_bounds()
        assert sim.firmware.gains == lee_firmware_gains(b.gains, LAB.vehicle, L_p=b.L_p, L_v=b.L_v)
        # The stand-in refuses (counts) a setpoint before arm and Lee: none came before both.
        assert sim.counts["rejected_commands"] == 0 and len(fs.sent) > 0 and all_finite(fs.sent)
        assert c.server.link.calls[:2] == [f"set_parameters({count})", "arm"]
        # The arming gate counted only while the server flew our setpoints.
        first = messages.stamp_seconds(fs.sent[0].header.stamp)
        assert c.supervisor.tracking_start is not None
        assert c.supervisor.tracking_start >= first + c.supervisor.config.arm_hold_s - 1e-6
        # A failsafe: notify_setpoints_stop, then land; the stream ends once the stop is acknowledged.
        c.supervisor.trigger_failsafe(c.node.now(), "test: failsafe")
        assert spin(nodes, lambda: any(e.startswith("land(") for e in server.events), 10.0)
        tail = server.events[server.events.index("arm(True)") + 1 :]
        assert tail[0] == "notify_setpoints_stop(100)" and tail[1].startswith("land(0.04, ")
        n = len(fs.sent)
        assert spin(nodes, lambda: sim.landed, 30.0)
        assert len(fs.sent) == n  # no setpoint after the stop took the high-level commander's landing
        assert sim.mocap.truth.p[0, 2] == pytest.approx(0.0)
        assert all_finite(fs.sent)
    finally:
        c.node.shutdown()
        sim.node.shutdown()


def test_a_refused_parameter_fails_safe_naming_it_and_nothing_is_streamed(domain: dict[str, str]) -> None:
    from quadsafe_ros.control.supervisor import FlightMode

    sim = standin()
    c, fs = client("-p", "vehicle_name:=cf_other", "-p", "pose_source:=pose")  # not a vehicle of this server
    try:
        give_trajectory(sim, c)
        nodes = [sim.node, c.node]
        assert spin(nodes, lambda: c.supervisor.mode == FlightMode.FAILSAFE, 30.0)
        reason = c.supervisor.reason
        assert "did not take the Lee parameters (cf_other.params.ctrlLee." in reason and "not declared" in reason
        assert fs.sent == [] and "arm(True)" not in sim.standin.server.events
    finally:
        c.node.shutdown()
        sim.node.shutdown()


@pytest.mark.parametrize("server", ["none", "mute"])
def test_no_server_or_a_mute_one_times_out_with_a_clear_reason(domain: dict[str, str], server: str) -> None:
    """No crazyflie_server at all, or one that never answers (a node offering set_parameters that is
    never spun): the parameter call fails within server_timeout_s with the reason; nothing streams."""
    from quadsafe_ros.control.supervisor import FlightMode

    feeder = PosesPublisher()
    mute = None
    if server == "mute":
        mute = make_node("crazyflie_server", namespace="/")
        assert mute.create_service("rcl_interfaces/srv/SetParameters", "/crazyflie_server/set_parameters", lambda r: r)
    c, fs = client("-p", "server_timeout_s:=1.0", "-p", "use_sim_time:=false")
    try:
        give_trajectory(c)
        nodes = [c.node, feeder.node]
        spin(nodes, lambda: feeder.pub.get_subscription_count() > 0, 10.0)

        modes = set()

        def fed() -> bool:  # hovering exactly at p_d(0): the gate would hold, were our setpoints flown
            feeder.frame(c.node.now(), [(NAME, START, None)])
            modes.add(c.supervisor.mode)
            return c.supervisor.mode == FlightMode.FAILSAFE

        assert spin(nodes, fed, 20.0), c.supervisor.reason
        assert FlightMode.ARMED in modes and FlightMode.TRACKING not in modes  # never tracks unconfigured
        reason = c.supervisor.reason
        assert reason.startswith("crazyflie_server: ") and "Lee parameters" in reason
        assert ("not available within 1 s" if server == "none" else "timed out") in reason
        print(f"{server}: {reason}")
        assert fs.sent == [] and c.server is not None and c.server.link.calls == ["set_parameters(26)"]
    finally:
        if mute is not None:
            mute.shutdown()
        feeder.node.shutdown()
        c.node.shutdown()


def test_a_setpoint_is_refused_by_the_stand_in_until_lee_and_arming(domain: dict[str, str]) -> None:
    from quadsafe_ros.crazyflie.setpoint_packing import hover_setpoint

    sim = standin()
    try:
        give_trajectory(sim)
        sp = messages.full_state_msg(sim.node, 0.0, hover_setpoint(START, 0.0), "world")
        sim.on_full_state(sp)
        # The firmware (its estimator) runs from power-on, but no setpoint reaches it.
        assert sim.firmware is not None and sim.firmware.setpoint is None
        assert sim.counts["rejected_commands"] == 1 and sim.hold.received_at is None
        sim.standin.server.arm(True)
        sim.on_full_state(sp)
        assert sim.counts["rejected_commands"] == 2  # the default controller (0) is not Lee
        assert sim.standin.server.set_parameter(f"{NAME}.params.stabilizer.controller", 5) is None
        sim.on_full_state(sp)
        assert sim.counts["rejected_commands"] == 2 and sim.firmware.setpoint is not None
        assert sim.hold.received_at is not None
    finally:
        sim.node.shutdown()


def _published(node: Any) -> set[str]:
    """Every topic a DdsNode writes (its publishers, resolved names)."""
    return {p.topic for p in node._publishers}


def test_in_client_mode_nothing_of_ours_publishes_on_a_name_the_server_writes(domain: dict[str, str]) -> None:
    """The nodes backend:=crazyswarm2 starts (planner, controller, monitor), built as the launch builds
    them, against the server's and motion_capture_tracking's outputs (transport.crazyswarm2.server_outputs).
    The planner plans at start-up (minutes), so its topics are read from its source instead."""
    import ast
    from pathlib import Path

    from monitor_node.node import MonitorNode
    from quadsafe_ros.transport.crazyswarm2 import colliding_topics, server_inputs, server_outputs

    c = ControllerNode(make_node("controller", *CLIENT))
    m = MonitorNode(make_node("monitor"))
    try:
        ours = _published(c.node) | _published(m.node)
        planner_src = (Path(__file__).resolve().parent.parent / "planner_node" / "node.py").read_text()
        for call in ast.walk(ast.parse(planner_src)):
            if isinstance(call, ast.Call) and getattr(call.func, "attr", "") == "create_publisher":
                topic = call.args[1]
                assert isinstance(topic, ast.Constant) and isinstance(topic.value, str)
                ours.add(topic.value if topic.value.startswith("/") else f"{NS}/{topic.value}")
        assert f"{NS}/cmd_full_state" in ours and f"{NS}/trajectory" in ours and f"{NS}/controller_status" in ours
        assert colliding_topics(ours, NAME) == []
        # What we write that the server reads: the setpoint stream only, with the server's type and QoS.
        shared = ours & set(server_inputs(NAME))
        assert shared == {f"{NS}/cmd_full_state"}
        (pub,) = [p for p in c.node._publishers if p.topic == f"{NS}/cmd_full_state"]
        kind, profile = server_inputs(NAME)[f"{NS}/cmd_full_state"]
        assert pub.type_name == kind and pub.qos == profile == qos.DEFAULT  # SystemDefaultsQoS: reliable, depth 10
        # Services: the server offers <name>/emergency (std_srvs/Empty): ours are quadsafe_go, ... here.
        from quadsafe_ros.transport.crazyswarm2 import SERVER_SERVICE_NAMES

        offered = {f"{NS}/{name}" for name in c.operator.inbox.services}
        assert offered == {f"{NS}/quadsafe_{name}" for name in ("go", "abort", "emergency")}
        assert not offered & {f"{NS}/{name}" for name in SERVER_SERVICE_NAMES}
        # The layout's poses are read, never written.
        assert "/poses" not in ours and "/tf" not in ours and f"{NS}/pose" not in ours
        assert set(server_outputs(NAME)) >= {f"{NS}/pose", f"{NS}/odom", f"{NS}/status"}
    finally:
        m.node.shutdown()
        c.node.shutdown()


# ---------------------------------------------------------------------- golden bytes of what the client sends


def test_what_the_client_mode_sends_is_rclpys_bytes_and_jazzys_hashes(domain: dict[str, str]) -> None:
    """FullState (the setpoint stream), the Arm, Land and NotifySetpointsStop requests the link sends,
    and the Status the stand-in publishes, built by our code on the DDS backend's classes, serialise to
    the bytes real rclpy made (../shared/ros2-golden/crazyswarm2) and carry Jazzy's RIHS01 hashes."""
    import json
    from pathlib import Path

    import yaml

    from quadsafe_ros.crazyflie.server_parameters import NOTIFY_REMAIN_VALID_MS
    from quadsafe_ros.crazyflie.setpoint_packing import FullStateSetpoint
    from quadsafe_ros.transport.messages import types
    from quadsafe_ros.transport.messages.crazyswarm2 import (
        fill_arm_request,
        fill_land_request,
        fill_notify_request,
        status_msg,
    )

    golden = Path(__file__).resolve().parent / "data" / "ros2_golden" / "crazyswarm2"
    hashes = {
        **json.loads((golden / "index.json").read_text())["type_hashes"],
        **json.loads((golden / "services" / "index.json").read_text())["type_hashes"],
    }
    node = make_node("golden_check")
    try:

        def check(msg: Any, name: str, folder: Path = golden) -> None:
            raw = (folder / f"{name.replace('/', '__')}.cdr").read_bytes()
            assert types.serialize(msg, name) == raw, name
            assert types.type_hash(name) == hashes[name], name

        v = yaml.safe_load((golden / "crazyflie_interfaces__msg__FullState.yaml").read_text())
        sp = FullStateSetpoint(
            position=tuple(v["pose"]["position"][k] for k in "xyz"),
            velocity=tuple(v["twist"]["linear"][k] for k in "xyz"),
            acceleration=tuple(v["acc"][k] for k in "xyz"),
            quaternion=tuple(v["pose"]["orientation"][k] for k in "xyzw"),
            body_rate=tuple(v["twist"]["angular"][k] for k in "xyz"),
        )
        stamp = v["header"]["stamp"]["sec"] + v["header"]["stamp"]["nanosec"] * 1e-9
        check(messages.full_state_msg(node, stamp, sp, "world"), "crazyflie_interfaces/msg/FullState")

        services = golden / "services"
        arm_cls = node.service_types("crazyflie_interfaces/srv/Arm")[0]
        check(fill_arm_request(arm_cls(), True), "crazyflie_interfaces/srv/Arm_Request", services)
        land_cls = node.service_types("crazyflie_interfaces/srv/Land")[0]
        check(fill_land_request(land_cls(), 0.04, 3.0), "crazyflie_interfaces/srv/Land_Request", services)
        notify_cls = node.service_types("crazyflie_interfaces/srv/NotifySetpointsStop")[0]
        req = fill_notify_request(notify_cls(), NOTIFY_REMAIN_VALID_MS)
        check(req, "crazyflie_interfaces/srv/NotifySetpointsStop_Request", services)
        for srv in ("Arm", "Land", "NotifySetpointsStop"):
            assert (
                types.type_hash(f"crazyflie_interfaces/srv/{srv}_Request")
                == hashes[f"crazyflie_interfaces/srv/{srv}_Request"]
            )

        s = yaml.safe_load((golden / "crazyflie_interfaces__msg__Status.yaml").read_text())
        status = status_msg(
            node, s["header"]["stamp"]["sec"], "cf1", s["supervisor_info"], battery_voltage=s["battery_voltage"]
        )
        for field in (
            "rssi",
            "num_rx_broadcast",
            "num_tx_broadcast",
            "num_rx_unicast",
            "num_tx_unicast",
            "latency_unicast",
        ):
            setattr(status, field, s[field])  # radio statistics: the stand-in has no radio (zeros)
        check(status, "crazyflie_interfaces/msg/Status")
    finally:
        node.shutdown()


def test_an_emergency_calls_the_servers_emergency_and_the_motors_stop(domain: dict[str, str]) -> None:
    from node_harness import all_finite

    from quadsafe_ros.control.supervisor import FlightMode

    sim = standin()
    c, fs = client()
    try:
        give_trajectory(sim, c)
        nodes = [sim.node, c.node]
        assert spin(nodes, lambda: c.supervisor.mode == FlightMode.ARMED and c.server.link.ready, 30.0)
        assert spin(nodes, lambda: sim.hold.received_at is not None, 10.0)  # flying on our setpoints
        c.supervisor.on_emergency(c.node.now(), "test: emergency")
        assert spin(nodes, lambda: sim.standin.server.emergency, 10.0)
        assert sim.standin.server.events[-1] == "emergency()"
        n = len(fs.sent)
        assert spin(nodes, lambda: sim.landed, 30.0)  # motors off: it falls and rests on the floor
        assert len(fs.sent) == n and all_finite(fs.sent)  # and nothing is streamed after it
        assert sim.standin.server.low_level_refusal() == "emergency stop is latched"
    finally:
        c.node.shutdown()
        sim.node.shutdown()
