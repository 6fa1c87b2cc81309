"""The views people expect: TF from the sim and the bridge, an RViz config and a Foxglove layout.

Specification (issue 13, item 4):
- sim_node broadcasts the true pose on ``/tf`` as ``world -> <name>`` (what RViz's TF and
  RobotModel displays read), equal to its odometry; mocap_bridge broadcasts the accepted
  pose under a child frame of its own (``<name>_mocap``), since Crazyswarm2's server
  broadcasts ``<name>``.
- The monitor shows its verdict as a text Marker by the vehicle (``status_marker``).
- The shipped RViz config (config/quadsafe.rviz) and Foxglove layout
  (config/quadsafe.foxglove.json) name only topics that the suite publishes, with the
  display's type matching the topic's, and a latched topic read transient-local (RViz's
  default is volatile: an RViz started after the planner would show nothing).
"""

from __future__ import annotations

import ast
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from node_harness import in_process_domain, make_node, spin, tap

from quadsafe_ros.geometry.so3 import rotation_from_quaternion
from quadsafe_ros.transport import default_child_frame, messages
from quadsafe_ros.transport.messages import types

REPO = Path(__file__).resolve().parents[1]
NODE_FILES = sorted(REPO.glob("*/node.py"))
NS = "/cf1"
RVIZ_TYPES = {
    "rviz_default_plugins/MarkerArray": messages.MARKER_ARRAY,
    "rviz_default_plugins/Marker": messages.MARKER,
    "rviz_default_plugins/Path": messages.PATH,
    "rviz_default_plugins/Odometry": messages.ODOM,
    "rviz_default_plugins/Pose": messages.POSE,
}


def published_topics() -> dict[str, tuple[str, str]]:
    """topic (resolved in /cf1) -> (type name, QoS preset name) of every create_publisher in a node."""
    out: dict[str, tuple[str, str]] = {}
    for path in NODE_FILES:
        for call in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(call, ast.Call) and getattr(call.func, "attr", "") == "create_publisher"):
                continue
            type_arg, topic_arg, qos_arg = call.args[:3]
            if not (
                isinstance(topic_arg, ast.Constant)
                and isinstance(topic_arg.value, str)
                and isinstance(type_arg, ast.Attribute)
            ):
                continue
            name = topic_arg.value
            topic = name if name.startswith("/") else f"{NS}/{name}"
            qos_name = qos_arg.attr if isinstance(qos_arg, ast.Attribute) else ast.unparse(qos_arg)
            out[topic] = (getattr(messages, type_arg.attr), qos_name)
    return out


PUBLISHED = published_topics()


def test_the_suite_publishes_what_the_views_need() -> None:
    assert PUBLISHED["/tf"] == (messages.TF, "TF")
    assert PUBLISHED[f"{NS}/markers"] == (messages.MARKER_ARRAY, "LATCHED")
    assert PUBLISHED[f"{NS}/status_marker"][0] == messages.MARKER


def rviz_displays() -> list[dict[str, Any]]:
    cfg = yaml.safe_load((REPO / "config" / "quadsafe.rviz").read_text())
    return cfg["Visualization Manager"]["Displays"]


def test_the_rviz_config_names_only_topics_we_publish_with_matching_types_and_durability() -> None:
    with_topics = [d for d in rviz_displays() if "Topic" in d]
    assert {d["Topic"]["Value"] for d in with_topics} >= {f"{NS}/markers", f"{NS}/path", f"{NS}/odom"}
    for d in with_topics:
        topic = d["Topic"]["Value"]
        assert topic in PUBLISHED, f"{d['Name']}: {topic} is published by no node"
        type_name, qos_name = PUBLISHED[topic]
        assert RVIZ_TYPES[d["Class"]] == type_name, f"{d['Name']}: {d['Class']} cannot show {type_name}"
        latched = qos_name == "LATCHED"
        assert (d["Topic"]["Durability Policy"] == "Transient Local") == latched, d["Name"]
    assert any(d["Class"] == "rviz_default_plugins/TF" for d in rviz_displays())
    cfg = yaml.safe_load((REPO / "config" / "quadsafe.rviz").read_text())
    assert cfg["Visualization Manager"]["Global Options"]["Fixed Frame"] == "world"


def test_the_foxglove_layout_names_only_topics_and_fields_we_publish() -> None:
    pytest.importorskip("rosbags", reason="the message definitions come from the rosbags typestore")
    layout = json.loads((REPO / "config" / "quadsafe.foxglove.json").read_text())
    named: set[str] = set()
    for panel in layout["configById"].values():
        named.update(panel.get("topics", {}))
        for path in [p["value"] for p in panel.get("paths", [])] + [panel.get("topicPath", "")]:
            if not path:
                continue
            topic, _, field = path.partition(".")
            named.add(topic)
            if field:
                fields = [f[0] for f in types.typestore().fielddefs[PUBLISHED[topic][0]][1]]
                assert field.split(".")[0] in fields, f"{path}: {PUBLISHED[topic][0]} has no field {field!r}"
    assert named and named <= set(PUBLISHED), named - set(PUBLISHED)
    # the layout's panels are all placed
    placed = set(re.findall(r'"([A-Za-z0-9]+![A-Za-z0-9_]+)"', json.dumps(layout["layout"])))
    assert placed == set(layout["configById"])


def test_the_launch_file_rewrites_the_rviz_namespace() -> None:
    pytest.importorskip("launch_ros", reason="launch is not installed (CI): runs under a sourced Jazzy")
    import importlib.util

    spec = importlib.util.spec_from_file_location("quadsafe_launch", REPO / "launch" / "quadsafe.launch.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    text = (REPO / "config" / "quadsafe.rviz").read_text()
    assert mod.rviz_config_for(text, "cf1") == text
    out = mod.rviz_config_for(text, "/cf7")
    assert "/cf1/" not in out and "/cf7/markers" in out


@pytest.fixture
def domain() -> Iterator[dict[str, str]]:
    pytest.importorskip("cyclonedds", reason="these nodes run on the DDS backend")
    with in_process_domain() as env:
        yield env


def tf_pose(msg: Any) -> tuple[str, str, np.ndarray, np.ndarray]:
    (ts,) = msg.transforms
    tr, q = ts.transform.translation, ts.transform.rotation
    return (
        ts.header.frame_id,
        ts.child_frame_id,
        np.array([tr.x, tr.y, tr.z]),
        rotation_from_quaternion(np.array([q.x, q.y, q.z, q.w])),
    )


@pytest.mark.dds
def test_the_sim_broadcasts_world_to_vehicle_equal_to_its_odometry(domain: Any) -> None:
    from sim_node.node import SimNode

    node = make_node("sim", "-p", "start_at_trajectory:=false", "-p", "initial_position:=[0.3, -0.2, 1.0]")
    sim = SimNode(node)
    try:
        taps = tap(sim, "pub_tf", "pub_odom")
        assert spin([node], lambda: len(taps["pub_tf"].sent) >= 3, timeout=10)
    finally:
        node.shutdown()
    frame, child, p, R = tf_pose(taps["pub_tf"].sent[-1])
    assert (frame, child) == ("world", default_child_frame(node.namespace))  # cf1 in /cf1
    t_odom, state = messages.odometry_from_msg(taps["pub_odom"].sent[-1])
    np.testing.assert_allclose(p, state.p[0], atol=1e-9)
    np.testing.assert_allclose(R, state.R[0], atol=1e-9)
    assert messages.stamp_seconds(taps["pub_tf"].sent[-1].transforms[0].header.stamp) == pytest.approx(t_odom)


@pytest.mark.dds
def test_the_bridge_broadcasts_under_a_child_frame_of_its_own(domain: Any) -> None:
    from mocap_bridge.node import MocapBridge, RawPose

    b = MocapBridge(make_node("mocap_bridge", "-p", "body_name:=cf1"))
    try:
        taps = tap(b, "pub_tf")
        b.on_raw(RawPose(1.0, "cf1", np.array([0.1, 0.2, 1.0]), np.array([0.0, 0.0, 0.0, 1.0])))
    finally:
        b.node.shutdown()
    frame, child, p, _ = tf_pose(taps["pub_tf"].sent[-1])
    assert (frame, child) == ("world", "cf1_mocap")
    np.testing.assert_allclose(p, [0.1, 0.2, 1.0])


@pytest.mark.dds
def test_the_monitor_shows_its_verdict_by_the_vehicle(domain: Any) -> None:
    from monitor_node.node import MonitorNode
    from quadsafe_ros.model.state import QuadState

    m = MonitorNode(make_node("monitor"))
    try:
        out = tap(m, "pub_text")["pub_text"]
        state = QuadState(np.array([[0.5, 0.5, 1.0]]), np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3)))
        m.on_odom(messages.odometry_msg(m.node, 10.0, state, "world", "cf1"))
    finally:
        m.node.shutdown()
    marker = out.sent[-1]
    assert marker.type == marker.TEXT_VIEW_FACING and marker.text.startswith("WAITING")
    assert marker.pose.position.z > 1.0 and marker.header.frame_id == "world"
