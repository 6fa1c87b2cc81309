"""ROS_AUTOMATIC_DISCOVERY_RANGE / ROS_STATIC_PEERS on the DDS backend, between real processes.

- LOCALHOST: the participant's sockets are loopback-only where Cyclone lets them be (no
  multicast socket, nothing bound to another interface's address; the unicast *receive*
  sockets are Cyclone 11.0.1's 0.0.0.0 ones, on exactly the participant's own ports), and two
  processes on this host still talk.
- Across hosts, modelled by two network namespaces joined by a veth pair (a lab network of
  two machines; needs root and iproute2, else skipped): a participant on the "other host"
  that names this one as its peer gets nothing from or to a LOCALHOST participant; with
  SUBNET and ROS_STATIC_PEERS naming it, a participant that never multicasts is found.

Sockets are read from /proc (the process's socket inodes in /proc/PID/fd, their local
addresses in /proc/PID/net/udp), which is what ``ss -ulpn`` prints.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import struct
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from dds_helpers import Peer, dds_domain, peers

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def udp_sockets(pid: int) -> list[tuple[str, int]]:
    """(local address, port) of every UDP socket process ``pid`` holds."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        with contextlib.suppress(OSError):
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    out = []
    for path, v6 in ((f"/proc/{pid}/net/udp", False), (f"/proc/{pid}/net/udp6", True)):
        if not Path(path).exists():
            continue
        for line in Path(path).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] not in inodes:
                continue
            addr, port = fields[1].split(":")
            if v6:
                raw = bytes.fromhex(addr)
                ip = socket.inet_ntop(socket.AF_INET6, b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4)))
            else:
                ip = socket.inet_ntoa(struct.pack("<I", int(addr, 16)))
            out.append((ip, int(port, 16)))
    return out


def localhost_env(base: dict[str, str], **extra: str) -> dict[str, str]:
    env = {k: v for k, v in base.items() if k not in ("CYCLONEDDS_URI", "ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS")}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.update(extra)
    return env


def test_localhost_sockets_are_loopback_and_two_processes_talk() -> None:
    with dds_domain() as base, peers() as started:
        env = localhost_env(base)
        domain = int(env["ROS_DOMAIN_ID"])
        sub = Peer(env, "sub", "--count", "5", "--timeout", "60", "--grace", "1.0", name="sub")
        started.append(sub)
        sub.wait_event("ready")
        socks = udp_sockets(sub.proc.pid)
        base_port = 7400 + 250 * domain
        own_unicast = {base_port + 10 + 2 * i for i in range(32)} | {base_port + 11 + 2 * i for i in range(32)}
        assert socks, "the participant holds no UDP socket"
        for ip, port in socks:
            if ip in ("127.0.0.1", "::1"):
                continue
            # Cyclone 11.0.1 binds unicast receive sockets to ANY in every configuration.
            assert ip in ("0.0.0.0", "::") and port in own_unicast, f"socket {ip}:{port} of {socks}"
        assert any(ip == "127.0.0.1" for ip, _ in socks), f"nothing sends from loopback: {socks}"
        assert not {base_port, base_port + 1} & {p for _, p in socks}, f"multicast discovery/data sockets: {socks}"
        pub = Peer(env, "pub", "--count", "5", "--wait-match", "1", "--timeout", "60", name="pub")
        started.append(pub)
        assert sub.wait_event("exit", timeout=90)["received"] == 5
        assert sub.finish() == 0


def test_off_is_alone_even_on_one_host() -> None:
    with dds_domain() as base, peers() as started:
        env = localhost_env(base, ROS_AUTOMATIC_DISCOVERY_RANGE="OFF")
        sub = Peer(env, "sub", "--count", "1", "--timeout", "6", name="sub")
        started.append(sub)
        sub.wait_event("ready")
        started.append(Peer(env, "pub", "--count", "20", "--rate", "5", "--timeout", "6", name="pub"))
        assert sub.wait_event("exit", timeout=60)["received"] == 0


# ------------------------------------------------------------------ two "hosts"


@contextlib.contextmanager
def two_hosts() -> Iterator[tuple[str, str, str, str]]:
    """Two network namespaces on one veth link: (ns A, address A, ns B, address B)."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 to make network namespaces")
    tag = uuid.uuid4().hex[:6]
    a, b = f"qsa{tag}", f"qsb{tag}"
    octet = 1 + int(tag[:2], 16) % 250
    addr_a, addr_b = f"10.{octet}.77.1", f"10.{octet}.77.2"
    steps = [
        ["ip", "netns", "add", a],
        ["ip", "netns", "add", b],
        ["ip", "link", "add", f"va{tag}", "netns", a, "type", "veth", "peer", "name", f"vb{tag}", "netns", b],
        ["ip", "-n", a, "addr", "add", f"{addr_a}/24", "dev", f"va{tag}"],
        ["ip", "-n", b, "addr", "add", f"{addr_b}/24", "dev", f"vb{tag}"],
        ["ip", "-n", a, "link", "set", f"va{tag}", "up"],
        ["ip", "-n", b, "link", "set", f"vb{tag}", "up"],
        ["ip", "-n", a, "link", "set", "lo", "up"],
        ["ip", "-n", b, "link", "set", "lo", "up"],
    ]
    try:
        for step in steps:
            done = subprocess.run(step, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                pytest.skip(f"cannot make network namespaces here ({' '.join(step)}: {done.stderr.strip()})")
        yield a, addr_a, b, addr_b
    finally:
        for ns in (a, b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, check=False)


def foreign_env(base: dict[str, str], *, peer: str | None) -> dict[str, str]:
    """The other host's participant: Cyclone's own configuration, multicast off, one peer or none."""
    peers_xml = f'<Peers><Peer address="{peer}"/></Peers>' if peer else ""
    env = {k: v for k, v in base.items() if k not in ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY")}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"  # rmw leaves Cyclone's configuration alone
    env["CYCLONEDDS_URI"] = (
        "<CycloneDDS><Domain><General><AllowMulticast>false</AllowMulticast></General>"
        f"<Discovery><ParticipantIndex>auto</ParticipantIndex>{peers_xml}</Discovery></Domain></CycloneDDS>"
    )
    return env


def test_another_host_cannot_reach_a_localhost_participant() -> None:
    with dds_domain() as base, two_hosts() as (ns_a, addr_a, ns_b, _addr_b), peers() as started:
        sub = Peer(
            localhost_env(base),
            "sub",
            "--count",
            "1",
            "--timeout",
            "12",
            name="vehicle side",
            prefix=("ip", "netns", "exec", ns_a),
        )
        started.append(sub)
        sub.wait_event("ready", timeout=60)
        hostile = Peer(
            foreign_env(base, peer=addr_a),
            "pub", "--count", "40", "--rate", "5", "--wait-match", "1", "--timeout", "10",
            name="other host", prefix=("ip", "netns", "exec", ns_b),
        )  # fmt: skip
        started.append(hostile)
        assert sub.wait_event("exit", timeout=60)["received"] == 0
        assert hostile.wait_event("timeout", timeout=60)["where"] == "match"  # it never saw our reader


@pytest.mark.parametrize("discovery_range", ["SUBNET", "LOCALHOST"])
def test_static_peers_reach_a_host_that_never_multicasts(discovery_range: str) -> None:
    """SUBNET + peers, or LOCALHOST + peers ("this host and those": the lab recipe)."""
    with dds_domain() as base, two_hosts() as (ns_a, _addr_a, ns_b, addr_b), peers() as started:
        # The mocap PC only answers (no multicast, no peers); it is up before the lab PC starts,
        # as Cyclone repeats a participant's announcement to its peers only every SPDPInterval.
        mocap = Peer(
            foreign_env(base, peer=None),
            "pub", "--count", "5", "--wait-match", "1", "--timeout", "60",
            name="mocap PC", prefix=("ip", "netns", "exec", ns_b),
        )  # fmt: skip
        started.append(mocap)
        mocap.wait_event("ready", timeout=60)
        env_a = localhost_env(base, ROS_AUTOMATIC_DISCOVERY_RANGE=discovery_range, ROS_STATIC_PEERS=addr_b)
        sub = Peer(env_a, "sub", "--count", "5", "--timeout", "60", name="lab PC", prefix=("ip", "netns", "exec", ns_a))
        started.append(sub)
        assert sub.wait_event("exit", timeout=90)["received"] == 5
