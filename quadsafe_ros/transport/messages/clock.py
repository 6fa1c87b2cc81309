"""rosgraph_msgs/Clock: what a simulator publishes on ``/clock`` for ``use_sim_time``."""

from __future__ import annotations

from typing import Any

from quadsafe_ros.transport.messages.common import CLOCK, MessageFactory

__all__ = ["clock_msg"]


def clock_msg(node: MessageFactory, t: float) -> Any:
    """Clock message of sim time ``t`` (s)."""
    msg = node.message(CLOCK)()
    msg.clock = node.time_msg(t)
    return msg
