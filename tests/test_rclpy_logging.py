"""Under real rclpy, one call site may log at every severity (skipped where rclpy is absent, as in CI).

rclpy keys log calls by call site and raises "Logger severity cannot be changed between calls"
when one site changes severity. Shared helpers that are handed the level do exactly that
(crazyflie_link's ``log=lambda level, text: ...``, the Crazyswarm2 server link's ``_log``): the
rclpy backend's logger must absorb it, or the first failure message after an info kills the node.
"""

from __future__ import annotations

import pytest


def test_one_call_site_logs_at_every_severity_under_rclpy() -> None:
    pytest.importorskip("rclpy", reason="rclpy is not installed (CI): this runs for real under a sourced Jazzy")
    from quadsafe_ros.transport import factory

    node = factory.create_node("log_probe", argv=["prog"], backend="rclpy")
    try:

        def log(level: str, text: str) -> None:
            getattr(node.logger, level)(text)  # one call site, the level chosen at run time

        for level in ("info", "warning", "error", "debug", "info"):
            log(level, f"probe at {level}")
    finally:
        node.shutdown()
