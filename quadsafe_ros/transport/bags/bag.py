"""rosbag2 bags (MCAP storage, metadata version 9) written and read with ``rosbags``.

What a real Jazzy ``ros2 bag record -s mcap`` produces is our reference
(``tests/data/ros2_golden/bag_real_jazzy``): a directory with one ``.mcap`` file
and a ``metadata.yaml`` whose topics carry the publishers' offered QoS profiles and
the RIHS01 ``type_description_hash``, ``ros_distro: jazzy``. ``rosbags.rosbag2.Writer``
writes almost exactly that; this module adds what it leaves out:

- ``ros_distro`` is ours to choose (``jazzy``) instead of ``rosbags``, in
  ``metadata.yaml`` and in the copy rosbag2 keeps inside the MCAP file, and both
  list their keys in rosbag2's order;
- each MCAP channel carries ``topic_type_hash`` next to ``offered_qos_profiles``,
  and each message the sender's time as ``publish_time`` (the receive time is the
  ``log_time``), as rosbag2's MCAP plugin writes them;
- periodic flushing: rosbags keeps messages in a 1 MiB in-memory chunk, which at
  500 Hz of PoseStamped is ~20 s of data. :meth:`BagWriter.flush` closes the
  chunk and hands it to the OS every ``flush_interval`` seconds, so a process that
  dies mid-record loses at most that fraction of a second, and
  :func:`reindex` turns what it left behind into a complete bag again (the
  analogue of ``ros2 bag reindex``).

Nothing here talks DDS: the recorder lives in ``bag_recorder.py``.
"""

from __future__ import annotations

import logging
import os
import shutil
import struct
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, Literal, NamedTuple

import yaml
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinitionFormat,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.errors import ReaderError, WriterError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.rosbag2.storage_mcap import (
    Channel,
    McapReader,
    McapWriter,
    write_channel,
    write_record,
    write_string,
)

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.messages.types import normalize_type_name, typestore

__all__ = [
    "BagInfo",
    "BagMessage",
    "BagWriter",
    "TopicInfo",
    "bag_info",
    "format_bag_info",
    "make_qos",
    "qos_summary",
    "read_bag",
    "reindex",
]

_log = logging.getLogger(__name__)

ROS_DISTRO = "jazzy"
BAG_VERSION: Literal[9] = 9
# rmw's "infinite" duration as rosbag2 writes it (RMW_DURATION_INFINITE = {INT64_MAX / 1e9 s, rest ns}).
INFINITE = QosTime(9223372036, 854775807)
_DDS_INFINITY_NS = 2**63 - 1
_MCAP_MAGIC = b"\x89MCAP0\r\n"


# ---------------------------------------------------------------------------- QoS in bag form


def make_qos(
    *,
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "keep_last",
    depth: int = 10,
    deadline_ns: int | None = None,
    lifespan_ns: int | None = None,
    liveliness: str = "automatic",
    liveliness_lease_ns: int | None = None,
) -> Qos:
    """A QoS profile in the form rosbag2 stores it (``offered_qos_profiles`` entries).

    The defaults are ROS's default profile (reliable, volatile, keep-last 10, everything
    else infinite/automatic), which is what ``bag_real_jazzy``'s ``/cf1/odom`` shows.
    Durations are nanoseconds; ``None`` (or DDS infinity, 2**63-1) is rmw's infinite.
    """
    enums: dict[str, Any] = {
        "reliability": QosReliability,
        "durability": QosDurability,
        "history": QosHistory,
        "liveliness": QosLiveliness,
    }
    values = {"reliability": reliability, "durability": durability, "history": history, "liveliness": liveliness}
    parsed: dict[str, Any] = {}
    for key, value in values.items():
        try:
            parsed[key] = enums[key][str(value).upper()]
        except KeyError:
            names = ", ".join(m.name.lower() for m in enums[key])
            raise QuadsafeError(f"qos.{key}: {value!r} is not one of {names}") from None
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise QuadsafeError(f"qos.depth: expected an integer >= 0, got {depth!r}")
    return Qos(
        parsed["history"],
        depth,
        parsed["reliability"],
        parsed["durability"],
        _qos_time(deadline_ns, "qos.deadline"),
        _qos_time(lifespan_ns, "qos.lifespan"),
        parsed["liveliness"],
        _qos_time(liveliness_lease_ns, "qos.liveliness_lease_duration"),
        False,
    )


def _qos_time(ns: int | None, where: str) -> QosTime:
    if ns is None or ns >= _DDS_INFINITY_NS:
        return INFINITE
    if isinstance(ns, bool) or not isinstance(ns, int) or ns < 0:
        raise QuadsafeError(f"{where}: expected nanoseconds >= 0 or None (infinite), got {ns!r}")
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def qos_summary(qos: Qos) -> str:
    """One-line description, e.g. ``reliable, volatile, keep_last(10)``."""
    hist = qos.history.name.lower()
    if qos.history == QosHistory.KEEP_LAST:
        hist += f"({qos.depth})"
    parts = [qos.reliability.name.lower(), qos.durability.name.lower(), hist]
    if qos.deadline != INFINITE:
        parts.append(f"deadline {qos.deadline.sec + qos.deadline.nsec * 1e-9:g}s")
    if qos.lifespan != INFINITE:
        parts.append(f"lifespan {qos.lifespan.sec + qos.lifespan.nsec * 1e-9:g}s")
    if qos.liveliness != QosLiveliness.AUTOMATIC or qos.liveliness_lease_duration != INFINITE:
        lease = qos.liveliness_lease_duration
        parts.append(f"liveliness {qos.liveliness.name.lower()} {lease.sec + lease.nsec * 1e-9:g}s")
    return ", ".join(parts)


def _yaml_dump(data: Any) -> str:
    # Keys stay in insertion order (rosbag2's order, see _rosbag2_layout) and long values
    # such as the RIHS01 hash stay on one line, as in the metadata.yaml rosbag2 writes.
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=2**16)


def _yaml_load(text: str) -> Any:
    return yaml.safe_load(text)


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


# ---------------------------------------------------------------------------- writing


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
        write_string(metadata, _yaml_dump(profiles).strip() if profiles else offered_qos_profiles)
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
        info = _yaml_load(metadata)
        info["ros_distro"] = self.ros_distro
        super().close(version, _yaml_dump(_rosbag2_layout(info)).strip())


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
        info = _yaml_load(self.metapath.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        info["ros_distro"] = self.ros_distro
        tmp = self.metapath.with_suffix(".yaml.tmp")
        tmp.write_text(_yaml_dump({"rosbag2_bagfile_information": _rosbag2_layout(info)}), encoding="utf-8")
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
    return str(_store_from_msgdef(msgtype, msgdef).hash_rihs01(msgtype))


def _store_from_msgdef(msgtype: str, msgdef: str) -> Any:
    """A typestore holding ``msgtype`` as the bag defines it (for types we do not ship)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        store.register(get_types_from_msg(msgdef, msgtype))
    except Exception as exc:  # rosbags raises its own parse errors
        raise QuadsafeError(f"message type {msgtype!r}: cannot parse its definition in the bag: {exc}") from exc
    return store


# ---------------------------------------------------------------------------- reading


class BagMessage(NamedTuple):
    """One message of a bag: ``timestamp`` is the recorder's receive time (ns since the epoch)."""

    topic: str
    msgtype: str
    timestamp: int
    data: bytes
    message: Any  # the decoded rosbags message, or None when read with decode=False


def _open_reader(path: Path) -> Reader:
    if not path.exists():
        raise QuadsafeError(f"bag {path}: no such file or directory")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        if any(path.glob("*.mcap")):
            raise QuadsafeError(
                f"bag {path}: no metadata.yaml, the recorder did not close it (killed?); "
                f"run `quadsafe bag reindex {path}` to recover what it flushed"
            )
        raise QuadsafeError(f"bag {path}: not a rosbag2 directory (no metadata.yaml)")
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, FileNotFoundError) as exc:
        raise QuadsafeError(f"bag {path}: {exc}") from exc
    return reader


def read_bag(
    path: str | os.PathLike[str],
    topics: Iterable[str] | None = None,
    *,
    decode: bool = True,
    skip_invalid: bool = False,
) -> Iterator[BagMessage]:
    """Iterate over a rosbag2 bag's messages in timestamp order (ours or one from ``ros2 bag record``).

    ``topics`` filters by name. With ``decode`` each message is deserialised with our
    typestore (Jazzy standard types and quadsafe_msgs), or for a type we do not ship,
    with the definition stored in the bag. A message that fails to deserialise raises
    QuadsafeError naming topic and time, or with ``skip_invalid`` is logged and skipped.
    """
    path = Path(path)
    wanted = None if topics is None else set(topics)
    reader = _open_reader(path)
    try:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if wanted is not None and (missing := wanted - {c.topic for c in reader.connections}):
            raise QuadsafeError(f"bag {path}: no topic {sorted(missing)} (it has {sorted(reader.topics)})")
        stores: dict[str, Any] = {}
        if decode:
            ours = typestore()
            for c in conns:
                if c.msgtype in ours.fielddefs:
                    stores[c.msgtype] = ours
                elif c.msgdef.format == MessageDefinitionFormat.MSG and c.msgdef.data:
                    stores[c.msgtype] = _store_from_msgdef(c.msgtype, c.msgdef.data)
                else:
                    raise QuadsafeError(f"bag {path}: {c.topic} has type {c.msgtype!r} we cannot decode")
        if not conns:
            return
        for conn, timestamp, raw in reader.messages(connections=conns):
            message = None
            if decode:
                try:
                    message = stores[conn.msgtype].deserialize_cdr(raw, conn.msgtype)
                except Exception as exc:  # rosbags raises SerdeError, struct.error, IndexError...
                    where = f"bag {path}: {conn.topic} message at t={timestamp} ns ({len(raw)} bytes)"
                    if not skip_invalid:
                        raise QuadsafeError(f"{where}: cannot deserialise as {conn.msgtype}: {exc}") from exc
                    _log.warning("%s: skipped, cannot deserialise as %s: %s", where, conn.msgtype, exc)
                    continue
            yield BagMessage(conn.topic, conn.msgtype, timestamp, bytes(raw), message)
    finally:
        reader.close()


# ---------------------------------------------------------------------------- info


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    message_count: int
    serialization_format: str
    offered_qos: tuple[Qos, ...]
    type_hash: str


@dataclass(frozen=True)
class BagInfo:
    """What ``ros2 bag info`` shows, read from ``metadata.yaml`` as it does."""

    path: Path
    version: int
    storage_identifier: str
    ros_distro: str
    files: tuple[str, ...]
    bag_size: int
    start_ns: int
    duration_ns: int
    message_count: int
    compression: str
    topics: tuple[TopicInfo, ...] = field(default_factory=tuple)
    custom_data: Mapping[str, str] | None = None

    @property
    def end_ns(self) -> int:
        return self.start_ns + self.duration_ns


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Parse a bag's ``metadata.yaml`` (errors name the missing or malformed key)."""
    path = Path(path)
    if path.is_dir() and not (path / "metadata.yaml").exists():
        _open_reader(path)  # raises the right message (crashed recording or not a bag)
    meta_path = path / "metadata.yaml"
    try:
        doc = _yaml_load(meta_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise QuadsafeError(f"bag {path}: cannot read metadata.yaml: {exc}") from exc
    except Exception as exc:
        raise QuadsafeError(f"{meta_path}: not valid YAML: {exc}") from exc
    where = f"{meta_path}: rosbag2_bagfile_information"
    try:
        meta = doc["rosbag2_bagfile_information"]
        topics = tuple(
            TopicInfo(
                name=str(t["topic_metadata"]["name"]),
                type=str(t["topic_metadata"]["type"]),
                message_count=int(t["message_count"]),
                serialization_format=str(t["topic_metadata"]["serialization_format"]),
                offered_qos=tuple(parse_qos(t["topic_metadata"].get("offered_qos_profiles") or [])),
                type_hash=str(t["topic_metadata"].get("type_description_hash", "")),
            )
            for t in meta["topics_with_message_count"] or []
        )
        files = tuple(str(f) for f in meta["relative_file_paths"])
        fmt, mode = meta.get("compression_format") or "", meta.get("compression_mode") or ""
        return BagInfo(
            path=path,
            version=int(meta["version"]),
            storage_identifier=str(meta["storage_identifier"]),
            ros_distro=str(meta.get("ros_distro") or "unknown"),
            files=files,
            bag_size=sum((path / Path(f).name).stat().st_size for f in files if (path / Path(f).name).exists()),
            start_ns=int(meta["starting_time"]["nanoseconds_since_epoch"]),
            duration_ns=int(meta["duration"]["nanoseconds"]),
            message_count=int(meta["message_count"]),
            compression=f"{fmt} ({mode})" if fmt else "none",
            topics=topics,
            custom_data=meta.get("custom_data"),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise QuadsafeError(f"{where}: missing or malformed entry {exc}") from exc


def _format_size(size: int) -> str:
    value = float(size)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024:
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} TiB"


def _format_time(ns: int) -> str:
    sec, frac = divmod(ns, 1_000_000_000)
    return f"{time.strftime('%b %e %Y %H:%M:%S', time.localtime(sec))}.{frac:09d} ({sec}.{frac:09d})"


def format_bag_info(info: BagInfo, *, qos: bool = True) -> str:
    """The report of ``ros2 bag info`` (same fields and layout), plus each topic's offered QoS."""
    pad = " " * 19
    lines = [f"Files:             {info.files[0] if info.files else ''}"]
    lines += [pad + f for f in info.files[1:]]
    empty = info.message_count == 0
    lines += [
        f"Bag size:          {_format_size(info.bag_size)}",
        f"Storage id:        {info.storage_identifier}",
        f"ROS Distro:        {info.ros_distro}",
        f"Duration:          {info.duration_ns / 1e9:.9f}s",
        f"Start:             {'-' if empty else _format_time(info.start_ns)}",
        f"End:               {'-' if empty else _format_time(info.end_ns)}",
        f"Messages:          {info.message_count}",
    ]
    if info.compression != "none":
        lines.append(f"Compression:       {info.compression}")
    first = True
    for t in info.topics:
        head = "Topic information: " if first else pad
        first = False
        lines.append(
            f"{head}Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | "
            f"Serialization Format: {t.serialization_format}"
        )
        if qos:
            for q in t.offered_qos:
                lines.append(f"{pad}  QoS: {qos_summary(q)}")
    if first:
        lines.append("Topic information: ")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- recovery


def _complete_prefix(data: bytes) -> tuple[int, bool]:
    """End offset of the last complete MCAP record before any data-end/footer, and whether a footer exists."""
    n = len(data)
    if n < 8 or data[:8] != _MCAP_MAGIC:
        raise QuadsafeError("not an MCAP file (bad magic)")
    off = end = 8
    while off + 9 <= n:
        op = data[off]
        (length,) = struct.unpack_from("<Q", data, off + 1)
        rec_end = off + 9 + length
        if op == 0x0F or op == 0x02 or not 0x01 <= op <= 0x0F or rec_end > n:
            return end, op == 0x02 and data[-8:] == _MCAP_MAGIC
        off = end = rec_end
    return end, False


def _channel_metadata(raw: bytes) -> dict[str, str]:
    out: dict[str, str] = {}
    off = 0
    while off + 4 <= len(raw):
        (klen,) = struct.unpack_from("<I", raw, off)
        key = raw[off + 4 : off + 4 + klen].decode()
        off += 4 + klen
        (vlen,) = struct.unpack_from("<I", raw, off)
        out[key] = raw[off + 4 : off + 4 + vlen].decode()
        off += 4 + vlen
    return out


def reindex(path: str | os.PathLike[str]) -> int:
    """Make an unclosed bag (recorder killed, machine crashed) complete again; returns its message count.

    Keeps every record the writer had flushed (all messages up to the last
    ``flush_interval``), then rewrites the bag with a proper summary and
    ``metadata.yaml``, topic QoS and type hashes taken from the MCAP channels (the
    messages' publish_time is not carried over: it becomes the receive time). A bag
    that is already complete is left as it is.
    """
    path = Path(path)
    mcaps = sorted(path.glob("*.mcap"))
    if not path.is_dir() or not mcaps:
        raise QuadsafeError(f"bag {path}: no .mcap file to reindex")
    if len(mcaps) > 1:
        raise QuadsafeError(f"bag {path}: {len(mcaps)} .mcap files, reindex handles single-file bags")
    src = mcaps[0]
    data = src.read_bytes()
    try:
        end, has_footer = _complete_prefix(data)
    except QuadsafeError as exc:
        raise QuadsafeError(f"bag {src}: {exc}") from None
    if has_footer and (path / "metadata.yaml").exists():
        return bag_info(path).message_count
    with tempfile.TemporaryDirectory(prefix=".reindex-", dir=path) as tmp_dir:
        tmp = Path(tmp_dir)
        # A footer with summary offset 0 tells the reader to scan the data section.
        repaired = tmp / "scan.mcap"
        data_end = b"\x0f" + struct.pack("<QI", 4, 0)
        footer = b"\x02" + struct.pack("<QQQI", 20, 0, 0, 0) + _MCAP_MAGIC
        repaired.write_bytes(data[:end] + data_end + footer)
        del data
        reader = McapReader(repaired)
        try:
            reader.open()
        except ReaderError as exc:
            raise QuadsafeError(f"bag {src}: cannot recover: {exc}") from exc
        new_bag = tmp / path.name
        count = 0
        try:
            with BagWriter(new_bag) as out:
                handles: dict[int, Connection] = {}
                for conn in reader.connections:
                    meta = _channel_metadata(reader.channels[conn.id].metadata)
                    ext = conn.ext
                    assert isinstance(ext, ConnectionExtRosbag2)
                    handles[conn.id] = out.add_topic(
                        conn.topic,
                        conn.msgtype,
                        ext.offered_qos_profiles,
                        type_hash=meta.get("topic_type_hash") or None,
                        msgdef=conn.msgdef.data or None,
                        serialization_format=ext.serialization_format,
                    )
                for conn, timestamp, raw in reader.messages_scan(reader.connections):
                    out.write(handles[conn.id], timestamp, raw)
                    count += 1
        finally:
            reader.close()
        new_mcap = next(new_bag.glob("*.mcap"))
        target = path / new_mcap.name
        os.replace(new_mcap, target)
        if target != src:
            src.unlink()
        os.replace(new_bag / "metadata.yaml", path / "metadata.yaml")
        shutil.rmtree(new_bag, ignore_errors=True)
    _log.info("reindexed %s: %d messages recovered", path, count)
    return count


def offered_qos_yaml(profiles: Sequence[Qos]) -> list[dict[str, Any]]:
    """The ``offered_qos_profiles`` entries exactly as they appear in metadata.yaml (v9)."""
    return [dict(x) for x in dump_qos_v9(list(profiles))]
