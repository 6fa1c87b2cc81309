"""NatNet packets built per the protocol (the NatNet SDK's packet layout), independently of the parser.

Used by tests/test_natnet.py: a stand-in for Motive on loopback (FakeMotive) and the
byte-level builders it sends. Versions: 3.x (Motive 2.x), 4.0, 4.1+ (sized sections).
"""

from __future__ import annotations

import socket
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field

NAT_CONNECT, NAT_SERVERINFO, NAT_REQUEST_MODELDEF, NAT_MODELDEF, NAT_FRAMEOFDATA, NAT_KEEPALIVE = 0, 1, 4, 5, 7, 10

Version = tuple[int, int]


def packet(message_id: int, payload: bytes) -> bytes:
    return struct.pack("<HH", message_id, len(payload)) + payload


def cstr(s: str) -> bytes:
    return s.encode() + b"\0"


@dataclass
class Body:
    id: int
    pos: tuple[float, float, float] = (0.0, 0.0, 1.0)
    quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    error: float = 2e-4
    valid: bool = True

    def encode(self) -> bytes:
        return struct.pack("<i3f4ffh", self.id, *self.pos, *self.quat, self.error, 1 if self.valid else 0)


def _section(version: Version, count: int, items: bytes) -> bytes:
    head = struct.pack("<i", count)
    if version >= (4, 1):
        head += struct.pack("<i", len(items))
    return head + items


@dataclass
class Frame:
    number: int
    bodies: Sequence[Body]
    timestamp: float
    marker_sets: Sequence[tuple[str, int]] = (("cf1", 4), ("all", 6))
    unlabeled: int = 2
    skeleton_bodies: Sequence[Sequence[Body]] = ((Body(101), Body(102)),)
    labeled: int = 3
    force_plates: Sequence[Sequence[int]] = ((2, 1),)  # per plate: frames per channel
    devices: Sequence[Sequence[int]] = ((1,),)
    assets: int = 1
    params: int = 0  # bit 0 recording, bit 1 tracked models changed

    def payload(self, version: Version) -> bytes:
        out = struct.pack("<i", self.number)
        ms = b"".join(
            cstr(name) + struct.pack("<i", n) + struct.pack("<3f", 0.1, 0.2, 0.3) * n for name, n in self.marker_sets
        )
        out += _section(version, len(self.marker_sets), ms)
        out += _section(version, self.unlabeled, struct.pack("<3f", 1.0, 2.0, 3.0) * self.unlabeled)
        out += _section(version, len(self.bodies), b"".join(b.encode() for b in self.bodies))
        sk = b"".join(
            struct.pack("<ii", 7 + i, len(bs)) + b"".join(b.encode() for b in bs)
            for i, bs in enumerate(self.skeleton_bodies)
        )
        out += _section(version, len(self.skeleton_bodies), sk)
        if version >= (
            4,
            1,
        ):  # assets: id, rigid bodies (id, pos, quat, err, params), markers (id, pos, size, params, residual)
            asset = struct.pack("<ii", 1, 1) + struct.pack("<i3f4ffh", 5, 0, 0, 0, 0, 0, 0, 1, 0, 1)
            asset += struct.pack("<i", 1) + struct.pack("<i3ffhf", 9, 0, 0, 0, 0.01, 0, 0.0)
            out += _section(version, self.assets, asset * self.assets)
        lm = struct.pack("<i3ffhf", (1 << 16) | 3, 0.5, 0.5, 0.5, 0.014, 4, 1e-4) * self.labeled
        out += _section(version, self.labeled, lm)
        for plates in (self.force_plates, self.devices):
            items = b""
            for i, chans in enumerate(plates):
                items += struct.pack("<ii", i, len(chans)) + b"".join(
                    struct.pack("<i", n) + struct.pack("<f", 0.5) * n for n in chans
                )
            out += _section(version, len(plates), items)
        out += struct.pack("<IId", 0x12345678, 0, self.timestamp)
        out += struct.pack("<QQQ", 1000, 1100, 1200)
        if version >= (4, 1):
            out += struct.pack("<II", 0, 0)
        out += struct.pack("<h", self.params)
        out += struct.pack("<i", 0)  # end-of-data tag that PacketClient.cpp writes; parsers ignore it
        return out

    def packet(self, version: Version) -> bytes:
        return packet(NAT_FRAMEOFDATA, self.payload(version))


def _rb_description(version: Version, name: str, rid: int, parent: int = -1, markers: int = 3) -> bytes:
    out = cstr(name) + struct.pack("<ii3f", rid, parent, 0.0, 0.0, 0.0)
    if version >= (4, 2):
        out += struct.pack("<4f", 0.0, 0.0, 0.0, 1.0)
    out += struct.pack("<i", markers) + struct.pack("<3f", 0.01, 0.0, 0.0) * markers + struct.pack("<i", 0) * markers
    if version >= (4, 0):
        out += b"".join(cstr(f"{name}_m{i}") for i in range(markers))
    return out


def model_definitions(version: Version, bodies: Sequence[tuple[str, int]]) -> bytes:
    """NAT_MODELDEF with a marker set, the rigid bodies, a skeleton and a camera description."""
    descs: list[tuple[int, bytes]] = [(0, cstr("all") + struct.pack("<i", 2) + cstr("m0") + cstr("m1"))]
    descs += [(1, _rb_description(version, name, rid)) for name, rid in bodies]
    descs.append((2, cstr("skel") + struct.pack("<ii", 7, 1) + _rb_description(version, "bone", 101, parent=0)))
    descs.append((5, cstr("cam1") + struct.pack("<3f4f", 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0)))
    out = struct.pack("<i", len(descs))
    for kind, body in descs:
        out += struct.pack("<i", kind) + (struct.pack("<i", len(body)) if version >= (4, 1) else b"") + body
    return packet(NAT_MODELDEF, out)


def server_info(version: Version, app: str = "Motive") -> bytes:
    name = app.encode().ljust(256, b"\0")
    payload = name + bytes([3, 1, 0, 0]) + bytes([version[0], version[1], 0, 0])
    payload += struct.pack("<QH?4B", 10_000_000, 1511, True, 239, 255, 42, 99)
    return packet(NAT_SERVERINFO, payload)


@dataclass
class FakeMotive:
    """Motive's command port on loopback: answers NAT_CONNECT and NAT_REQUEST_MODELDEF, and
    sends frames to whoever connected (unicast) or to a multicast group."""

    version: Version
    bodies: Sequence[tuple[str, int]] = (("cf1", 1), ("cf2", 2))
    requests: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = int(self.sock.getsockname()[1])
        self.client: tuple[str, int] | None = None

    def serve(self) -> None:
        """Answer every pending request."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except BlockingIOError:
                return
            (mid,) = struct.unpack_from("<H", data)
            self.requests.append(mid)
            self.client = addr
            if mid == NAT_CONNECT:
                self.sock.sendto(server_info(self.version), addr)
            elif mid == NAT_REQUEST_MODELDEF:
                self.sock.sendto(model_definitions(self.version, self.bodies), addr)

    def send(self, data: bytes, to: tuple[str, int] | None = None) -> None:
        dest = to or self.client
        assert dest is not None, "no client has connected"
        self.sock.sendto(data, dest)

    def close(self) -> None:
        self.sock.close()
