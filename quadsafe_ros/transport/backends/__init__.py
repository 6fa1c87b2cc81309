"""The two implementations of ``interface.Node``; only ``transport/factory.py`` imports them.

rclpy_backend.py:
    RclpyNode                        interface.Node on real rclpy (ROS 2 Jazzy)
    to_rclpy_qos                     a QosProfile as rclpy's QoSProfile
dds_backend.py:
    DdsNode                          interface.Node on Cyclone DDS, on the ROS 2 wire format
    dds_qos                          a QosProfile as rmw_cyclonedds sets it

Both import without their libraries (rclpy and cyclonedds are imported inside the
functions that need them), so importing this package needs neither.
"""

from quadsafe_ros.transport.backends.dds_backend import DdsNode, dds_qos
from quadsafe_ros.transport.backends.rclpy_backend import RclpyNode, to_rclpy_qos

__all__ = ["DdsNode", "RclpyNode", "dds_qos", "to_rclpy_qos"]
