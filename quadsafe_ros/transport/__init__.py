"""Transport layer: the ROS 2 graph for the nodes, on rclpy or on Cyclone DDS, behind one interface.

Nodes see only :func:`create_node` / :func:`run_node` and what they return (the
Protocols of ``interface.py``); nothing outside this package knows which backend runs.
Importing this package is cheap: no rclpy, cyclonedds or rosbags (the backends are
imported by ``factory.py`` when a node is created; ``messages``, ``bags`` and
``backends`` are subpackages imported on demand).

The map (names re-exported here are marked *):

- ``interface.py``: Protocols ``Logger``*, ``Publisher``*, ``Subscription``*, ``Timer``*, ``Node``*
- ``factory.py``: ``create_node``* a node on the chosen backend; ``run_node``* a node
  process's life; ``rclpy_available``*; ``BackendName``* (the only module importing the backends)
- ``guards.py``: what both backends share: ``finite_check``*, ``DropLog``*,
  ``guarded_subscription_callback``*, ``guarded_timer_callback``*, ``refuse_non_finite``*
- ``qos.py``*: ``QosProfile`` and the presets ``DEFAULT``, ``SENSOR_DATA``, ``LATCHED``, ``CLOCK``
- ``parameter_reader.py``: ``ParameterReader``* validated parameter declaration;
  ``default_child_frame``* the vehicle's frame name from the namespace
- ``domain.py``: ``domain_id_from_env``* ROS_DOMAIN_ID, validated
- ``names.py``: ``resolve_topic``*, ``fully_qualified_node_name``*, ``normalize_namespace``*,
  ``validate_node_name``*, ``dds_topic_name``*
- ``clock.py``: ``seconds_to_stamp``*, ``stamp_to_seconds``*; ``RosClock``, ``TimerSchedule`` (DDS time)
- ``params.py``: ``--ros-args`` and parameter files parsed as rcl does: ``parse_ros_args``,
  ``RosArgs``, ``ParameterStore``, ``load_params_file``, ``param_type``, ``parse_param_value``,
  ``remove_ros_args``
- ``loopback.py``: Cyclone pinned to 127.0.0.1: ``CYCLONE_LOOPBACK_XML``, ``loopback_environment``,
  ``write_loopback_config``
- ``discovery.py``: ``ros_discovery_info`` (what ``ros2 node list`` reads) for the DDS backend
- ``messages/``: message types (``types.py``) and every message <-> core conversion
  (``from quadsafe_ros.transport import messages``; see its docstring)
- ``bags/``: rosbag2 (MCAP) writer, reader, info, reindex, and the DDS recorder (see its docstring)
- ``backends/``: ``rclpy_backend.RclpyNode``, ``dds_backend.DdsNode`` (used by ``factory.py`` only)
"""

from quadsafe_ros.transport import qos
from quadsafe_ros.transport.clock import seconds_to_stamp, stamp_to_seconds
from quadsafe_ros.transport.domain import domain_id_from_env
from quadsafe_ros.transport.factory import BackendName, create_node, rclpy_available, run_node
from quadsafe_ros.transport.guards import (
    DropLog,
    finite_check,
    guarded_subscription_callback,
    guarded_timer_callback,
    refuse_non_finite,
)
from quadsafe_ros.transport.interface import Logger, Node, Publisher, Subscription, Timer
from quadsafe_ros.transport.names import (
    dds_topic_name,
    fully_qualified_node_name,
    normalize_namespace,
    resolve_topic,
    validate_node_name,
)
from quadsafe_ros.transport.parameter_reader import ParameterReader, default_child_frame

__all__ = [
    "BackendName",
    "DropLog",
    "Logger",
    "Node",
    "ParameterReader",
    "Publisher",
    "Subscription",
    "Timer",
    "create_node",
    "dds_topic_name",
    "default_child_frame",
    "domain_id_from_env",
    "finite_check",
    "fully_qualified_node_name",
    "guarded_subscription_callback",
    "guarded_timer_callback",
    "normalize_namespace",
    "qos",
    "rclpy_available",
    "refuse_non_finite",
    "resolve_topic",
    "run_node",
    "seconds_to_stamp",
    "stamp_to_seconds",
    "validate_node_name",
]
