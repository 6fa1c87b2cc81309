"""QoS profiles in the form rosbag2 stores them (``offered_qos_profiles`` of metadata.yaml v9)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2.metadata import dump_qos_v9

from quadsafe_ros.errors import QuadsafeError

__all__ = ["INFINITE", "make_qos", "offered_qos_yaml", "qos_summary"]

# rmw's "infinite" duration as rosbag2 writes it (RMW_DURATION_INFINITE = {INT64_MAX / 1e9 s, rest ns}).
INFINITE = QosTime(9223372036, 854775807)
_DDS_INFINITY_NS = 2**63 - 1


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


def offered_qos_yaml(profiles: Sequence[Qos]) -> list[dict[str, Any]]:
    """The ``offered_qos_profiles`` entries exactly as they appear in metadata.yaml (v9)."""
    return [dict(x) for x in dump_qos_v9(list(profiles))]
