"""ROS 2 services on plain Cyclone DDS, as rmw_cyclonedds (Jazzy, 2.2) puts them on the wire.

Read from rmw_cyclonedds_cpp's ``rmw_node.cpp`` (``rmw_init_cs``, ``rmw_send_request``,
``rmw_send_response``, ``rmw_take_response``, ``rmw_service_server_is_available``) and
../shared/reference/ros2-wire-facts.md:

- a service named ``/a/b`` is a request topic ``rq/a/bRequest`` and a reply topic
  ``rr/a/bReply``, of DDS types ``<pkg>::srv::dds_::<Name>_Request_`` / ``_Response_``;
  both endpoints use ``rmw_qos_profile_services_default`` (``qos.SERVICES``: reliable,
  volatile, keep-last 10) and carry USER_DATA ``serviceid=<id>;`` (server) or
  ``clientid=<id>;`` (client) ahead of ``typehash=<RIHS01 of the _Request or _Response
  type>;``; the id is the participant's GUID prefix and a per-process counter, in
  rmw's ``csid_to_string`` format, and it tells which request and reply endpoint belong to
  one client or server;
- every sample is rmw's ``cdds_request_header_t`` (uint64 client guid, int64 sequence
  number) followed by the request or response fields (``types.idl_service_wire_class``);
  the client guid is the instance handle of the client's request writer; the server copies
  the header into its reply, and a client keeps only replies carrying its own guid;
- a client is ready when a matched request reader and a matched reply writer carry the same
  ``serviceid`` (or, for servers without one, when both exist); a server answers once the
  asking client's reply reader (same ``clientid``) is matched, waiting up to 100 ms for it
  as rmw does, and drops the reply if the client is gone;
- the node's graph entry lists a server's request reader and reply writer and a client's
  request writer and reply reader, so ``ros2 service list`` / ``ros2 node info`` see them.

Samples are written and taken as raw CDR: the header is 16 bytes, so the message that follows
keeps its alignment and is (de)serialised with the plain request/response classes the user
sees (``node.service_types``). Everything user-facing runs in the node's spin thread:
the server's callback, and a client's ``on_done`` (reply, timeout, no server, refusal).
"""

from __future__ import annotations

import collections
import itertools
import math
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.backends.dds_endpoints import dds_qos, raw_take, user_data_value
from quadsafe_ros.transport.guards import finite_check, guarded_service_callback
from quadsafe_ros.transport.messages.types import idl_class, idl_service_wire_class, service_type_names
from quadsafe_ros.transport.qos import SERVICES

# The owning DdsNode (dds_backend.py, which imports this module: typed loosely to keep imports one-way).
_Owner = Any

__all__ = ["DdsClient", "DdsService", "OnDone", "service_topics"]

OnDone = Callable[[Any, str], None]

_HEADER = struct.Struct("<Qq")  # cdds_request_header_t: client guid, sequence number (little-endian CDR)
_ENCAPSULATION = 4
_TAKE_BATCH = 32
# rmw_send_response waits this long for the asking client's reply reader to be matched.
_REPLY_MATCH_WAIT_S = 0.1


def service_topics(service: str) -> tuple[str, str]:
    """Fully qualified service name -> its DDS request and reply topics ('/x' -> 'rq/xRequest', 'rr/xReply')."""
    if not service.startswith("/"):
        raise QuadsafeError(f"service {service!r} is not fully qualified")
    return f"rq{service}Request", f"rr{service}Reply"


def endpoint_id(participant_guid: bytes, counter: int) -> str:
    """rmw_cyclonedds' client/service id: GUID prefix + big-endian counter, as ``csid_to_string`` prints it."""
    raw = participant_guid[:12] + counter.to_bytes(4, "big")
    return f"{raw[0]:2x}" + "".join(f".{b:x}" for b in raw[1:])


def _wire(header: tuple[int, int], body: bytes) -> bytes:
    """Header + message, from a message's own CDR (4-byte encapsulation, then its fields)."""
    data = body[:_ENCAPSULATION] + _HEADER.pack(*header) + body[_ENCAPSULATION:]
    return data.ljust((len(data) + 3) & ~3, b"\0")  # as DataWriter.write pads


def _split(data: bytes) -> tuple[tuple[int, int], bytes]:
    """Raw sample -> ((client guid, sequence number), the message's own CDR); ValueError if too short."""
    if len(data) < _ENCAPSULATION + _HEADER.size:
        raise ValueError(f"{len(data)} bytes cannot hold the 16-byte request header")
    guid, seq = _HEADER.unpack_from(data, _ENCAPSULATION)
    return (guid, seq), data[:_ENCAPSULATION] + data[_ENCAPSULATION + _HEADER.size :]


def _serialize(msg: Any) -> bytes:
    from cyclonedds.idl._support import Endianness

    return bytes(msg.serialize(endianness=Endianness.Little, use_version_2=False))


def _write_raw(writer: Any, data: bytes) -> None:
    from cyclonedds._clayer import ddspy_write
    from cyclonedds.core import DDSException

    ret = ddspy_write(writer._ref, data)
    if ret < 0:
        raise DDSException(ret, "Occurred while writing a service sample")


class _Endpoints:
    """The request/reply reader and writer pair of one client or server."""

    def __init__(self, node: _Owner, srv_type: str, service: str, *, server: bool) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader

        self.node = node
        self.service = service
        self.srv_type = srv_type
        req_name, resp_name = service_type_names(srv_type)
        self.request_cls: Any = idl_class(req_name)
        self.response_cls: Any = idl_class(resp_name)
        self.id = endpoint_id(node._ctx.gid, node._ctx.next_endpoint_id())
        rq, rr = service_topics(service)
        key = "serviceid" if server else "clientid"
        ctx, dp = node._ctx, node._ctx.participant

        def topic(name: str, type_name: str) -> Any:
            return ctx.topic(name, type_name, idl_service_wire_class(type_name))

        def qos(type_name: str, writer: bool) -> Any:
            return dds_qos(SERVICES, type_name, writer=writer, user_data=f"{key}={self.id};")

        in_name, out_name = (req_name, resp_name) if server else (resp_name, req_name)
        in_topic, out_topic = (rq, rr) if server else (rr, rq)
        self.reader = DataReader(dp, topic(in_topic, in_name), qos=qos(in_name, False))
        self.writer = DataWriter(dp, topic(out_topic, out_name), qos=qos(out_name, True))
        self.mask = SampleState.NotRead | ViewState.Any | InstanceState.Any
        self.condition = ReadCondition(self.reader, self.mask)

    def take(self) -> list[tuple[bytes, Any]]:
        return [(data, info) for data, info in raw_take(self.reader, self.mask, _TAKE_BATCH) if info.valid_data]


class DdsService:
    """A server: ``callback(request) -> response`` answers every request (interface.Node.create_service)."""

    def __init__(self, node: _Owner, srv_type: str, service: str, callback: Callable[[Any], Any]) -> None:
        self.ends = _Endpoints(node, srv_type, service, server=True)
        self.service = service
        self._serve = guarded_service_callback(service, callback, self.ends.response_cls, node.logger)
        self.condition = self.ends.condition
        self.answered = 0

    @property
    def reader_gid(self) -> bytes:
        return bytes(self.ends.reader.guid.bytes)

    @property
    def writer_gid(self) -> bytes:
        return bytes(self.ends.writer.guid.bytes)

    def dispatch(self) -> int:
        """Answer every waiting request; returns how many were answered."""
        ran = 0
        while batch := self.ends.take():
            for data, info in batch:
                self._answer(data, info.publication_handle)
                ran += 1
            if self.ends.node._halted():
                break
        return ran

    def _answer(self, data: bytes, client_writer: int) -> None:
        log = self.ends.node.logger
        try:
            header, body = _split(data)
        except ValueError as exc:
            log.warning(f"service {self.service}: dropped a request: {exc}")
            return
        response = self._respond(body)
        if not self._client_reader_matched(client_writer):
            log.warning(f"service {self.service}: the client's reply reader is not matched; reply dropped")
            return
        try:
            _write_raw(self.ends.writer, _wire(header, _serialize(response)))
        except Exception as exc:  # a string over its bound, an int out of range...
            log.error(f"service {self.service}: cannot send the reply ({exc}); sending a zero response")
            _write_raw(self.ends.writer, _wire(header, _serialize(self.ends.response_cls())))
        self.answered += 1

    def _respond(self, body: bytes) -> Any:
        """The callback's response to one request, or a zero response (logged) when there is none."""
        ends = self.ends
        try:
            request = ends.request_cls.deserialize(body, has_header=True)
        except Exception as exc:  # malformed CDR
            ends.node.logger.warning(
                f"service {self.service}: cannot deserialise a request ({exc}); answering a zero response"
            )
            return ends.response_cls()
        return self._serve(request)

    def _client_reader_matched(self, client_writer: int) -> bool:
        """rmw's check_for_response_reader: is the asking client's reply reader matched (wait up to 100 ms)?"""
        ends = self.ends
        deadline = time.monotonic() + _REPLY_MATCH_WAIT_S
        while True:
            writer_ep = ends.reader.get_matched_publication_data(client_writer)
            if writer_ep is None:
                return False  # the client has gone
            client_id = user_data_value(writer_ep.qos, "clientid")
            if client_id is None:
                return True  # a client without an id: assume all is well, as rmw does
            for handle in ends.writer.get_matched_subscriptions():
                reader_ep = ends.writer.get_matched_subscription_data(handle)
                if reader_ep is not None and user_data_value(reader_ep.qos, "clientid") == client_id:
                    return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)

    def close(self) -> None:
        pass  # the entities go with the participant (dds_backend._Context._close)


class DdsClient:
    """A client (interface.ServiceClient): ``call_async`` sends, ``on_done`` runs in the spin thread."""

    def __init__(self, node: _Owner, srv_type: str, service: str) -> None:
        self.ends = _Endpoints(node, srv_type, service, server=False)
        self.service = service
        self.condition = self.ends.condition
        # What rmw puts in the request header (ctypes may hand the uint64 over as a negative int64).
        self.guid = int(self.ends.writer.get_instance_handle()) & 0xFFFF_FFFF_FFFF_FFFF
        self._seq = itertools.count(1)
        self._lock = threading.Lock()
        self._pending: dict[int, tuple[float, OnDone]] = {}
        self._done: collections.deque[tuple[OnDone, Any, str]] = collections.deque()
        self.ignored = 0  # replies for another client (another guid) or after their timeout

    @property
    def reader_gid(self) -> bytes:
        return bytes(self.ends.reader.guid.bytes)

    @property
    def writer_gid(self) -> bytes:
        return bytes(self.ends.writer.guid.bytes)

    def service_is_ready(self) -> bool:
        """rmw's check_for_service_reader_writer: a matched request reader and reply writer of one server."""
        ends = self.ends
        try:
            readers = ends.writer.get_matched_subscriptions()
            writers = ends.reader.get_matched_publications()
        except Exception:  # the participant is gone (node shut down)
            return False
        ids = set()
        for handle in readers:
            ep = ends.writer.get_matched_subscription_data(handle)
            sid = user_data_value(ep.qos, "serviceid") if ep is not None else None
            if sid is not None:
                ids.add(sid)
        if not ids:
            return bool(readers) and bool(writers)
        for handle in writers:
            ep = ends.reader.get_matched_publication_data(handle)
            if ep is not None and user_data_value(ep.qos, "serviceid") in ids:
                return True
        return False

    def call_async(self, request: Any, on_done: OnDone, timeout_s: float) -> None:
        """Send ``request``; ``on_done`` runs later in the spin thread. Never raises (see interface.ServiceClient)."""
        try:
            reason = self._send(request, on_done, timeout_s)
        except Exception as exc:  # a serialiser error, the participant gone...
            reason = f"cannot send the request: {exc}"
        if reason:
            self._finish(on_done, None, f"service {self.service}: {reason}")

    def _send(self, request: Any, on_done: OnDone, timeout_s: float) -> str:
        """Send and register the call; the reason it was not sent otherwise."""
        node = self.ends.node
        if isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float)) or not math.isfinite(timeout_s):
            return f"timeout_s must be a finite number of seconds, got {timeout_s!r}"
        if timeout_s <= 0:
            return f"timeout_s must be > 0, got {timeout_s!r}"
        if not isinstance(request, self.ends.request_cls):
            return f"expected a {self.ends.srv_type} request (node.service_types), got {type(request).__name__}"
        bad = finite_check(request)
        if bad is not None:
            return f"refused to send a non-finite value in request field {bad}"
        if not node.ok():
            return "the node is shut down"
        if not self.service_is_ready():
            return "no server is available"
        body = _serialize(request)
        with self._lock:
            seq = next(self._seq)
            self._pending[seq] = (time.monotonic() + float(timeout_s), on_done)
        try:
            _write_raw(self.ends.writer, _wire((self.guid, seq), body))
        except Exception:
            with self._lock:
                self._pending.pop(seq, None)
            raise
        node._wake()
        return ""

    def _finish(self, on_done: OnDone, response: Any, reason: str) -> None:
        self._done.append((on_done, response, reason))
        self.ends.node._wake()

    def dispatch(self) -> int:
        """Take the replies that arrived: each one for us completes its call."""
        for data, _info in self.ends.take():
            try:
                (guid, seq), body = _split(data)
            except ValueError:
                self.ignored += 1
                continue
            if guid != self.guid:
                self.ignored += 1  # another client's reply on the shared reply topic
                continue
            with self._lock:
                call = self._pending.pop(seq, None)
            if call is None:
                self.ignored += 1  # timed out already, or a duplicate
                continue
            self._done.append((call[1], *self._decode(body)))
        return self.complete()

    def _decode(self, body: bytes) -> tuple[Any, str]:
        try:
            response = self.ends.response_cls.deserialize(body, has_header=True)
        except Exception as exc:
            return None, f"service {self.service}: cannot deserialise the reply ({exc})"
        bad = finite_check(response)
        if bad is not None:
            return None, f"service {self.service}: non-finite value in reply field {bad}"
        return response, ""

    def next_deadline(self) -> float | None:
        """The monotonic time the next pending call times out at (0 if a result waits to be delivered)."""
        if self._done:
            return 0.0
        with self._lock:
            return min((d for d, _ in self._pending.values()), default=None)

    def complete(self, now: float | None = None) -> int:
        """Time out overdue calls, then run every finished call's ``on_done``; returns how many ran."""
        now = time.monotonic() if now is None else now
        with self._lock:
            overdue = [seq for seq, (deadline, _) in self._pending.items() if deadline <= now]
            for seq in overdue:
                self._done.append((self._pending.pop(seq)[1], None, f"service {self.service}: no reply (timed out)"))
        ran = 0
        while self._done:
            on_done, response, reason = self._done.popleft()
            ran += 1
            try:
                on_done(response, reason)
            except QuadsafeError as exc:
                self.ends.node.logger.error(f"service {self.service}: done callback: {exc}")
            if self.ends.node._halted():
                break
        return ran

    def close(self) -> None:
        """Forget every pending call: after shutdown no ``on_done`` runs."""
        with self._lock:
            self._pending.clear()
        self._done.clear()
