"""Recovery: make an unclosed bag (recorder killed, machine crashed) complete again (``ros2 bag reindex``)."""

from __future__ import annotations

import logging
import os
import shutil
import struct
import tempfile
from pathlib import Path

from rosbags.interfaces import Connection, ConnectionExtRosbag2
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.storage_mcap import McapReader

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.bags.info import bag_info
from quadsafe_ros.transport.bags.writer import BagWriter

__all__ = ["reindex"]

_log = logging.getLogger(__name__)

_MCAP_MAGIC = b"\x89MCAP0\r\n"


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
