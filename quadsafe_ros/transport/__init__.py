"""Transport layer: the ROS 2 graph for the nodes, on rclpy or on Cyclone DDS, behind one interface.

Nodes see only :func:`create_node` / :func:`run_node` and what they return (the
Protocols of ``interface.py``); nothing outside this package knows which backend runs.
Importing this package is cheap: no rclpy, cyclonedds or rosbags (the backends are
imported by ``factory.py`` when a node is created; ``messages``, ``bags`` and
``backends`` are subpackages imported on demand).

The map: every public name, by module (``*`` = re-exported here).

interface.py, the Protocols nodes program against:
    Logger*                          debug / info / warning / error, ROS console format
    Publisher*                       publish (refuses non-finite), subscription count, acks
    Subscription*                    publisher count
    Timer*                           cancel
    ServiceClient*                   service_is_ready, call_async (on_done in the spin thread)
    Node*                            parameters (declare with constraints, set, apply_live),
                                     endpoints, services (service_types, create_service,
                                     create_client, create_trigger_service), messages,
                                     time, spin, shutdown
factory.py, the only module that imports the backends (lazily):
    create_node*                     a node on rclpy or DDS ("auto", QUADSAFE_TRANSPORT)
    run_node*                        a node process's life: --help, build, spin, on_exit,
                                     exit status; the one stop path of both backends
    node_usage                       a node's --help text
    rclpy_available*                 rclpy importable (a sourced ROS 2 environment)
    BackendName*                     "auto" | "rclpy" | "dds"
stopping.py:
    StopSignals                      the first SIGINT/SIGTERM stops spin() after the running
                                     callback (or a start with KeyboardInterrupt), later
                                     ones are ignored (Ctrl-C of ros2 launch sends two)
guards.py, the behaviour both backends share:
    finite_check*                    path of the first NaN/Inf float in a message, or None
    DropLog*                         rate-limited "dropped message on <topic>" warnings
    guarded_subscription_callback*   drop non-finite messages, log QuadsafeErrors, keep spinning
    guarded_timer_callback*          log a timer's QuadsafeErrors, keep spinning
    refuse_non_finite*               the publishers' NaN check
    guarded_service_callback         a server's callback: bad request/exception -> zero response
    trigger_callback                 () -> (success, message) as a std_srvs/Trigger server
remote_parameters.py, another node's parameters through its parameter services:
    set_remote_parameters*           <target>/set_parameters: typed values, per-parameter reasons
    get_remote_parameters*           <target>/get_parameters: name -> value
    parameter_services               '/crazyflie_server' -> its set/get_parameters service names
    PARAMETER_TYPES                  rcl_interfaces ParameterType -> ParameterValue field
qos.py* (the module is re-exported: ``qos.LATCHED``):
    QosProfile                       reliability, durability, keep-last depth
    DEFAULT, SENSOR_DATA             rclpy's default and sensor-data profiles
    LATCHED, CLOCK                   transient-local depth 1; rclpy's /clock subscription
    SERVICES                         rmw_qos_profile_services_default (every service endpoint)
parameter_reader.py:
    ParameterReader*                 declare a node's parameters with validation; .live()
    default_child_frame*             the vehicle's frame name from the namespace
parameter_rules.py, the parameter behaviour both backends share:
    ParameterConstraints             choices, range, length: problem(), text(), numeric_range()
    LiveParameters                   per node: rules, live appliers, read-only once spinning
    plain_value                      rclpy's array.array values as lists
domain.py:
    domain_id_from_env*              ROS_DOMAIN_ID, validated (0..232)
names.py:
    resolve_topic*                   a topic name expanded as rcl does
    fully_qualified_node_name*       '/cf1' + 'controller' -> '/cf1/controller'
    normalize_namespace*             '' -> '/', 'cf1' -> '/cf1'
    validate_node_name*              letters, digits, '_'
    dds_topic_name*                  '/cf1/pose' -> 'rt/cf1/pose'
operator.py, the operator's commands and the heartbeats wired onto a node:
    OperatorInbox                    <ns>/operator, /all/operator, <ns>/go|abort|emergency (Trigger)
    HeartbeatPublisher               <ns>/heartbeat on a steady timer
    watch_heartbeats                 steady receipt times of one role's heartbeats
    OPERATOR_QOS, HEARTBEAT_QOS, OPERATOR_TOPIC, ALL_OPERATOR_TOPIC, HEARTBEAT_TOPIC, OPERATOR_SERVICES
crazyswarm2.py, the Crazyswarm2 client mode (issue 13):
    SERVER_NODE, POSES_TOPIC, LAB_LAYOUTS, SERVICE_TYPES   the server's names; the lab layouts
    server_outputs, server_inputs, server_services         its topics (type, QoS) and services per vehicle
    colliding_topics, layout_pose_source                   our names against its; layout -> pose_source
    ServerLink, LinkState            Lee parameters + arm at go; notify_setpoints_stop + land; emergency
server_standin.py, the stand-in crazyflie_server on a node (sim_node server:=crazyswarm2):
    StandInWiring                    its services, /crazyflie_server/set_parameters, status, /poses
    parameter_value, position_and_yaw
clock.py:
    seconds_to_stamp*                s -> (sec, nanosec)
    stamp_to_seconds*                (sec, nanosec) -> s
    RosClock, TimerSchedule          the DDS backend's clock and timers
params.py, ``--ros-args`` and parameter files parsed as rcl does:
    parse_ros_args, RosArgs          the command line
    ParameterStore                   declared parameters and their overrides
    ParameterRejectedError           a value breaks its constraints (a ParameterError)
    load_params_file                 a ROS parameter YAML file
    param_type, parse_param_value    rcl's typing of values
    remove_ros_args                  argv without its ROS section
discovery_options.py, ROS 2's discovery variables as rcl and rmw_cyclonedds read them:
    discovery_options_from_env       ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS, ROS_LOCALHOST_ONLY
    DiscoveryOptions, DISCOVERY_RANGES  the range, the peers, rcl's warnings
    rmw_config_fragment              rmw_cyclonedds' Cyclone XML for them
    cyclone_config                   + loopback pin for LOCALHOST + CYCLONEDDS_URI
    security_enabled                 ROS_SECURITY_ENABLE=true (SROS2)
cyclone_domain.py, the Cyclone domain the DDS backend and the recorder join:
    acquire_domain, DomainLease      create/join it configured from the environment; refuse SROS2
    SECURITY_REFUSAL                 why the DDS backend cannot run secured
loopback.py, local graphs (``quadsafe sil``, the graph benchmark):
    loopback_environment             ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, domain, DDS backend
    CYCLONE_LOOPBACK_XML             a Cyclone file pinned to 127.0.0.1 (the tests' CYCLONEDDS_URI)
    write_loopback_config            that file written out
vehicle_view.py, one node serving several vehicles (a roster's sim and planner):
    VehicleView, vehicle_views       a Node per vehicle: topics under <vehicle>/, parameters
                                     <vehicle>.<name> defaulting to the node's <name>
discovery.py, the graph on plain DDS (what ``ros2 node list`` reads):
    DISCOVERY_TOPIC, DISCOVERY_TYPE  ``ros_discovery_info``, rmw_dds_common/ParticipantEntitiesInfo
    NodeEntities                     one node: namespace, name, reader and writer GUIDs
    participant_entities_info        the sample for a participant and its nodes
    discovery_qos                    the QoS rmw_cyclonedds gives it
messages/                            message types and every message <-> core conversion
                                     (``from quadsafe_ros.transport import messages``)
bags/                                rosbag2 (MCAP) writer, reader, info, reindex, recorder
backends/                            RclpyNode, DdsNode (for factory.py and their tests)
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
from quadsafe_ros.transport.interface import Logger, Node, Publisher, ServiceClient, Subscription, Timer
from quadsafe_ros.transport.names import (
    dds_topic_name,
    fully_qualified_node_name,
    normalize_namespace,
    resolve_topic,
    validate_node_name,
)
from quadsafe_ros.transport.parameter_reader import ParameterReader, default_child_frame
from quadsafe_ros.transport.remote_parameters import get_remote_parameters, set_remote_parameters

__all__ = [
    "BackendName",
    "DropLog",
    "Logger",
    "Node",
    "ParameterReader",
    "Publisher",
    "ServiceClient",
    "Subscription",
    "Timer",
    "create_node",
    "dds_topic_name",
    "default_child_frame",
    "domain_id_from_env",
    "finite_check",
    "fully_qualified_node_name",
    "get_remote_parameters",
    "guarded_subscription_callback",
    "guarded_timer_callback",
    "normalize_namespace",
    "qos",
    "rclpy_available",
    "refuse_non_finite",
    "resolve_topic",
    "run_node",
    "seconds_to_stamp",
    "set_remote_parameters",
    "stamp_to_seconds",
    "validate_node_name",
]
