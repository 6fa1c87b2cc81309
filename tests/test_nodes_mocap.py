"""mocap_bridge: relays of motion_capture_tracking (NamedPoseArray) and vrpn_mocap (PoseStamped).

Specification: the output contract equals sim_node's (pose, odom in ENU ``world``, child
frame the body), the velocity is a filtered estimate that converges to the true one, and
every bad sample (other body, untracked frame, NaN, non-unit quaternion, out of order,
teleport) is rejected and counted, never relayed.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from node_harness import LogCapture, all_finite, in_process_domain, make_node, spin, tap

from mocap_bridge.node import NAMED_POSE_ARRAY, MocapBridge, RawPose
from quadsafe_ros.transport import messages, qos

pytestmark = [pytest.mark.dds, pytest.mark.timeout(120)]

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


@pytest.fixture
def log(capsys: pytest.CaptureFixture[str]) -> LogCapture:
    return LogCapture(capsys)


@pytest.fixture
def domain() -> Iterator[dict[str, str]]:
    with in_process_domain() as env:
        yield env


@pytest.fixture
def make(domain: dict[str, str]) -> Iterator[Any]:
    made: list[MocapBridge] = []

    def build(*ros_args: str) -> tuple[MocapBridge, dict[str, Any]]:
        b = MocapBridge(make_node("mocap_bridge", "-p", "body_name:=cf1", *ros_args))
        made.append(b)
        return b, tap(b, "pub_pose", "pub_odom")

    yield build
    for b in made:
        for t in ("pub_pose", "pub_odom"):
            assert all_finite(getattr(b, t).sent)
        b.node.shutdown()


def raw(t: float, p: Any, q: Any = IDENTITY, body: str = "cf1") -> RawPose:
    return RawPose(t, body, np.asarray(p, dtype=float), np.asarray(q, dtype=float))


def test_constant_velocity_is_relayed_with_a_converging_velocity_estimate(make: Any) -> None:
    b, taps = make()
    v = np.array([0.3, -0.2, 0.1])
    for k in range(100):
        b.on_raw(raw(10.0 + 0.01 * k, [1.0, 2.0, 0.5] + v * 0.01 * k))
    assert b.counts["accepted"] == 100 and len(taps["pub_pose"].sent) == 100
    last = taps["pub_odom"].sent[-1]
    assert last.header.frame_id == "world" and last.child_frame_id == "cf1"
    t, state = messages.odometry_from_msg(last)
    assert t == pytest.approx(10.99)
    np.testing.assert_allclose(state.v[0], v, atol=2e-3)  # the filter has converged to the true velocity
    m = messages.pose_stamped_from_msg(taps["pub_pose"].sent[-1], expected_frame="world")
    np.testing.assert_allclose(m.p, [1.0, 2.0, 0.5] + v * 0.99, atol=1e-12)


def test_bad_samples_are_rejected_counted_and_never_relayed(make: Any, log: LogCapture) -> None:
    b, taps = make("-p", "max_speed:=3.0")
    b.on_raw(raw(1.00, [0.0, 0.0, 1.0]))
    b.on_raw(raw(1.01, [0.0, 0.0, math.nan]))  # NaN (a NatNet source would hand these over)
    b.on_raw(raw(1.02, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.3]))  # non-unit quaternion
    b.on_raw(raw(1.00, [0.0, 0.0, 1.0]))  # repeated stamp
    b.on_raw(raw(0.99, [0.0, 0.0, 1.0]))  # older stamp
    b.on_raw(raw(1.03, [0.5, 0.0, 1.0]))  # 0.5 m in 30 ms = 16.7 m/s > 3 m/s: a teleport
    b.on_raw(raw(1.04, [0.01, 0.0, 1.0]))  # a plausible next sample is accepted
    assert b.counts == {
        "accepted": 2,
        "untracked": 0,
        "other_body": 0,
        "wrong_frame": 0,
        "position_only": 0,
        "non_finite": 1,
        "non_unit_quaternion": 1,
        "out_of_order": 2,
        "teleport": 1,
    }
    assert len(taps["pub_pose"].sent) == 2 == len(taps["pub_odom"].sent)
    warns = "\n".join(log.lines("WARN"))
    for reason in ("non_finite", "non_unit_quaternion", "out_of_order", "teleport"):
        assert f"rejected pose ({reason})" in warns
    assert "16.67 m/s over 30.0 ms > max_speed 3 m/s" in warns


def test_a_track_lost_for_long_is_reacquired(make: Any, log: LogCapture) -> None:
    b, taps = make("-p", "reacquire_after_s:=0.2")
    b.on_raw(raw(1.0, [0.0, 0.0, 1.0]))
    b.on_raw(raw(1.4, [3.0, 0.0, 1.0]))  # 7.5 m/s > max_speed, but after 0.4 s without a pose: a new track
    assert b.counts["accepted"] == 2 and b.counts["teleport"] == 0
    assert "track re-acquired" in log.text
    _, state = messages.odometry_from_msg(taps["pub_odom"].sent[-1])
    assert state.v[0].tolist() == [0.0, 0.0, 0.0]  # the filter restarted: no velocity from the jump


def test_y_up_sources_are_converted_to_enu(make: Any) -> None:
    b, taps = make("-p", "up_axis:=y_up")
    b.on_raw(raw(1.0, [1.0, 1.5, -2.0]))  # Y-up: 1.5 m high, z toward the viewer
    m = messages.pose_stamped_from_msg(taps["pub_pose"].sent[-1])
    np.testing.assert_allclose(m.p, [1.0, 2.0, 1.5])


def named_pose_array(node: Any, t: float, bodies: dict[str, Any]) -> Any:
    arr_cls = messages.ensure_message_type(node, NAMED_POSE_ARRAY)
    pose_cls = messages.ensure_message_type(node, "motion_capture_tracking_interfaces/msg/NamedPose")
    msg = arr_cls()
    msg.header.stamp = node.time_msg(t)
    msg.header.frame_id = "world"
    entries = []
    for name, p in bodies.items():
        e = pose_cls(name=name)
        e.pose.position.x, e.pose.position.y, e.pose.position.z = (float(x) for x in p)
        e.pose.orientation.w = 1.0
        entries.append(e)
    msg.poses = entries
    return msg


def test_named_pose_array_relay_over_dds_picks_the_body(make: Any, log: LogCapture) -> None:
    b, taps = make()
    probe = make_node("mocap", namespace="/")
    try:
        pub = probe.create_publisher(NAMED_POSE_ARRAY, "/poses", qos.SENSOR_DATA)
        assert spin([b.node, probe], lambda: pub.get_subscription_count() > 0, timeout=10)
        frames = [
            {"cf2": [5.0, 5.0, 1.0], "cf1": [0.1, 0.2, 1.0]},
            {"cf2": [5.0, 5.0, 1.0]},  # cf1 untracked in this frame
            {"cf1": [0.11, 0.2, 1.0]},
        ]
        for k, bodies in enumerate(frames):
            pub.publish(named_pose_array(probe, 3.0 + 0.01 * k, bodies))
        assert spin([b.node, probe], lambda: b.counts["accepted"] == 2 and b.counts["untracked"] == 1, timeout=10)
    finally:
        probe.shutdown()
    assert b.counts["other_body"] == 2
    got = [messages.pose_stamped_from_msg(m).p.tolist() for m in taps["pub_pose"].sent]
    assert got == [[0.1, 0.2, 1.0], [0.11, 0.2, 1.0]]
    assert "rejected pose (untracked): frame at 3.010000 s has no pose of 'cf1'" in log.text


def test_pose_stamped_relay_over_dds_uses_the_vrpn_topic(make: Any) -> None:
    b, taps = make("-p", "source:=pose_stamped")
    probe = make_node("vrpn", namespace="/")
    try:
        pub = probe.create_publisher(messages.POSE, "/vrpn_mocap/cf1/pose", qos.SENSOR_DATA)
        assert spin([b.node, probe], lambda: pub.get_subscription_count() > 0, timeout=10)
        for k in range(5):
            pub.publish(
                messages.pose_stamped_msg(probe, 7.0 + 0.01 * k, [0.0, 0.0, 1.0 + 0.001 * k], np.eye(3), "world")
            )
        assert spin([b.node, probe], lambda: b.counts["accepted"] == 5, timeout=10)
    finally:
        probe.shutdown()
    assert [round(messages.stamp_seconds(m.header.stamp), 6) for m in taps["pub_odom"].sent] == [
        7.0,
        7.01,
        7.02,
        7.03,
        7.04,
    ]


def test_unknown_source_is_named_and_defaulted(make: Any, log: LogCapture) -> None:
    b, _ = make("-p", "source:=optitrack7")
    assert (
        "rejected parameter 'source': must be one of ['named_pose_array', 'named_pose_array_v2', 'pose_stamped', 'natnet']"
        in log.text
    )
    assert b.source.description.startswith("NamedPoseArray relay of /poses")
