"""Private helpers the bag modules share: YAML as rosbag2 writes it, opening a bag, foreign types."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError

from quadsafe_ros.errors import FileError, QuadsafeError
from quadsafe_ros.files.bounded import MAX_YAML_BYTES, load_yaml, read_text

__all__ = ["open_reader", "store_from_msgdef", "yaml_dump", "yaml_load"]


def yaml_dump(data: Any) -> str:
    # Keys stay in insertion order (rosbag2's order, see writer.rosbag2_layout) and long values
    # such as the RIHS01 hash stay on one line, as in the metadata.yaml rosbag2 writes.
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=2**16)


def yaml_load(text: str, label: str = "metadata.yaml") -> Any:
    """Parse YAML with bounded resources (nesting, alias expansion: :mod:`quadsafe_ros.files.bounded`)."""
    try:
        return load_yaml(text, label)
    except FileError as exc:
        raise QuadsafeError(str(exc)) from None


def open_reader(path: Path) -> Reader:
    if not path.exists():
        raise QuadsafeError(f"bag {path}: no such file or directory")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        if any(path.glob("*.mcap")):
            raise QuadsafeError(
                f"bag {path}: no metadata.yaml, the recorder did not close it (killed?); "
                f"run `quadsafe bag reindex {path}` to recover what it flushed"
            )
        raise QuadsafeError(f"bag {path}: not a rosbag2 directory (no metadata.yaml)")
    if path.is_dir():
        # rosbags parses metadata.yaml without limits: check it with ours first (alias bombs).
        meta = path / "metadata.yaml"
        try:
            yaml_load(read_text(meta, what="metadata.yaml", max_bytes=MAX_YAML_BYTES), str(meta))
        except FileError as exc:
            raise QuadsafeError(str(exc)) from None
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, FileNotFoundError) as exc:
        raise QuadsafeError(f"bag {path}: {exc}") from exc
    except Exception as exc:  # a corrupt file: rosbags' parsers raise struct.error, KeyError, TypeError...
        raise QuadsafeError(f"bag {path}: cannot read it ({type(exc).__name__}: {exc})") from exc
    return reader


def store_from_msgdef(msgtype: str, msgdef: str) -> Any:
    """A typestore holding ``msgtype`` as the bag defines it (for types we do not ship)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        store.register(get_types_from_msg(msgdef, msgtype))
    except Exception as exc:  # rosbags raises its own parse errors
        raise QuadsafeError(f"message type {msgtype!r}: cannot parse its definition in the bag: {exc}") from exc
    return store
