"""DDS transport benchmark: one-way latency and throughput of a PoseStamped between two processes.

    python -m benchmarks.bench_dds [--quick] [--duration S] [--rates 100 500] [--qos default sensor]

For each QoS profile (ROS default: reliable keep-last 10; sensor data: best effort
keep-last 5) and each rate, two child processes talk through our DDS backend
(``create_node(backend="dds")``, topic ``rt/bench/pose``, the same code path the
nodes use, serialisation and callback dispatch included):

- the publisher waits until it sees the subscriber, publishes 0.5 s of warm-up
  messages, then ``rate * duration`` messages paced like a ROS timer (a late tick
  fires once, without a catch-up burst), each
  stamped in ``header.stamp`` with the wall clock just before ``publish()``
  (``pose.position.x`` = sequence number);
- the subscriber stamps each callback with the same wall clock (one machine, one
  CLOCK_REALTIME), so latency = receive - send is the one-way delay from publish()
  to the callback.

Printed per case: messages sent / received / lost (best effort may drop; reliable
must not), the achieved publish and receive rates, and latency median, p99 and max.
Cyclone is pinned to loopback (127.0.0.1, no multicast) unless CYCLONEDDS_URI is set.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._machine import describe_run

POSE = "geometry_msgs/msg/PoseStamped"
TOPIC = "/bench/pose"
WARMUP_S = 0.5
# Clear of the test suite's domains (30..99) and of a user's default graph (0).
DEFAULT_DOMAIN = 29

from quadsafe_ros.transport.loopback import CYCLONE_LOOPBACK_XML  # noqa: E402


def _profile(name: str) -> Any:
    from quadsafe_ros.transport import qos

    return {"default": qos.DEFAULT, "sensor": qos.SENSOR_DATA}[name]


def _emit(**data: Any) -> None:
    sys.stdout.write(json.dumps(data) + "\n")
    sys.stdout.flush()


# --------------------------------------------------------------------------- child roles


def role_pub(a: argparse.Namespace) -> int:
    from quadsafe_ros.transport import create_node

    node = create_node("bench_pub", argv=["bench_pub"], backend="dds")
    pub = node.create_publisher(POSE, TOPIC, _profile(a.profile))
    msg = node.message(POSE)()
    msg.header.frame_id = "world"
    msg.pose.orientation.w = 1.0
    deadline = time.monotonic() + a.timeout
    while pub.get_subscription_count() < 1:
        node.spin_once(0.02)
        if time.monotonic() > deadline:
            _emit(event="error", where="no subscriber matched")
            return 2
    period = 1.0 / a.rate
    warmup = round(WARMUP_S * a.rate)
    sent_ns: list[int] = []
    t_next = time.monotonic()
    for seq in range(-warmup, a.count):
        now = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
        msg.pose.position.x = float(seq)
        pub.publish(msg)
        if seq >= 0:
            sent_ns.append(now)
        # Like a ROS timer: a late tick fires once, it does not burst to catch up (a burst of
        # back-to-back samples would overflow the subscriber's keep-last queue and read as loss).
        t_next = max(t_next + period, time.monotonic())
        delay = t_next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    acked = pub.wait_for_all_acked(30.0) if a.profile == "default" else True
    span = (sent_ns[-1] - sent_ns[0]) / 1e9 if len(sent_ns) > 1 else 0.0
    _emit(event="done", sent=len(sent_ns), rate=(len(sent_ns) - 1) / span if span > 0 else 0.0, acked=acked)
    # Stay matched until the subscriber has everything and leaves (it reports first).
    while pub.get_subscription_count() > 0 and time.monotonic() < deadline:
        node.spin_once(0.05)
    node.shutdown()
    return 0


def role_sub(a: argparse.Namespace) -> int:
    from quadsafe_ros.transport import create_node

    node = create_node("bench_sub", argv=["bench_sub"], backend="dds")
    seqs: list[int] = []
    lat_ns: list[int] = []
    recv_ns: list[int] = []

    def on_pose(msg: Any) -> None:
        now = time.time_ns()
        seq = int(msg.pose.position.x)
        if seq < 0:
            return  # warm-up
        seqs.append(seq)
        recv_ns.append(now)
        lat_ns.append(now - (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec))

    sub = node.create_subscription(POSE, TOPIC, on_pose, _profile(a.profile))
    _emit(event="ready")
    deadline = time.monotonic() + a.timeout
    matched = False
    # Until the publisher's last message (or it went away, or the timeout).
    while time.monotonic() < deadline:
        node.spin_once(0.05)
        n = sub.get_publisher_count()
        matched = matched or n > 0
        if (seqs and seqs[-1] == a.count - 1) or (matched and n == 0):
            break
    # A best-effort last message may be lost: spin a moment for stragglers.
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        node.spin_once(0.05)
    node.shutdown()
    span = (recv_ns[-1] - recv_ns[0]) / 1e9 if len(recv_ns) > 1 else 0.0
    lat = np.asarray(lat_ns, dtype=float) / 1e6
    _emit(
        event="result",
        received=len(seqs),
        in_order=seqs == sorted(seqs),
        duplicates=len(seqs) - len(set(seqs)),
        missing=sorted(set(range(a.count)) - set(seqs))[:20],
        rate=(len(recv_ns) - 1) / span if span > 0 else 0.0,
        median_ms=float(np.median(lat)) if lat.size else float("nan"),
        p99_ms=float(np.percentile(lat, 99)) if lat.size else float("nan"),
        max_ms=float(lat.max()) if lat.size else float("nan"),
        min_ms=float(lat.min()) if lat.size else float("nan"),
    )
    return 0


# --------------------------------------------------------------------------- orchestration


def _read_event(proc: subprocess.Popen[str], name: str, timeout: float) -> dict[str, Any]:
    """The next JSON event called ``name`` from a child's stdout (blocking readline, bounded by the child's own timeout)."""
    assert proc.stdout is not None
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        line = proc.stdout.readline()
        if not line:
            break
        try:
            event = json.loads(line)
        except json.JSONDecodeError:
            continue
        if event.get("event") == name:
            return event
        if event.get("event") == "error":
            raise RuntimeError(f"child reported {event}")
    raise RuntimeError(f"no {name!r} event from the child (exit code {proc.poll()})")


def run_case(qos: str, rate: float, duration: float, env: dict[str, str]) -> dict[str, Any]:
    count = max(2, round(rate * duration))
    timeout = duration + 90.0
    common = ["--profile", qos, "--rate", str(rate), "--count", str(count), "--timeout", str(timeout)]
    cmd = [sys.executable, "-m", "benchmarks.bench_dds"]
    cwd = str(Path(__file__).resolve().parent.parent)
    sub = subprocess.Popen([*cmd, "--role", "sub", *common], env=env, cwd=cwd, stdout=subprocess.PIPE, text=True)
    pub = None
    try:
        _read_event(sub, "ready", 60)
        pub = subprocess.Popen([*cmd, "--role", "pub", *common], env=env, cwd=cwd, stdout=subprocess.PIPE, text=True)
        done = _read_event(pub, "done", timeout)
        result = _read_event(sub, "result", timeout)
    finally:
        for p in (sub, pub):
            if p is not None:
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
    return {"qos": qos, "target": rate, "sent": done["sent"], "pub_rate": done["rate"], **result}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench_dds", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="3 s per case instead of 10")
    p.add_argument("--duration", type=float, default=None, help="seconds of publishing per case (default 10)")
    p.add_argument("--rates", type=float, nargs="+", default=[100.0, 500.0])
    p.add_argument("--qos", nargs="+", default=["default", "sensor"], choices=["default", "sensor"])
    p.add_argument("--domain", type=int, default=None, help=f"DDS domain (default $ROS_DOMAIN_ID or {DEFAULT_DOMAIN})")
    p.add_argument("--role", choices=["pub", "sub"], help=argparse.SUPPRESS)
    p.add_argument("--profile", choices=["default", "sensor"], default="default", help=argparse.SUPPRESS)
    p.add_argument("--rate", type=float, default=100.0, help=argparse.SUPPRESS)
    p.add_argument("--count", type=int, default=1000, help=argparse.SUPPRESS)
    p.add_argument("--timeout", type=float, default=120.0, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.role == "pub":
        return role_pub(a)
    if a.role == "sub":
        return role_sub(a)

    duration = a.duration if a.duration is not None else (3.0 if a.quick else 10.0)
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    env["ROS_DOMAIN_ID"] = str(a.domain if a.domain is not None else os.environ.get("ROS_DOMAIN_ID", DEFAULT_DOMAIN))
    with tempfile.TemporaryDirectory(prefix="bench-dds-") as tmp:
        if not env.get("CYCLONEDDS_URI"):
            cfg = Path(tmp) / "cyclonedds.xml"
            cfg.write_text(CYCLONE_LOOPBACK_XML)
            env["CYCLONEDDS_URI"] = cfg.as_uri()
            env["_BENCH_LOOPBACK"] = "1"
        print("DDS transport: PoseStamped one-way latency publish() -> callback, two processes")
        where = "loopback config" if env.get("_BENCH_LOOPBACK") else f"CYCLONEDDS_URI={env.get('CYCLONEDDS_URI')}"
        print(f"  {describe_run(env, where)}; {duration:g} s per case")
        rows = []
        for qos in a.qos:
            for rate in a.rates:
                row = run_case(qos, rate, duration, env)
                rows.append(row)
                print(
                    f"  done: {qos} {rate:g} Hz: {row['received']}/{row['sent']} received, median {row['median_ms']:.3f} ms",
                    flush=True,
                )
    print()
    head = (
        f"{'QoS':<8} {'target':>7} {'sent':>6} {'recv':>6} {'lost':>5} {'pub Hz':>8} {'recv Hz':>8} "
        f"{'median ms':>10} {'p99 ms':>8} {'max ms':>8}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['qos']:<8} {r['target']:>7g} {r['sent']:>6} {r['received']:>6} {r['sent'] - r['received']:>5} "
            f"{r['pub_rate']:>8.1f} {r['rate']:>8.1f} {r['median_ms']:>10.3f} {r['p99_ms']:>8.3f} {r['max_ms']:>8.3f}"
        )
    for r in rows:
        lost = r["sent"] - r["received"]
        if not r["in_order"] or r["duplicates"]:
            print(f"WARNING: {r['qos']} {r['target']:g} Hz: samples out of order or duplicated")
        elif lost:
            # Reliable keep-last-10 (like best effort keep-last-5) may overwrite samples the
            # subscriber has not taken yet: what a real rclpy subscription would lose too.
            print(f"note: {r['qos']} {r['target']:g} Hz lost {lost} (first missing seq {r['missing'][:5]})")
    print("pub Hz below target: the publishing process missed ticks (a late tick fires once, no catch-up burst)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
