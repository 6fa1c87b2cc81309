"""NatNet: the parser against packets built per the protocol, fuzzing, the UDP receiver on loopback,
and the bridge's NatNet source end to end.

Specification: every valid packet of the supported versions parses to exactly what was
sent; any other byte string is refused with NatNetParseError (never another exception,
never NaN, never a long loop); the receiver drops bad datagrams, counts them and keeps
receiving; through the bridge, only poses of the chosen, tracked body arrive.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from natnet_packets import Body, FakeMotive, Frame, model_definitions, packet, server_info

from mocap_bridge.natnet import (
    NAT_FRAMEOFDATA,
    FrameOfData,
    ModelDefinitions,
    NatNetParams,
    NatNetParseError,
    NatNetReceiver,
    NatNetVersion,
    ServerInfo,
    StampMapper,
    parse_packet,
    request_packet,
)
from quadsafe_ros.errors import ParameterError

VERSIONS = [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)]
F32 = 1e-6


def _frame(number: int = 42, t: float = 12.5, **kw: Any) -> Frame:
    bodies = kw.pop("bodies", [Body(1, (0.5, 1.0, -0.25), (0.0, 0.0, 0.6, 0.8)), Body(2, (1.0, 2.0, 3.0), valid=False)])
    return Frame(number, bodies, t, **kw)


def _assert_finite(obj: Any) -> None:
    if isinstance(obj, FrameOfData):
        assert math.isfinite(obj.timestamp)
        for rb in obj.rigid_bodies:
            assert all(math.isfinite(v) for v in (*rb.position, *rb.quaternion, rb.mean_error))


# ---------------------------------------------------------------------------- parser


@pytest.mark.parametrize("version", VERSIONS)
def test_frame_parses_to_what_was_sent(version: tuple[int, int]) -> None:
    v = NatNetVersion(*version)
    got = parse_packet(_frame(params=0b10).packet(version), v)
    assert isinstance(got, FrameOfData)
    assert got.frame_number == 42 and got.timestamp == 12.5
    assert [rb.id for rb in got.rigid_bodies] == [1, 2]  # skeleton bones are not top-level bodies
    a, b = got.rigid_bodies
    np.testing.assert_allclose(a.position, (0.5, 1.0, -0.25), atol=F32)
    np.testing.assert_allclose(a.quaternion, (0.0, 0.0, 0.6, 0.8), atol=F32)
    assert a.mean_error == pytest.approx(2e-4, rel=1e-6)
    assert a.tracking_valid and not b.tracking_valid
    assert got.tracked_models_changed and not got.is_recording
    assert (got.stamp_camera_mid_exposure, got.stamp_data_received, got.stamp_transmit) == (1000, 1100, 1200)


@pytest.mark.parametrize("version", VERSIONS)
def test_model_definitions_give_names_and_ids(version: tuple[int, int]) -> None:
    got = parse_packet(model_definitions(version, [("cf1", 1), ("wand", 17)]), NatNetVersion(*version))
    assert isinstance(got, ModelDefinitions)
    assert [(rb.name, rb.id) for rb in got.rigid_bodies] == [("cf1", 1), ("wand", 17)]
    assert got.id_of("wand") == 17 and got.id_of("nope") is None and got.name_of(1) == "cf1"


def test_server_info_and_requests() -> None:
    info = parse_packet(server_info((4, 1)), None)
    assert isinstance(info, ServerInfo)
    assert (
        info.natnet_version == (4, 1) and info.application == "Motive" and info.high_res_clock_frequency == 10_000_000
    )
    assert request_packet(0) == struct.pack("<HH", 0, 5) + b"Ping\0"
    assert request_packet(4) == struct.pack("<HH", 4, 1) + b"\0"


def test_a_frame_needs_the_version() -> None:
    with pytest.raises(NatNetParseError) as err:
        parse_packet(_frame().packet((3, 1)), None)
    assert err.value.kind == "unsupported"


def test_a_body_with_nan_is_never_returned() -> None:
    frame = _frame(bodies=[Body(1, (math.nan, 0.0, 1.0)), Body(2, quat=(0, 0, math.inf, 1)), Body(3)])
    got = parse_packet(frame.packet((3, 1)), NatNetVersion(3, 1))
    assert isinstance(got, FrameOfData)
    assert [rb.id for rb in got.rigid_bodies] == [3] and got.non_finite_ids == (1, 2)


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_every_truncation_is_refused(version: tuple[int, int]) -> None:
    """Any proper prefix of a frame, whether the header admits it or still claims the full size."""
    full = _frame().packet(version)
    body_end = len(full) - 4  # the end-of-data tag is optional
    v = NatNetVersion(*version)
    for n in range(body_end - 1):
        cut = full[:n]
        with pytest.raises(NatNetParseError):
            parse_packet(cut, v)
        if n >= 4:
            relabelled = struct.pack("<HH", NAT_FRAMEOFDATA, n - 4) + cut[4:]
            with pytest.raises(NatNetParseError) as err:
                parse_packet(relabelled, v)
            assert err.value.kind in ("truncated", "malformed")


def test_packet_that_stalls_pypi_natnet_is_refused_at_once() -> None:
    """A 14-byte model definition with a 50-million marker-name count (natnet 0.3.0 loops on it)."""
    payload = struct.pack("<ii", 1, 0) + b"a\0" + struct.pack("<i", 50_000_000)
    with pytest.raises(NatNetParseError) as err:
        parse_packet(packet(5, payload), NatNetVersion(3, 1))
    assert err.value.kind == "truncated"


def test_sized_sections_must_agree_with_their_content() -> None:
    good = bytearray(_frame(marker_sets=(), unlabeled=0).packet((4, 1)))
    # frame number (4), marker sets count + size (8), unlabeled count + size (8): rigid body size at 24..28
    off = 4 + 4 + 8 + 8 + 4
    (size,) = struct.unpack_from("<i", good, off)
    struct.pack_into("<i", good, off, size - 1)
    with pytest.raises(NatNetParseError):
        parse_packet(bytes(good), NatNetVersion(4, 1))


# ---------------------------------------------------------------------------- fuzzing

VALID = [_frame().packet(v) for v in VERSIONS] + [model_definitions(v, [("cf1", 1)]) for v in VERSIONS]


def _parse_or_refuse(data: bytes, version: NatNetVersion | None) -> None:
    try:
        got = parse_packet(data, version)
    except NatNetParseError as exc:
        assert exc.kind in ("truncated", "malformed", "unsupported")
        return
    _assert_finite(got)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.binary(max_size=600), version=st.sampled_from([None, *[NatNetVersion(*v) for v in VERSIONS]]))
def test_fuzz_random_bytes(data: bytes, version: NatNetVersion | None) -> None:
    _parse_or_refuse(data, version)
    if len(data) >= 4:  # the same bytes behind a consistent frame header
        for mid in (1, 5, 7):
            _parse_or_refuse(struct.pack("<HH", mid, len(data) - 4) + data[4:], version)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    which=st.integers(0, len(VALID) - 1),
    edits=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), min_size=1, max_size=8),
    big=st.lists(st.tuples(st.integers(0, 10_000), st.sampled_from([-1, 2**31 - 1, 50_000_000, 65535])), max_size=2),
    version=st.sampled_from([NatNetVersion(*v) for v in VERSIONS]),
)
def test_fuzz_mutated_valid_packets(
    which: int, edits: list[tuple[int, int]], big: list[tuple[int, int]], version: NatNetVersion
) -> None:
    """Byte edits and absurd counts inside real packets: refused or parsed, never anything else."""
    data = bytearray(VALID[which])
    for pos, value in edits:
        data[pos % len(data)] = value
    for pos, value in big:
        p = 4 + (pos % max(1, len(data) - 8))
        struct.pack_into("<i", data, p, value)
    _parse_or_refuse(bytes(data), version)


# ---------------------------------------------------------------------------- time stamps


def test_stamps_follow_the_latency_floor_and_keep_the_servers_order() -> None:
    rng = np.random.default_rng(3)
    m = StampMapper(drift_rate=1e-3)
    latency = 0.004 + rng.exponential(0.002, 500)
    server = 100.0 + 0.01 * np.arange(500)
    receipt = 5000.0 + server + latency
    mapped = np.array([m.map(s, r) for s, r in zip(server, receipt, strict=True)])
    assert np.all(mapped <= receipt + 1e-12)  # never in the future of the receipt
    assert np.all(np.diff(mapped) > 0)  # the server's order, despite the jitter
    np.testing.assert_allclose(mapped[100:] - server[100:] - 5000.0, latency.min(), atol=1e-3)
    # a datagram that arrives late but was sent earlier maps before its successor
    assert m.map(server[-1] - 0.005, receipt[-1] + 0.01) < mapped[-1]
    # Motive restarted: its clock jumps back, the mapping re-anchors
    assert m.map(1.0, receipt[-1] + 0.02) == pytest.approx(receipt[-1] + 0.02)
    assert m.resets == 1


def test_stamps_follow_a_slow_server_clock() -> None:
    m = StampMapper(drift_rate=1e-3)
    for k in range(20_000):  # 200 s at 100 Hz, the server clock 200 ppm slow
        s = 0.01 * k * (1 - 2e-4)
        out = m.map(s, 0.01 * k + 0.003)
    assert 0.01 * 19_999 + 0.003 - out < 0.01  # lag stays bounded


# ---------------------------------------------------------------------------- receiver on loopback


@pytest.fixture
def motive() -> Iterator[FakeMotive]:
    m = FakeMotive((3, 1))
    yield m
    m.close()


def _pump(rx: NatNetReceiver, motive: FakeMotive | None, until: Any, timeout: float = 3.0) -> list[Any]:
    events: list[Any] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if motive is not None:
            motive.serve()
        events += rx.poll(time.monotonic())
        if until(events):
            return events
        time.sleep(0.002)
    return events


def test_unicast_stream_with_bad_packets_keeps_running(motive: FakeMotive) -> None:
    rx = NatNetReceiver(
        NatNetParams(server_address="127.0.0.1", local_address="127.0.0.1", multicast=False, command_port=motive.port)
    )
    rx.open()
    try:
        ev = _pump(rx, motive, lambda e: any(isinstance(x, ModelDefinitions) for x in e))
        assert rx.version == (3, 1) and rx.model is not None and rx.model.id_of("cf1") == 1
        assert any(isinstance(x, ServerInfo) for x in ev)
        good = _frame().packet((3, 1))
        sequence = [
            good,
            _frame(number=43, bodies=[Body(1, valid=False)]).packet((3, 1)),
            good[:57],
            b"\x07\x00garbage!" * 3,
        ]
        sequence += [_frame(number=44 + k).packet((3, 1)) for k in range(20)]
        for data in sequence:
            motive.send(data)
        ev = _pump(rx, motive, lambda e: sum(isinstance(x, FrameOfData) for x in e) >= 22)
        frames = [x for x in ev if isinstance(x, FrameOfData)]
        assert [f.frame_number for f in frames] == [42, 43, *range(44, 64)]
        assert not frames[1].rigid_bodies[0].tracking_valid
        assert rx.counts["truncated"] + rx.counts["malformed"] == 2 and rx.counts["frames"] == 22
        assert 4 in motive.requests and 0 in motive.requests  # connected, asked for the model
        assert 10 in motive.requests  # unicast keep-alive
    finally:
        rx.close()


def test_frames_before_the_version_is_known_are_counted(motive: FakeMotive) -> None:
    rx = NatNetReceiver(
        NatNetParams(server_address="127.0.0.1", local_address="127.0.0.1", multicast=False, command_port=motive.port)
    )
    rx.open()
    try:
        rx.poll(time.monotonic())
        motive.serve()  # answers NAT_CONNECT ... but first a frame overtakes the server info
        motive.requests.clear()
        dropped = rx.handle(_frame().packet((3, 1)))
        assert dropped.kind == "no_version" and rx.counts["no_version"] == 1  # type: ignore[union-attr]
        _pump(rx, motive, lambda e: rx.version is not None)
        assert rx.version == (3, 1)
    finally:
        rx.close()


def test_unsupported_server_version_is_refused() -> None:
    rx = NatNetReceiver(NatNetParams(multicast=False, local_address="127.0.0.1"))
    got = rx.handle(server_info((2, 10)))
    assert got.kind == "unsupported" and rx.version is None  # type: ignore[union-attr]


def test_config_refusals_name_the_parameter() -> None:
    with pytest.raises(ParameterError, match="natnet_multicast_group"):
        NatNetParams(multicast_group="10.0.0.1")
    with pytest.raises(ParameterError, match="natnet_server_address"):
        NatNetParams(server_address="motive.local")
    with pytest.raises(ParameterError, match="natnet_version"):
        NatNetVersion.parse("2.9")
    with pytest.raises(ParameterError, match="natnet_data_port"):
        NatNetParams(data_port=70000)


def _loopback_multicast_works(group: str, port: int) -> bool:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        rx.bind(("", port))
        rx.setsockopt(
            socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(group) + socket.inet_aton("127.0.0.1")
        )
        rx.settimeout(0.5)
        tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
        tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
        tx.sendto(b"probe", (group, port))
        return rx.recv(16) == b"probe"
    except OSError:
        return False
    finally:
        rx.close()
        tx.close()


def test_multicast_stream_on_loopback(motive: FakeMotive) -> None:
    group, port = "239.255.42.99", 21511 + (int(time.time() * 1000) % 1000)
    if not _loopback_multicast_works(group, port + 1):
        pytest.skip("this machine does not route multicast on the loopback interface")
    rx = NatNetReceiver(
        NatNetParams(
            server_address="127.0.0.1",
            local_address="127.0.0.1",
            multicast=True,
            multicast_group=group,
            data_port=port,
            command_port=motive.port,
        )
    )
    rx.open()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
    tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
    try:
        _pump(rx, motive, lambda e: rx.model is not None)
        for k in range(10):
            tx.sendto(_frame(number=k).packet((3, 1)), (group, port))
        ev = _pump(rx, motive, lambda e: sum(isinstance(x, FrameOfData) for x in e) >= 10)
        assert [x.frame_number for x in ev if isinstance(x, FrameOfData)] == list(range(10))
    finally:
        tx.close()
        rx.close()


# ---------------------------------------------------------------------------- the bridge's NatNet source


@pytest.fixture
def bridge_env() -> Iterator[None]:
    pytest.importorskip("cyclonedds", reason="the bridge test runs a DDS node")
    from node_harness import in_process_domain

    with in_process_domain():
        yield


def _bridge(motive: FakeMotive, *params: str) -> tuple[Any, Any, dict[str, Any]]:
    from node_harness import make_node, tap

    from mocap_bridge.natnet_source import NatNetSource
    from mocap_bridge.node import MocapBridge

    args = [
        "-p",
        "natnet_server_address:=127.0.0.1",
        "-p",
        "natnet_local_address:=127.0.0.1",
        "-p",
        "natnet_multicast:=false",
        "-p",
        f"natnet_command_port:={motive.port}",
        *params,
    ]
    node = make_node("mocap_bridge", *args)
    source = NatNetSource("", "cf1")
    bridge = MocapBridge(node, source=source)
    return bridge, source, tap(bridge, "pub_pose", "pub_odom")


def _stream(bridge: Any, motive: FakeMotive, frames: list[bytes], until: Any, timeout: float = 5.0) -> bool:
    """Send ``frames`` at Motive's pace (one per 10 ms) while the bridge spins."""
    from node_harness import spin

    deadline = time.monotonic() + timeout
    sent = 0
    next_send = time.monotonic()
    while time.monotonic() < deadline:
        motive.serve()
        if motive.client is not None and sent < len(frames) and time.monotonic() >= next_send:
            motive.send(frames[sent])
            sent += 1
            next_send += 0.01
        spin([bridge.node], timeout=0.005)
        if sent == len(frames) and until():
            return True
    return False


def test_bridge_relays_only_the_chosen_tracked_body(motive: FakeMotive, bridge_env: None) -> None:
    bridge, source, taps = _bridge(motive, "-p", "up_axis:=y_up")
    try:
        assert spin_until_model(bridge, motive, source)
        good = [
            _frame(number=k, t=1.0 + 0.01 * k, bodies=[Body(2), Body(1, (0.001 * k, 1.0, -0.5))]).packet((3, 1))
            for k in range(30)
        ]
        bad = [  # one 10 ms slot each, as the good frames: Motive's clock and ours advance together
            _frame(number=30, t=1.30, bodies=[Body(2)]).packet((3, 1)),  # body missing
            _frame(number=31, t=1.31, bodies=[Body(1, valid=False)]).packet((3, 1)),  # untracked
            _frame(number=32, t=1.32, bodies=[Body(1, (math.nan, 0, 0))]).packet((3, 1)),  # NaN
            good[0][:60],  # truncated
            b"\x07\x00\x10\x00" + bytes(range(16)),  # garbage
            _frame(number=33, t=1.20, bodies=[Body(1, (0.02, 1.0, -0.5))]).packet((3, 1)),  # older stamp
            _frame(number=34, t=1.36, bodies=[Body(1, (9.0, 1.0, -0.5))]).packet((3, 1)),  # teleport
        ]
        after = [
            _frame(number=40 + k, t=1.37 + 0.01 * k, bodies=[Body(1, (0.030 + 0.001 * k, 1.0, -0.5))]).packet((3, 1))
            for k in range(5)
        ]
        assert _stream(bridge, motive, good + bad + after, lambda: bridge.counts["accepted"] >= 35)
        c = bridge.counts
        assert c["accepted"] == 35 and len(taps["pub_pose"].sent) == 35
        assert c["other_body"] == 31 and c["untracked"] == 2 and c["non_finite"] == 1
        assert c.get("truncated", 0) + c.get("malformed", 0) == 2 and c["out_of_order"] == 1 and c["teleport"] == 1
        from quadsafe_ros.transport import messages

        last = messages.pose_stamped_from_msg(taps["pub_pose"].sent[-1], expected_frame="world")
        np.testing.assert_allclose(last.p, [0.034, 0.5, 1.0], atol=1e-6)  # Y up -> ENU: (x, -z, y)
        stamps = [messages.pose_stamped_from_msg(m, expected_frame="world").t for m in taps["pub_pose"].sent]
        # Motive's frame spacing on our clock (receipt times would jitter): the offset only
        # steps down when a datagram arrives with a new lowest latency and otherwise creeps up by
        # at most the drift allowance (1e-3 s/s), so the median spacing is 10 ms to 1e-5 s.
        assert float(np.median(np.diff(stamps))) == pytest.approx(0.01, abs=1.5e-5)
        assert np.all(np.diff(stamps) > 0)
    finally:
        source.close()
        bridge.node.shutdown()


def test_bridge_by_id_and_unknown_name(motive: FakeMotive, bridge_env: None) -> None:
    bridge, source, _ = _bridge(motive, "-p", "natnet_body_id:=2", "-p", "natnet_version:='3.1'")
    try:
        frames = [
            _frame(number=k, t=0.01 * k, bodies=[Body(1), Body(2, (0.0, 0.0, 1.0 + 0.001 * k))]).packet((3, 1))
            for k in range(10)
        ]
        assert _stream(bridge, motive, [b"x"] + frames, lambda: bridge.counts["accepted"] >= 10)
        assert bridge.counts["other_body"] == 10
    finally:
        source.close()
        bridge.node.shutdown()
    motive.bodies = (("wand", 5),)
    bridge, source, _ = _bridge(motive)
    try:
        assert spin_until_model(bridge, motive, source)
        assert _stream(bridge, motive, [_frame().packet((3, 1))], lambda: bridge.counts.get("unknown_body", 0) == 1)
        assert bridge.counts["accepted"] == 0
    finally:
        source.close()
        bridge.node.shutdown()


def spin_until_model(bridge: Any, motive: FakeMotive, source: Any, timeout: float = 5.0) -> bool:
    from node_harness import spin

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        motive.serve()
        spin([bridge.node], timeout=0.01)
        if source.receiver.model is not None:
            return True
    return False
