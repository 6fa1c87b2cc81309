"""What ``ros2 bag info`` shows: a bag's metadata.yaml parsed (:func:`bag_info`) and reported (:func:`format_bag_info`).

``ros2 bag info`` trusts metadata.yaml; a bag whose MCAP file was replaced, truncated or
corrupted still shows full counts there. :func:`mcap_content` reads what the MCAP files
themselves hold (their summary section, or a scan of the records when there is none, with
rosbags' MCAP reader) and :func:`bag_disagreements` lists where metadata.yaml says otherwise.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import parse_qos

from quadsafe_ros.errors import FileError, QuadsafeError
from quadsafe_ros.files.bounded import MAX_YAML_BYTES, read_text
from quadsafe_ros.transport.bags._common import open_reader, yaml_load
from quadsafe_ros.transport.bags.qos import qos_summary

__all__ = ["BagInfo", "McapContent", "TopicInfo", "bag_disagreements", "bag_info", "format_bag_info", "mcap_content"]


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
        open_reader(path)  # raises the right message (crashed recording or not a bag)
    meta_path = path / "metadata.yaml"
    try:
        text = read_text(meta_path, what="metadata.yaml", max_bytes=MAX_YAML_BYTES)
    except FileError as exc:
        raise QuadsafeError(f"bag {path}: {exc.problem}") from None
    doc = yaml_load(text, str(meta_path))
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


@dataclass(frozen=True)
class McapContent:
    """What a bag's MCAP files hold: messages per topic (type, count) and the log-time span."""

    message_count: int
    start_ns: int | None  # first log time (None without messages)
    end_ns: int | None  # last log time
    topics: Mapping[str, tuple[str, int]]


def mcap_content(info: BagInfo) -> McapContent:
    """Read the MCAP files ``info`` lists (summary section, else a scan); a corrupt file raises QuadsafeError."""
    from rosbags.rosbag2.storage_mcap import McapReader

    if info.storage_identifier != "mcap":
        raise QuadsafeError(f"bag {info.path}: storage {info.storage_identifier!r}, only MCAP bags can be checked")
    if info.compression.endswith("(file)"):
        raise QuadsafeError(f"bag {info.path}: compressed per file ({info.compression}), cannot check its MCAP files")
    if not info.files:
        raise QuadsafeError(f"bag {info.path}: metadata.yaml lists no storage file")
    topics: dict[str, tuple[str, int]] = {}
    total, start, end = 0, None, None
    for name in info.files:
        path = info.path / Path(name).name
        if not path.is_file():
            raise QuadsafeError(f"bag {info.path}: {name}, listed in metadata.yaml, is missing")
        reader = McapReader(path)
        try:
            reader.open()
        except Exception as exc:  # rosbags raises ReaderError, struct.error, TypeError... on a corrupt file
            raise QuadsafeError(f"bag {info.path}: {path.name} is not a readable MCAP file ({exc})") from None
        try:
            for c in reader.connections:
                msgtype, count = topics.get(c.topic, (c.msgtype, 0))
                topics[c.topic] = (msgtype, count + int(c.msgcount))
            meta = reader.metadata
            total += int(meta.message_count)
            if meta.message_count:
                start = meta.start_time if start is None else min(start, meta.start_time)
                last = meta.end_time - 1  # rosbags reports one past the last log time
                end = last if end is None else max(end, last)
        finally:
            reader.close()
    return McapContent(total, start, end, topics)


def bag_disagreements(info: BagInfo, content: McapContent) -> list[str]:
    """Where metadata.yaml (``info``) and the MCAP files (``content``) disagree, one line each."""
    out: list[str] = []
    if info.message_count != content.message_count:
        out.append(f"messages: metadata.yaml says {info.message_count}, the MCAP files hold {content.message_count}")
    listed = {t.name: t for t in info.topics}
    for name in sorted(set(listed) | set(content.topics)):
        if name not in content.topics:
            out.append(
                f"{name}: listed in metadata.yaml ({listed[name].message_count} messages), not in the MCAP files"
            )
            continue
        msgtype, count = content.topics[name]
        if name not in listed:
            out.append(f"{name}: {count} messages of {msgtype} in the MCAP files, not listed in metadata.yaml")
            continue
        t = listed[name]
        if t.type != msgtype:
            out.append(f"{name}: type {t.type} in metadata.yaml, {msgtype} in the MCAP files")
        if t.message_count != count:
            out.append(f"{name}: metadata.yaml says {t.message_count} messages, the MCAP files hold {count}")
    if content.message_count and content.start_ns is not None and info.message_count:
        if info.start_ns != content.start_ns:
            out.append(f"start: metadata.yaml says {info.start_ns} ns, the first message is at {content.start_ns} ns")
        if content.end_ns is not None and abs(info.end_ns - content.end_ns) > 1:
            out.append(f"end: metadata.yaml says {info.end_ns} ns, the last message is at {content.end_ns} ns")
    return out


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
