"""visualization_msgs markers for RViz and Foxglove: the plan (MarkerArray), the monitor's verdict as text."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.transport.messages.common import MARKER, MARKER_ARRAY, POINT, MessageFactory, set_header, write_vec3
from quadsafe_ros.values import Array

__all__ = ["plan_markers_msg", "status_text_marker_msg"]

# RGBA per layer: what RViz/Foxglove users expect to tell apart at a glance.
_COLORS: dict[str, tuple[float, float, float, float]] = {
    "tube": (0.1, 0.8, 0.2, 0.18),
    "obstacles": (0.85, 0.1, 0.1, 0.9),
    "inflated_obstacles": (1.0, 0.55, 0.0, 0.25),
    "target": (0.1, 0.3, 1.0, 0.35),
    "domain": (0.6, 0.6, 0.6, 1.0),
    "trajectory": (1.0, 1.0, 1.0, 1.0),
}


def _color(msg: Any, rgba: tuple[float, float, float, float]) -> None:
    msg.r, msg.g, msg.b, msg.a = rgba


def _cube_marker(node: MessageFactory, ns: str, idx: int, lo: Array, hi: Array, stamp: float, frame_id: str) -> Any:
    cls: Any = node.message(MARKER)
    m = cls()
    set_header(node, m, stamp, frame_id)
    m.ns, m.id, m.type, m.action = ns, idx, cls.CUBE, cls.ADD
    write_vec3(m.pose.position, 0.5 * (lo + hi))
    m.pose.orientation.w = 1.0
    # RViz draws nothing for a zero scale (the seed's zero-width pole): give it a visible 5 mm.
    write_vec3(m.scale, np.maximum(hi - lo, 5e-3))
    _color(m.color, _COLORS[ns])
    return m


def plan_markers_msg(
    node: MessageFactory,
    *,
    stamp: float,
    frame_id: str,
    tube_lower: ArrayLike,
    tube_upper: ArrayLike,
    obstacles_lower: ArrayLike,
    obstacles_upper: ArrayLike,
    margin: float,
    target_lower: ArrayLike,
    target_upper: ArrayLike,
    trajectory_points: ArrayLike,
    domain_lower: ArrayLike | None = None,
    domain_upper: ArrayLike | None = None,
) -> Any:
    """MarkerArray of a plan: a DELETEALL first (stale markers of an earlier plan go), then
    namespaces ``tube``, ``obstacles``, ``inflated_obstacles`` (by ``margin``, the infinity-norm
    inflation of (3.2)), ``target``, ``domain`` (line list of its edges) and ``trajectory`` (line strip)."""
    cls: Any = node.message(MARKER)
    markers: list[Any] = []
    clear = cls()
    set_header(node, clear, stamp, frame_id)
    clear.action = cls.DELETEALL
    markers.append(clear)
    tl, tu = np.asarray(tube_lower, dtype=float).reshape(-1, 3), np.asarray(tube_upper, dtype=float).reshape(-1, 3)
    for i, (lo, hi) in enumerate(zip(tl, tu, strict=True)):
        markers.append(_cube_marker(node, "tube", i, lo, hi, stamp, frame_id))
    ol = np.asarray(obstacles_lower, dtype=float).reshape(-1, 3)
    ou = np.asarray(obstacles_upper, dtype=float).reshape(-1, 3)
    for i, (lo, hi) in enumerate(zip(ol, ou, strict=True)):
        markers.append(_cube_marker(node, "obstacles", i, lo, hi, stamp, frame_id))
        markers.append(_cube_marker(node, "inflated_obstacles", i, lo - margin, hi + margin, stamp, frame_id))
    markers.append(
        _cube_marker(
            node,
            "target",
            0,
            np.asarray(target_lower, dtype=float),
            np.asarray(target_upper, dtype=float),
            stamp,
            frame_id,
        )
    )
    point_cls = node.message(POINT)

    def points(rows: Sequence[Array]) -> list[Any]:
        out = []
        for r in rows:
            pt = point_cls()
            write_vec3(pt, r)
            out.append(pt)
        return out

    if domain_lower is not None and domain_upper is not None:
        lo, hi = np.asarray(domain_lower, dtype=float), np.asarray(domain_upper, dtype=float)
        corners = [np.where([(k >> a) & 1 for a in range(3)], hi, lo) for k in range(8)]
        edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
        m = cls()
        set_header(node, m, stamp, frame_id)
        m.ns, m.id, m.type, m.action = "domain", 0, cls.LINE_LIST, cls.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = 0.01
        _color(m.color, _COLORS["domain"])
        m.points = points([corners[i] for e in edges for i in e])
        markers.append(m)
    m = cls()
    set_header(node, m, stamp, frame_id)
    m.ns, m.id, m.type, m.action = "trajectory", 0, cls.LINE_STRIP, cls.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = 0.01  # line width [m]
    _color(m.color, _COLORS["trajectory"])
    m.points = points(list(np.asarray(trajectory_points, dtype=float).reshape(-1, 3)))
    markers.append(m)
    out = node.message(MARKER_ARRAY)()
    out.markers = markers
    return out


# The verdict's text colour: white while fine, red on a violation or a failsafe.
_STATUS_OK = (1.0, 1.0, 1.0, 1.0)
_STATUS_BAD = (1.0, 0.15, 0.15, 1.0)


def status_text_marker_msg(
    node: MessageFactory, t: float, frame_id: str, position: ArrayLike, text: str, *, alarm: bool
) -> Any:
    """A TEXT_VIEW_FACING Marker with ``text`` 0.15 m above ``position`` (the vehicle), so RViz
    and Foxglove show the live errors against the bounds next to the vehicle."""
    cls: Any = node.message(MARKER)
    m = cls()
    set_header(node, m, t, frame_id)
    m.ns, m.id, m.type, m.action = "tracking_status", 0, cls.TEXT_VIEW_FACING, cls.ADD
    write_vec3(m.pose.position, np.asarray(position, dtype=float).reshape(3) + np.array([0.0, 0.0, 0.15]))
    m.pose.orientation.w = 1.0
    m.scale.z = 0.06  # text height [m]
    _color(m.color, _STATUS_BAD if alarm else _STATUS_OK)
    m.text = text
    return m
