"""OptiTrack NatNet: a bounds-checked parser of the streams Motive 2.x / 3.x send, and a UDP receiver.

Why not PyPI ``natnet`` (0.3.0, read in full before writing this): its parser follows the
SDK's layout, but a 14-byte garbage model-definition packet (a marker-set description
with a 50-million marker count) keeps it busy for minutes, because reading a string past
the end of the buffer does not fail; parse errors surface as struct.error,
UnicodeDecodeError, TypeError or AssertionError; it reads uint64 with the native ``L``
(4 bytes on Windows); it misses NatNet 4.1's precision timestamp in the frame suffix (so it
reads the frame parameters from the wrong bytes); its receive threads die on the first bad
packet; and before the server info arrives every frame raises. For a safety-relevant
input that must drop bad packets, count them and keep running, the protocol is small
enough to implement directly from the NatNet SDK's packet layout (NatNetClient.py of the
SDK's Python sample and PacketClient.cpp), with every count checked against the bytes
left before anything is read.

Packets: ``uint16 message id, uint16 payload size, payload`` (little endian). Parsed:
``NAT_SERVERINFO`` (1, the server's NatNet version), ``NAT_MODELDEF`` (5, rigid body names
and ids) and ``NAT_FRAMEOFDATA`` (7). Supported bitstream versions: 3.0 and 3.1 (Motive
2.x), 4.0, 4.1 and later 4.x (Motive 3.x). From 4.1 on, every section of a frame and every
data description carries its size in bytes; sections this module does not need are
skipped by it.

Rigid bodies in a frame (3.0+): ``int32 id, float32 x y z, float32 qx qy qz qw,
float32 mean marker error, int16 params`` with bit 0 of params "tracking valid".
A body with a non-finite value is not returned (its id goes to ``non_finite_ids``): the
parser never returns NaN.

Frames: Motive's default streaming frame is Y up (x, y up, z towards the viewer). The
bridge converts with ``up_axis:=y_up`` (``quadsafe_ros.geometry.frames.mocap_to_enu``:
ENU (x, y, z) = (x, -z, y)); with Motive's "Up Axis" set to Z, use ``z_up``. Units are
metres (Motive's streaming default); ``position_scale`` in the source handles other
settings.

The receiver opens a command socket (NAT_CONNECT, NAT_REQUEST_MODELDEF and, in unicast,
NAT_KEEPALIVE go to the server's command port 1510; replies come back to it) and, for
multicast, a data socket on port 1511 joined to the group (default 239.255.42.99). In
unicast the server sends the frames to the command socket. Everything is non-blocking:
:meth:`NatNetReceiver.poll` drains the sockets and returns what arrived.
"""

from __future__ import annotations

import math
import socket
import struct
from dataclasses import dataclass, field
from typing import NamedTuple

from quadsafe_ros.errors import ParameterError, QuadsafeError

__all__ = [
    "NAT_CONNECT",
    "NAT_SERVERINFO",
    "NAT_REQUEST",
    "NAT_RESPONSE",
    "NAT_REQUEST_MODELDEF",
    "NAT_MODELDEF",
    "NAT_REQUEST_FRAMEOFDATA",
    "NAT_FRAMEOFDATA",
    "NAT_MESSAGESTRING",
    "NAT_KEEPALIVE",
    "NAT_UNRECOGNIZED_REQUEST",
    "DEFAULT_MULTICAST_GROUP",
    "DEFAULT_COMMAND_PORT",
    "DEFAULT_DATA_PORT",
    "NatNetVersion",
    "NatNetParseError",
    "RigidBodyData",
    "FrameOfData",
    "RigidBodyDescription",
    "ModelDefinitions",
    "ServerInfo",
    "Dropped",
    "parse_packet",
    "parse_frame_of_data",
    "parse_model_definitions",
    "parse_server_info",
    "request_packet",
    "StampMapper",
    "NatNetParams",
    "NatNetReceiver",
]

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100

DEFAULT_MULTICAST_GROUP = "239.255.42.99"
DEFAULT_COMMAND_PORT = 1510
DEFAULT_DATA_PORT = 1511


class NatNetVersion(NamedTuple):
    """Bitstream version (major, minor); compares as a tuple."""

    major: int
    minor: int

    @classmethod
    def parse(cls, text: str) -> NatNetVersion:
        parts = text.strip().split(".")
        try:
            major, minor = int(parts[0]), int(parts[1]) if len(parts) > 1 else 0
        except (ValueError, IndexError):
            raise ParameterError("natnet_version", f"expected 'MAJOR.MINOR' such as '3.1', got {text!r}") from None
        v = cls(major, minor)
        if not v.supported:
            raise ParameterError("natnet_version", f"{v} is not supported (3.0 to 4.x: Motive 2.x and 3.x)")
        return v

    @property
    def supported(self) -> bool:
        return (3, 0) <= self < (5, 0)

    @property
    def sized_sections(self) -> bool:
        """4.1 and later prefix each frame section and data description with its byte size."""
        return self >= (4, 1)

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}"


class NatNetParseError(QuadsafeError):
    """A packet that is not a valid NatNet packet; ``kind`` is 'truncated', 'malformed' or 'unsupported'."""

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f"NatNet packet {kind}: {detail}")
        self.kind = kind
        self.detail = detail


@dataclass(frozen=True)
class RigidBodyData:
    """One rigid body of a frame, in the server's frame and units (finite values only)."""

    id: int
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]  # (x, y, z, w)
    mean_error: float
    tracking_valid: bool


@dataclass(frozen=True)
class FrameOfData:
    frame_number: int
    rigid_bodies: tuple[RigidBodyData, ...]
    non_finite_ids: tuple[int, ...]  # bodies dropped for a NaN/Inf value
    timestamp: float  # s, the server's clock
    timecode: int
    timecode_sub: int
    stamp_camera_mid_exposure: int  # high-resolution ticks (server clock)
    stamp_data_received: int
    stamp_transmit: int
    is_recording: bool
    tracked_models_changed: bool


@dataclass(frozen=True)
class RigidBodyDescription:
    name: str
    id: int
    parent_id: int


@dataclass(frozen=True)
class ModelDefinitions:
    rigid_bodies: tuple[RigidBodyDescription, ...]

    def id_of(self, name: str) -> int | None:
        for rb in self.rigid_bodies:
            if rb.name == name:
                return rb.id
        return None

    def name_of(self, body_id: int) -> str | None:
        for rb in self.rigid_bodies:
            if rb.id == body_id:
                return rb.name
        return None


@dataclass(frozen=True)
class ServerInfo:
    application: str
    server_version: tuple[int, int, int, int]
    natnet_version: NatNetVersion
    high_res_clock_frequency: int | None  # ticks per second, when the server sends it


@dataclass(frozen=True)
class Dropped:
    """A packet the receiver dropped: ``kind`` as NatNetParseError, or 'no_version' / 'unexpected'."""

    kind: str
    detail: str


# ---------------------------------------------------------------------------- reader

_I32 = struct.Struct("<i")
_U32 = struct.Struct("<I")
_I16 = struct.Struct("<h")
_U16 = struct.Struct("<H")
_U64 = struct.Struct("<Q")
_F32 = struct.Struct("<f")
_F64 = struct.Struct("<d")
_RIGID_BODY = struct.Struct("<i3f4ffh")  # id, position, quaternion, mean error, params (38 bytes)


class _Reader:
    """Little-endian reads from a byte window; every read and count is checked against what is left."""

    def __init__(self, data: bytes | memoryview, start: int = 0, end: int | None = None, where: str = "packet") -> None:
        self.data = data
        self.pos = start
        self.end = len(data) if end is None else end
        self.where = where

    @property
    def left(self) -> int:
        return self.end - self.pos

    def _need(self, n: int, what: str) -> None:
        if n > self.left:
            raise NatNetParseError("truncated", f"{self.where}: {what} needs {n} bytes, {self.left} left")

    def unpack(self, s: struct.Struct, what: str) -> tuple[float | int, ...]:
        self._need(s.size, what)
        out = s.unpack_from(self.data, self.pos)
        self.pos += s.size
        return out

    def i32(self, what: str) -> int:
        return int(self.unpack(_I32, what)[0])

    def u32(self, what: str) -> int:
        return int(self.unpack(_U32, what)[0])

    def i16(self, what: str) -> int:
        return int(self.unpack(_I16, what)[0])

    def u64(self, what: str) -> int:
        return int(self.unpack(_U64, what)[0])

    def f64(self, what: str) -> float:
        return float(self.unpack(_F64, what)[0])

    def skip(self, n: int, what: str) -> None:
        if n < 0:
            raise NatNetParseError("malformed", f"{self.where}: negative size {n} for {what}")
        self._need(n, what)
        self.pos += n

    def count(self, what: str, min_size: int) -> int:
        """An int32 element count, refused when even ``min_size`` bytes per element cannot fit."""
        n = self.i32(what)
        if n < 0:
            raise NatNetParseError("malformed", f"{self.where}: negative {what} {n}")
        if n * min_size > self.left:
            raise NatNetParseError(
                "truncated", f"{self.where}: {n} {what} need at least {n * min_size} bytes, {self.left} left"
            )
        return n

    def cstring(self, what: str) -> str:
        raw = bytes(self.data[self.pos : self.end])
        nul = raw.find(b"\0")
        if nul < 0:
            raise NatNetParseError("truncated", f"{self.where}: {what} has no terminating NUL")
        self.pos += nul + 1
        return raw[:nul].decode("utf-8", errors="replace")

    def sized(self, what: str) -> _Reader:
        """A 4.1+ section: int32 byte size, then that many bytes (returned as a sub-reader; self skips them)."""
        size = self.i32(f"{what} size")
        if size < 0:
            raise NatNetParseError("malformed", f"{self.where}: negative {what} size {size}")
        self._need(size, what)
        sub = _Reader(self.data, self.pos, self.pos + size, f"{self.where}/{what}")
        self.pos += size
        return sub


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


# ---------------------------------------------------------------------------- frames


def _rigid_body(r: _Reader, bodies: list[RigidBodyData] | None, bad: list[int] | None) -> None:
    rid, x, y, z, qx, qy, qz, qw, err, params = r.unpack(_RIGID_BODY, "rigid body")
    if bodies is None or bad is None:
        return
    floats = (float(x), float(y), float(z), float(qx), float(qy), float(qz), float(qw), float(err))
    if not _finite(*floats):
        bad.append(int(rid))
        return
    bodies.append(
        RigidBodyData(int(rid), floats[0:3], floats[3:7], floats[7], bool(int(params) & 0x01))  # type: ignore[arg-type]
    )


def _skip_markers(r: _Reader, what: str) -> None:
    n = r.count(what, 12)
    r.skip(12 * n, what)


def parse_frame_of_data(payload: bytes | memoryview, version: NatNetVersion) -> FrameOfData:
    """NAT_FRAMEOFDATA payload (after the 4-byte header) for bitstream ``version``."""
    if not version.supported:
        raise NatNetParseError("unsupported", f"bitstream version {version}")
    r = _Reader(payload, where="frame")
    sized = version.sized_sections
    frame_number = r.i32("frame number")
    bodies: list[RigidBodyData] = []
    bad: list[int] = []

    def section(what: str, parse_items: object) -> None:
        """Count, then (4.1+) the byte size, then the items; unsized versions parse every item."""
        n = r.count(what, 0)
        if sized:
            sub = r.sized(what)
            parse_items(sub, n)  # type: ignore[operator]
            if sub.left != 0:
                raise NatNetParseError(
                    "malformed", f"frame: {what} size disagrees with its content by {sub.left} bytes"
                )
        else:
            parse_items(r, n)  # type: ignore[operator]

    def marker_sets(rr: _Reader, n: int) -> None:
        for _ in range(n):
            rr.cstring("marker set name")
            _skip_markers(rr, "marker set markers")

    def other_markers(rr: _Reader, n: int) -> None:
        rr.skip(12 * n, "unlabeled markers")

    def rigid_bodies(rr: _Reader, n: int, keep: bool = True) -> None:
        if n * _RIGID_BODY.size > rr.left:
            raise NatNetParseError("truncated", f"frame: {n} rigid bodies need {n * _RIGID_BODY.size} bytes")
        for _ in range(n):
            _rigid_body(rr, bodies if keep else None, bad if keep else None)

    def skeletons(rr: _Reader, n: int) -> None:
        for _ in range(n):
            rr.i32("skeleton id")
            m = rr.count("skeleton rigid bodies", _RIGID_BODY.size)
            rigid_bodies(rr, m, keep=False)

    def labeled_markers(rr: _Reader, n: int) -> None:
        rr.skip(26 * n, "labeled markers")  # id, xyz, size, int16 params, residual (3.0+)

    def channels(what: str) -> object:
        def parse(rr: _Reader, n: int) -> None:
            # the count was read by section(); re-parse the items with it
            for _ in range(n):
                rr.i32(f"{what} id")
                nch = rr.count(f"{what} channels", 4)
                for _ in range(nch):
                    frames = rr.count(f"{what} channel frames", 4)
                    rr.skip(4 * frames, f"{what} channel data")

        return parse

    def skipped(rr: _Reader, n: int) -> None:
        rr.skip(rr.left, "asset data")  # only reached with sized sections (4.1+)

    section("marker sets", marker_sets)
    section("unlabeled markers", other_markers)
    section("rigid bodies", rigid_bodies)
    section("skeletons", skeletons)
    if sized:
        section("assets", skipped)
    section("labeled markers", labeled_markers)
    section("force plates", channels("force plate"))
    section("devices", channels("device"))
    timecode = r.u32("timecode")
    timecode_sub = r.u32("timecode sub")
    timestamp = r.f64("timestamp")
    if not math.isfinite(timestamp):
        raise NatNetParseError("malformed", f"frame {frame_number}: non-finite timestamp")
    mid, received, transmit = r.u64("mid-exposure stamp"), r.u64("data-received stamp"), r.u64("transmit stamp")
    if sized:
        r.skip(8, "precision timestamp")
    params = r.i16("frame params")
    return FrameOfData(
        frame_number=frame_number,
        rigid_bodies=tuple(bodies),
        non_finite_ids=tuple(bad),
        timestamp=timestamp,
        timecode=timecode,
        timecode_sub=timecode_sub,
        stamp_camera_mid_exposure=mid,
        stamp_data_received=received,
        stamp_transmit=transmit,
        is_recording=bool(params & 0x01),
        tracked_models_changed=bool(params & 0x02),
    )


# ---------------------------------------------------------------------------- model definitions


def _rigid_body_description(r: _Reader, version: NatNetVersion) -> RigidBodyDescription:
    name = r.cstring("rigid body name")
    rid = r.i32("rigid body id")
    parent = r.i32("rigid body parent id")
    r.skip(12, "rigid body offset")
    if version >= (4, 2):
        r.skip(16, "rigid body orientation")
    n = r.count("rigid body markers", 16)
    r.skip(16 * n, "rigid body marker offsets and labels")
    if version >= (4, 0):
        for _ in range(n):
            r.cstring("rigid body marker name")
    return RigidBodyDescription(name, rid, parent)


def _skip_description(r: _Reader, kind: int, version: NatNetVersion) -> None:
    """Data descriptions other than rigid bodies, for versions without per-description sizes."""
    if kind == 0:  # marker set: name, count, names
        r.cstring("marker set name")
        for _ in range(r.count("marker set names", 1)):
            r.cstring("marker name")
    elif kind == 2:  # skeleton: name, id, rigid body descriptions
        r.cstring("skeleton name")
        r.i32("skeleton id")
        for _ in range(r.count("skeleton bones", 1 + 4 + 4 + 12 + 4)):
            _rigid_body_description(r, version)
    elif kind == 3:  # force plate
        r.i32("force plate id")
        r.cstring("force plate serial")
        r.skip(4 + 4 + 12 + 144 * 4 + 12 * 4 + 4 + 4, "force plate geometry")
        for _ in range(r.count("force plate channel names", 1)):
            r.cstring("force plate channel name")
    elif kind == 4:  # device
        r.i32("device id")
        r.cstring("device name")
        r.cstring("device serial")
        r.skip(8, "device types")
        for _ in range(r.count("device channel names", 1)):
            r.cstring("device channel name")
    elif kind == 5:  # camera
        r.cstring("camera name")
        r.skip(28, "camera pose")
    else:
        raise NatNetParseError("malformed", f"model definitions: unknown data description type {kind}")


def parse_model_definitions(payload: bytes | memoryview, version: NatNetVersion) -> ModelDefinitions:
    """NAT_MODELDEF payload: the rigid body descriptions (name, id, parent) it holds."""
    if not version.supported:
        raise NatNetParseError("unsupported", f"bitstream version {version}")
    r = _Reader(payload, where="model definitions")
    n = r.count("data descriptions", 4)
    bodies: list[RigidBodyDescription] = []
    for _ in range(n):
        kind = r.i32("data description type")
        if version.sized_sections:
            sub = r.sized(f"data description type {kind}")
            if kind == 1:
                bodies.append(_rigid_body_description(sub, version))
            # other kinds (and unknown future ones) are skipped by their size
        elif kind == 1:
            bodies.append(_rigid_body_description(r, version))
        else:
            _skip_description(r, kind, version)
    return ModelDefinitions(tuple(bodies))


def parse_server_info(payload: bytes | memoryview) -> ServerInfo:
    """NAT_SERVERINFO (sSender / sSender_Server): 256-byte name, app version, NatNet version, [clock, ...]."""
    r = _Reader(payload, where="server info")
    r._need(264, "name and versions")
    raw = bytes(payload[:256])
    app = raw.split(b"\0", 1)[0].decode("utf-8", errors="replace")
    sv = tuple(int(b) for b in bytes(payload[256:260]))
    nv = bytes(payload[260:264])
    r.pos = 264
    freq = r.u64("clock frequency") if r.left >= 8 else None
    return ServerInfo(app, (sv[0], sv[1], sv[2], sv[3]), NatNetVersion(nv[0], nv[1]), freq)


def parse_packet(
    data: bytes | memoryview, version: NatNetVersion | None
) -> FrameOfData | ModelDefinitions | ServerInfo | int:
    """One datagram: a parsed frame, model definitions or server info, or the message id of
    another (unparsed) message. Frames and model definitions need ``version``."""
    if len(data) < 4:
        raise NatNetParseError("truncated", f"{len(data)} bytes: no header")
    message_id, size = _U16.unpack_from(data, 0)[0], _U16.unpack_from(data, 2)[0]
    if size > len(data) - 4:
        raise NatNetParseError("truncated", f"message {message_id} declares {size} bytes, {len(data) - 4} arrived")
    payload = memoryview(data)[4 : 4 + size]
    if message_id == NAT_SERVERINFO:
        return parse_server_info(payload)
    if message_id in (NAT_FRAMEOFDATA, NAT_MODELDEF):
        if version is None:
            raise NatNetParseError("unsupported", "the bitstream version is not known yet (no server info)")
        if message_id == NAT_FRAMEOFDATA:
            return parse_frame_of_data(payload, version)
        return parse_model_definitions(payload, version)
    return int(message_id)


def request_packet(message_id: int, text: str = "") -> bytes:
    """A client request: NAT_CONNECT carries "Ping", requests without text carry one NUL."""
    body = (("Ping" if message_id == NAT_CONNECT and not text else text).encode("utf-8")) + b"\0"
    return _U16.pack(message_id) + _U16.pack(len(body)) + body


# ---------------------------------------------------------------------------- time


class StampMapper:
    """Maps the server's frame timestamps onto the local clock.

    t_local = t_server + offset, where the offset follows the *latency floor*: the smallest
    (receipt - t_server) seen, allowed to grow by at most ``drift_rate`` seconds per second
    so that a server clock running slow relative to ours is followed. The mapped stamps keep
    the server's ordering (a reordered datagram maps before its predecessor and the bridge
    rejects it as out of order) and never lie in the future of their receipt. A server
    clock that jumps back by more than ``reset_jump_s`` (Motive restarted, a recording
    looped) re-anchors the offset.
    """

    def __init__(self, drift_rate: float = 1e-3, reset_jump_s: float = 1.0) -> None:
        self.drift_rate = drift_rate
        self.reset_jump_s = reset_jump_s
        self.offset: float | None = None
        self._last: tuple[float, float] | None = None  # (server, receipt)
        self.resets = 0

    def map(self, server_t: float, receipt_t: float) -> float:
        candidate = receipt_t - server_t
        if self.offset is None or self._last is None or server_t < self._last[0] - self.reset_jump_s:
            if self._last is not None:
                self.resets += 1
            self.offset = candidate
            self._last = (server_t, receipt_t)
        else:
            grown = self.offset + self.drift_rate * max(0.0, receipt_t - self._last[1])
            self.offset = min(grown, candidate)
            if server_t >= self._last[0]:
                self._last = (server_t, receipt_t)
        return server_t + self.offset


# ---------------------------------------------------------------------------- receiver


@dataclass(frozen=True)
class NatNetParams:
    """Where the stream comes from. ``local_address`` is this machine's address on the
    mocap network (multicast group membership and the unicast command socket bind to it;
    '0.0.0.0' lets the OS choose)."""

    server_address: str = "127.0.0.1"
    local_address: str = "0.0.0.0"
    multicast: bool = True
    multicast_group: str = DEFAULT_MULTICAST_GROUP
    command_port: int = DEFAULT_COMMAND_PORT
    data_port: int = DEFAULT_DATA_PORT
    version: NatNetVersion | None = None  # None: ask the server (NAT_CONNECT -> NAT_SERVERINFO)
    keepalive_period_s: float = 1.0
    retry_period_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("command_port", "data_port"):
            port = getattr(self, name)
            if not (isinstance(port, int) and 0 <= port <= 65535):
                raise ParameterError(f"natnet_{name}", f"must be a UDP port 0..65535, got {port!r}")
        for name in ("server_address", "local_address", "multicast_group"):
            try:
                socket.inet_aton(getattr(self, name))
            except OSError:
                raise ParameterError(f"natnet_{name}", f"not an IPv4 address: {getattr(self, name)!r}") from None
        if self.multicast and not 224 <= int(self.multicast_group.split(".")[0]) <= 239:
            raise ParameterError("natnet_multicast_group", f"{self.multicast_group} is not a multicast address")
        if self.version is not None and not self.version.supported:
            raise ParameterError("natnet_version", f"{self.version} is not supported (3.0 to 4.x)")


@dataclass
class NatNetReceiver:
    """Non-blocking NatNet client: :meth:`open`, then :meth:`poll` from a timer, then :meth:`close`."""

    config: NatNetParams
    counts: dict[str, int] = field(default_factory=dict)
    version: NatNetVersion | None = None
    server: ServerInfo | None = None
    model: ModelDefinitions | None = None
    _command: socket.socket | None = None
    _data: socket.socket | None = None
    _last_request: float = -math.inf
    _last_keepalive: float = -math.inf

    def __post_init__(self) -> None:
        self.version = self.config.version
        for k in (
            "frames",
            "model_definitions",
            "server_info",
            "other",
            "truncated",
            "malformed",
            "unsupported",
            "no_version",
        ):
            self.counts.setdefault(k, 0)

    @property
    def command_address(self) -> tuple[str, int]:
        assert self._command is not None
        addr = self._command.getsockname()
        return (str(addr[0]), int(addr[1]))

    def open(self) -> None:
        cfg = self.config
        try:
            cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
            cmd.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            cmd.bind((cfg.local_address, 0))
            cmd.setblocking(False)
            self._command = cmd
            if cfg.multicast:
                data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
                data.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                if hasattr(socket, "SO_REUSEPORT"):
                    data.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
                data.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
                data.bind(("", cfg.data_port))
                mreq = socket.inet_aton(cfg.multicast_group) + socket.inet_aton(cfg.local_address)
                data.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
                data.setblocking(False)
                self._data = data
        except OSError as exc:
            self.close()
            where = "multicast data" if cfg.multicast else "command"
            raise ParameterError(
                "natnet", f"cannot open the {where} socket ({exc}); check natnet_local_address and the ports"
            ) from None

    def close(self) -> None:
        for s in (self._command, self._data):
            if s is not None:
                s.close()
        self._command = self._data = None

    def send(self, message_id: int, text: str = "") -> None:
        if self._command is None:
            return
        try:
            self._command.sendto(
                request_packet(message_id, text), (self.config.server_address, self.config.command_port)
            )
        except OSError:
            self.counts["send_errors"] = self.counts.get("send_errors", 0) + 1

    def request_model_definitions(self) -> None:
        self.send(NAT_REQUEST_MODELDEF)

    def poll(self, now: float, max_packets: int = 256) -> list[FrameOfData | ModelDefinitions | ServerInfo | Dropped]:
        """Drain both sockets (at most ``max_packets`` datagrams) and handle the requests due at ``now``."""
        cfg = self.config
        if self.version is None and now - self._last_request >= cfg.retry_period_s:
            self.send(NAT_CONNECT)
            self._last_request = now
        elif self.version is not None and self.model is None and now - self._last_request >= cfg.retry_period_s:
            self.request_model_definitions()
            self._last_request = now
        if not cfg.multicast and now - self._last_keepalive >= cfg.keepalive_period_s:
            self.send(NAT_KEEPALIVE)
            self._last_keepalive = now
        out: list[FrameOfData | ModelDefinitions | ServerInfo | Dropped] = []
        for sock in (self._data, self._command):
            while sock is not None and len(out) < max_packets:
                try:
                    data = sock.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError as exc:  # e.g. ICMP port unreachable from a server that is not up yet
                    self.counts["socket_errors"] = self.counts.get("socket_errors", 0) + 1
                    out.append(Dropped("socket_error", str(exc)))
                    break
                out.append(self._handle(data))
        return out

    def handle(self, data: bytes) -> FrameOfData | ModelDefinitions | ServerInfo | Dropped:
        """Parse one datagram as :meth:`poll` does (exposed for tests and replays)."""
        return self._handle(data)

    def _handle(self, data: bytes) -> FrameOfData | ModelDefinitions | ServerInfo | Dropped:
        try:
            got = parse_packet(data, self.version)
        except NatNetParseError as exc:
            kind = "no_version" if exc.kind == "unsupported" and self.version is None else exc.kind
            self.counts[kind] = self.counts.get(kind, 0) + 1
            return Dropped(kind, exc.detail)
        if isinstance(got, ServerInfo):
            self.counts["server_info"] += 1
            if not got.natnet_version.supported:
                self.counts["unsupported"] += 1
                return Dropped("unsupported", f"server streams NatNet {got.natnet_version} (supported: 3.0 to 4.x)")
            if self.config.version is None:
                self.version = got.natnet_version
            self.server = got
            self.request_model_definitions()
            return got
        if isinstance(got, ModelDefinitions):
            self.counts["model_definitions"] += 1
            self.model = got
            return got
        if isinstance(got, FrameOfData):
            self.counts["frames"] += 1
            if got.tracked_models_changed:
                self.request_model_definitions()
            return got
        self.counts["other"] += 1
        return Dropped("unexpected", f"message id {got}")
