"""QoS profiles, chosen per topic, identical on both backends.

The presets equal what real rclpy publishers offer in Jazzy (tests/data/ros2_golden/qos,
``ros2 topic info -v``): every other policy is left at the ROS default (deadline,
lifespan and liveliness lease infinite, liveliness automatic).

- DEFAULT: ``create_publisher(T, topic, 10)``: reliable, volatile, keep-last 10.
- SENSOR_DATA: ``rclpy.qos.qos_profile_sensor_data``: best-effort, volatile, keep-last 5.
- LATCHED: reliable, transient-local, keep-last 1 (late joiners get the last sample).
- TF: what tf2_ros's TransformBroadcaster offers on ``/tf`` (reliable, volatile, keep-last 100).
- CLOCK: what rclpy's TimeSource subscribes ``/clock`` with
  (``QoSProfile(depth=1, reliability=BEST_EFFORT)``, volatile).
- SERVICES: ``rmw_qos_profile_services_default``, every service's request and reply
  endpoints (reliable, volatile, keep-last 10).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from quadsafe_ros.errors import ParameterError

__all__ = ["CLOCK", "DEFAULT", "LATCHED", "SENSOR_DATA", "SERVICES", "TF", "QosProfile"]

Reliability = Literal["reliable", "best_effort"]
Durability = Literal["volatile", "transient_local"]


@dataclass(frozen=True)
class QosProfile:
    """A keep-last QoS profile: reliability, durability, history depth."""

    reliability: Reliability = "reliable"
    durability: Durability = "volatile"
    depth: int = 10

    def __post_init__(self) -> None:
        if self.reliability not in ("reliable", "best_effort"):
            raise ParameterError("qos.reliability", f"must be 'reliable' or 'best_effort', got {self.reliability!r}")
        if self.durability not in ("volatile", "transient_local"):
            raise ParameterError("qos.durability", f"must be 'volatile' or 'transient_local', got {self.durability!r}")
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 1:
            raise ParameterError("qos.depth", f"must be an integer >= 1, got {self.depth!r}")

    def with_depth(self, depth: int) -> QosProfile:
        """The same profile with another history depth."""
        return replace(self, depth=depth)

    def compatible_with(self, reader: QosProfile) -> bool:
        """DDS request/offered rule as this (writer) profile against a reader's profile.

        A best-effort writer never serves a reliable reader; a volatile writer never
        serves a transient-local reader (ROS logs "incompatible QoS" for both).
        """
        if self.reliability == "best_effort" and reader.reliability == "reliable":
            return False
        return not (self.durability == "volatile" and reader.durability == "transient_local")


DEFAULT = QosProfile("reliable", "volatile", 10)
SENSOR_DATA = QosProfile("best_effort", "volatile", 5)
LATCHED = QosProfile("reliable", "transient_local", 1)
TF = QosProfile("reliable", "volatile", 100)
CLOCK = QosProfile("best_effort", "volatile", 1)
SERVICES = QosProfile("reliable", "volatile", 10)
