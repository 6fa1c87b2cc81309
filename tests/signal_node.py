"""A node process for tests/test_node_signals.py: ``python tests/signal_node.py idle|busy|sleepy --ros-args ...``.

It runs through ``run_node`` like every real node. ``idle`` has no timer, subscription or
traffic (rclpy.spin would block in rcl_wait forever); ``busy`` burns 30 ms of Python in a
10 ms timer (always behind: a callback is running whenever a signal comes); ``swallow`` and
``mangle`` start with library code that catches a signal's KeyboardInterrupt (it goes on, or it
raises ImportError instead); ``sleepy``
blocks 50 ms per callback in C (time.sleep); ``pairs`` publishes message n on ``first``,
burns 20 ms, then message n on ``second`` (a signal must not cut a pair). ``on_exit`` publishes a last message on
``last_words`` and waits for its acknowledgement, as the controller's stop command does,
then prints ``on_exit done``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadsafe_ros.transport import Node, messages, qos, run_node

PAIRS_QOS = qos.DEFAULT.with_depth(1000)  # reliable and deep: the test's reader loses nothing


class SignalNode:
    def __init__(self, node: Node, mode: str) -> None:
        self.node = node
        self.pub = node.create_publisher(messages.TRACKING_STATUS, "last_words", qos.DEFAULT)
        self.ticks = 0
        if mode == "busy":
            node.create_timer(0.01, self.burn)
        elif mode == "sleepy":
            node.create_timer(0.01, self.sleep)
        elif mode == "pairs":
            self.first = node.create_publisher(messages.TRACKING_STATUS, "first", PAIRS_QOS)
            self.second = node.create_publisher(messages.TRACKING_STATUS, "second", PAIRS_QOS)
            node.create_timer(0.01, self.pair)
        print(f"signal_node {mode} up", file=sys.stderr, flush=True)
        if mode in ("swallow", "mangle"):
            self.library_start(mangle=mode == "mangle")

    @staticmethod
    def library_start(*, mangle: bool) -> None:
        """Starting work whose library code catches the KeyboardInterrupt of a signal (a solver probe
        whose import it interrupted): ``swallow`` goes on as if nothing came, ``mangle`` raises ImportError."""
        print("signal_node starting", file=sys.stderr, flush=True)
        end = time.monotonic() + 10.0
        while time.monotonic() < end:
            try:
                time.sleep(0.01)
            except KeyboardInterrupt:
                if mangle:
                    raise ImportError('generic_type: type "ObjSense" is already registered!') from None
                break  # swallowed: the start goes on
        print("signal_node started", file=sys.stderr, flush=True)

    def burn(self) -> None:
        end = time.monotonic() + 0.03
        while time.monotonic() < end:
            pass
        self.ticks += 1
        if self.ticks == 3:
            print("signal_node spinning", file=sys.stderr, flush=True)

    def pair(self) -> None:
        self.ticks += 1
        self.first.publish(self._msg(self.ticks))
        end = time.monotonic() + 0.02
        while time.monotonic() < end:
            pass
        self.second.publish(self._msg(self.ticks))
        if self.ticks == 3:
            print("signal_node spinning", file=sys.stderr, flush=True)

    def _msg(self, n: int) -> Any:
        return messages.tracking_status_msg(
            self.node, self.node.now(), frame_id="world", state=0, detail="pair", trajectory_time=float(n)
        )

    def sleep(self) -> None:
        time.sleep(0.05)
        self.ticks += 1
        if self.ticks == 3:
            print("signal_node spinning", file=sys.stderr, flush=True)

    def on_exit(self) -> None:
        msg: Any = messages.tracking_status_msg(
            self.node, self.node.now(), frame_id="world", state=4, detail="last words", trajectory_time=-1.0
        )
        self.pub.publish(msg)
        self.pub.wait_for_all_acked(1.0)
        print("signal_node on_exit done", file=sys.stderr, flush=True)


def main() -> int:
    mode = sys.argv[1]
    argv = [sys.argv[0], *sys.argv[2:]]
    return run_node("signal_node", lambda node: SignalNode(node, mode), argv, on_exit=SignalNode.on_exit)


if __name__ == "__main__":
    sys.exit(main())
