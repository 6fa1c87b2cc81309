"""The two implementations of ``interface.Node``; only ``transport/factory.py`` imports them.

rclpy_backend.py:
    RclpyNode                        interface.Node on real rclpy (ROS 2 Jazzy)
    to_rclpy_qos                     a QosProfile as rclpy's QoSProfile
rclpy_services.py:
    RclpyClient                      interface.ServiceClient on an rclpy Client (timeouts, on_done)
    service_class                    'pkg/srv/Name' -> rclpy's srv class
dds_backend.py:
    DdsNode                          interface.Node on Cyclone DDS, on the ROS 2 wire format
    dds_qos                          a QosProfile as rmw_cyclonedds sets it
console.py:
    StderrLogger                     ROS-format console logging (the DDS backend)
dds_endpoints.py:
    dds_qos, raw_take, user_data_value  QoS, raw takes, USER_DATA entries of DDS endpoints
dds_subscription.py:
    DdsSubscription                  a topic's reader and callback (raw takes, deserialised one by one)
    dds_subscription.dispatch_in_order  a sim-time node's backlog in the order written: /clock interleaved
dds_services.py:
    DdsService, DdsClient            services as rmw_cyclonedds puts them on the wire
    service_topics, endpoint_id      '/x' -> rq/xRequest, rr/xReply; rmw's client/service id

Both import without their libraries (rclpy and cyclonedds are imported inside the
functions that need them), so importing this package needs neither.
"""

from quadsafe_ros.transport.backends.dds_backend import DdsNode, dds_qos
from quadsafe_ros.transport.backends.rclpy_backend import RclpyNode, to_rclpy_qos

__all__ = ["DdsNode", "RclpyNode", "dds_qos", "to_rclpy_qos"]
