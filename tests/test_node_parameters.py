"""Parameters like a ROS 2 node's, the same on both transports: constraints, read-only, live changes.

Each test runs on Cyclone DDS (CI) and on real rclpy where it is importable (a sourced
Jazzy): ``node.set_parameter`` is what ``ros2 param set`` does through rclpy's parameter
services (the on-set callback answers both), and the DDS backend, which has no parameter
services, gives the same answers through the same call. The rclpy-only test reads the
descriptors ``ros2 param describe`` prints.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import pytest
from backend_harness import BACKENDS, backend_env, skip_without

from controller_node.node import ControllerNode
from monitor_node.node import MonitorNode
from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport import ParameterReader, create_node

NS = "/params"
pytestmark = [pytest.mark.timeout(120)]


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> Iterator[str]:
    with backend_env(request.param):
        yield request.param


def make(backend: str, name: str, *ros_args: str) -> Any:
    return create_node(name, argv=["test", "--ros-args", "-r", f"__ns:={NS}", *ros_args], backend=backend)


def test_an_override_outside_its_constraints_leaves_the_default_in_the_parameter(backend: str) -> None:
    node = make(
        backend,
        "reader",
        *("-p", "rate:=-5.0", "-p", "mode:=sideways", "-p", "xyz:=[1.0, 2.0]", "-p", "port:=0", "-p", "ok:=3.0"),
    )
    try:
        read = ParameterReader(node)
        assert read("rate", 100.0, "[Hz]", exclusive_minimum=0.0) == 100.0
        assert read("mode", "pose", choices=("pose", "odom")) == "pose"
        assert read("xyz", [0.0, 0.0, 0.0], length=3) == [0.0, 0.0, 0.0]
        assert read("port", 1510, minimum=1, maximum=65535) == 1510
        assert read("ok", 1.0, minimum=0.0) == 3.0
        # What the parameter server holds is the value in use, not the rejected one.
        assert [node.get_parameter(n) for n in ("rate", "mode", "xyz", "port", "ok")] == [
            100.0,
            "pose",
            [0.0, 0.0, 0.0],
            1510,
            3.0,
        ]
        assert len(read.rejected) == 4
        assert read.rejected[0].startswith("rejected parameter 'rate': must be > 0.0, got -5.0 (-p rate)")
        assert "'mode'" in read.rejected[1] and "'xyz'" in read.rejected[2] and "'port'" in read.rejected[3]
    finally:
        node.shutdown()


def test_a_value_rejected_after_declaring_is_reset_to_the_default(backend: str) -> None:
    """A node may refuse a combination (the sim's lockstep without publish_clock): the server shows its choice."""
    node = make(backend, "reset", "-p", "lockstep:=true")
    try:
        read = ParameterReader(node)
        assert read("lockstep", False) is True
        assert read._reject("lockstep", "needs publish_clock:=true", False) is False
        assert node.get_parameter("lockstep") is False
    finally:
        node.shutdown()


def test_a_running_node_refuses_bad_values_and_applies_its_live_ones(backend: str) -> None:
    node = make(backend, "live")
    try:
        read = ParameterReader(node)
        read("timeout", 0.1, "[s]", exclusive_minimum=0.0)
        read("mode", "pose", choices=("pose", "odom"))
        read("count", 3, minimum=1)
        applied: list[Any] = []

        def apply(value: float) -> None:
            if not math.isfinite(value):
                raise QuadsafeError("must be finite")
            applied.append(value)

        read.live("timeout", apply)
        assert node.set_parameter("mode", "odom") is None  # still starting: everything may be set
        node.spin_once(0.0)  # the node runs: from now on 'mode' and 'count' are read-only
        assert "read-only" in (node.set_parameter("mode", "pose") or "")
        assert "read-only" in (node.set_parameter("count", 5) or "")
        assert node.get_parameter("mode") == "odom"
        for bad in (-3.0, 0.0, math.nan, "abc", 1):
            assert node.set_parameter("timeout", bad) is not None, bad  # out of range, NaN, wrong type
        assert node.set_parameter("timeout", math.inf) == "timeout: must be finite"
        assert applied == [] and node.get_parameter("timeout") == 0.1
        assert node.set_parameter("timeout", 0.25) is None
        assert applied == [0.25] and node.get_parameter("timeout") == 0.25
        assert node.set_parameter("no_such_parameter", 1.0) is not None
    finally:
        node.shutdown()


def test_the_controller_applies_its_supervisor_parameters_live_and_nothing_else(backend: str) -> None:
    node = make(backend, "controller", "-p", "pose_timeout_s:=-3.0")
    try:
        c = ControllerNode(node)
        assert c.supervisor.config.pose_timeout_s == 0.1 and node.get_parameter("pose_timeout_s") == 0.1
        node.spin_once(0.0)
        assert node.set_parameter("pose_timeout_s", 0.25) is None
        assert c.supervisor.config.pose_timeout_s == 0.25
        assert (
            node.set_parameter("failsafe_thrust_ratio", 0.5) is None
            and c.supervisor.config.failsafe_thrust_ratio == 0.5
        )
        assert node.set_parameter("failsafe_on_violation", False) is None
        assert c.supervisor.config.failsafe_on_violation is False
        assert node.set_parameter("failsafe_thrust_ratio", 1.5) is not None
        # SupervisorParams refuses an infinite pose timeout: the change is refused, nothing changes.
        assert "finite" in (node.set_parameter("pose_timeout_s", math.inf) or "")
        assert c.supervisor.config.pose_timeout_s == 0.25 and node.get_parameter("pose_timeout_s") == 0.25
        for name, value in (("pose_source", "odom"), ("scenario", "seed_5m"), ("gate_v1_max", 1.0)):
            assert "read-only" in (node.set_parameter(name, value) or ""), name
    finally:
        node.shutdown()


def test_the_monitor_applies_violation_tolerance_live(backend: str) -> None:
    node = make(backend, "monitor")
    try:
        m = MonitorNode(node)
        node.spin_once(0.0)
        assert node.set_parameter("violation_tolerance", -0.1) is not None and m.tolerance == 0.0
        assert node.set_parameter("violation_tolerance", 0.05) is None and m.tolerance == 0.05
        assert "read-only" in (node.set_parameter("pose_source", "pose") or "")
    finally:
        node.shutdown()


def test_rclpy_descriptors_carry_the_constraints_ros2_param_describe_shows() -> None:
    skip_without("rclpy")
    with backend_env("rclpy"):
        node = make("rclpy", "described")
        try:
            read = ParameterReader(node)
            read("timeout", 0.1, "no pose for this long [s]", exclusive_minimum=0.0)
            read("ratio", 0.8, minimum=0.0, maximum=0.999)
            read("port", 1510, minimum=1, maximum=65535)
            read("mode", "pose", "'pose' or 'odom'", choices=("pose", "odom"))
            read.live("ratio", lambda v: None)
            node.spin_once(0.0)
            d = {n: node._node.describe_parameter(n) for n in ("timeout", "ratio", "port", "mode")}
            fp = d["timeout"].floating_point_range[0]
            assert (fp.from_value, fp.to_value) == (0.0, math.inf) and d["timeout"].additional_constraints == "> 0.0"
            assert d["timeout"].description == "no pose for this long [s]" and d["timeout"].read_only
            assert not d["ratio"].read_only and d["ratio"].floating_point_range[0].to_value == 0.999
            ir = d["port"].integer_range[0]
            assert (ir.from_value, ir.to_value) == (1, 65535)
            assert d["mode"].additional_constraints == "one of ['pose', 'odom']" and d["mode"].read_only
        finally:
            node.shutdown()
