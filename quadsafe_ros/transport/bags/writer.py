"""Writing rosbag2 bags (MCAP storage, metadata version 9) with ``rosbags``, as Jazzy's rosbag2 does.

``rosbags.rosbag2.Writer`` writes almost exactly what ``ros2 bag record -s mcap`` does;
:class:`BagWriter` adds what it leaves out (see the package docstring): ``ros_distro:
jazzy`` in metadata.yaml and in the MCAP file, keys in rosbag2's order, each channel's
``topic_type_hash``, each message's ``publish_time``, and periodic flushing.
"""

from __future__ import annotations

import os
import struct
import threading
import time
from collections.abc import Mapping, Sequence
from io import BytesIO
from pathlib import Path
from typing import Any, Literal

from rosbags.interfaces import Connection, ConnectionExtRosbag2, Qos
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.errors import WriterError
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_record, write_string

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.bags._common import store_from_msgdef, yaml_dump, yaml_load
from quadsafe_ros.transport.bags.qos import offered_qos_yaml
from quadsafe_ros.transport.messages.types import normalize_type_name, typestore

__all__ = ["BAG_VERSION", "ROS_DISTRO", "BagWriter"]

ROS_DISTRO = "jazzy"
BAG_VERSION: Literal[9] = 9


def _rosbag2_layout(meta: Mapping[str, Any]) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` with its keys in the order rosbag2 (Jazzy) writes them."""

    def times(d: Mapping[str, Any]) -> dict[str, Any]:
        return {"sec": d["sec"], "nsec": d["nsec"]}

    def qos(q: Mapping[str, Any]) -> dict[str, Any]:
        return {
            "history": q["history"],
            "depth": q["depth"],
            "reliability": q["reliability"],
            "durability": q["durability"],
            "deadline": times(q["deadline"]),
            "lifespan": times(q["lifespan"]),
            "liveliness": q["liveliness"],
            "liveliness_lease_duration": times(q["liveliness_lease_duration"]),
            "avoid_ros_namespace_conventions": q["avoid_ros_namespace_conventions"],
        }

    topics = []
    for t in meta["topics_with_message_count"]:
        tm = t["topic_metadata"]
        profiles = tm["offered_qos_profiles"]
        topics.append(
            {
                "topic_metadata": {
                    "name": tm["name"],
                    "type": tm["type"],
                    "serialization_format": tm["serialization_format"],
                    "offered_qos_profiles": [qos(q) for q in profiles] if isinstance(profiles, list) else profiles,
                    "type_description_hash": tm["type_description_hash"],
                },
                "message_count": t["message_count"],
            }
        )
    return {
        "version": meta["version"],
        "storage_identifier": meta["storage_identifier"],
        "duration": {"nanoseconds": meta["duration"]["nanoseconds"]},
        "starting_time": {"nanoseconds_since_epoch": meta["starting_time"]["nanoseconds_since_epoch"]},
        "message_count": meta["message_count"],
        "topics_with_message_count": topics,
        "compression_format": meta["compression_format"],
        "compression_mode": meta["compression_mode"],
        "relative_file_paths": list(meta["relative_file_paths"]),
        "files": [
            {
                "path": f["path"],
                "starting_time": {"nanoseconds_since_epoch": f["starting_time"]["nanoseconds_since_epoch"]},
                "duration": {"nanoseconds": f["duration"]["nanoseconds"]},
                "message_count": f["message_count"],
            }
            for f in meta["files"]
        ],
        "custom_data": meta.get("custom_data"),
        "ros_distro": meta["ros_distro"],
    }


class _McapStorage(McapWriter):
    """rosbags' MCAP storage plus what rosbag2's MCAP plugin also writes, and flushing."""

    ros_distro: str = ROS_DISTRO

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        # rosbag2 (Jazzy) stores both keys in the channel's metadata map; rosbags writes only the first.
        ext = connection.ext
        assert isinstance(ext, ConnectionExtRosbag2)
        # Re-emitted (rosbags sorts the keys) so the channel's YAML reads like rosbag2's.
        profiles = offered_qos_yaml(ext.offered_qos_profiles)
        metadata = BytesIO()
        write_string(metadata, "offered_qos_profiles")
        write_string(metadata, yaml_dump(profiles).strip() if profiles else offered_qos_profiles)
        write_string(metadata, "topic_type_hash")
        write_string(metadata, connection.digest)
        self.channels.append(
            Channel(connection.id, connection.msgtype, connection.topic, ext.serialization_format, metadata.getvalue())
        )
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    # rosbag2 (Jazzy) puts the publisher's send time in each MCAP message's publish_time and
    # the receive time in log_time; rosbags writes the receive time twice. BagWriter sets this
    # (under its lock) for the one write it is about to make.
    publish_time: int | None = None

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        chunk = self.chunk
        self.message_start_time = min(timestamp, self.message_start_time)
        self.message_end_time = max(timestamp, self.message_end_time)
        self.channel_stats[connection.id] += 1
        chunk.message_start_time = min(timestamp, chunk.message_start_time)
        chunk.message_end_time = max(timestamp, chunk.message_end_time)
        chunk.msgs[connection.id].append((timestamp, chunk.bio.tell()))
        rec = BytesIO()
        rec.write(struct.pack("<HIQQ", connection.id, 0, timestamp, self.publish_time or timestamp))
        rec.write(data)
        write_record(chunk.bio, 0x05, rec)
        if chunk.bio.tell() > 2**20:
            self.close_chunk()

    def flush(self) -> None:
        """Write the pending chunk (if it holds messages) and push the file to the OS."""
        # A chunk with only schema/channel records would carry an empty time range; keep those
        # pending until the first message so every chunk on disk is a well-formed one.
        if self.chunk.msgs:
            self.close_chunk()
        self.bio.flush()

    def close(self, version: int, metadata: str) -> None:
        info = yaml_load(metadata)
        info["ros_distro"] = self.ros_distro
        super().close(version, yaml_dump(_rosbag2_layout(info)).strip())


class _Rosbag2Writer(Writer):
    STORAGE_PLUGINS = {StoragePlugin.MCAP: _McapStorage}  # noqa: RUF012 (class-level table, as in rosbags)

    def __init__(self, path: Path, ros_distro: str) -> None:
        super().__init__(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self.ros_distro = ros_distro

    def open(self) -> None:
        super().open()
        assert isinstance(self.storage, _McapStorage)
        self.storage.ros_distro = self.ros_distro

    def close(self) -> None:
        super().close()
        # rosbags writes ``ros_distro: rosbags`` into metadata.yaml: set ours, atomically as it does.
        info = yaml_load(self.metapath.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        info["ros_distro"] = self.ros_distro
        tmp = self.metapath.with_suffix(".yaml.tmp")
        tmp.write_text(yaml_dump({"rosbag2_bagfile_information": _rosbag2_layout(info)}), encoding="utf-8")
        tmp.replace(self.metapath)

    def flush(self) -> None:
        assert isinstance(self.storage, _McapStorage)
        self.storage.flush()


class BagWriter:
    """A rosbag2 directory (MCAP, version 9) being written: topics, CDR messages, receive times.

    Usage::

        with BagWriter("flight1") as bag:
            pose = bag.add_topic("/cf1/pose", "geometry_msgs/msg/PoseStamped", [make_qos(...)])
            bag.write(pose, time.time_ns(), cdr_bytes)

    ``write`` takes the serialised CDR message exactly as it came off the wire (4-byte
    encapsulation header + XCDR1): a recorder never re-encodes. Messages are flushed to
    the file every ``flush_interval`` seconds (on ``write`` and on :meth:`flush_if_due`),
    and :meth:`close` writes the MCAP summary and ``metadata.yaml``. The writer is
    thread-safe, and leaving the ``with`` block through an exception still closes the
    bag, so what was recorded stays readable.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        flush_interval: float = 0.2,
        ros_distro: str = ROS_DISTRO,
    ) -> None:
        if not (flush_interval > 0):
            raise QuadsafeError(f"flush_interval: expected a positive number of seconds, got {flush_interval!r}")
        self.path = Path(path)
        if self.path.exists():
            raise QuadsafeError(f"bag {self.path}: already exists, not overwriting (choose another -o)")
        self.flush_interval = float(flush_interval)
        self._writer = _Rosbag2Writer(self.path, ros_distro)
        self._lock = threading.RLock()
        self._topics: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}
        self._open = False
        self._closed = False
        self._last_flush = time.monotonic()

    # -- lifecycle

    def open(self) -> BagWriter:
        with self._lock:
            if self._open or self._closed:
                raise QuadsafeError(f"bag {self.path}: already opened")
            try:
                self._writer.open()
            except WriterError as exc:
                raise QuadsafeError(f"bag {self.path}: {exc}") from exc
            self._open = True
            self._last_flush = time.monotonic()
            return self

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._open

    def close(self) -> None:
        """Write the last chunk, the MCAP summary and ``metadata.yaml``; idempotent."""
        with self._lock:
            if not self._open:
                return
            self._open = False
            self._closed = True
            self._writer.close()

    # -- topics and messages

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        offered_qos: Sequence[Qos] = (),
        *,
        type_hash: str | None = None,
        msgdef: str | None = None,
        serialization_format: str = "cdr",
    ) -> Connection:
        """Declare a topic; returns the handle for :meth:`write`.

        ``msgtype`` is ``pkg/msg/Name``. Its message definition and RIHS01 hash come from
        our typestore (Jazzy's standard types and quadsafe_msgs); for a type it does not
        know, pass ``msgdef`` (rosbag2's concatenated .msg text) and ``type_hash``.
        ``offered_qos`` lists the publishers' offered profiles, as rosbag2 records them.
        """
        if not isinstance(topic, str) or not topic.startswith("/") or topic.endswith("/") or " " in topic:
            raise QuadsafeError(f"topic {topic!r}: expected an absolute ROS name like '/cf1/pose'")
        msgtype = normalize_type_name(msgtype)
        for i, q in enumerate(offered_qos):
            if not isinstance(q, Qos):
                raise QuadsafeError(f"{topic}: offered_qos[{i}] is {type(q).__name__}, expected rosbags Qos (make_qos)")
        store = typestore()
        if msgdef is None:
            if msgtype not in store.fielddefs:
                raise QuadsafeError(f"{topic}: message type {msgtype!r} unknown; pass its msgdef and type_hash")
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
        if type_hash is None:
            type_hash = _hash_for(msgtype, msgdef)
        if not type_hash.startswith("RIHS01_"):
            raise QuadsafeError(f"{topic}: type_hash {type_hash!r} is not an RIHS01 hash")
        with self._lock:
            self._require_open()
            if topic in self._topics:
                raise QuadsafeError(f"{topic}: topic already added to bag {self.path}")
            conn = self._writer.add_connection(
                topic,
                msgtype,
                msgdef=msgdef,
                rihs01=type_hash,
                serialization_format=serialization_format,
                offered_qos_profiles=list(offered_qos),
            )
            self._topics[topic] = conn
            self._counts[topic] = 0
            return conn

    def topic(self, name: str) -> Connection | None:
        """The handle of an added topic, or None."""
        return self._topics.get(name)

    def write(
        self,
        connection: Connection | str,
        timestamp_ns: int,
        data: bytes | bytearray | memoryview,
        *,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialised message with its receive time (ns since the epoch).

        ``publish_time_ns`` is the sender's timestamp (DDS source timestamp), stored as the
        MCAP message's publish_time as rosbag2 does; it defaults to the receive time.
        """
        conn = self._topics.get(connection) if isinstance(connection, str) else connection
        if conn is None:
            raise QuadsafeError(f"topic {connection!r}: not added to bag {self.path}")
        if isinstance(timestamp_ns, bool) or not isinstance(timestamp_ns, int) or not 0 <= timestamp_ns < 2**63:
            raise QuadsafeError(f"{conn.topic}: timestamp {timestamp_ns!r} is not int nanoseconds in [0, 2^63)")
        if len(data) < 4:
            raise QuadsafeError(f"{conn.topic}: {len(data)} bytes is shorter than the CDR encapsulation header")
        if publish_time_ns is not None and (
            isinstance(publish_time_ns, bool) or not isinstance(publish_time_ns, int) or not 0 < publish_time_ns < 2**63
        ):
            raise QuadsafeError(f"{conn.topic}: publish time {publish_time_ns!r} is not int nanoseconds in (0, 2^63)")
        with self._lock:
            self._require_open()
            storage = self._writer.storage
            assert isinstance(storage, _McapStorage)
            storage.publish_time = publish_time_ns
            try:
                self._writer.write(conn, timestamp_ns, bytes(data) if isinstance(data, bytearray) else data)
            finally:
                storage.publish_time = None
            self._counts[conn.topic] += 1
            self._flush_if_due_locked()

    def flush(self) -> None:
        """Put everything written so far into the file (survives a crash of this process)."""
        with self._lock:
            if self._open:
                self._writer.flush()
                self._last_flush = time.monotonic()

    def flush_if_due(self) -> None:
        """Flush if ``flush_interval`` has passed since the last flush (call it when idle)."""
        with self._lock:
            if self._open:
                self._flush_if_due_locked()

    def _flush_if_due_locked(self) -> None:
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self._writer.flush()
            self._last_flush = time.monotonic()

    def _require_open(self) -> None:
        if not self._open:
            raise QuadsafeError(f"bag {self.path}: not open")

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        with self._lock:
            return dict(self._counts)

    @property
    def message_count(self) -> int:
        with self._lock:
            return sum(self._counts.values())


def _hash_for(msgtype: str, msgdef: str) -> str:
    store = typestore()
    if msgtype in store.fielddefs:
        return str(store.hash_rihs01(msgtype))
    return str(store_from_msgdef(msgtype, msgdef).hash_rihs01(msgtype))
