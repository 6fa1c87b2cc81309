"""The DDS domain a process joins: ``ROS_DOMAIN_ID``, as every node, recorder and CLI of ours reads it.

Backend-neutral (it reads the environment only), so the CLI and the bag recorder use it
without knowing which backend runs.
"""

from __future__ import annotations

import os

from quadsafe_ros.errors import ParameterError

__all__ = ["domain_id_from_env"]


def domain_id_from_env() -> int:
    """ROS_DOMAIN_ID (default 0), validated as ROS does (0..232)."""
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError:
        raise ParameterError("ROS_DOMAIN_ID", f"must be an integer, got {raw!r}") from None
    if not 0 <= value <= 232:
        raise ParameterError("ROS_DOMAIN_ID", f"must be in 0..232, got {value}")
    return value
