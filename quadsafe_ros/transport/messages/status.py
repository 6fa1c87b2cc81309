"""quadsafe_msgs/TrackingStatus: the controller's and the monitor's live tracking errors against the bounds."""

from __future__ import annotations

from typing import Any

from quadsafe_ros.transport.messages.common import TRACKING_STATUS, MessageFactory, set_header

__all__ = ["tracking_status_msg"]


def tracking_status_msg(
    node: MessageFactory,
    t: float,
    *,
    frame_id: str,
    state: int,
    detail: str,
    e_p: float = 0.0,
    e_v: float = 0.0,
    e_r: float = 0.0,
    e_w: float = 0.0,
    v1: float = 0.0,
    v2: float = 0.0,
    l_p: float = 0.0,
    l_v: float = 0.0,
    bound: float = 0.0,
    trajectory_time: float = -1.0,
) -> Any:
    """TrackingStatus stamped t (errors are norms; ``state`` one of the message's constants)."""
    msg = node.message(TRACKING_STATUS)()
    set_header(node, msg, t, frame_id)
    msg.e_p, msg.e_v, msg.e_r, msg.e_w = float(e_p), float(e_v), float(e_r), float(e_w)
    msg.v1, msg.v2, msg.l_p, msg.l_v, msg.bound = float(v1), float(v2), float(l_p), float(l_v), float(bound)
    msg.state = int(state)
    msg.detail = detail
    msg.trajectory_time = float(trajectory_time)
    return msg
