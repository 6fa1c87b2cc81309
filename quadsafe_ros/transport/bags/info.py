"""What ``ros2 bag info`` shows: a bag's metadata.yaml parsed (:func:`bag_info`) and reported (:func:`format_bag_info`)."""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import parse_qos

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.bags._common import open_reader, yaml_load
from quadsafe_ros.transport.bags.qos import qos_summary

__all__ = ["BagInfo", "TopicInfo", "bag_info", "format_bag_info"]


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
        doc = yaml_load(meta_path.read_text(encoding="utf-8"))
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
