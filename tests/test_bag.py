"""Bags: rosbag2 (MCAP, v9) as real Jazzy writes them, read back, recovered after a crash, recorded over DDS.

The reference is tests/data/ros2_golden/bag_real_jazzy, recorded by a real
``ros2 bag record -s mcap`` from rclpy publishers (provenance/pubs.py): /cf1/pose
(PoseStamped, sensor-data QoS, ~100 Hz), /cf1/odom (Odometry, default QoS, every 10th
tick), /quadsafe/path (Path, transient local, one message of 5 poses).
"""

from __future__ import annotations

import os
import re
import signal
import struct
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from dds_helpers import GOLDEN_DIR, REPO_ROOT, Peer, dds_domain, peers
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.typesys import get_types_from_msg

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport import qos
from quadsafe_ros.transport.bags import (
    BagWriter,
    bag_info,
    format_bag_info,
    make_qos,
    qos_summary,
    read_bag,
    reindex,
)
from quadsafe_ros.transport.bags.reindex import _channel_metadata
from quadsafe_ros.transport.messages.types import from_dict, serialize, type_hash

GOLDEN_BAG = GOLDEN_DIR / "bag_real_jazzy"
POSE = "geometry_msgs/msg/PoseStamped"


def golden_meta() -> dict[str, Any]:
    return yaml.safe_load((GOLDEN_BAG / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def golden_topic(name: str) -> dict[str, Any]:
    return next(t for t in golden_meta()["topics_with_message_count"] if t["topic_metadata"]["name"] == name)


def our_meta(bag: Path) -> dict[str, Any]:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def mcap_channels(mcap: Path) -> tuple[dict[str, dict[str, str]], dict[str, str]]:
    """Per topic the MCAP channel's metadata map, and per type the schema text."""
    reader = McapReader(mcap)
    reader.open()
    try:
        channels = {c.topic: _channel_metadata(c.metadata) for c in reader.channels.values()}
        schemas = {s.name: s.data for s in reader.schemas.values()}
    finally:
        reader.close()
    return channels, schemas


def mcap_records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, start, end) of each top-level MCAP record after the magic."""
    out, off = [], 8
    while off + 9 <= len(data) - 8:
        op, length = data[off], struct.unpack_from("<Q", data, off + 1)[0]
        out.append((op, off, off + 9 + length))
        off += 9 + length
    return out


def mcap_message_times(mcap: Path) -> list[tuple[int, int]]:
    """(log_time, publish_time) of every message record, in file order (uncompressed chunks)."""
    data = mcap.read_bytes()
    out: list[tuple[int, int]] = []
    for op, start, _end in mcap_records(data):
        if op != 0x06:
            continue
        body = start + 9
        clen = struct.unpack_from("<I", data, body + 28)[0]
        assert data[body + 32 : body + 32 + clen] == b""  # neither rosbag2's default nor ours compresses
        size = struct.unpack_from("<Q", data, body + 32 + clen)[0]
        chunk = data[body + 40 + clen : body + 40 + clen + size]
        off = 0
        while off < len(chunk):
            rop, rlen = chunk[off], struct.unpack_from("<Q", chunk, off + 1)[0]
            if rop == 0x05:
                log_time, publish_time = struct.unpack_from("<QQ", chunk, off + 9 + 6)
                out.append((log_time, publish_time))
            off += 9 + rlen
    return out


def pose_cdr(x: float, sec: int = 0) -> bytes:
    msg = from_dict(
        POSE,
        {
            "header": {"stamp": {"sec": sec}, "frame_id": "world"},
            "pose": {"position": {"x": x}, "orientation": {"w": 1}},
        },
    )
    return serialize(msg, POSE)


def qos_txt(name: str) -> dict[str, Any]:
    """The profile ``ros2 topic info -v`` printed for a real publisher (tests/data/ros2_golden/qos)."""
    text = (GOLDEN_DIR / "qos" / name).read_text()
    depth = re.search(r"History \(Depth\): KEEP_LAST \((\d+)\)", text)
    assert depth is not None
    return {
        "reliability": re.search(r"Reliability: (\w+)", text).group(1).lower(),  # type: ignore[union-attr]
        "durability": re.search(r"Durability: (\w+)", text).group(1).lower(),  # type: ignore[union-attr]
        "depth": int(depth.group(1)),
    }


# ---------------------------------------------------------------------------- the real Jazzy bag


def test_read_real_jazzy_bag_topics_counts_and_values() -> None:
    msgs = list(read_bag(GOLDEN_BAG))
    meta = golden_meta()
    assert len(msgs) == meta["message_count"] == 402
    counts: dict[str, int] = {}
    types: dict[str, str] = {}
    for m in msgs:
        counts[m.topic] = counts.get(m.topic, 0) + 1
        types[m.topic] = m.msgtype
    assert counts == {"/cf1/pose": 365, "/cf1/odom": 36, "/quadsafe/path": 1}
    assert types == {"/cf1/pose": POSE, "/cf1/odom": "nav_msgs/msg/Odometry", "/quadsafe/path": "nav_msgs/msg/Path"}
    stamps = [m.timestamp for m in msgs]
    assert stamps == sorted(stamps)
    assert stamps[0] == meta["starting_time"]["nanoseconds_since_epoch"]
    assert stamps[-1] == stamps[0] + meta["duration"]["nanoseconds"]

    # pubs.py: x = 0.01 * tick, z = 1, w = 1, frame 'world', stamped with the node clock.
    poses = [m for m in msgs if m.topic == "/cf1/pose"]
    xs = [p.message.pose.position.x for p in poses]
    ticks = [round(x / 0.01) for x in xs]
    assert all(abs(x - 0.01 * k) < 1e-12 for x, k in zip(xs, ticks, strict=True))
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)  # best effort may drop, never reorder
    for p in poses:
        assert p.message.header.frame_id == "world"
        assert p.message.pose.position.z == 1.0 and p.message.pose.orientation.w == 1.0
        sent = p.message.header.stamp.sec * 10**9 + p.message.header.stamp.nanosec
        assert 0 <= p.timestamp - sent < 10**9  # bag time is the recorder's receive time

    (path,) = [m.message for m in msgs if m.topic == "/quadsafe/path"]
    assert [ps.pose.position.x for ps in path.poses] == [0.0, 0.5, 1.0, 1.5, 2.0]
    odom = [m.message for m in msgs if m.topic == "/cf1/odom"]
    assert all(o.child_frame_id == "cf1" and o.twist.twist.linear.x == 1.0 for o in odom)


def test_read_bag_filters_topics_and_raw_mode() -> None:
    raw = list(read_bag(GOLDEN_BAG, ["/quadsafe/path"], decode=False))
    assert len(raw) == 1 and raw[0].message is None
    # The raw bytes are rclpy's CDR, which our serialiser reproduces exactly.
    (decoded,) = read_bag(GOLDEN_BAG, ["/quadsafe/path"])
    assert serialize(decoded.message, "nav_msgs/msg/Path") == raw[0].data == decoded.data
    with pytest.raises(QuadsafeError, match="no topic"):
        list(read_bag(GOLDEN_BAG, ["/nope"]))


def test_bag_info_of_real_jazzy_bag_matches_its_metadata_and_publishers() -> None:
    info = bag_info(GOLDEN_BAG)
    meta = golden_meta()
    assert (info.version, info.storage_identifier, info.ros_distro) == (9, "mcap", "jazzy")
    assert info.message_count == 402 and info.duration_ns == meta["duration"]["nanoseconds"]
    assert info.bag_size == (GOLDEN_BAG / "bag_real_0.mcap").stat().st_size
    by_name = {t.name: t for t in info.topics}
    # The offered QoS in the metadata agree with `ros2 topic info -v` of the same publishers.
    for topic, txt in (
        ("/cf1/pose", "cf1_pose_sensor_data.txt"),
        ("/cf1/odom", "cf1_odom_default.txt"),
        ("/quadsafe/path", "path_transient_local.txt"),
    ):
        (q,) = by_name[topic].offered_qos
        expected = qos_txt(txt)
        assert q.reliability.name.lower() == expected["reliability"]
        assert q.durability.name.lower() == expected["durability"]
        assert q.depth == expected["depth"]
    text = format_bag_info(info)
    assert "Storage id:        mcap" in text and "ROS Distro:        jazzy" in text
    assert "Messages:          402" in text and "Duration:          3.644767805s" in text
    assert "Topic: /cf1/pose | Type: geometry_msgs/msg/PoseStamped | Count: 365 | Serialization Format: cdr" in text
    assert "QoS: best_effort, volatile, keep_last(5)" in text


# ---------------------------------------------------------------------------- our writer vs Jazzy's


def test_rewriting_the_jazzy_bag_gives_the_same_metadata(tmp_path: Path) -> None:
    """Re-record the golden messages with our writer: metadata.yaml and MCAP channels match rosbag2's."""
    out = tmp_path / "copy"
    info = bag_info(GOLDEN_BAG)
    gold_times = dict(mcap_message_times(GOLDEN_BAG / "bag_real_0.mcap"))  # log_time -> publish_time
    with BagWriter(out) as bag:
        for t in info.topics:
            bag.add_topic(t.name, t.type, t.offered_qos)  # hash from our typestore
        for m in read_bag(GOLDEN_BAG, decode=False):
            bag.write(m.topic, m.timestamp, m.data, publish_time_ns=gold_times[m.timestamp])

    gold, ours = golden_meta(), our_meta(out)
    assert list(ours) == list(gold)  # same keys in rosbag2's order
    (mcap,) = out.glob("*.mcap")
    assert ours["relative_file_paths"] == [mcap.name]
    assert [f["path"] for f in ours["files"]] == [mcap.name]
    for f in gold["files"]:
        f["path"] = mcap.name
    gold["relative_file_paths"] = [mcap.name]
    assert ours == gold  # every topic's type, count, offered QoS and RIHS01 hash; times; distro; custom_data

    gold_channels, gold_schemas = mcap_channels(GOLDEN_BAG / "bag_real_0.mcap")
    our_channels, our_schemas = mcap_channels(mcap)
    assert our_channels == gold_channels  # offered_qos_profiles text and topic_type_hash, per channel
    for name, text in gold_schemas.items():
        # rosbag2 keeps the .msg comments, rosbags does not: the same definitions nonetheless.
        assert get_types_from_msg(our_schemas[name], name) == get_types_from_msg(text, name)

    assert [m.data for m in read_bag(out, decode=False)] == [m.data for m in read_bag(GOLDEN_BAG, decode=False)]
    # rosbag2 keeps the sender's time as publish_time (the latched path was sent 3.9 s before recording).
    assert sorted(mcap_message_times(mcap)) == sorted(gold_times.items())


def test_written_bag_has_jazzy_layout_for_our_own_types(tmp_path: Path) -> None:
    out = tmp_path / "status"
    name = "quadsafe_msgs/msg/TrackingStatus"
    t0 = 1_800_000_000_000_000_000
    with BagWriter(out) as bag:
        conn = bag.add_topic("/cf1/tracking_status", name, [make_qos()])
        for i in range(5):
            msg = from_dict(name, {"header": {"frame_id": "world"}, "e_p": 0.01 * i})
            bag.write(conn, t0 + i * 10_000_000, serialize(msg, name))
        assert bag.counts == {"/cf1/tracking_status": 5}
    meta = our_meta(out)
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["ros_distro"] == "jazzy"
    assert meta["custom_data"] is None and meta["compression_format"] == ""
    (topic,) = meta["topics_with_message_count"]
    gold_topic = golden_topic("/cf1/odom")  # default QoS, as offered here
    assert list(topic) == list(gold_topic) and list(topic["topic_metadata"]) == list(gold_topic["topic_metadata"])
    assert topic["topic_metadata"]["offered_qos_profiles"] == gold_topic["topic_metadata"]["offered_qos_profiles"]
    assert topic["topic_metadata"]["type_description_hash"] == type_hash(name)
    assert topic["message_count"] == 5
    assert meta["starting_time"]["nanoseconds_since_epoch"] == t0
    assert meta["duration"]["nanoseconds"] == 40_000_000
    assert [m.message.e_p for m in read_bag(out)] == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04])


def test_presets_convert_to_the_profiles_real_publishers_offer() -> None:
    for preset, topic in (
        (qos.DEFAULT, "/cf1/odom"),
        (qos.SENSOR_DATA, "/cf1/pose"),
        (qos.LATCHED, "/quadsafe/path"),
    ):
        q = make_qos(reliability=preset.reliability, durability=preset.durability, depth=preset.depth)
        (gold,) = bag_info(GOLDEN_BAG).topics[[t.name for t in bag_info(GOLDEN_BAG).topics].index(topic)].offered_qos
        assert q == gold, topic
    assert qos_summary(make_qos(deadline_ns=1_500_000_000)) == "reliable, volatile, keep_last(10), deadline 1.5s"


def test_writer_and_reader_refuse_bad_input(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b") as bag:
        with pytest.raises(QuadsafeError, match="unknown"):
            bag.add_topic("/x", "nope_msgs/msg/Nothing")
        with pytest.raises(QuadsafeError, match="absolute ROS name"):
            bag.add_topic("x", POSE)
        with pytest.raises(QuadsafeError, match="offered_qos"):
            bag.add_topic("/x", POSE, [qos.DEFAULT])  # type: ignore[list-item]
        conn = bag.add_topic("/x", POSE)
        with pytest.raises(QuadsafeError, match="already added"):
            bag.add_topic("/x", POSE)
        with pytest.raises(QuadsafeError, match="not added"):
            bag.write("/y", 1, pose_cdr(0.0))
        with pytest.raises(QuadsafeError, match="timestamp"):
            bag.write(conn, -1, pose_cdr(0.0))
        with pytest.raises(QuadsafeError, match="publish time"):
            bag.write(conn, 1, pose_cdr(0.0), publish_time_ns=0)
        with pytest.raises(QuadsafeError, match="shorter than the CDR"):
            bag.write(conn, 1, b"\x00")
        bag.write(conn, 1, pose_cdr(1.0))
    with pytest.raises(QuadsafeError, match="not open"):
        bag.write(conn, 2, pose_cdr(2.0))
    with pytest.raises(QuadsafeError, match="already exists"):
        BagWriter(tmp_path / "b")
    with pytest.raises(QuadsafeError, match="is not one of"):
        make_qos(reliability="sometimes")
    with pytest.raises(QuadsafeError, match="no such file"):
        list(read_bag(tmp_path / "missing"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(QuadsafeError, match="not a rosbag2 directory"):
        bag_info(tmp_path / "empty")
    assert [m.message.pose.position.x for m in read_bag(tmp_path / "b")] == [1.0]


def test_a_corrupt_message_is_reported_or_skipped(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b") as bag:
        conn = bag.add_topic("/x", POSE)
        bag.write(conn, 1, pose_cdr(1.0))
        bag.write(conn, 2, pose_cdr(2.0)[:20])  # truncated mid-string
        bag.write(conn, 3, pose_cdr(3.0))
    with pytest.raises(QuadsafeError, match=r"/x message at t=2 ns"):
        list(read_bag(tmp_path / "b"))
    assert [m.message.pose.position.x for m in read_bag(tmp_path / "b", skip_invalid=True)] == [1.0, 3.0]


# ---------------------------------------------------------------------------- crashes

CRASHING_WRITER = textwrap.dedent(
    """
    import os, sys, time
    from quadsafe_ros.transport.bags import BagWriter
    from quadsafe_ros.transport.messages.types import from_dict, serialize
    out, n, rate, interval = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
    bag = BagWriter(out, flush_interval=interval).open()
    conn = bag.add_topic("/crash/pose", "geometry_msgs/msg/PoseStamped")
    t0 = time.monotonic()
    for i in range(n):
        msg = from_dict("geometry_msgs/msg/PoseStamped", {"pose": {"position": {"x": float(i)}}})
        bag.write(conn, time.time_ns(), serialize(msg, "geometry_msgs/msg/PoseStamped"))
        delay = t0 + (i + 1) / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    os._exit(3)  # die without closing: no summary, no footer, no metadata.yaml
    """
)


def test_a_killed_writer_loses_at_most_one_flush_interval(tmp_path: Path) -> None:
    out = tmp_path / "crashed"
    n, rate, interval = 400, 200.0, 0.1
    proc = subprocess.run(
        [sys.executable, "-c", CRASHING_WRITER, str(out), str(n), str(rate), str(interval)],
        cwd=REPO_ROOT,
        timeout=120,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 3, proc.stderr
    assert not (out / "metadata.yaml").exists()
    with pytest.raises(QuadsafeError, match="quadsafe bag reindex"):
        list(read_bag(out))

    recovered = reindex(out)
    # Paced writes: at most rate * interval messages (plus the one that triggered nothing) since the last flush.
    assert n - (rate * interval + 1) <= recovered <= n
    xs = [m.message.pose.position.x for m in read_bag(out)]
    assert xs == [float(i) for i in range(recovered)]
    info = bag_info(out)
    assert info.message_count == recovered and info.ros_distro == "jazzy"
    assert info.topics[0].type_hash == type_hash(POSE)
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []
    assert reindex(out) == recovered  # a complete bag is left alone


def test_reindex_recovers_a_file_cut_mid_record(tmp_path: Path) -> None:
    out = tmp_path / "cut"
    with BagWriter(out, flush_interval=1e9) as bag:
        conn = bag.add_topic("/x", POSE, [make_qos(reliability="best_effort", depth=5)])
        for i in range(300):
            bag.write(conn, 1_000 + i, pose_cdr(float(i)))
            if i % 100 == 99:
                bag.flush()  # three chunks of 100 on disk
    (mcap,) = out.glob("*.mcap")
    data = mcap.read_bytes()
    chunks = [(a, b) for op, a, b in mcap_records(data) if op == 0x06]
    assert len(chunks) == 3
    for cut, expected in (
        (len(data) - 200, 300),  # inside the summary: every message survives
        ((chunks[2][0] + chunks[2][1]) // 2, 200),  # inside the third chunk: the first two survive
        (chunks[1][1] + 3, 200),  # inside the second chunk's message index
    ):
        (out / "metadata.yaml").unlink(missing_ok=True)
        for f in out.glob("*.mcap"):
            f.unlink()
        mcap.write_bytes(data[:cut])
        assert reindex(out) == expected, cut
        assert [m.message.pose.position.x for m in read_bag(out)] == [float(i) for i in range(expected)]
        (q,) = bag_info(out).topics[0].offered_qos
        assert (q.reliability.name, q.depth) == ("BEST_EFFORT", 5)


# ---------------------------------------------------------------------------- recording over DDS


class Recorder:
    """``quadsafe bag record`` as a child process; stderr goes to a file for diagnostics."""

    def __init__(self, env: dict[str, str], out: Path, *args: str) -> None:
        self.log_path = out.parent / f"{out.name}.log"
        self.log = self.log_path.open("w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "quadsafe_ros", "bag", "record", "-o", str(out), *args],
            env=env,
            cwd=REPO_ROOT,
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )

    def stop(self, sig: int, timeout: float = 60.0) -> int:
        self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout=timeout)
        finally:
            self.kill()
        return code

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=30)
        self.log.close()

    def output(self) -> str:
        return self.log_path.read_text()


@pytest.fixture
def dds_env() -> Iterator[dict[str, str]]:
    with dds_domain() as env:
        yield env


@pytest.mark.dds
@pytest.mark.timeout(300)
def test_record_500hz_reliable_topic_loses_nothing(dds_env: dict[str, str], tmp_path: Path) -> None:
    n = 1500  # 3 s at 500 Hz
    out = tmp_path / "rec500"
    rec = Recorder(dds_env, out, "/bench/pose")
    try:
        with peers() as running:
            pub = Peer(
                dds_env,
                "pub",
                "--topic",
                "/bench/pose",
                "--qos",
                "default",
                "--count",
                str(n),
                "--rate",
                "500",
                "--wait-match",
                "1",
                "--until-unmatched",
                "--timeout",
                "240",
                name="pub",
            )
            running.append(pub)
            pub.wait_event("matched", timeout=120)  # the recorder discovered it and subscribed
            t_first = time.time_ns()
            done = pub.wait_event("done", timeout=180)
            assert done["acked"], "the recorder did not acknowledge every sample"
            t_last = time.time_ns()
            assert rec.stop(signal.SIGINT) == 0, rec.output()
    finally:
        rec.kill()
    msgs = list(read_bag(out))
    assert len(msgs) == n, rec.output()
    assert [m.message.header.stamp.sec for m in msgs] == list(range(n))  # all of them, in order
    assert [m.message.pose.position.x for m in msgs] == [i / 2 for i in range(n)]
    stamps = [m.timestamp for m in msgs]
    assert stamps == sorted(stamps) and t_first - 10**9 < stamps[0] and stamps[-1] < t_last + 10**9
    # publish_time is the writer's source timestamp: increasing, and before the receive time (one clock).
    (mcap,) = out.glob("*.mcap")
    times = sorted(mcap_message_times(mcap))
    sent = [p for _, p in times]
    assert sent == sorted(sent) and len(set(sent)) == n
    assert all(-(10**7) < log - pub < 30 * 10**9 for log, pub in times)
    meta = our_meta(out)
    (topic,) = meta["topics_with_message_count"]
    assert (
        topic["topic_metadata"]["offered_qos_profiles"]
        == golden_topic("/cf1/odom")["topic_metadata"]["offered_qos_profiles"]
    )  # the publisher's default profile, as real rclpy offers it
    assert topic["topic_metadata"]["type_description_hash"] == type_hash(POSE)
    assert f"{n} messages" in rec.output()


FOREIGN_PUBLISHER = textwrap.dedent(
    """
    # A publisher of a type our typestore does not know: `-a` must leave it out.
    import time
    from dataclasses import dataclass
    import cyclonedds.idl.annotations as annotate
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.types import int32
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic
    from quadsafe_ros.transport.domain import domain_id_from_env

    @dataclass
    @annotate.final
    class Bar(IdlStruct, typename="foo_msgs::msg::dds_::Bar_"):
        value: int32 = 0

    dp = DomainParticipant(domain_id_from_env())
    writer = DataWriter(dp, Topic(dp, "rt/foreign/bar", Bar))
    print("ready", flush=True)
    for i in range(100000):
        writer.write(Bar(i))
        time.sleep(0.05)
    """
)


@pytest.mark.dds
@pytest.mark.timeout(300)
def test_record_all_follows_publishers_qos_and_late_topics(dds_env: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "all"
    foreign = subprocess.Popen(
        [sys.executable, "-c", FOREIGN_PUBLISHER], env=dds_env, cwd=REPO_ROOT, stdout=subprocess.PIPE, text=True
    )
    rec: Recorder | None = None
    try:
        with peers() as running:
            # Latched before the recorder exists: it must still get the sample (transient local).
            latched = Peer(
                dds_env,
                "pub",
                "--topic",
                "/quadsafe/latched",
                "--qos",
                "latched",
                "--count",
                "1",
                "--until-unmatched",
                "--timeout",
                "240",
                name="latched",
            )
            running.append(latched)
            latched.wait_event("done", timeout=120)
            assert foreign.stdout is not None and foreign.stdout.readline().strip() == "ready"
            rec = Recorder(dds_env, out, "-a")
            # Topics that appear while recording; each waits until the recorder subscribed.
            reliable = Peer(
                dds_env,
                "pub",
                "--topic",
                "/late/pose",
                "--qos",
                "default",
                "--count",
                "200",
                "--rate",
                "200",
                "--wait-match",
                "1",
                "--until-unmatched",
                "--timeout",
                "240",
                name="reliable",
            )
            sensor = Peer(
                dds_env,
                "pub",
                "--topic",
                "/late/sensor",
                "--qos",
                "sensor",
                "--count",
                "200",
                "--rate",
                "200",
                "--wait-match",
                "1",
                "--until-unmatched",
                "--timeout",
                "240",
                name="sensor",
            )
            running += [reliable, sensor]
            assert reliable.wait_event("done", timeout=180)["acked"]
            sensor.wait_event("done", timeout=180)
            assert rec.stop(signal.SIGTERM) == 0, rec.output()
    finally:
        foreign.kill()
        foreign.wait(timeout=30)
        if rec is not None:
            rec.kill()

    counts: dict[str, list[Any]] = {}
    for m in read_bag(out):
        counts.setdefault(m.topic, []).append(m.message)
    # Other topics our backend may announce (e.g. /rosout) are fine; the foreign type is not.
    assert {"/quadsafe/latched", "/late/pose", "/late/sensor"} <= set(counts), rec.output()
    assert "/foreign/bar" not in counts
    assert [m.header.stamp.sec for m in counts["/quadsafe/latched"]] == [0]
    assert [m.header.stamp.sec for m in counts["/late/pose"]] == list(range(200))
    sensor_seqs = [m.header.stamp.sec for m in counts["/late/sensor"]]
    # Best effort may drop on a loaded machine, but never reorders or invents.
    assert sensor_seqs and sensor_seqs == sorted(set(sensor_seqs)) and set(sensor_seqs) <= set(range(200))

    # The offered QoS learned from DCPSPublication are what real rclpy publishers offer.
    offered = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in our_meta(out)["topics_with_message_count"]
    }
    for ours, real in (
        ("/quadsafe/latched", "/quadsafe/path"),
        ("/late/pose", "/cf1/odom"),
        ("/late/sensor", "/cf1/pose"),
    ):
        assert offered[ours] == golden_topic(real)["topic_metadata"]["offered_qos_profiles"], ours
    assert "foo_msgs/msg/Bar is unknown" in rec.output()


def test_record_cli_rejects_bad_arguments(tmp_path: Path) -> None:
    from quadsafe_ros.cli import main

    assert main(["bag", "record", "-o", str(tmp_path / "x")]) == 2  # nothing to record
    assert main(["bag", "record", "-o", str(tmp_path / "x"), "-a", "/cf1/pose"]) == 2
    assert main(["bag", "record", "-o", str(tmp_path / "x"), "bad topic"]) == 2
    assert main(["bag", "record", "-o", str(tmp_path / "x"), "--domain", "999", "/a"]) == 2
    assert not (tmp_path / "x").exists()
    assert main(["bag", "info", str(tmp_path)]) == 2


def test_info_cli_prints_like_ros2_bag_info(capsys: pytest.CaptureFixture[str]) -> None:
    from quadsafe_ros.cli import main

    assert main(["bag", "info", str(GOLDEN_BAG)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == "Files:             bag_real_0.mcap"
    assert "Bag size:          94.1 KiB" in out
    assert "Topic information: Topic: /cf1/odom | Type: nav_msgs/msg/Odometry | Count: 36" in out
    assert "QoS: reliable, transient_local, keep_last(1)" in out


def test_env_domain_is_validated(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from quadsafe_ros.transport.bags.recorder import BagRecorder

    monkeypatch.setitem(os.environ, "ROS_DOMAIN_ID", "abc")
    with pytest.raises(QuadsafeError, match="ROS_DOMAIN_ID"):
        BagRecorder(tmp_path / "x", ["/a"])
