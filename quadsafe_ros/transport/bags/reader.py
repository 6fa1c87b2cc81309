"""Reading rosbag2 bags (ours or one from ``ros2 bag record``) message by message."""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from rosbags.interfaces import MessageDefinitionFormat

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.bags._common import open_reader, store_from_msgdef
from quadsafe_ros.transport.messages.types import typestore

__all__ = ["BagMessage", "read_bag"]

_log = logging.getLogger(__name__)


class BagMessage(NamedTuple):
    """One message of a bag: ``timestamp`` is the recorder's receive time (ns since the epoch)."""

    topic: str
    msgtype: str
    timestamp: int
    data: bytes
    message: Any  # the decoded rosbags message, or None when read with decode=False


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
    reader = open_reader(path)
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
                    stores[c.msgtype] = store_from_msgdef(c.msgtype, c.msgdef.data)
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
