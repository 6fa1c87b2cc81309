"""``quadsafe bag record``: record ROS 2 topics over Cyclone DDS into a rosbag2 (MCAP) bag.

What ``ros2 bag record`` does, on the DDS wire directly
(tests/data/ros2_golden and ../shared/reference/ros2-wire-facts.md):

- Discovery: every publication in the domain arrives on the DCPSPublication builtin
  topic with its DDS topic (``rt/<ros name>``), type (``<pkg>::msg::dds_::<Name>_``)
  and offered QoS. A topic is recorded if it was asked for, or with ``-a`` if our
  typestore knows its type; topics that appear later are picked up as they appear.
- QoS: like rosbag2's recorder, the subscription adapts to the publishers it found:
  reliable if every publisher offers reliable (a reliable reader would never match a
  best-effort writer), transient-local if every publisher is (so latched samples
  reach us), and those publishers' offered profiles go into the bag's metadata.
- No loss: the reader keeps *all* samples (KEEP_ALL history, unlimited resources), so
  Cyclone's receive thread queues everything while this loop writes; a reliable
  reader also acknowledges only what it has stored, so a reliable publisher is never
  outrun. The loop blocks on a WaitSet and drains each reader completely when woken.
- Bytes: the CDR payload exactly as it came off the wire (rmw's serialised message;
  no decode/re-encode), stamped with the receive time, as rosbag2 records it.
- Stop: :meth:`BagRecorder.stop` (the CLI calls it from SIGINT/SIGTERM) ends the
  loop, the readers are drained a last time and the bag is closed (MCAP summary and
  metadata.yaml written); the writer flushes every ``flush_interval`` so a hard crash
  loses at most that much (recover with ``quadsafe bag reindex``).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
from cyclonedds.core import InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration
from rosbags.interfaces import Qos as BagQos
from rosbags.interfaces import QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.bags.qos import INFINITE
from quadsafe_ros.transport.bags.writer import BagWriter
from quadsafe_ros.transport.cyclone_domain import acquire_domain
from quadsafe_ros.transport.domain import domain_id_from_env
from quadsafe_ros.transport.messages.types import idl_class, serialize, type_hash, typestore
from quadsafe_ros.transport.names import dds_topic_name, resolve_topic

try:  # The raw wire bytes of each sample: no Python deserialise + serialise round trip.
    from cyclonedds._clayer import ddspy_take as _ddspy_take
except ImportError:  # pragma: no cover - another cyclonedds layout: fall back to take() + serialize()
    _ddspy_take = None

__all__ = ["BagRecorder", "RecordStats", "dds_to_ros_topic", "dds_to_ros_type", "offered_qos_from_dds"]

_log = logging.getLogger(__name__)

_ANY_STATE = SampleState.Any | ViewState.Any | InstanceState.Any
_TAKE_BATCH = 256
_DDS_INFINITY = 2**63 - 1


def dds_to_ros_topic(dds_topic: str) -> str | None:
    """``rt/cf1/pose`` -> ``/cf1/pose``; None for DDS topics that are not ROS topics."""
    if not dds_topic.startswith("rt/") or len(dds_topic) <= 3:
        return None
    return "/" + dds_topic[3:]


def dds_to_ros_type(dds_type: str) -> str | None:
    """``geometry_msgs::msg::dds_::PoseStamped_`` -> ``geometry_msgs/msg/PoseStamped``; None otherwise."""
    parts = dds_type.split("::")
    if len(parts) != 4 or parts[1] != "msg" or parts[2] != "dds_" or not parts[3].endswith("_"):
        return None
    return f"{parts[0]}/msg/{parts[3][:-1]}"


def _bag_time(ns: int | None) -> QosTime:
    if ns is None or ns >= _DDS_INFINITY:
        return INFINITE
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def offered_qos_from_dds(qos: Qos) -> BagQos:
    """A discovered writer's DDS QoS -> the profile rosbag2 records (``offered_qos_profiles``).

    Mapping as rmw_cyclonedds reports it: DDS infinity -> rmw infinite
    (9223372036 s 854775807 ns), keep-all -> depth 0.
    """
    rel = qos[Policy.Reliability]
    reliability = QosReliability.BEST_EFFORT if rel == Policy.Reliability.BestEffort else QosReliability.RELIABLE
    dur = qos[Policy.Durability]
    if dur is None or dur == Policy.Durability.Volatile:
        durability = QosDurability.VOLATILE
    elif dur == Policy.Durability.TransientLocal:
        durability = QosDurability.TRANSIENT_LOCAL
    else:  # transient/persistent have no rmw equivalent
        durability = QosDurability.UNKNOWN
    hist = qos[Policy.History]
    if isinstance(hist, Policy.History.KeepLast):
        history, depth = QosHistory.KEEP_LAST, int(hist.depth)
    elif hist is None:
        history, depth = QosHistory.KEEP_LAST, 1  # the DDS default
    else:
        history, depth = QosHistory.KEEP_ALL, 0
    live = qos[Policy.Liveliness]
    if isinstance(live, Policy.Liveliness.ManualByTopic):
        liveliness = QosLiveliness.MANUAL_BY_TOPIC
    elif isinstance(live, Policy.Liveliness.ManualByParticipant):
        liveliness = QosLiveliness.MANUAL_BY_NODE
    else:
        liveliness = QosLiveliness.AUTOMATIC
    deadline = qos[Policy.Deadline]
    lifespan = qos[Policy.Lifespan]
    return BagQos(
        history,
        depth,
        reliability,
        durability,
        _bag_time(deadline.deadline if deadline else None),
        _bag_time(lifespan.lifespan if lifespan else None),
        liveliness,
        _bag_time(getattr(live, "lease_duration", None)),
        False,
    )


def reader_qos_for(offered: Sequence[BagQos], ros_type: str) -> Qos:
    """The recorder's reader QoS for a topic, given its publishers' offered profiles (rosbag2's rule)."""
    reliable = bool(offered) and all(q.reliability == QosReliability.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    return Qos(
        Policy.Reliability.Reliable(duration(seconds=1)) if reliable else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if latched else Policy.Durability.Volatile,
        # Never drop a sample in our own cache: the loop may stall (disk flush, GC) for a while.
        Policy.History.KeepAll,
        Policy.ResourceLimits(max_samples=-1, max_instances=-1, max_samples_per_instance=-1),
        # ROS logs a warning per endpoint without the type hash (ros2-wire-facts.md).
        Policy.Userdata(f"typehash={type_hash(ros_type)};".encode()),
        Policy.DataRepresentation(use_cdrv0_representation=True),  # XCDR1, as rmw_cyclonedds
    )


@dataclass
class _Publication:
    topic: str
    ros_type: str
    qos: BagQos


@dataclass
class _Subscription:
    topic: str
    ros_type: str
    reader: DataReader[Any]
    connection: Any
    qos: Qos
    reliable: bool
    latched: bool
    count: int = 0


@dataclass
class RecordStats:
    """What was recorded: messages per topic, and when (wall time) the bag was open."""

    counts: dict[str, int] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    started: float = 0.0
    stopped: float = 0.0

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class BagRecorder:
    """Subscribe to ROS 2 topics on a DDS domain and write every sample to a bag.

    ``topics``: ROS names to record (``/cf1/pose``; relative names resolve to ``/``), or
    ``all_topics=True`` for every topic whose type our typestore knows. ``on_subscribed``
    is called with (topic, type) each time a subscription is created.
    """

    def __init__(
        self,
        output: str | os.PathLike[str],
        topics: Iterable[str] = (),
        *,
        all_topics: bool = False,
        domain_id: int | None = None,
        flush_interval: float = 0.2,
        on_subscribed: Callable[[str, str], None] | None = None,
    ) -> None:
        # Relative names resolve against the root namespace, as for ``ros2 bag record``.
        wanted = {resolve_topic(t, "/", "quadsafe_bag_recorder") for t in topics}
        if all_topics and wanted:
            raise QuadsafeError("topics: give either topic names or -a/--all, not both")
        if not all_topics and not wanted:
            raise QuadsafeError("topics: nothing to record (name topics or pass -a/--all)")
        self.domain_id = _domain_id(domain_id)
        self.wanted = wanted
        self.all_topics = all_topics
        self.on_subscribed = on_subscribed
        self.output = Path(output)
        self._writer = BagWriter(self.output, flush_interval=flush_interval)
        self._stop = threading.Event()
        self._publications: dict[Any, _Publication] = {}
        self._subs: dict[str, _Subscription] = {}
        self._warned: set[tuple[str, str]] = set()
        self._failed: set[str] = set()
        self.stats = RecordStats()

    def stop(self) -> None:
        """Ask :meth:`run` to finish (safe from a signal handler or another thread)."""
        self._stop.set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    @property
    def message_count(self) -> int:
        """Messages written to the bag so far (thread-safe: the writer counts under its lock)."""
        return int(self._writer.message_count)

    def run(self, duration_s: float | None = None) -> RecordStats:
        """Record until :meth:`stop` (or for ``duration_s`` seconds); always leaves a closed bag."""
        lease = acquire_domain(self.domain_id)  # discovery range/peers as the nodes' (cyclone_domain.py)
        for warning in lease.warnings:
            _log.warning("%s", warning)
        try:
            participant = DomainParticipant(self.domain_id)
        except Exception:
            lease.release()
            raise
        builtin = BuiltinDataReader(participant, BuiltinTopicDcpsPublication)
        waitset = WaitSet(participant)
        waitset.attach(ReadCondition(builtin, _ANY_STATE))
        deadline = None if duration_s is None else time.monotonic() + duration_s
        self._writer.open()
        self.stats.started = time.time()
        try:
            while not self._stop.is_set():
                if deadline is not None and time.monotonic() >= deadline:
                    break
                waitset.wait(duration(milliseconds=100))
                self._discover(participant, builtin, waitset)
                self._drain()
                self._writer.flush_if_due()
            # Samples that arrived between the last wake-up and the stop request.
            self._discover(participant, builtin, waitset)
            self._drain()
        finally:
            self.stats.stopped = time.time()
            self._writer.close()
            self.stats.counts = {t: s.count for t, s in self._subs.items()}
            self.stats.types = {t: s.ros_type for t, s in self._subs.items()}
            del waitset, builtin, participant
            lease.release()
        return self.stats

    # -- discovery

    def _discover(self, participant: DomainParticipant, builtin: BuiltinDataReader, waitset: WaitSet) -> None:
        fresh: list[str] = []
        while samples := builtin.take(_TAKE_BATCH):
            for s in samples:
                info = s.sample_info
                if not info.valid_data or info.instance_state != InstanceState.Alive:
                    self._publications.pop(s.key, None)  # that publisher went away
                    continue
                topic, ros_type = dds_to_ros_topic(s.topic_name), dds_to_ros_type(s.type_name)
                if topic is None or ros_type is None or not self._selected(topic, ros_type):
                    continue
                pub = _Publication(topic, ros_type, offered_qos_from_dds(s.qos))
                offered_hash = _user_data_type_hash(s.qos)
                if offered_hash and offered_hash != type_hash(ros_type):
                    self._warn_once(
                        topic,
                        "hash",
                        f"{topic}: a publisher's {ros_type} has type hash {offered_hash}, ours is"
                        f" {type_hash(ros_type)} (another version of the .msg?); recording its bytes as ours",
                    )
                self._publications[s.key] = pub
                if topic in self._subs:
                    self._check_late_publisher(self._subs[topic], pub)
                elif topic not in fresh:
                    fresh.append(topic)
        # Subscribe after the whole batch: all publishers known so far decide the reader QoS.
        for topic in fresh:
            if topic in self._failed:
                continue
            try:
                self._subscribe(participant, waitset, topic)
            except Exception as exc:  # one odd topic must not stop the recording of the others
                self._failed.add(topic)
                _log.warning("%s: cannot subscribe (%s), not recorded", topic, exc)

    def _selected(self, topic: str, ros_type: str) -> bool:
        if not self.all_topics and topic not in self.wanted:
            return False
        if ros_type not in typestore().fielddefs:
            self._warn_once(topic, ros_type, f"{topic}: type {ros_type} is unknown to our typestore, not recorded")
            return False
        return True

    def _subscribe(self, participant: DomainParticipant, waitset: WaitSet, topic: str) -> None:
        pubs = [p for p in self._publications.values() if p.topic == topic]
        types = {p.ros_type for p in pubs}
        ros_type = pubs[0].ros_type
        if len(types) > 1:
            _log.warning("%s: publishers disagree on the type %s; recording %s", topic, sorted(types), ros_type)
        offered = [p.qos for p in pubs if p.ros_type == ros_type]
        qos = reader_qos_for(offered, ros_type)
        dds_type = idl_class(ros_type)  # what can fail for an odd type, before the bag has the topic
        conn = self._writer.add_topic(topic, ros_type, offered)
        reader: DataReader[Any] = DataReader(participant, Topic(participant, dds_topic_name(topic), dds_type), qos)
        waitset.attach(ReadCondition(reader, _ANY_STATE))
        reliable = qos[Policy.Reliability] != Policy.Reliability.BestEffort
        latched = qos[Policy.Durability] == Policy.Durability.TransientLocal
        self._subs[topic] = _Subscription(topic, ros_type, reader, conn, qos, reliable, latched)
        _log.info("Subscribed to topic '%s' (%s)", topic, ros_type)
        if self.on_subscribed is not None:
            self.on_subscribed(topic, ros_type)

    def _check_late_publisher(self, sub: _Subscription, pub: _Publication) -> None:
        if pub.ros_type != sub.ros_type:
            self._warn_once(sub.topic, pub.ros_type, f"{sub.topic}: a publisher of {pub.ros_type} is not recorded")
        elif sub.reliable and pub.qos.reliability != QosReliability.RELIABLE:
            self._warn_once(sub.topic, "qos", f"{sub.topic}: a best-effort publisher appeared, not recorded")
        elif sub.latched and pub.qos.durability != QosDurability.TRANSIENT_LOCAL:
            self._warn_once(sub.topic, "durability", f"{sub.topic}: a volatile publisher appeared, not recorded")

    def _warn_once(self, topic: str, what: str, message: str) -> None:
        if (topic, what) not in self._warned:
            self._warned.add((topic, what))
            _log.warning("%s", message)

    # -- data

    def _drain(self) -> None:
        for sub in self._subs.values():
            while True:
                taken, batch = _take_raw(sub.reader, sub.topic, sub.ros_type)
                if batch:
                    now = time.time_ns()
                    for data, sent in batch:
                        # publish_time: the writer's source timestamp, as rosbag2 records it.
                        self._writer.write(
                            sub.connection, now, data, publish_time_ns=sent if 0 < sent < 2**63 else None
                        )
                    sub.count += len(batch)
                if taken < _TAKE_BATCH:
                    break


def _take_raw(reader: DataReader[Any], topic: str, ros_type: str) -> tuple[int, list[tuple[bytes, int]]]:
    """Take up to a batch of samples: (how many were taken, the valid ones' (CDR bytes, source timestamp)).

    Oldest first.

    Invalid samples (a writer went away: instance state "no writers") carry no data.
    """
    if _ddspy_take is not None:
        ret = _ddspy_take(reader._ref, _ANY_STATE, _TAKE_BATCH)
        if isinstance(ret, int):
            raise QuadsafeError(f"{topic}: take failed with DDS return code {ret}")
        return len(ret), [(data, info.source_timestamp) for data, info in ret if info.valid_data]
    samples = reader.take(_TAKE_BATCH)  # pragma: no cover
    return len(samples), [  # pragma: no cover
        (serialize(s, ros_type), s.sample_info.source_timestamp) for s in samples if s.sample_info.valid_data
    ]


def _user_data_type_hash(qos: Qos) -> str | None:
    """The ``typehash=RIHS01_...;`` a ROS 2 endpoint announces in USER_DATA, if any."""
    ud = qos[Policy.Userdata]
    if ud is None:
        return None
    for item in ud.data.decode("utf-8", "replace").split(";"):
        key, _, value = item.partition("=")
        if key.strip() == "typehash" and value.startswith("RIHS01_"):
            return value.strip()
    return None


def _domain_id(domain_id: int | None) -> int:
    if domain_id is None:
        return domain_id_from_env()  # ROS_DOMAIN_ID, as every node of ours reads it
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
        raise QuadsafeError(f"domain: {domain_id!r} is not a DDS domain id in 0..232")
    return domain_id
