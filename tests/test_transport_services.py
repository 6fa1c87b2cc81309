"""ROS 2 services on the transport: types from the .srv files, the DDS wire format, both backends.

Ground truth: the bytes real rclpy serialises for the crazyflie_server's service requests
(tests/data/ros2_golden/crazyswarm2/services, from ../shared/ros2-golden/crazyswarm2) and for
std_srvs / rcl_interfaces (tests/data/ros2_golden/services, made with real rclpy by
provenance/make_golden_services.py.txt), and the RIHS01 hashes Jazzy installs for them.
rmw_cyclonedds' wire format (request header, topics, ids) is in
quadsafe_ros/transport/backends/dds_services.py. Tests on real rclpy skip without it (CI).
"""

from __future__ import annotations

import json
import math
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from backend_harness import BACKENDS, backend_env
from dds_helpers import GOLDEN_DIR, REPO_ROOT
from hypothesis import given, settings
from hypothesis import strategies as st
from node_harness import in_process_domain

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.transport import create_node, get_remote_parameters, set_remote_parameters
from quadsafe_ros.transport.messages import types

pytestmark = [pytest.mark.timeout(120)]

SERVICE_GOLDEN = [
    *sorted((GOLDEN_DIR / "crazyswarm2" / "services").glob("*.cdr")),
    *sorted((GOLDEN_DIR / "services").glob("*.cdr")),
]
HASHES = {
    **json.loads((GOLDEN_DIR / "crazyswarm2" / "services" / "index.json").read_text())["type_hashes"],
    **json.loads((GOLDEN_DIR / "services" / "index.json").read_text())["type_hashes"],
}


def type_of(path: Path) -> str:
    return path.stem.replace("__", "/")


def golden_values(path: Path) -> Any:
    return yaml.safe_load(path.with_suffix(".yaml").read_text())


def spin(nodes: list[Any], until: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for n in nodes:
            n.spin_once(0.005)
        if until():
            return True
    return False


# ------------------------------------------------------------------ types (no DDS needed)


@pytest.fixture(scope="module")
def typestore() -> None:
    """The types come from rosbags (and their classes from cyclonedds): both absent under a bare Jazzy venv."""
    pytest.importorskip("rosbags")
    pytest.importorskip("cyclonedds")


@pytest.mark.parametrize("name", sorted(n for n in HASHES if n.endswith(("_Request", "_Response"))))
def test_service_types_hash_as_jazzy_installs_them(typestore: None, name: str) -> None:
    """The _Request / _Response halves of each .srv (what USER_DATA carries) hash as the real packages'."""
    assert types.type_hash(name) == HASHES[name]


@pytest.mark.parametrize("path", SERVICE_GOLDEN, ids=lambda p: p.stem)
def test_service_messages_reproduce_rclpy_bytes(typestore: None, path: Path) -> None:
    name = type_of(path)
    raw = path.read_bytes()
    assert types.serialize(types.idl_from_dict(name, golden_values(path)), name) == raw
    assert types.serialize(types.from_dict(name, golden_values(path)), name) == raw
    assert types.serialize(types.idl_deserialize(raw, name), name) == raw
    pkg, _, short = name.split("/")
    assert types.idl_class(name).__idl_typename__ == f"{pkg}::srv::dds_::{short}_"


SHARED_CRAZYSWARM2 = REPO_ROOT.parent / "shared" / "ros2-golden" / "crazyswarm2"


@pytest.mark.skipif(not SHARED_CRAZYSWARM2.is_dir(), reason="the shared ground-truth directory is not on this machine")
def test_vendored_crazyswarm2_services_are_the_shared_copy() -> None:
    """The vendored request bytes are the shared ones, and our .srv copies have the installed fields."""
    full = json.loads((SHARED_CRAZYSWARM2 / "index.json").read_text())
    ours = json.loads((GOLDEN_DIR / "crazyswarm2" / "services" / "index.json").read_text())
    for name, info in ours["messages"].items():
        assert full["messages"][name] == info
        for suffix in (".cdr", ".yaml"):
            vendored = GOLDEN_DIR / "crazyswarm2" / "services" / f"{info['file']}{suffix}"
            assert vendored.read_bytes() == (SHARED_CRAZYSWARM2 / f"{info['file']}{suffix}").read_bytes()
    assert all(full["type_hashes"][k] == v for k, v in ours["type_hashes"].items())

    def fields(text: str) -> list[str]:
        return [ln.split("#")[0].strip() for ln in text.splitlines() if ln.split("#")[0].strip()]

    copies = sorted((REPO_ROOT / "msg_defs" / "third_party" / "crazyflie_interfaces" / "srv").glob("*.srv"))
    assert {p.stem for p in copies} == {"Arm", "Land", "NotifySetpointsStop", "Takeoff", "GoTo"}
    for path in copies:
        upstream = SHARED_CRAZYSWARM2 / "definitions" / "crazyflie_interfaces" / "srv" / path.name
        assert fields(path.read_text()) == fields(upstream.read_text())


def test_service_type_names_and_errors(typestore: None) -> None:
    assert types.service_type_names("std_srvs/SetBool") == (
        "std_srvs/srv/SetBool_Request",
        "std_srvs/srv/SetBool_Response",
    )
    assert types.field_names("std_srvs/srv/Empty_Response") == ["structure_needs_at_least_one_member"]
    assert types.field_names("crazyflie_interfaces/srv/Arm_Request") == ["arm"]
    with pytest.raises(QuadsafeError, match="nav_msgs/srv/Nope"):
        types.service_type_names("nav_msgs/srv/Nope")
    with pytest.raises(QuadsafeError, match="expected 'pkg/srv/Name'"):
        types.service_type_names("std_srvs/msg/SetBool")
    wire = types.idl_service_wire_class("std_srvs/srv/SetBool_Request")
    assert wire.__idl_typename__ == "std_srvs::srv::dds_::SetBool_Request_"
    assert list(wire.__annotations__)[:3] == ["rmw_client_guid", "rmw_sequence_number", "data"]


@settings(max_examples=60, deadline=None)
@given(
    guid=st.integers(0, 2**64 - 1),
    seq=st.integers(-(2**63), 2**63 - 1),
    group_mask=st.integers(0, 255),
    height=st.floats(-1e6, 1e6, width=32),
    sec=st.integers(-(2**31), 2**31 - 1),
    nanosec=st.integers(0, 2**32 - 1),
)
def test_rmw_header_framing_round_trips(
    typestore: None, guid: int, seq: int, group_mask: int, height: float, sec: int, nanosec: int
) -> None:
    """Header + request and back: the header as sent, the request's fields unchanged (alignment kept)."""
    from quadsafe_ros.transport.backends.dds_services import _split, _wire

    name = "crazyflie_interfaces/srv/Land_Request"
    values = {"group_mask": group_mask, "height": height, "duration": {"sec": sec, "nanosec": nanosec}}
    body = types.serialize(types.idl_from_dict(name, values), name)
    data = _wire((guid, seq), body)
    assert len(data) % 4 == 0 and data[4:20] == guid.to_bytes(8, "little") + seq.to_bytes(8, "little", signed=True)
    header, back = _split(data)
    assert header == (guid, seq)
    assert types.to_dict(types.idl_deserialize(back, name)) == values
    wire_cls: Any = types.idl_service_wire_class(name)
    decoded = wire_cls.deserialize(data, has_header=True)  # the DDS topic type reads the same bytes
    assert (decoded.rmw_client_guid, decoded.rmw_sequence_number, decoded.height) == (guid, seq, height)


@settings(max_examples=80, deadline=None)
@given(
    value=st.one_of(
        st.booleans(),
        st.integers(-(2**63), 2**63 - 1),
        st.floats(allow_nan=False, allow_infinity=False),
        st.text(max_size=20),
    )
)
def test_a_remote_parameter_value_is_typed_as_rclpy_types_it(value: Any) -> None:
    from quadsafe_ros.transport.remote_parameters import PARAMETER_TYPES, _typed

    kind, field, sent = _typed("p", value)
    expected = {bool: 1, int: 2, float: 3, str: 4}[type(value)]
    assert (kind, field, sent) == (expected, PARAMETER_TYPES[expected], value)


# ------------------------------------------------------------------ DDS backend, one process


@pytest.fixture
def dds() -> Iterator[dict[str, str]]:
    pytest.importorskip("cyclonedds")
    with in_process_domain() as env:
        yield env


def dds_node(name: str) -> Any:
    return create_node(name, argv=["test"], backend="dds")


class RawEndpoints:
    """A foreign (raw cyclonedds) reader of a service's requests and writer of its replies."""

    def __init__(self, node: Any, service: str, srv_type: str) -> None:
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader

        from quadsafe_ros.transport.backends.dds_endpoints import dds_qos
        from quadsafe_ros.transport.backends.dds_services import service_topics
        from quadsafe_ros.transport.qos import SERVICES

        req, resp = types.service_type_names(srv_type)
        rq, rr = service_topics(service)
        ctx = node._ctx
        self.reader = DataReader(
            ctx.participant,
            ctx.topic(rq, req, types.idl_service_wire_class(req)),
            qos=dds_qos(SERVICES, req, writer=False),
        )
        self.writer = DataWriter(
            ctx.participant,
            ctx.topic(rr, resp, types.idl_service_wire_class(resp)),
            qos=dds_qos(SERVICES, resp, writer=True),
        )

    def take(self) -> list[bytes]:
        from quadsafe_ros.transport.backends.dds_endpoints import raw_take

        return [d for d, info in raw_take(self.reader, 0xFFFF, 32) if info.valid_data]

    def reply(self, guid: int, seq: int, body: bytes) -> None:
        from quadsafe_ros.transport.backends.dds_services import _wire, _write_raw

        _write_raw(self.writer, _wire((guid, seq), body))


@pytest.mark.parametrize(
    ("srv_type", "path"),
    [
        ("crazyflie_interfaces/srv/Arm", "crazyswarm2/services/crazyflie_interfaces__srv__Arm_Request"),
        ("crazyflie_interfaces/srv/Land", "crazyswarm2/services/crazyflie_interfaces__srv__Land_Request"),
        (
            "crazyflie_interfaces/srv/NotifySetpointsStop",
            "crazyswarm2/services/crazyflie_interfaces__srv__NotifySetpointsStop_Request",
        ),
        ("std_srvs/srv/SetBool", "services/std_srvs__srv__SetBool_Request"),
    ],
)
def test_a_request_on_the_wire_is_rmws_header_then_rclpys_bytes(dds: Any, srv_type: str, path: str) -> None:
    golden = GOLDEN_DIR / f"{path}.cdr"
    node = dds_node("wire_client")
    try:
        server = RawEndpoints(node, "/cf1/svc", srv_type)
        client = node.create_client(srv_type, "/cf1/svc")
        assert spin([node], client.service_is_ready, 10)
        request = types.idl_from_dict(types.service_type_names(srv_type)[0], golden_values(golden))
        assert isinstance(request, node.service_types(srv_type)[0])
        done: list[tuple[Any, str]] = []
        client.call_async(request, lambda r, why: done.append((r, why)), 5.0)
        got: list[bytes] = []
        assert spin([node], lambda: bool(got.extend(server.take()) or got), 10)
        data = got[0]
        raw = golden.read_bytes()
        assert data[:4] == raw[:4]  # CDR little-endian encapsulation
        guid, seq = int.from_bytes(data[4:12], "little"), int.from_bytes(data[12:20], "little", signed=True)
        assert (guid, seq) == (client.guid, 1)
        assert data[20 : 20 + len(raw) - 4] == raw[4:]
        assert set(data[20 + len(raw) - 4 :]) <= {0}  # only padding after the message
        # The reply comes back through the same header; the response is the plain class.
        server.reply(
            guid, seq, types.serialize(node.service_types(srv_type)[1](), types.service_type_names(srv_type)[1])
        )
        assert spin([node], lambda: bool(done), 10)
        assert done[0][1] == "" and isinstance(done[0][0], node.service_types(srv_type)[1])
    finally:
        node.shutdown()


def test_a_client_keeps_only_replies_for_its_own_guid_and_times_out(dds: Any) -> None:
    node = dds_node("guid_client")
    try:
        server = RawEndpoints(node, "/svc/sb", "std_srvs/srv/SetBool")
        client = node.create_client("std_srvs/srv/SetBool", "/svc/sb")
        req_cls, resp_cls = node.service_types("std_srvs/srv/SetBool")
        assert spin([node], client.service_is_ready, 10)
        done: list[tuple[Any, str]] = []
        client.call_async(req_cls(data=True), lambda r, why: done.append((r, why)), 5.0)
        got: list[bytes] = []
        assert spin([node], lambda: bool(got.extend(server.take()) or got), 10)
        seq = int.from_bytes(got[0][12:20], "little", signed=True)
        body = types.serialize(resp_cls(success=True, message="for someone else"), "std_srvs/srv/SetBool_Response")
        server.reply(client.guid ^ 1, seq, body)  # same sequence number, another client's guid
        assert spin([node], lambda: client.ignored == 1, 10)
        assert done == []
        server.reply(
            client.guid, seq, types.serialize(resp_cls(success=True, message="mine"), "std_srvs/srv/SetBool_Response")
        )
        assert spin([node], lambda: bool(done), 10)
        assert done[0][0].message == "mine" and done[0][1] == ""
        # A call nobody answers times out on the steady clock, once.
        t0 = time.monotonic()
        client.call_async(req_cls(data=False), lambda r, why: done.append((r, why)), 0.3)
        assert spin([node], lambda: len(done) == 2, 5)
        assert done[1][0] is None and "timed out" in done[1][1] and 0.25 <= time.monotonic() - t0 < 3
        # A reply after the timeout is ignored.
        server.reply(client.guid, 2, body)
        assert spin([node], lambda: client.ignored == 2, 10)
        assert len(done) == 2
    finally:
        node.shutdown()


def test_call_async_never_raises_and_reports_in_the_spin_thread(dds: Any) -> None:
    node = dds_node("refusals")
    try:
        req_cls, resp_cls = node.service_types("crazyflie_interfaces/srv/Land")
        lonely = node.create_client("crazyflie_interfaces/srv/Land", "/cf1/land")
        done: list[tuple[Any, str, str]] = []

        def record(r: Any, why: str) -> None:
            done.append((r, why, threading.current_thread().name))

        lonely.call_async(req_cls(height=0.04), record, 1.0)  # no server
        lonely.call_async(resp_cls(), record, 1.0)  # the wrong class
        lonely.call_async(req_cls(height=math.nan), record, 1.0)  # a NaN never leaves
        lonely.call_async(req_cls(), record, math.inf)
        lonely.call_async(req_cls(), record, 0.0)
        assert done == []  # nothing runs in the caller's thread
        result: list[Any] = []
        t = threading.Thread(target=lambda: result.append(node.spin_once(0.2)), name="spinner")
        t.start()
        t.join()
        reasons = [why for _, why, _ in done]
        assert len(done) == 5 and all(r is None for r, *_ in done)
        assert all(thread == "spinner" for *_, thread in done)
        assert "no server" in reasons[0] and "Land request" in reasons[1] and "height" in reasons[2]
        assert "finite" in reasons[3] and "> 0" in reasons[4]
        assert all(r.startswith("service /cf1/land: ") for r in reasons)
        with pytest.raises(QuadsafeError, match="unknown"):
            node.create_client("crazyflie_interfaces/srv/Nope", "/x")
        assert node.create_service("crazyflie_interfaces/srv/Nope", "/x", lambda r: r) is False
        assert node.create_service("std_srvs/srv/Empty", "bad name!", lambda r: r) is False
    finally:
        node.shutdown()


def test_service_and_client_in_one_process_graph_entry_and_shutdown(dds: Any) -> None:
    server_node, client_node = dds_node("server"), dds_node("client")
    try:
        req_cls, resp_cls = server_node.service_types("std_srvs/srv/SetBool")
        seen: list[bool] = []

        def serve(req: Any) -> Any:
            seen.append(req.data)
            if len(seen) == 2:
                raise ValueError("second call")
            return resp_cls(success=req.data, message="ok")

        assert server_node.create_service("std_srvs/srv/SetBool", "~/enable", serve)
        client = client_node.create_client("std_srvs/srv/SetBool", "/server/enable")
        assert spin([server_node, client_node], client.service_is_ready, 10)
        done: list[tuple[Any, str]] = []
        for n in (1, 2):
            client.call_async(req_cls(data=True), lambda r, why: done.append((r, why)), 5.0)
            assert spin([server_node, client_node], lambda n=n: len(done) == n, 10)
        assert (done[0][0].success, done[0][0].message) == (True, "ok")
        assert (done[1][0].success, done[1][0].message) == (False, "")  # the raise: a zero response
        # The graph entry lists the endpoints, as rmw's add_service_graph / add_client_graph do.
        svc, cli = server_node._services[0], client_node._clients[0]
        assert svc.reader_gid in server_node.entities().reader_gids
        assert svc.writer_gid in server_node.entities().writer_gids
        assert cli.writer_gid in client_node.entities().writer_gids
        assert cli.reader_gid in client_node.entities().reader_gids
        # A call pending at shutdown never reports.
        client.call_async(req_cls(data=True), lambda r, why: done.append((r, why)), 5.0)
        client_node.shutdown()
        spin([server_node], lambda: False, 0.3)
        assert len(done) == 2
    finally:
        server_node.shutdown()
        client_node.shutdown()


# ------------------------------------------------------------------ DDS backend, two processes


class ServicePeer:
    """tests/service_peer.py in a child process; JSON lines on stdout; exits when stdin closes."""

    def __init__(self, env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(REPO_ROOT / "tests" / "service_peer.py"), "--timeout", "90"],
            env=env,
            cwd=str(REPO_ROOT),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.events: queue.Queue[dict[str, Any]] = queue.Queue()
        self.stderr: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=lambda: self.stderr.extend(self.proc.stderr or []), daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout or []:
            self.events.put(json.loads(line))

    def next(self, timeout: float = 30) -> dict[str, Any]:
        try:
            return self.events.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"no event from the service peer; stderr: {self.stderr[-10:]}") from None

    def close(self) -> None:
        if self.proc.stdin:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def test_services_across_two_processes(dds: dict[str, str]) -> None:
    peer = ServicePeer(dds)
    node = dds_node("caller")
    try:
        assert peer.next() == {"event": "ready", "offered": [True, True, True, True]}
        # Straight away, before discovery has matched anything: the call waits for the server.
        params: list[tuple[dict[str, str], str]] = []
        set_remote_parameters(node, "/svc/server", {"a": 1.5, "locked": True}, lambda f, w: params.append((f, w)), 20.0)
        assert spin([node], lambda: bool(params), 25)
        assert params == [({"locked": "locked"}, "")]
        assert peer.next() == {"event": "parameters", "names": ["a", "locked"], "types": [3, 1]}
        set_bool = node.create_client("std_srvs/srv/SetBool", "/svc/set_bool")
        explode = node.create_client("std_srvs/srv/Trigger", "/svc/explode")
        arm = node.create_client("crazyflie_interfaces/srv/Arm", "/svc/arm")
        assert spin(
            [node], lambda: set_bool.service_is_ready() and explode.service_is_ready() and arm.service_is_ready(), 30
        )
        done: dict[str, tuple[Any, str]] = {}

        def call(name: str, client: Any, request: Any) -> tuple[Any, str]:
            client.call_async(request, lambda r, why: done.__setitem__(name, (r, why)), 10.0)
            assert spin([node], lambda: name in done, 15), name
            return done[name]

        r, why = call("set_bool", set_bool, node.service_types("std_srvs/srv/SetBool")[0](data=True))
        assert why == "" and (r.success, r.message) == (True, "data was True")
        assert peer.next() == {"event": "request", "service": "set_bool", "data": True}
        r, why = call("explode", explode, node.service_types("std_srvs/srv/Trigger")[0]())
        assert why == "" and (r.success, r.message) == (False, "")
        assert peer.next() == {"event": "request", "service": "explode"}
        r, why = call("arm", arm, node.service_types("crazyflie_interfaces/srv/Arm")[0](arm=True))
        assert why == "" and r.structure_needs_at_least_one_member == 0
        assert peer.next() == {"event": "request", "service": "arm", "arm": True}
        assert any("callback raised RuntimeError: boom" in line for line in peer.stderr)
    finally:
        node.shutdown()
        peer.close()


# ------------------------------------------------------------------ remote parameters


def parameter_server(node: Any, store: dict[str, Any], read_only: set[str]) -> None:
    """``/<node>/set_parameters`` and ``get_parameters`` built from create_service (what rclpy offers)."""
    set_resp = node.service_types("rcl_interfaces/srv/SetParameters")[1]
    get_resp = node.service_types("rcl_interfaces/srv/GetParameters")[1]
    result_cls = node.message("rcl_interfaces/msg/SetParametersResult")
    value_cls = node.message("rcl_interfaces/msg/ParameterValue")
    fields = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value"}
    store["_received"] = []

    def on_set(req: Any) -> Any:
        results = []
        for p in req.parameters:
            store["_received"].append((p.name, p.value.type, getattr(p.value, fields[p.value.type])))
            if p.name in read_only:
                results.append(result_cls(successful=False, reason=f"parameter '{p.name}' is read-only"))
            else:
                store[p.name] = getattr(p.value, fields[p.value.type])
                results.append(result_cls(successful=True, reason=""))
        return set_resp(results=results)

    def on_get(req: Any) -> Any:
        values = []
        for name in req.names:
            v = store.get(name)
            kind = {bool: 1, int: 2, float: 3, str: 4}.get(type(v), 0)
            pv = value_cls(type=kind)
            if kind:
                setattr(pv, fields[kind], v)
            values.append(pv)
        return get_resp(values=values)

    assert node.create_service("rcl_interfaces/srv/SetParameters", "~/set_parameters", on_set)
    assert node.create_service("rcl_interfaces/srv/GetParameters", "~/get_parameters", on_get)


def test_remote_parameters_against_a_dds_server(dds: Any) -> None:
    server, caller = dds_node("crazyflie_server"), dds_node("controller")
    try:
        store: dict[str, Any] = {}
        parameter_server(server, store, read_only={"label"})
        raw = RawEndpoints(server, "/crazyflie_server/set_parameters", "rcl_interfaces/srv/SetParameters")
        results: list[tuple[dict[str, Any], str]] = []
        values = {"flag": True, "count": -7, "gain": 0.25, "label": "cf1"}  # the golden request's values
        set_remote_parameters(caller, "/nobody", values, lambda f, why: results.append((f, why)), 1.0)
        assert spin([caller, server], lambda: bool(results), 5)
        assert "/nobody/set_parameters: no server" in results[0][1]  # after waiting 1 s for one
        assert results[0][0] == dict.fromkeys(values, results[0][1])
        set_remote_parameters(caller, "crazyflie_server", values, lambda f, why: results.append((f, why)), 5.0)
        assert spin([caller, server], lambda: len(results) == 2, 10)
        assert results[1] == ({"label": "parameter 'label' is read-only"}, "")
        assert store["_received"] == [("flag", 1, True), ("count", 2, -7), ("gain", 3, 0.25), ("label", 4, "cf1")]
        assert (store["flag"], store["count"], store["gain"]) == (True, -7, 0.25)
        # What went over the wire is rclpy's SetParameters request, byte for byte.
        golden = (GOLDEN_DIR / "services" / "rcl_interfaces__srv__SetParameters_Request.cdr").read_bytes()
        wire = raw.take()[-1]
        assert wire[:4] + wire[20 : 20 + len(golden) - 4] == golden
        assert len(caller._clients) == 2  # one client per target (/nobody, /crazyflie_server), reused
        got: list[tuple[dict[str, Any], str]] = []
        get_remote_parameters(
            caller, "/crazyflie_server", ["gain", "flag", "missing"], lambda v, why: got.append((v, why)), 5.0
        )
        assert spin([caller, server], lambda: bool(got), 10)
        assert got[0] == ({"gain": 0.25, "flag": True, "missing": None}, "")
        for bad in ({"x": math.nan}, {"x": [1, 2]}, {"x": 2**63}, {}):
            with pytest.raises(ParameterError):
                set_remote_parameters(caller, "/crazyflie_server", bad, lambda f, why: None, 1.0)
        with pytest.raises(ParameterError):
            set_remote_parameters(caller, "/bad name", {"x": 1}, lambda f, why: None, 1.0)
    finally:
        caller.shutdown()
        server.shutdown()


# ------------------------------------------------------------------ both backends (rclpy under a sourced Jazzy)


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> Iterator[str]:
    with backend_env(request.param):
        yield request.param


def test_service_round_trip_timeout_and_shutdown_on_each_backend(backend: str) -> None:
    server = create_node("srv_host", argv=["test"], backend=backend)
    caller = create_node("srv_caller", argv=["test"], backend=backend)
    try:
        req_cls, resp_cls = server.service_types("std_srvs/srv/SetBool")
        assert server.create_service(
            "std_srvs/srv/SetBool", "/rt/enable", lambda r: resp_cls(success=r.data, message=str(r.data))
        )
        assert server.create_service("std_srvs/srv/SetBool", "/rt/broken", lambda r: 1 / 0)
        assert server.create_trigger_service("/rt/go", lambda: (True, "going"))
        client = caller.create_client("std_srvs/srv/SetBool", "/rt/enable")
        broken = caller.create_client("std_srvs/srv/SetBool", "/rt/broken")
        go = caller.create_client("std_srvs/srv/Trigger", "/rt/go")
        assert spin(
            [server, caller],
            lambda: client.service_is_ready() and broken.service_is_ready() and go.service_is_ready(),
            20,
        )
        done: list[tuple[Any, str]] = []
        client.call_async(req_cls(data=True), lambda r, why: done.append((r, why)), 10.0)
        broken.call_async(req_cls(data=True), lambda r, why: done.append((r, why)), 10.0)
        go.call_async(caller.service_types("std_srvs/srv/Trigger")[0](), lambda r, why: done.append((r, why)), 10.0)
        assert spin([server, caller], lambda: len(done) == 3, 20)
        answers = sorted((r.success, r.message, why) for r, why in done)
        assert answers == [(False, "", ""), (True, "True", ""), (True, "going", "")]
        # The server stops spinning: the call times out (steady clock), exactly once.
        t0 = time.monotonic()
        client.call_async(req_cls(data=False), lambda r, why: done.append((r, why)), 0.4)
        assert spin([caller], lambda: len(done) == 4, 10)
        assert done[3][0] is None and "timed out" in done[3][1] and time.monotonic() - t0 >= 0.35
        spin([caller], lambda: False, 0.3)
        assert len(done) == 4
        # Pending at shutdown: no report, no error.
        client.call_async(req_cls(data=False), lambda r, why: done.append((r, why)), 5.0)
        caller.shutdown()
        assert len(done) == 4
    finally:
        caller.shutdown()
        server.shutdown()


def test_remote_parameters_against_a_real_rclpy_node() -> None:
    """The rclpy backend sets and reads a plain rclpy node's declared parameters (its own services)."""
    with backend_env("rclpy"):
        import rclpy
        from rcl_interfaces.msg import ParameterDescriptor

        caller = create_node("param_caller", argv=["test"], backend="rclpy")
        target = rclpy.create_node("param_target")
        try:
            target.declare_parameter("gain", 1.0)
            target.declare_parameter("flag", False)
            target.declare_parameter("label", "x", ParameterDescriptor(read_only=True))

            def spin_both(until: Callable[[], bool], timeout: float) -> bool:
                deadline = time.monotonic() + timeout
                while time.monotonic() < deadline:
                    rclpy.spin_once(target, timeout_sec=0.005)
                    caller.spin_once(0.005)
                    if until():
                        return True
                return False

            results: list[tuple[dict[str, str], str]] = []
            # No wait for discovery here: the first call waits for the server itself.
            values = {"gain": 0.5, "flag": True, "label": "y", "count": 3}
            set_remote_parameters(caller, "/param_target", values, lambda f, why: results.append((f, why)), 10.0)
            assert spin_both(lambda: bool(results), 20)
            failures, why = results[0]
            assert why == "" and set(failures) == {"label", "count"}, results
            assert target.get_parameter("gain").value == 0.5 and target.get_parameter("flag").value is True
            got: list[tuple[dict[str, Any], str]] = []
            get_remote_parameters(caller, "/param_target", ["gain", "label"], lambda v, w: got.append((v, w)), 10.0)
            assert spin_both(lambda: bool(got), 20)
            assert got[0] == ({"gain": 0.5, "label": "x"}, "")
            get_remote_parameters(caller, "/param_target", ["gain", "nope"], lambda v, w: got.append((v, w)), 10.0)
            assert spin_both(lambda: len(got) == 2, 20)
            assert got[1][0] == {} and "not declared" in got[1][1]
        finally:
            target.destroy_node()
            caller.shutdown()
