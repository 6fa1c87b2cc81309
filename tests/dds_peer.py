"""A child process for the multi-process DDS tests: one role per invocation, JSON events on stdout.

Roles (``python tests/dds_peer.py ROLE [options] [--ros-args ...]``):

  pub       publish PoseStamped seq 0..N-1 (header.stamp.sec = seq, pose.position.x = seq / 2)
  sub       subscribe, print every message, exit after --count messages
  badpub    a foreign writer (raw cyclonedds, not our publisher) sending a NaN pose, a
            sample with invalid UTF-8 in frame_id, then a good pose, in rounds
  inspect   print the QoS/type/user data a publication on --topic offers (DCPSPublication)
  graph     print the nodes announced on ros_discovery_info until --expect is seen
  params    declare parameters from --declare JSON, print their values, spin once
  clockpub  publish /clock from --start in --step increments at --rate Hz
  simtimer  a node with use_sim_time; a timer of --period s prints sim and wall time
  spin      a node publishing from a timer inside spin(); prints "stopped" when spin returns

Every role exits by itself (count reached, --timeout, or the peer it serves going away);
the tests wait on these events instead of sleeping.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport import create_node, qos
from quadsafe_ros.transport.messages.types import to_dict

POSE = "geometry_msgs/msg/PoseStamped"


def emit(event: str, **data: Any) -> None:
    sys.stdout.write(json.dumps({"event": event, **data}) + "\n")
    sys.stdout.flush()


def profile(name: str, depth: int | None) -> qos.QosProfile:
    base = {
        "default": qos.DEFAULT,
        "sensor": qos.SENSOR_DATA,
        "latched": qos.LATCHED,
        "clock": qos.CLOCK,
    }[name]
    return base.with_depth(depth) if depth else base


def pose(node: Any, seq: int, frame: str = "world") -> Any:
    msg = node.message(POSE)()
    msg.header.stamp.sec = seq
    msg.header.frame_id = frame
    msg.pose.position.x = seq / 2
    msg.pose.orientation.w = 1.0
    return msg


def role_pub(a: argparse.Namespace, ros: list[str]) -> int:
    node = create_node(a.name, argv=["peer", *ros])
    pub = node.create_publisher(a.type, a.topic, profile(a.qos, a.depth))
    emit("ready", topic=pub.topic)
    deadline = time.monotonic() + a.timeout
    if a.wait_match:
        while pub.get_subscription_count() < a.wait_match:
            node.spin_once(0.05)
            if time.monotonic() > deadline:
                emit("timeout", where="match")
                return 2
        emit("matched", count=pub.get_subscription_count())
    if a.start_file:
        # The test creates this file once the subscriber reports its side matched too.
        from pathlib import Path

        while not Path(a.start_file).exists():
            node.spin_once(0.02)
            if time.monotonic() > deadline:
                emit("timeout", where="start file")
                return 2
    period = 1.0 / a.rate
    next_t = time.monotonic()
    for seq in range(a.count):
        pub.publish(pose(node, seq))
        emit("published", seq=seq)
        next_t += period
        while time.monotonic() < next_t:
            node.spin_once(max(0.0, next_t - time.monotonic()))
    acked = pub.wait_for_all_acked(30.0) if a.qos != "sensor" else True
    emit("done", acked=acked)
    # Stay up (latched data lives in this writer) until the readers we served have gone,
    # or until the test terminates us.
    had = a.wait_match > 0 or pub.get_subscription_count() > 0
    while time.monotonic() < deadline:
        node.spin_once(0.05)
        n = pub.get_subscription_count()
        had = had or n > 0
        if a.until_unmatched and had and n == 0:
            break
    node.shutdown()
    return 0


def role_sub(a: argparse.Namespace, ros: list[str]) -> int:
    node = create_node(a.name, argv=["peer", *ros])
    got: list[Any] = []

    def on_msg(msg: Any) -> None:
        got.append(msg)
        emit("msg", data=to_dict(msg), wall=time.time())

    sub = node.create_subscription(a.type, a.topic, on_msg, profile(a.qos, a.depth))
    emit("ready", topic=sub.topic)
    deadline = time.monotonic() + a.timeout
    matched = False
    if a.expect_incompatible:
        # DDS-level status (test-only): the writer was discovered and refused on QoS grounds.
        while time.monotonic() < deadline:
            node.spin_once(0.05)
            status = sub.reader.get_requested_incompatible_qos_status()
            if status.total_count > 0:
                emit("incompatible", count=status.total_count, matched=sub.get_publisher_count())
                break
    while len(got) < a.count and time.monotonic() < deadline:
        node.spin_once(0.05)
        if not matched and sub.get_publisher_count() > 0:
            matched = True
            emit("matched")
    if a.wait_unmatched:
        # The writer leaving makes DDS deliver an invalid "no writers" sample: it must not
        # reach the callback.
        while sub.get_publisher_count() > 0 and time.monotonic() < deadline:
            node.spin_once(0.05)
        emit("unmatched", publishers=sub.get_publisher_count())
    # A short grace period shows nothing extra (e.g. a second latched sample) arrives.
    end = time.monotonic() + a.grace
    while time.monotonic() < end:
        node.spin_once(0.05)
    emit("exit", received=len(got))
    node.shutdown()
    return 0 if len(got) >= a.count else 3


def role_badpub(a: argparse.Namespace, ros: list[str]) -> int:
    # A foreign peer built on raw cyclonedds, so that our publisher's own NaN guard is not
    # what stops the bad samples: the subscriber must.
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic

    from quadsafe_ros.transport.backends.dds_backend import dds_qos
    from quadsafe_ros.transport.domain import domain_id_from_env
    from quadsafe_ros.transport.messages.types import idl_class

    class BadStr(str):
        """A str whose UTF-8 encoding is invalid: the reader's decode must fail."""

        __slots__ = ()

        def encode(self, *_: Any, **__: Any) -> bytes:  # type: ignore[override]
            return b"\xff\xfe\xfd"

    cls = idl_class(POSE)
    dp = DomainParticipant(domain_id_from_env())
    topic = Topic(dp, "rt" + a.topic, cls)
    writer = DataWriter(dp, topic, qos=dds_qos(profile(a.qos, a.depth), POSE, writer=True))
    emit("ready")
    deadline = time.monotonic() + a.timeout
    had = False
    seq = 0
    while time.monotonic() < deadline:
        n = len(writer.get_matched_subscriptions())
        had = had or n > 0
        if had and n == 0:
            break
        if n:
            nan = cls()
            nan.header.stamp.sec = 1000 + seq
            nan.pose.position.x = math.nan
            writer.write(nan)
            bad = cls()
            bad.header.stamp.sec = 2000 + seq
            bad.header.frame_id = BadStr("xyz")
            writer.write(bad)
            good = cls()
            good.header.stamp.sec = seq
            good.pose.position.x = seq / 2
            good.pose.orientation.w = 1.0
            writer.write(good)
            emit("round", seq=seq)
            seq += 1
        time.sleep(0.1)
    emit("exit", rounds=seq)
    return 0


def _policy_dict(qos: Any) -> dict[str, Any]:
    from cyclonedds.qos import Policy

    out: dict[str, Any] = {}
    rel = qos[Policy.Reliability]
    out["reliability"] = "reliable" if isinstance(rel, Policy.Reliability.Reliable) else "best_effort"
    out["durability"] = (
        "transient_local"
        if qos[Policy.Durability] == Policy.Durability.TransientLocal
        else ("volatile" if qos[Policy.Durability] == Policy.Durability.Volatile else repr(qos[Policy.Durability]))
    )
    hist = qos[Policy.History]
    out["history_depth"] = getattr(hist, "depth", None)
    ud = qos[Policy.Userdata]
    out["user_data"] = ud.data.decode() if ud is not None else None
    ds = qos[Policy.DurabilityService]
    out["durability_service_depth"] = getattr(ds.history, "depth", None) if ds is not None else None
    dl = qos[Policy.Deadline]
    out["deadline"] = dl.deadline if dl is not None else None
    ls = qos[Policy.Lifespan]
    out["lifespan"] = ls.lifespan if ls is not None else None
    lv = qos[Policy.Liveliness]
    out["liveliness"] = type(lv).__name__ if lv is not None else None
    out["liveliness_lease"] = getattr(lv, "lease_duration", None)
    return out


def role_inspect(a: argparse.Namespace, ros: list[str]) -> int:
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.util import duration

    from quadsafe_ros.transport.domain import domain_id_from_env

    dp = DomainParticipant(domain_id_from_env())
    reader = BuiltinDataReader(dp, BuiltinTopicDcpsPublication)
    emit("ready")
    deadline = time.monotonic() + a.timeout
    while time.monotonic() < deadline:
        for ep in reader.take(N=64):
            if getattr(ep, "topic_name", None) == a.topic:
                emit(
                    "publication",
                    topic=ep.topic_name,
                    type=ep.type_name,
                    qos=_policy_dict(ep.qos),
                    infinity=duration(infinite=True),
                )
                return 0
        time.sleep(0.05)
    emit("timeout")
    return 2


def role_graph(a: argparse.Namespace, ros: list[str]) -> int:
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from quadsafe_ros.transport import discovery
    from quadsafe_ros.transport.domain import domain_id_from_env
    from quadsafe_ros.transport.messages.types import idl_class

    dp = DomainParticipant(domain_id_from_env())
    topic = Topic(dp, discovery.DISCOVERY_TOPIC, idl_class(discovery.DISCOVERY_TYPE))
    reader = DataReader(dp, topic, qos=discovery.discovery_qos(writer=False))
    emit("ready")
    deadline = time.monotonic() + a.timeout
    while time.monotonic() < deadline:
        for s in reader.take(N=64):
            if not s.sample_info.valid_data:
                continue
            nodes = [
                {
                    "namespace": n.node_namespace,
                    "name": n.node_name,
                    "readers": len(n.reader_gid_seq),
                    "writers": len(n.writer_gid_seq),
                }
                for n in s.node_entities_info_seq
            ]
            emit("nodes", gid=bytes(s.gid.data).hex(), nodes=nodes)
            fqns = {("" if n["namespace"] == "/" else n["namespace"]) + "/" + n["name"] for n in nodes}
            if a.expect in fqns:
                return 0
        time.sleep(0.05)
    emit("timeout")
    return 2


def role_params(a: argparse.Namespace, ros: list[str]) -> int:
    try:
        node = create_node(a.name, namespace=a.namespace, argv=["peer", *ros])
        spec = json.loads(a.declare)
        values = {k: node.declare_parameter(k, v, f"test parameter {k}") for k, v in spec.items()}
        values["use_sim_time"] = node.get_parameter("use_sim_time")
        emit("node", fqn=node.fully_qualified_name, name=node.name, namespace=node.namespace)
        emit("values", values=values)
        node.spin_once(0.0)
    except QuadsafeError as exc:
        emit("error", message=str(exc))
        return 4
    emit("ok")
    # Stay visible in the graph until the test is done with us.
    deadline = time.monotonic() + a.timeout
    while time.monotonic() < deadline and node.ok():
        node.spin_once(0.1)
    node.shutdown()
    return 0


def role_clockpub(a: argparse.Namespace, ros: list[str]) -> int:
    node = create_node(a.name, argv=["peer", *ros])
    pub = node.create_publisher("rosgraph_msgs/msg/Clock", "/clock", qos.DEFAULT.with_depth(1))
    emit("ready")
    deadline = time.monotonic() + a.timeout
    while pub.get_subscription_count() < 1:
        node.spin_once(0.05)
        if time.monotonic() > deadline:
            emit("timeout")
            return 2
    cls = node.message("rosgraph_msgs/msg/Clock")
    t = a.start
    period = 1.0 / a.rate
    had = True
    while time.monotonic() < deadline:
        msg = cls()
        msg.clock = node.time_msg(t)
        pub.publish(msg)
        t = round(t + a.step, 9)
        node.spin_once(period)
        n = pub.get_subscription_count()
        if had and n == 0:
            break
    emit("exit", last=t)
    return 0


def role_simtimer(a: argparse.Namespace, ros: list[str]) -> int:
    node = create_node(a.name, argv=["peer", *ros])
    fires: list[float] = []

    def tick() -> None:
        fires.append(node.now())
        emit("fire", sim=node.now(), wall=time.monotonic())

    node.create_timer(a.period, tick)
    emit("ready", use_sim_time=node.get_parameter("use_sim_time"))
    deadline = time.monotonic() + a.timeout
    while len(fires) < a.fires and time.monotonic() < deadline:
        node.spin_once(0.05)
    emit("exit", fires=len(fires))
    node.shutdown()
    return 0 if len(fires) >= a.fires else 3


def role_spin(a: argparse.Namespace, ros: list[str]) -> int:
    node = create_node(a.name, argv=["peer", *ros])
    pub = node.create_publisher(POSE, a.topic, profile(a.qos, a.depth))
    ticks = [0]

    def tick() -> None:
        ticks[0] += 1
        pub.publish(pose(node, ticks[0]))
        if ticks[0] == 3:
            emit("spinning")

    node.create_timer(1.0 / a.rate, tick)
    node.spin()  # returns on SIGTERM / Ctrl-C
    emit("stopped", ticks=ticks[0], ok=node.ok())
    return 0


ROLES = {
    "pub": role_pub,
    "sub": role_sub,
    "badpub": role_badpub,
    "inspect": role_inspect,
    "graph": role_graph,
    "params": role_params,
    "clockpub": role_clockpub,
    "simtimer": role_simtimer,
    "spin": role_spin,
}


def main(argv: list[str]) -> int:
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        own, ros = argv[:i], argv[i:]
    else:
        own, ros = argv, []
    p = argparse.ArgumentParser()
    p.add_argument("role", choices=sorted(ROLES))
    p.add_argument("--name", default="peer")
    p.add_argument("--namespace", default="")
    p.add_argument("--type", default=POSE)
    p.add_argument("--topic", default="/test/pose")
    p.add_argument("--qos", default="default", choices=["default", "sensor", "latched", "clock"])
    p.add_argument("--depth", type=int, default=0)
    p.add_argument("--count", type=int, default=10)
    p.add_argument("--rate", type=float, default=50.0)
    p.add_argument("--wait-match", type=int, default=0)
    p.add_argument("--until-unmatched", action="store_true")
    p.add_argument("--start-file", default="")
    p.add_argument("--expect-incompatible", action="store_true")
    p.add_argument("--wait-unmatched", action="store_true")
    p.add_argument("--timeout", type=float, default=60.0)
    p.add_argument("--grace", type=float, default=0.0)
    p.add_argument("--expect", default="")
    p.add_argument("--declare", default="{}")
    p.add_argument("--start", type=float, default=1.0)
    p.add_argument("--step", type=float, default=0.1)
    p.add_argument("--period", type=float, default=0.5)
    p.add_argument("--fires", type=int, default=3)
    a = p.parse_args(own)
    return ROLES[a.role](a, ros)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
