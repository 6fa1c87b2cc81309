"""``quadsafe go|abort|emergency``: the operator's commands to a vehicle's controller (issue 12).

    quadsafe go        [--namespace /cf1 ...] [--all] [--timeout S] [--wait]
    quadsafe abort     [--namespace /cf1 ...] [--all] [--timeout S]
    quadsafe emergency [--namespace /cf1 ...] [--all] [--timeout S]

Publishes one quadsafe_msgs/OperatorCommand (a fresh random nonce) on ``<ns>/operator``, or
with ``--all`` on ``/all/operator`` (every controller, as Crazyswarm2's ``all/``), reliable
and volatile, on the transport the nodes use (rclpy when sourced, else Cyclone DDS:
``QUADSAFE_TRANSPORT``, ``ROS_DOMAIN_ID`` and ``CYCLONEDDS_URI`` as for them). It then waits
for each controller's acknowledgement: the ``controller_status`` whose detail names the
nonce (``operator go (nonce N): accepted: ...`` or ``refused: ...``), printed.

``--wait`` (go only): while the controller refuses because it is not READY yet (no plan or
no fresh pose), send go again (a new nonce) every second until it is accepted or the timeout.
``--all`` without ``--namespace``: no status to wait for; success is every subscribed
controller's reliable acknowledgement of the delivery (their number is printed).

Exit status: 0 accepted (by every named controller); 1 refused, or no acknowledgement
within ``--timeout`` (the message says which); 2 bad arguments.
"""

from __future__ import annotations

import argparse
import os
import re
import secrets
import socket
import time
from typing import Any

from quadsafe_ros.errors import ParameterError

COMMANDS = ("go", "abort", "emergency")
DISCOVERY_POLL_S = 0.05
RETRY_S = 1.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--namespace",
        action="append",
        default=None,
        help="the vehicle's namespace (repeatable; default /cf1 unless --all)",
    )
    parser.add_argument("--all", action="store_true", help="every vehicle: publish on /all/operator")
    parser.add_argument("--timeout", type=float, default=5.0, help="wall seconds to wait for the answer (default 5)")
    parser.add_argument(
        "--wait", action="store_true", help="go: resend until the controller is READY and accepts (or the timeout)"
    )


def _namespaces(args: argparse.Namespace) -> list[str]:
    given = args.namespace if args.namespace is not None else ([] if args.all else ["/cf1"])
    out = []
    for ns in given:
        clean = "/" + str(ns).strip().strip("/")
        if clean == "/" or not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", clean):
            raise ParameterError("--namespace", f"must be a ROS namespace such as /cf1, got {ns!r}")
        out.append(clean)
    return out


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.transport import create_node, messages
    from quadsafe_ros.transport.operator import ALL_OPERATOR_TOPIC, OPERATOR_QOS

    command = args.command_name
    if command not in COMMANDS:
        raise ParameterError("command", f"must be one of {list(COMMANDS)}, got {command!r}")
    if not (args.timeout > 0 and args.timeout < 1e6):
        raise ParameterError("--timeout", f"must be > 0 s, got {args.timeout}")
    if args.wait and command != "go":
        raise ParameterError("--wait", "is for go only (abort and emergency are accepted in any state)")
    namespaces = _namespaces(args)
    node = create_node("quadsafe_operator", namespace="/", argv=["quadsafe"])
    sender = f"quadsafe {command}@{socket.gethostname()}:{os.getpid()}"
    replies: dict[str, tuple[bool, str]] = {}
    nonces: set[int] = set()

    def on_status(ns: str) -> Any:
        def receive(msg: Any) -> None:
            m = re.match(r"operator (\w+) \(nonce (\d+)\): (accepted|refused): (.*)", str(msg.detail))
            if m and int(m.group(2)) in nonces:
                replies[ns] = (m.group(3) == "accepted", m.group(4))

        return receive

    try:
        topics = [ALL_OPERATOR_TOPIC] if args.all else [f"{ns}/operator" for ns in namespaces]
        pubs = [node.create_publisher(messages.OPERATOR_COMMAND, t, OPERATOR_QOS) for t in topics]
        for ns in namespaces:
            node.create_subscription(messages.TRACKING_STATUS, f"{ns}/controller_status", on_status(ns), OPERATOR_QOS)
        deadline = time.monotonic() + args.timeout
        while any(p.get_subscription_count() == 0 for p in pubs):  # discovery: a command to nobody is lost
            if time.monotonic() > deadline:
                missing = [p.topic for p in pubs if p.get_subscription_count() == 0]
                print(f"quadsafe {command}: no controller subscribes {', '.join(missing)} within {args.timeout:g} s")
                return 1
            node.spin_once(DISCOVERY_POLL_S)
        node.spin_once(0.2)  # let the status subscriptions match the controllers' writers too
        sent_at = -float("inf")
        while True:
            now = time.monotonic()
            retry = args.wait and namespaces and any(not ok for ok, _ in replies.values())
            if now - sent_at >= RETRY_S and (sent_at < 0 or retry):
                nonce = secrets.randbits(63)
                nonces.add(nonce)
                if retry:
                    replies.clear()
                for p in pubs:
                    p.publish(messages.operator_command_msg(node, max(node.now(), 0.0), command, nonce, sender))
                sent_at = now
            if not namespaces:
                ok = all(p.wait_for_all_acked(max(deadline - time.monotonic(), 0.0)) for p in pubs)
                n = sum(p.get_subscription_count() for p in pubs)
                print(
                    f"quadsafe {command}: delivered to {n} controller(s) on {ALL_OPERATOR_TOPIC}"
                    if ok
                    else f"quadsafe {command}: not acknowledged by every controller within {args.timeout:g} s"
                )
                return 0 if ok else 1
            done = len(replies) == len(namespaces) and not (args.wait and any(not ok for ok, _ in replies.values()))
            if done or now > deadline:
                break
            node.spin_once(0.05)
        code = 0
        for ns in namespaces:
            if ns not in replies:
                print(
                    f"quadsafe {command}: {ns}: no acknowledgement in {ns}/controller_status within {args.timeout:g} s"
                )
                code = 1
            else:
                ok, text = replies[ns]
                print(f"quadsafe {command}: {ns}: {'accepted' if ok else 'refused'}: {text}")
                code = code if ok else 1
        return code
    finally:
        node.shutdown()
