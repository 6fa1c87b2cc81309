"""The DDS backend between real processes over Cyclone DDS on loopback.

Each test gets its own ROS_DOMAIN_ID and a Cyclone config pinned to 127.0.0.1
(tests/dds_helpers.py); the peers are ``tests/dds_peer.py`` processes. Tests wait for
events (discovery, matching, data) with generous timeouts instead of sleeping, so a
loaded 2-core machine only makes them slower, never wrong.

What is checked against real ROS 2 Jazzy: the QoS each publisher offers on the wire
(read back from DDS discovery) equals ``ros2 topic info -v`` of real rclpy publishers
(tests/data/ros2_golden/qos), the DDS type name and the USER_DATA type hash equal Jazzy's.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest
from dds_helpers import GOLDEN_DIR, Peer, dds_domain

pytestmark = [pytest.mark.dds, pytest.mark.timeout(240)]

POSE_HASH = json.loads((GOLDEN_DIR / "index.json").read_text())["type_hashes"]["geometry_msgs/msg/PoseStamped"]
INFINITY = 2**63 - 1  # DDS_INFINITY in nanoseconds


@pytest.fixture
def env() -> Iterator[dict[str, str]]:
    with dds_domain() as e:
        yield e


@pytest.fixture
def spawn(env: dict[str, str]) -> Iterator:
    started: list[Peer] = []

    def start(*args: str, name: str = "peer") -> Peer:
        p = Peer(env, *args, name=name)
        started.append(p)
        return p

    yield start
    for p in started:
        p.kill()


def seqs(peer: Peer) -> list[int]:
    return [e["data"]["header"]["stamp"]["sec"] for e in peer.all("msg")]


def golden_qos(file: str) -> dict[str, str]:
    return dict(re.findall(r"^\s+([A-Za-z ()]+?):\s+(.+)$", (GOLDEN_DIR / "qos" / file).read_text(), flags=re.M))


def assert_wire_qos_matches_golden(publication: dict, golden_file: str) -> None:
    g = golden_qos(golden_file)
    q = publication["qos"]
    assert publication["type"] == "geometry_msgs::msg::dds_::PoseStamped_"
    assert q["user_data"] == f"typehash={POSE_HASH};"
    assert q["reliability"].upper() == g["Reliability"]
    assert q["durability"].upper() == g["Durability"]
    assert f"KEEP_LAST ({q['history_depth']})" == g["History (Depth)"]
    assert q["deadline"] == q["lifespan"] == q["liveliness_lease"] == INFINITY  # "Infinite"
    assert q["liveliness"] == "Liveliness.Automatic" and g["Liveliness"] == "AUTOMATIC"
    if q["durability"] == "transient_local":
        # Without a durability service of the same depth late joiners get one old sample.
        assert q["durability_service_depth"] == q["history_depth"]


@pytest.mark.parametrize(
    ("qos", "golden"),
    [
        ("default", "cf1_odom_default.txt"),
        ("sensor", "cf1_pose_sensor_data.txt"),
        ("latched", "path_transient_local.txt"),
    ],
)
def test_presets_on_the_wire_equal_real_rclpy_publishers(spawn, qos: str, golden: str) -> None:
    """What our writer offers in DDS discovery is what `ros2 topic info -v` showed for rclpy."""
    pub = spawn(
        "pub",
        "--topic",
        "pose",
        "--qos",
        qos,
        "--count",
        "1",
        "--timeout",
        "90",
        "--ros-args",
        "-r",
        "__ns:=/cf1",
        name="pub",
    )
    inspect = spawn("inspect", "--topic", "rt/cf1/pose", name="inspect")
    assert_wire_qos_matches_golden(inspect.wait_event("publication"), golden)
    pub.kill()


def test_reliable_delivery_is_complete_and_in_order(spawn, env) -> None:
    """Reliable + keep-last deeper than the burst: nothing lost, duplicated or reordered.

    (With keep-last 10 a reader stalled for 10 samples loses the oldest: that is ROS's
    semantics too, so the guarantee tested here needs the depth to cover the burst.)
    """
    go = Path(env["QUADSAFE_TEST_TMP"]) / "go"
    sub = spawn(
        "sub",
        "--topic",
        "/cf1/odom_test",
        "--depth",
        "64",
        "--count",
        "40",
        "--timeout",
        "150",
        "--name",
        "listener",
        name="sub",
    )
    sub.wait_event("ready")
    pub = spawn(
        "pub",
        "--topic",
        "odom_test",
        "--depth",
        "64",
        "--count",
        "40",
        "--rate",
        "200",
        "--wait-match",
        "1",
        "--start-file",
        str(go),
        "--until-unmatched",
        "--timeout",
        "150",
        "--name",
        "talker",
        "--ros-args",
        "-r",
        "__ns:=/cf1",
        name="pub",
    )
    pub.wait_event("matched")
    sub.wait_event("matched")
    go.touch()
    code = sub.finish(180)
    assert code == 0, (code, seqs(sub))
    assert seqs(sub) == list(range(40))
    assert [e["data"]["pose"]["position"]["x"] for e in sub.all("msg")] == [i / 2 for i in range(40)]
    assert pub.finish(120) == 0
    assert pub.all("done")[0]["acked"] is True


def test_a_writer_leaving_delivers_no_phantom_message(spawn) -> None:
    """DDS hands the reader an invalid "no writers" sample when the writer goes: filtered out."""
    sub = spawn(
        "sub",
        "--topic",
        "/cf1/pose",
        "--count",
        "5",
        "--wait-unmatched",
        "--grace",
        "0.5",
        "--timeout",
        "150",
        name="sub",
    )
    sub.wait_event("ready")
    pub = spawn("pub", "--topic", "/cf1/pose", "--count", "5", "--wait-match", "1", "--timeout", "3", name="pub")
    assert pub.finish(120) == 0
    assert sub.finish(150) == 0
    assert sub.wait_event("unmatched")["publishers"] == 0
    assert seqs(sub) == [0, 1, 2, 3, 4]
    assert sub.wait_event("exit")["received"] == 5


def test_sensor_data_profile_is_best_effort_and_ordered(spawn) -> None:
    sub = spawn("sub", "--topic", "/cf1/pose", "--qos", "sensor", "--count", "20", "--timeout", "150", name="sub")
    sub.wait_event("ready")
    pub = spawn(
        "pub",
        "--topic",
        "/cf1/pose",
        "--qos",
        "sensor",
        "--count",
        "100000",
        "--rate",
        "100",
        "--wait-match",
        "1",
        "--until-unmatched",
        "--timeout",
        "150",
        name="pub",
    )
    assert sub.finish(180) == 0
    got = seqs(sub)
    assert len(got) >= 20
    assert got == sorted(set(got))  # best effort may drop, never duplicates or reorders
    pub.kill()


def test_best_effort_writer_never_reaches_a_reliable_reader(spawn) -> None:
    """The DDS request/offered rule ROS reports as "incompatible QoS: RELIABILITY"."""
    pub = spawn(
        "pub",
        "--topic",
        "/cf1/pose",
        "--qos",
        "sensor",
        "--count",
        "100000",
        "--rate",
        "50",
        "--timeout",
        "90",
        name="pub",
    )
    pub.wait_event("ready")
    sub = spawn(
        "sub",
        "--topic",
        "/cf1/pose",
        "--qos",
        "default",
        "--count",
        "0",
        "--grace",
        "1.0",
        "--timeout",
        "90",
        "--expect-incompatible",
        name="sub",
    )
    ev = sub.wait_event("incompatible", 90)
    assert ev["matched"] == 0
    sub.finish(60)
    assert sub.all("msg") == []
    pub.kill()


def test_latched_topic_serves_the_last_sample_to_a_late_joiner(spawn) -> None:
    pub = spawn(
        "pub",
        "--topic",
        "/quadsafe/path",
        "--qos",
        "latched",
        "--count",
        "3",
        "--timeout",
        "120",
        name="pub",
    )
    pub.wait_event("done")  # all three published before anyone listened
    late = spawn(
        "sub",
        "--topic",
        "/quadsafe/path",
        "--qos",
        "latched",
        "--count",
        "1",
        "--grace",
        "1.5",
        "--timeout",
        "150",
        name="late",
    )
    assert late.finish(120) == 0
    assert seqs(late) == [2]  # exactly the last one, nothing older
    pub.kill()


def test_latched_depth_is_honoured_by_the_durability_service(spawn) -> None:
    pub = spawn(
        "pub",
        "--topic",
        "/quadsafe/tube",
        "--qos",
        "latched",
        "--depth",
        "3",
        "--count",
        "5",
        "--timeout",
        "120",
        name="pub",
    )
    pub.wait_event("done")
    late = spawn(
        "sub",
        "--topic",
        "/quadsafe/tube",
        "--qos",
        "latched",
        "--depth",
        "3",
        "--count",
        "3",
        "--grace",
        "1.5",
        "--timeout",
        "150",
        name="late",
    )
    assert late.finish(120) == 0
    assert seqs(late) == [2, 3, 4]
    pub.kill()


def test_malformed_and_non_finite_samples_are_dropped_and_logged(spawn) -> None:
    sub = spawn("sub", "--topic", "/cf1/pose", "--count", "3", "--timeout", "120", name="sub")
    sub.wait_event("ready")
    bad = spawn("badpub", "--topic", "/cf1/pose", "--timeout", "120", name="badpub")
    assert sub.finish(120) == 0  # the process kept running and exited normally
    got = seqs(sub)
    assert len(got) == 3 and all(s < 1000 for s in got), got  # only the good poses
    log = "\n".join(sub.stderr_lines)
    assert re.search(r"dropped message on /cf1/pose: non-finite value in field pose\.position\.x", log), log
    assert re.search(
        r"dropped message on /cf1/pose: cannot deserialise \d+ bytes as geometry_msgs/msg/PoseStamped", log
    )
    assert "Traceback" not in log
    bad.finish(60)


def test_parameter_file_overrides_and_remaps_reach_the_node(spawn, env, tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n    rate: 50\n"
        "/cf1/ctl:\n  ros__parameters:\n    gains:\n      kp: 0.05\n    frame: map\n    limits: [1.0, 2.0]\n"
    )
    declare = json.dumps({"rate": 10, "gains.kp": 0.01, "frame": "world", "limits": [0.0], "armed": False})
    node = spawn(
        "params",
        "--name",
        "controller",
        "--declare",
        declare,
        "--timeout",
        "90",
        "--ros-args",
        "-r",
        "__ns:=/cf1",
        "-r",
        "__node:=ctl",
        "--params-file",
        str(params),
        "-p",
        "armed:=true",
        "-p",
        "use_sim_time:=false",
        name="params",
    )
    assert node.wait_event("node") == {"event": "node", "fqn": "/cf1/ctl", "name": "ctl", "namespace": "/cf1"}
    assert node.wait_event("values")["values"] == {
        "rate": 50,
        "gains.kp": 0.05,
        "frame": "map",
        "limits": [1.0, 2.0],
        "armed": True,
        "use_sim_time": False,
    }
    node.wait_event("ok")
    # `ros2 node list` reads ros_discovery_info: the node is there under its remapped name.
    graph = spawn("graph", "--expect", "/cf1/ctl", name="graph")
    assert graph.finish(90) == 0
    node.kill()


@pytest.mark.parametrize(
    ("ros_args", "message"),
    [
        (["-p", "rat:=5"], r"parameter 'rat' \(-p rat\): node /peer has no such parameter"),
        (["-p", "rate:=5.0"], r"parameter 'rate' of /peer: expects type integer but -p rate gives 5.0 of type double"),
    ],
)
def test_bad_parameters_stop_the_node_with_a_clear_error(spawn, ros_args: list[str], message: str) -> None:
    node = spawn("params", "--declare", json.dumps({"rate": 10}), "--ros-args", *ros_args, name="params")
    assert re.search(message, node.wait_event("error")["message"])
    assert node.finish(60) == 4


def test_sim_time_timers_follow_clock(spawn) -> None:
    """With use_sim_time a 0.5 s timer fires every 0.5 s of /clock time, not of wall time."""
    timer = spawn(
        "simtimer",
        "--period",
        "0.5",
        "--fires",
        "4",
        "--timeout",
        "120",
        "--ros-args",
        "-p",
        "use_sim_time:=true",
        name="simtimer",
    )
    assert timer.wait_event("ready")["use_sim_time"] is True
    # /clock advances 0.2 s of sim time per message at 50 Hz: sim runs 10x faster than wall.
    clock = spawn("clockpub", "--start", "100.0", "--step", "0.2", "--rate", "50", "--timeout", "120", name="clock")
    assert timer.finish(120) == 0
    fires = timer.all("fire")
    sims = [f["sim"] for f in fires]
    step, period = 0.2, 0.5
    assert len(sims) >= 4 and all(s >= 100.0 for s in sims)
    for s in sims:  # only at instants /clock published (100.0 + k * step)
        assert abs((s - 100.0) / step - round((s - 100.0) / step)) < 1e-6, s
    # The timer was armed at the first /clock it saw (t0, on the grid, unknown to us
    # since best-effort samples sent before discovery completed are lost). Fire k comes
    # at the first /clock instant >= t0 + k * period: once per period of sim time.
    candidates = [100.0 + step * j for j in range(round((sims[0] - period - 100.0) / step) + 2)]
    assert any(all(math.floor((s - t0) / period + 1e-9) == k + 1 for k, s in enumerate(sims)) for t0 in candidates), (
        sims
    )
    gaps = [b - a for a, b in itertools.pairwise(sims)]
    assert all(period - step - 1e-6 <= g <= period + step + 1e-6 for g in gaps), sims
    wall = fires[-1]["wall"] - fires[0]["wall"]
    # Faster than real time, so these timers cannot be running on the wall clock.
    assert wall < sims[-1] - sims[0], (wall, sims)
    clock.kill()


def test_spin_returns_cleanly_on_sigterm(spawn) -> None:
    node = spawn("spin", "--topic", "/cf1/pose", "--rate", "50", name="spin")
    node.wait_event("spinning")
    node.proc.send_signal(signal.SIGTERM)
    assert node.finish(60) == 0
    stopped = node.wait_event("stopped")
    assert stopped["ticks"] >= 3 and stopped["ok"] is True  # still usable: a last message may go out
