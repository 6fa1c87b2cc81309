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
