"""motion_capture_tracking done right: per-body NaN, the frame the poses are in, the V2 message.

Specification (issue 13, item 3):
- motion_capture_tracking reports a body tracked by one marker with a NaN orientation
  ("position only"). That NaN is data: it never costs the *other* bodies of the frame their
  pose (the transport used to drop the whole frame, so cf1 went stale and failed safe), and
  for the vehicle itself it is counted as ``position_only``, never published as a pose.
- The frame_id the poses carry is honoured: the stream's frame is ``source_frame_id`` (or
  the first pose's), a pose in another frame is ``wrong_frame``, and the configured rigid
  transform world <- source places the poses in the output frame.
- The newer releases' NamedPoseArrayV2 is relayed like NamedPoseArray.
- The packages whose types the nodes import are declared in package.xml.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from node_harness import in_process_domain, make_node, spin, tap

from mocap_bridge.node import NAMED_POSE_ARRAY, MocapBridge
from mocap_bridge.sources import NAMED_POSE_ARRAY_V2
from quadsafe_ros.control.pose_filter import PoseFilter, PoseFilterParams, RejectedPose
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import quaternion_from_rotation, rotation_from_quaternion
from quadsafe_ros.transport import messages, qos

REPO = Path(__file__).resolve().parents[1]
GOLDEN = Path(__file__).resolve().parent / "data" / "ros2_golden" / "crazyswarm2"
NAN4 = (math.nan,) * 4


@pytest.fixture
def domain() -> Iterator[dict[str, str]]:
    with in_process_domain() as env:
        yield env


def frame_msg(node: Any, type_name: str, t: float, frame: str, bodies: dict[str, tuple[Any, Any]]) -> Any:
    arr_cls = messages.ensure_message_type(node, type_name)
    pose_cls = messages.ensure_message_type(node, "motion_capture_tracking_interfaces/msg/NamedPose")
    msg = arr_cls()
    msg.header.stamp = node.time_msg(t)
    msg.header.frame_id = frame
    entries = []
    for name, (p, q) in bodies.items():
        e = pose_cls(name=name)
        e.pose.position.x, e.pose.position.y, e.pose.position.z = (float(x) for x in p)
        o = e.pose.orientation
        o.x, o.y, o.z, o.w = (float(x) for x in q)
        entries.append(e)
    msg.poses = entries
    return msg


def fly_frames(
    type_name: str, frames: list[tuple[str, dict[str, tuple[Any, Any]]]], *ros_args: str, until: Any
) -> tuple[MocapBridge, list[Any]]:
    b = MocapBridge(make_node("mocap_bridge", "-p", "body_name:=cf1", *ros_args))
    taps = tap(b, "pub_pose", "pub_odom")
    probe = make_node("mocap", namespace="/")
    try:
        pub = probe.create_publisher(type_name, "/poses", qos.SENSOR_DATA)
        assert spin([b.node, probe], lambda: pub.get_subscription_count() > 0, timeout=10)
        for k, (frame, bodies) in enumerate(frames):
            pub.publish(frame_msg(probe, type_name, 5.0 + 0.01 * k, frame, bodies))
        assert spin([b.node, probe], lambda: until(b), timeout=10), b.counts
    finally:
        probe.shutdown()
        b.node.shutdown()
    return b, [messages.pose_stamped_from_msg(m) for m in taps["pub_pose"].sent]


UP = (0.0, 0.0, 0.0, 1.0)


def test_the_golden_frame_with_a_single_marker_body_still_gives_cf1_its_pose(domain: Any) -> None:
    # The golden NamedPoseArray (real rclpy): frame 'mocap', cf1 and a NaN-orientation marker.
    golden = yaml.safe_load((GOLDEN / "motion_capture_tracking_interfaces__msg__NamedPoseArray.yaml").read_text())
    bodies = {
        e["name"]: (
            [e["pose"]["position"][k] for k in "xyz"],
            [float(e["pose"]["orientation"][k]) for k in "xyzw"],
        )
        for e in golden["poses"]
    }
    assert math.isnan(bodies["marker_only"][1][0])
    frames = [(golden["header"]["frame_id"], bodies)] * 3
    b, poses = fly_frames(NAMED_POSE_ARRAY, frames, until=lambda b: b.counts["accepted"] >= 1)
    assert poses and np.allclose(poses[0].p, [0.5, 0.5, 1.0])
    assert b.counts["other_body"] >= 1  # the marker is another body, not a fault of cf1's frame
    assert b.node._drops.total == {}  # nothing dropped by the transport


def test_the_vehicle_seen_as_one_marker_is_position_only_and_never_a_pose(domain: Any) -> None:
    frames = [
        ("world", {"cf1": ([0.0, 0.0, 1.0], UP)}),
        ("world", {"cf1": ([0.0, 0.0, 1.0], NAN4), "cf2": ([1.0, 1.0, 1.0], UP)}),
        ("world", {"cf1": ([0.001, 0.0, 1.0], UP)}),
    ]
    b, poses = fly_frames(NAMED_POSE_ARRAY, frames, until=lambda b: b.counts["accepted"] == 2)
    assert b.counts["position_only"] == 1
    assert b.counts["non_finite"] == 0
    assert [round(m.t, 3) for m in poses] == [5.0, 5.02]


def test_a_pose_in_another_frame_is_refused_and_the_declared_frame_is_enforced(domain: Any) -> None:
    frames = [
        ("mocap", {"cf1": ([0.0, 0.0, 1.0], UP)}),
        ("world", {"cf1": ([0.0, 0.0, 1.0], UP)}),  # the stream's frame is 'mocap' now
        ("mocap", {"cf1": ([0.001, 0.0, 1.0], UP)}),
    ]
    b, _ = fly_frames(NAMED_POSE_ARRAY, frames, until=lambda b: b.counts["accepted"] == 2)
    assert b.counts["wrong_frame"] == 1
    frames = [("mocap", {"cf1": ([0.0, 0.0, 1.0], UP)})] * 3 + [("world", {"cf1": ([0.0, 0.0, 1.0], UP)})]
    b, _poses = fly_frames(
        NAMED_POSE_ARRAY, frames, "-p", "source_frame_id:=world", until=lambda b: b.counts["accepted"] == 1
    )
    assert b.counts["wrong_frame"] == 3


def test_the_transform_world_from_source_places_the_poses(domain: Any) -> None:
    frames = [("mocap", {"cf1": ([1.0, 0.0, 1.0], UP)})]
    _b, poses = fly_frames(
        NAMED_POSE_ARRAY,
        frames,
        "-p",
        "world_from_source_translation:=[0.5, -1.0, 0.0]",
        "-p",
        # 90 deg about z: source x is world y
        f"world_from_source_rotation:=[0.0, 0.0, {math.sqrt(0.5)}, {math.sqrt(0.5)}]",
        until=lambda b: b.counts["accepted"] == 1,
    )
    np.testing.assert_allclose(poses[0].p, [0.5, 0.0, 1.0], atol=1e-12)


def test_named_pose_array_v2_is_relayed(domain: Any) -> None:
    frames = [("world", {"cf2": ([2.0, 0.0, 1.0], NAN4), "cf1": ([0.0, 0.2, 1.0], UP)})] * 2
    b, poses = fly_frames(
        NAMED_POSE_ARRAY_V2, frames, "-p", "source:=named_pose_array_v2", until=lambda b: b.counts["accepted"] >= 1
    )
    assert b.source.description.startswith("NamedPoseArrayV2 relay of /poses")
    np.testing.assert_allclose(poses[0].p, [0.0, 0.2, 1.0])


unit = st.floats(-1.0, 1.0, allow_nan=False)
quats = st.tuples(unit, unit, unit, unit).filter(lambda q: np.linalg.norm(q) > 0.1)
coords = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(q_world=quats, q_body=quats, t=st.tuples(coords, coords, coords), p=st.tuples(coords, coords, coords))
def test_the_transform_is_a_rigid_motion_of_poses(q_world: Any, q_body: Any, t: Any, p: Any) -> None:
    qw = np.asarray(q_world) / np.linalg.norm(q_world)
    qb = np.asarray(q_body) / np.linalg.norm(q_body)
    f = PoseFilter(PoseFilterParams(world_from_source_translation=t, world_from_source_rotation=tuple(qw)))
    got = f.judge(0.0, p, qb, "cf1", "mocap")
    assert not isinstance(got, RejectedPose)
    C, R = rotation_from_quaternion(qw), rotation_from_quaternion(qb)
    np.testing.assert_allclose(got.p, C @ np.asarray(p) + np.asarray(t), atol=1e-9)
    np.testing.assert_allclose(got.R, C @ R, atol=1e-9)
    # a pose after it, in another frame, is refused whatever it says
    assert isinstance(f.judge(0.01, p, qb, "cf1", "world"), RejectedPose)
    assert quaternion_from_rotation(got.R).shape == (4,)


@pytest.mark.parametrize(
    "field, value",
    [
        ("world_from_source_rotation", (0.0, 0.0, 0.0, 0.0)),
        ("world_from_source_rotation", (0.0, 0.0, 0.0, 2.0)),
        ("world_from_source_translation", (0.0, math.nan, 0.0)),
    ],
)
def test_a_bad_transform_is_refused_by_name(field: str, value: Any) -> None:
    with pytest.raises(ParameterError, match=field):
        PoseFilterParams(**{field: value})


def test_package_xml_declares_every_third_party_interface_package() -> None:
    xml = (REPO / "ros" / "quadsafe_ros" / "package.xml").read_text()
    declared = set(re.findall(r"<exec_depend>([^<]+)</exec_depend>", xml))
    third_party = {p.name for p in (REPO / "msg_defs" / "third_party").iterdir() if p.is_dir()}
    assert third_party and third_party <= declared, third_party - declared
