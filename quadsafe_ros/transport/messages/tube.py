"""quadsafe_msgs/SafeTube: box i is ``centers[i] +- half_sizes[i]`` (the tube's waypoints p_i and radii r_i of (3.7))."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport.messages.common import (
    POINT,
    SAFE_TUBE,
    VECTOR3,
    MessageFactory,
    read_vec3,
    set_header,
    write_vec3,
)
from quadsafe_ros.values import Array

__all__ = ["safe_tube_from_msg", "safe_tube_msg"]


def safe_tube_msg(
    node: MessageFactory, centers: ArrayLike, half_sizes: ArrayLike, margin: float, *, stamp: float, frame_id: str
) -> Any:
    """SafeTube of boxes ``centers[i] +- half_sizes[i]`` grown with obstacles inflated by ``margin``."""
    c = np.asarray(centers, dtype=float).reshape(-1, 3)
    h = np.asarray(half_sizes, dtype=float).reshape(-1, 3)
    if c.shape != h.shape:
        raise ParameterError("safe_tube", f"{c.shape[0]} centers but {h.shape[0]} half sizes")
    msg = node.message(SAFE_TUBE)()
    set_header(node, msg, stamp, frame_id)
    point_cls, vec_cls = node.message(POINT), node.message(VECTOR3)
    centers_out, halves_out = [], []
    for ci, hi in zip(c, h, strict=True):
        pt, hv = point_cls(), vec_cls()
        write_vec3(pt, ci)
        write_vec3(hv, hi)
        centers_out.append(pt)
        halves_out.append(hv)
    msg.centers = centers_out
    msg.half_sizes = halves_out
    msg.margin = float(margin)
    return msg


def safe_tube_from_msg(msg: Any, where: str = "safe_tube") -> tuple[Array, Array, float]:
    """SafeTube -> (centers (N,3), half_sizes (N,3), margin); lengths must agree and half sizes be > 0."""
    c = np.array([read_vec3(p) for p in msg.centers], dtype=float).reshape(-1, 3)
    h = np.array([read_vec3(v) for v in msg.half_sizes], dtype=float).reshape(-1, 3)
    if c.shape != h.shape:
        raise ParameterError(f"{where}.half_sizes", f"has {h.shape[0]} entries, centers has {c.shape[0]}")
    if np.any(h <= 0.0):
        raise ParameterError(f"{where}.half_sizes", "every component must be > 0")
    return c, h, float(msg.margin)
