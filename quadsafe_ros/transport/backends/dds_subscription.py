"""The DDS backend's subscriptions, and the order a sim-time node handles what it received in.

A node on sim time (``use_sim_time``) runs its timers per ``/clock`` sample, so that they see
every sim instant they are due at (dds_backend.py). After the process stalled (a loaded
machine), its readers hold a backlog: ``/clock`` samples and the messages sent between them
(the sim publishes ``/clock`` before each pose). :func:`dispatch_in_order` hands them out in
the order they were written: every other message written before the next ``/clock`` sample's
source timestamp, then that sample (its timers fire), and so on. So a callback sees the clock
of the instant its message was sent at, and a timer sees the messages sent before its instant: a backlog is worked off as it was sent, not as "every
clock tick first, then every pose against the last tick" (which fired a pose watchdog on
a backlog it had not read yet) or "poses arriving meanwhile against a clock that no longer
advances" (which dropped valid poses as from the future).

Once the ``/clock`` reader is empty, what the other readers hold is handed out (one batch each,
so messages that keep arriving wait for the next round, where ``/clock`` comes first again):
a message not tied to the clock (a latched plan before the sim runs, a service reply) is never
held back. Source timestamps are the writers' wall clocks; every process of a graph runs on
one machine or on synchronised clocks, and a message written by a clock-less writer is
ordered by that timestamp too.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from quadsafe_ros.transport.backends.dds_endpoints import dds_qos, raw_take
from quadsafe_ros.transport.guards import guarded_subscription_callback
from quadsafe_ros.transport.messages.types import idl_class
from quadsafe_ros.transport.names import dds_topic_name
from quadsafe_ros.transport.qos import QosProfile

__all__ = ["DdsSubscription", "dispatch_in_order"]

TAKE_BATCH = 32


class DdsSubscription:
    """One topic's DataReader and callback; samples taken as raw CDR and deserialised one by one.

    ``node`` is the DdsNode (its participant, drop log, logger and ``_halted``), typed Any so that
    this module does not import dds_backend, which imports it."""

    def __init__(
        self,
        node: Any,
        type_name: str,
        topic: str,
        callback: Callable[[Any], None],
        qos: QosProfile,
        *,
        check: bool = True,
    ) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState
        from cyclonedds.sub import DataReader

        self._node = node
        self.type_name = type_name
        self.topic = topic
        self.qos = qos
        self.cls: Any = idl_class(type_name)
        dds_topic = node._ctx.topic(dds_topic_name(topic), type_name)
        self.reader = DataReader(node._ctx.participant, dds_topic, qos=dds_qos(qos, type_name, writer=False))
        self.mask = SampleState.NotRead | ViewState.Any | InstanceState.Any
        self.condition = ReadCondition(self.reader, self.mask)
        self._deliver = (
            guarded_subscription_callback(topic, callback, node.logger, node._drops, type_name) if check else callback
        )
        self.received = 0
        self._held: deque[tuple[bytes, Any]] = deque()  # taken, written after the clock sample handled last

    def get_publisher_count(self) -> int:
        return len(self.reader.get_matched_publications())

    def _run(self, data: bytes, info: Any) -> int:
        if not info.valid_data:
            return 0  # "no writers"/disposed notifications carry no message
        try:
            msg = self.cls.deserialize(data)
        except Exception as exc:  # malformed CDR: struct.error, UnicodeDecodeError, IndexError...
            self._node._drops.drop(
                self.topic, f"cannot deserialise {len(data)} bytes as {self.type_name}: {exc}", "malformed"
            )
            return 0
        self.received += 1
        self._deliver(msg)
        return 1

    def dispatch(self) -> int:
        """Take what is waiting (and what arrives meanwhile) and run the callback per valid sample;
        returns how many ran."""
        ran = 0
        while True:
            batch = raw_take(self.reader, self.mask, TAKE_BATCH)
            if not batch:
                return ran
            for data, info in batch:
                ran += self._run(data, info)
            if self._node._halted():
                return ran

    def take_one(self) -> tuple[bytes, Any] | None:
        """Take the next sample without handling it (:meth:`run`), None if none waits."""
        batch = raw_take(self.reader, self.mask, 1)
        return batch[0] if batch else None

    def run(self, sample: tuple[bytes, Any]) -> int:
        """Handle a sample :meth:`take_one` took: 1 if the callback ran."""
        return self._run(*sample)

    def dispatch_until(self, written_ns: int | None) -> int:
        """Run the callback for what was written up to ``written_ns`` (source time), in order, and
        keep what was written later for a later call; ``None``: what is kept and one batch more."""
        ran = 0
        if written_ns is None:
            self._held.extend(raw_take(self.reader, self.mask, TAKE_BATCH))
            while self._held and not self._node._halted():
                ran += self._run(*self._held.popleft())
            return ran
        while True:
            while self._held and int(self._held[0][1].source_timestamp) <= written_ns:
                ran += self._run(*self._held.popleft())
                if self._node._halted():
                    return ran
            if self._held:
                return ran  # the next one was written after that instant
            batch = raw_take(self.reader, self.mask, TAKE_BATCH)
            if not batch:
                return ran
            self._held.extend(batch)


def dispatch_in_order(clock: DdsSubscription, others: Sequence[DdsSubscription], halted: Callable[[], bool]) -> int:
    """A sim-time node's round: each /clock sample after the other readers' messages written
    before it, then what the others hold (module docstring). Returns how many ran."""
    ran = 0
    while not halted():
        sample = clock.take_one()
        if sample is None:
            break
        written = int(sample[1].source_timestamp)
        for sub in others:
            ran += sub.dispatch_until(written - 1)
            if halted():
                return ran
        ran += max(1, clock.run(sample))  # a sample ran (its timers may have fired) even if it carried no data
    for sub in others:
        if halted():
            break
        ran += sub.dispatch_until(None)
    return ran
