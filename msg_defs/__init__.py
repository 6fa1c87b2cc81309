"""msg_defs: the ``quadsafe_msgs`` ROS 2 interface package (ament_cmake).

The ``.msg`` files under ``quadsafe_msgs/msg`` are the single source of truth for
our message types: colcon builds them with rosidl on a Jazzy machine, and
``quadsafe_ros.transport`` parses the same files (through ``rosbags``) for the
Cyclone DDS backend and the bag writer.
"""

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent / "quadsafe_msgs"
MSG_DIR = PACKAGE_DIR / "msg"
THIRD_PARTY_DIR = Path(__file__).resolve().parent / "third_party"
"""Copies of third-party interface definitions (see third_party/README.md)."""
