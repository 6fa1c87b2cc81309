"""A Crazyflie stand-in on loopback UDP for real cflib (``udp://127.0.0.1:PORT``, one CRTP packet per datagram).

It answers what cflib's connection setup asks, in the firmware's formats:
link-service source ("Bitcraze Crazyflie"), platform protocol version, log reset and an
empty log TOC, zero memories, a parameter TOC (v2) with values, parameter reads and
writes (echoed as the firmware does), echo pings. It decodes and records what the link
sends: full-state setpoints (crtp_commander_generic.c's decoder), stop setpoints, notify
setpoint stop, high-level land/stop, external poses, other generic-commander types
(a modified firmware's PWM packet) and parameter writes, each with its arrival time.

``silent`` makes it stop answering (radio out of range); ``close()`` shuts the socket
(cflib then sees a link error: connection lost).
"""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
import time
import zlib
from dataclasses import dataclass, field
from typing import Any

from quadsafe_ros.crazyflie.setpoint_packing import FULL_STATE_TYPE, FullStateSetpoint, decode_full_state

PARAM, COMMANDER, MEM, LOG, LOC, GENERIC, HL, PLATFORM, LINK = 2, 3, 4, 5, 6, 7, 8, 13, 15
# ParamTocElement.types: code -> struct format
PARAM_TYPES = {"uint8_t": (0x08, "<B"), "uint16_t": (0x09, "<H"), "uint32_t": (0x0A, "<L"), "float": (0x06, "<f")}


def firmware_params(*, lee: bool = True, high_level_switch: bool = False) -> dict[str, tuple[str, float]]:
    """A parameter table like a stock firmware's, for what the link touches (names from the firmware)."""
    table: dict[str, tuple[str, float]] = {
        "stabilizer.controller": ("uint8_t", 0),
        "stabilizer.estimator": ("uint8_t", 0),
        "locSrv.extQuatStdDev": ("float", 4.5e-3),
        "kalman.resetEstimation": ("uint8_t", 0),
        "motorPowerSet.enable": ("uint8_t", 0),
        "motorPowerSet.m1": ("uint16_t", 0),
        "motorPowerSet.m2": ("uint16_t", 0),
        "motorPowerSet.m3": ("uint16_t", 0),
        "motorPowerSet.m4": ("uint16_t", 0),
    }
    if high_level_switch:
        table["commander.enHighLevel"] = ("uint8_t", 0)
    if lee:
        defaults = {"KR": 0.007, "KI": 0.03, "Kw": 0.00115, "J": 1.6e-5}
        for g, v in defaults.items():
            for a in "xyz":
                table[f"ctrlLee.{g}_{a}"] = ("float", v)
        for g, v in (("Kpos_P", 7.0), ("Kpos_D", 4.0), ("Kpos_I", 0.0)):
            for a in "xyz":
                table[f"ctrlLee.{g}{a}"] = ("float", v)
            table[f"ctrlLee.{g}_limit"] = ("float", 100.0 if g != "Kpos_I" else 2.0)
        table["ctrlLee.mass"] = ("float", 0.034)
    return table


@dataclass
class Received:
    full_state: list[tuple[float, FullStateSetpoint]] = field(default_factory=list)
    stop: list[float] = field(default_factory=list)
    notify_stop: list[float] = field(default_factory=list)
    hl: list[tuple[float, int, tuple[Any, ...]]] = field(default_factory=list)
    extpose: list[tuple[float, tuple[float, ...]]] = field(default_factory=list)
    generic_other: list[tuple[float, int, bytes]] = field(default_factory=list)
    rpyt: list[tuple[float, tuple[Any, ...]]] = field(default_factory=list)
    param_writes: list[tuple[float, str, float]] = field(default_factory=list)


class CrtpPeer:
    def __init__(self, params: dict[str, tuple[str, float]] | None = None, protocol_version: int = 12) -> None:
        self.names = list(params or firmware_params())
        table = params or firmware_params()
        self.types = {n: table[n][0] for n in self.names}
        self.values: dict[str, float] = {n: table[n][1] for n in self.names}
        self.protocol_version = protocol_version
        self.rx = Received()
        self.silent = False
        self.param_reads = 0
        self.lock = threading.Lock()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = int(self.sock.getsockname()[1])
        self.client: tuple[str, int] | None = None
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="crtp-peer", daemon=True)
        self._thread.start()

    @property
    def uri(self) -> str:
        return f"udp://127.0.0.1:{self.port}"

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2)
        self.sock.close()

    # ------------------------------------------------------------------ wire

    def _send(self, port: int, channel: int, data: bytes) -> None:
        if self.client is None or self.silent or self._stop:
            return
        header = ((port & 0x0F) << 4) | (3 << 2) | (channel & 0x03)
        with contextlib.suppress(OSError):
            self.sock.sendto(bytes([header]) + data, self.client)

    def _run(self) -> None:
        while not self._stop:
            try:
                data, addr = self.sock.recvfrom(64)
            except TimeoutError:
                continue
            except OSError:
                if self._stop:
                    return
                continue
            if not data:
                continue
            self.client = addr
            with self.lock:
                self._handle(data[0] >> 4, data[0] & 0x03, data[1:], time.monotonic())

    def _handle(self, port: int, ch: int, d: bytes, t: float) -> None:
        if port == LINK:
            if ch == 1:  # link-service source: the firmware's magic string
                self._send(LINK, 1, b"Bitcraze Crazyflie" + bytes(12))
            elif ch == 0:  # echo (cflib's latency pings)
                self._send(LINK, 0, d)
        elif port == PLATFORM and ch == 1 and d[:1] == b"\x00":
            self._send(PLATFORM, 1, bytes([0, self.protocol_version]))
        elif port == LOG:
            if ch == 1 and d[:1] == b"\x05":  # reset logging
                self._send(LOG, 1, bytes([5, 0, 0]))
            elif ch == 0 and d[:1] == b"\x03":  # TOC info v2: no log variables
                self._send(LOG, 0, struct.pack("<BHI", 3, 0, 0))
        elif port == MEM and ch == 0 and d[:1] == b"\x01":
            self._send(MEM, 0, bytes([1, 0]))
        elif port == PARAM:
            self._param(ch, d, t)
        elif port == GENERIC:
            if ch == 0 and d[:1] == bytes([FULL_STATE_TYPE]):
                self.rx.full_state.append((t, decode_full_state(d)))
            elif ch == 0 and d[:1] == b"\x00":
                self.rx.stop.append(t)
            elif ch == 1 and d[:1] == b"\x00":
                self.rx.notify_stop.append(t)
            elif ch == 0:
                self.rx.generic_other.append((t, d[0], bytes(d[1:])))
        elif port == HL:
            cmd = d[0]
            if cmd == 8:  # COMMAND_LAND_2: group mask, height, yaw, use current yaw, duration
                self.rx.hl.append((t, cmd, struct.unpack("<Bff?f", d[1:])))
            else:
                self.rx.hl.append((t, cmd, tuple(d[1:])))
        elif port == LOC and ch == 1 and d[:1] == b"\x08":
            self.rx.extpose.append((t, struct.unpack("<7f", d[1:29])))
        elif port == COMMANDER:
            self.rx.rpyt.append((t, struct.unpack("<fffH", d[:14])))

    def _param(self, ch: int, d: bytes, t: float) -> None:
        if ch == 0 and d[:1] == b"\x03":  # TOC info v2
            crc = zlib.crc32(",".join(self.names).encode())
            self._send(PARAM, 0, struct.pack("<BHI", 3, len(self.names), crc))
        elif ch == 0 and d[:1] == b"\x02":  # TOC item v2
            (idx,) = struct.unpack("<H", d[1:3])
            name = self.names[idx]
            group, var = name.split(".")
            code = PARAM_TYPES[self.types[name]][0]
            self._send(PARAM, 0, struct.pack("<BHB", 2, idx, code) + group.encode() + b"\0" + var.encode() + b"\0")
        elif ch == 1:  # read: id -> id, status, value
            self.param_reads += 1
            (idx,) = struct.unpack("<H", d[:2])
            name = self.names[idx]
            self._send(PARAM, 1, struct.pack("<HB", idx, 0) + self._pack(name))
        elif ch == 2:  # write: id, value -> stored, echoed back
            (idx,) = struct.unpack("<H", d[:2])
            name = self.names[idx]
            (value,) = struct.unpack(PARAM_TYPES[self.types[name]][1], d[2:])
            self.values[name] = value
            self.rx.param_writes.append((t, name, value))
            self._send(PARAM, 2, struct.pack("<H", idx) + self._pack(name))

    def _pack(self, name: str) -> bytes:
        fmt = PARAM_TYPES[self.types[name]][1]
        v = self.values[name]
        return struct.pack(fmt, v if fmt == "<f" else int(v))

    # ------------------------------------------------------------------ helpers for tests

    def wait(self, cond: Any, timeout: float = 3.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if cond():
                    return True
            time.sleep(0.005)
        with self.lock:
            return bool(cond())
