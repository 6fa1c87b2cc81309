"""The quadsafe node suite for one vehicle: ``ros2 launch quadsafe_ros quadsafe.launch.py``.

``backend:=sim`` (default) starts sim_node, which publishes /clock and runs in lockstep
with the controller (every node then uses sim time) and flies the scenario's loop (by
default the hardware's: the controller streams full-state setpoints, the sim runs the
Crazyflie firmware's Lee controller on a gyro and the delayed, noisy mocap poses); ``backend:=mocap`` starts
mocap_bridge instead (wall-clock time). Both publish the same ``pose`` and ``odom``
topics, so the planner, controller and monitor do not change. Everything runs in the
vehicle's ``namespace`` (topics /cf1/pose, /cf1/trajectory, ...; /clock stays global).

Arguments: backend (sim|mocap), namespace (cf1), rviz (false; true starts RViz2 with
config/quadsafe.rviz in the vehicle's namespace), one params file per node (defaults:
this package's config/<node>.yaml), and three that override the params files only when
given: scenario (lab, seed_5m or a file; planner, sim, controller, monitor, crazyflie_link),
uri (crazyflie_link) and real_time_factor (sim; 0 = as fast as possible). Left out, each
node keeps its params file's value (else its own default: scenario lab, uri
radio://0/80/2M/E7E7E7E7E7, real_time_factor 1.0): the ``uri`` in a lab's params file
is not replaced by a default radio address. ``use_sim_time`` follows the backend unless the
argument ``use_sim_time`` says otherwise (true beside a simulated server that publishes /clock).

``backend:=crazyswarm2`` (issue 13, next to a running ``ros2 launch crazyflie launch.py``)
starts only the planner, controller and monitor: the lab's crazyflie_server flies the
vehicle and motion_capture_tracking tracks it, so no mocap_bridge and no crazyflie_link run.
The controller streams cmd_full_state to the server (``server:=crazyswarm2``, onboard
mode), configures it at go (Lee, the certified gains, arm) and calls its
notify_setpoints_stop/land/emergency in a failsafe; ``lab_layout`` says where its poses
come from (``motion_capture_tracking``: ``/poses``; ``server_pose``: the server's
``/<name>/pose``); the monitor reads the server's ``odom``. Nothing of ours publishes on a
name the server writes (pose, odom, status, /tf of <name>). Go is the operator's.

Operator control (issue 12): the controller arms only on the operator's go
(``quadsafe go --namespace /cf1`` or ``ros2 service call /cf1/go std_srvs/srv/Trigger``).
With ``backend:=sim`` the launch sends it (``auto_go`` true) unless ``manual_go:=true``;
with ``backend:=mocap`` (a real vehicle) go is always the operator's (``auto_go`` false,
whatever a params file says). ``real_time_factor`` goes to the controller too (its
wall-clock pose watchdog is scaled by it).

Trust on the wire (docs/lab_network.md): ``discovery_range`` sets
ROS_AUTOMATIC_DISCOVERY_RANGE for every node; left out, ``backend:=sim`` runs them with
LOCALHOST (the whole graph is on this machine; sourcing Jazzy sets SUBNET otherwise) and
``backend:=mocap`` keeps the environment's. ``enclaves:=/quadsafe`` runs each node in the
SROS2 enclave ``/quadsafe/<node>`` (``--ros-args --enclave``); security itself is switched
on by ROS_SECURITY_KEYSTORE, ROS_SECURITY_ENABLE=true and ROS_SECURITY_STRATEGY=Enforce in
the environment, as for any ROS 2 node.

Several vehicles (issue 13 item 5): ``roster:=FILE`` (or a shipped roster, ``lab_pair``) flies
every vehicle of the roster (quadsafe_ros/files/roster.py): one planner_node in ``/`` plans
them once as a fleet (their tubes kept apart by the summed margins) and publishes each plan in
``/<name>``; with ``backend:=sim`` one sim_node in ``/`` simulates them all on the one /clock
(lockstep with every controller); per vehicle a controller_node and a monitor_node in
``/<name>`` with the scenario ``ROSTER#<name>`` (with ``backend:=mocap`` also its mocap_bridge
and crazyflie_link, given the vehicle's ``uri``). ``namespace``, ``scenario``, ``uri`` and
``rviz`` are not used then.

The nodes are made by an OpaqueFunction, where the launch arguments are known, so that
an argument left out adds nothing after the params file (a launch_ros parameter
dictionary cannot leave out a key by substitution).
"""

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.launch_context import LaunchContext
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = "quadsafe_ros"
NODES = ("planner", "sim", "controller", "monitor", "mocap_bridge", "crazyflie_link")
# Launch arguments that override a params file only when given: (type, the nodes they go to).
OVERRIDES: dict[str, tuple[type, tuple[str, ...]]] = {
    "scenario": (str, ("planner", "sim", "controller", "monitor", "crazyflie_link")),
    "uri": (str, ("crazyflie_link",)),
    "real_time_factor": (float, ("sim", "controller")),
}


def node_parameters(context: LaunchContext, name: str) -> list:
    """The ``parameters`` of node ``name``: its params file, then only the launch arguments given."""
    backend = LaunchConfiguration("backend").perform(context)
    extra: dict[str, object] = {}
    if name != "sim":  # the sim publishes /clock on wall time
        sim_time = LaunchConfiguration("use_sim_time").perform(context)
        extra["use_sim_time"] = backend == "sim" if sim_time == "" else sim_time == "true"
    if name == "controller":  # the operator's go: automatic in simulation only (module docstring)
        extra["auto_go"] = backend == "sim" and LaunchConfiguration("manual_go").perform(context) != "true"
    if backend == "crazyswarm2" and name == "controller":  # client mode (module docstring)
        extra.update(server="crazyswarm2", mode="onboard", pose_source=client_pose_source(context))
    for argument, (kind, nodes) in OVERRIDES.items():
        value = LaunchConfiguration(argument).perform(context)
        if name in nodes and value != "":
            extra[argument] = ParameterValue(LaunchConfiguration(argument), value_type=kind)
    params: list = [LaunchConfiguration(f"{name}_params")]
    if extra:
        params.append(extra)
    return params


DISCOVERY_RANGES = ("OFF", "LOCALHOST", "SUBNET", "SYSTEM_DEFAULT")


def node_wire(context: LaunchContext, name: str) -> dict:
    """Node keyword arguments for discovery range and SROS2 enclave (see the module docstring)."""
    backend = LaunchConfiguration("backend").perform(context)
    discovery = LaunchConfiguration("discovery_range").perform(context) or ("LOCALHOST" if backend == "sim" else "")
    prefix = LaunchConfiguration("enclaves").perform(context).rstrip("/")
    wire: dict = {}
    if discovery:
        if discovery not in DISCOVERY_RANGES:
            raise ValueError(f"discovery_range: one of {', '.join(DISCOVERY_RANGES)}, got {discovery!r}")
        wire["additional_env"] = {"ROS_AUTOMATIC_DISCOVERY_RANGE": discovery}
    if prefix:
        wire["ros_arguments"] = ["--enclave", f"{prefix}/{name}"]
    return wire


LAB_LAYOUTS = ("motion_capture_tracking", "server_pose")  # quadsafe_ros.transport.crazyswarm2.LAB_LAYOUTS


def client_pose_source(context: LaunchContext) -> str:
    """backend:=crazyswarm2: the controller's pose_source for ``lab_layout`` (transport.crazyswarm2.layout_pose_source)."""
    layout = LaunchConfiguration("lab_layout").perform(context)
    if layout not in LAB_LAYOUTS:
        raise ValueError(f"lab_layout: one of {', '.join(LAB_LAYOUTS)}, got {layout!r}")
    return "named_pose_array" if layout == "motion_capture_tracking" else "pose"


def _nodes(context: LaunchContext) -> list[Node]:
    backend = LaunchConfiguration("backend").perform(context)
    roster = LaunchConfiguration("roster").perform(context)
    if roster:
        return _fleet_nodes(context, roster)
    namespace = LaunchConfiguration("namespace")
    nodes = [
        Node(
            package=PACKAGE,
            executable="planner_node",
            name="planner",
            namespace=namespace,
            parameters=node_parameters(context, "planner"),
            output="screen",
            **node_wire(context, "planner"),
        ),
    ]
    if backend == "crazyswarm2":
        pass  # client mode: the lab's crazyflie_server and motion_capture_tracking run; no sim, bridge or link
    elif backend == "sim":
        nodes.append(
            Node(
                package=PACKAGE,
                executable="sim_node",
                name="sim",
                namespace=namespace,
                parameters=node_parameters(context, "sim"),
                output="screen",
                **node_wire(context, "sim"),
            )
        )
    else:
        nodes += [
            Node(
                package=PACKAGE,
                executable="mocap_bridge",
                name="mocap_bridge",
                namespace=namespace,
                parameters=node_parameters(context, "mocap_bridge"),
                output="screen",
                **node_wire(context, "mocap_bridge"),
            ),
            Node(
                package=PACKAGE,
                executable="crazyflie_link",
                name="crazyflie_link",
                namespace=namespace,
                parameters=node_parameters(context, "crazyflie_link"),
                output="screen",
                **node_wire(context, "crazyflie_link"),
            ),
        ]
    nodes += [
        Node(
            package=PACKAGE,
            executable="controller_node",
            name="controller",
            namespace=namespace,
            parameters=node_parameters(context, "controller"),
            output="screen",
            **node_wire(context, "controller"),
        ),
        Node(
            package=PACKAGE,
            executable="monitor_node",
            name="monitor",
            namespace=namespace,
            parameters=node_parameters(context, "monitor"),
            output="screen",
            **node_wire(context, "monitor"),
        ),
    ]
    if LaunchConfiguration("rviz").perform(context).lower() in ("true", "1"):
        nodes.append(_rviz(context))
    return nodes


def _fleet_nodes(context: LaunchContext, roster_name: str) -> list[Node]:
    """A roster's vehicles (module docstring, "Several vehicles"): one planner and (sim) one sim in /,
    per vehicle /<name> its controller and monitor (mocap: its bridge and link, with its URI)."""
    from quadsafe_ros.files.roster import load_roster, resolve_roster

    backend = LaunchConfiguration("backend").perform(context)
    path = str(resolve_roster(roster_name))  # absolute: every node reads the same file
    roster = load_roster(path)
    sim = backend == "sim"
    auto_go = sim and LaunchConfiguration("manual_go").perform(context) != "true"
    rtf = LaunchConfiguration("real_time_factor").perform(context)
    rtf_param = {"real_time_factor": ParameterValue(LaunchConfiguration("real_time_factor"), value_type=float)}

    def params(name: str, extra: dict) -> dict:
        """The keywords every fleet node shares: its params file, then the fleet's values."""
        return {
            "parameters": [LaunchConfiguration(f"{name}_params"), extra],
            "output": "screen",
            **node_wire(context, name),
        }

    rtf_given = rtf_param if rtf else {}
    nodes = [
        Node(
            package=PACKAGE,
            executable="planner_node",
            name="planner",
            namespace="/",
            **params("planner", {"roster": path, "use_sim_time": sim}),
        )
    ]
    if sim:
        nodes.append(
            Node(
                package=PACKAGE,
                executable="sim_node",
                name="sim",
                namespace="/",
                **params("sim", {"roster": path, **rtf_given}),
            )
        )
    for v in roster.vehicles:
        ref = v.scenario.source
        if not sim:
            nodes.append(
                Node(
                    package=PACKAGE,
                    executable="mocap_bridge",
                    name="mocap_bridge",
                    namespace=v.name,
                    **params("mocap_bridge", {"use_sim_time": False}),
                )
            )
            link = {"use_sim_time": False, "scenario": ref, "uri": v.uri}
            nodes.append(
                Node(
                    package=PACKAGE,
                    executable="crazyflie_link",
                    name="crazyflie_link",
                    namespace=v.name,
                    **params("crazyflie_link", link),
                )
            )
        ctl = {"use_sim_time": sim, "scenario": ref, "auto_go": auto_go, **rtf_given}
        nodes.append(
            Node(
                package=PACKAGE,
                executable="controller_node",
                name="controller",
                namespace=v.name,
                **params("controller", ctl),
            )
        )
        nodes.append(
            Node(
                package=PACKAGE,
                executable="monitor_node",
                name="monitor",
                namespace=v.name,
                **params("monitor", {"use_sim_time": sim, "scenario": ref}),
            )
        )
    return nodes


def rviz_config_for(template: str, namespace: str) -> str:
    """The shipped RViz config (written for /cf1) with its topics in ``namespace``."""
    ns = "/" + namespace.strip("/")
    return template if ns == "/cf1" else template.replace("/cf1/", f"{ns}/")


def _rviz(context: LaunchContext) -> Node:
    import tempfile
    from pathlib import Path

    shipped = Path(PathJoinSubstitution([FindPackageShare(PACKAGE), "config", "quadsafe.rviz"]).perform(context))
    text = rviz_config_for(shipped.read_text(), LaunchConfiguration("namespace").perform(context))
    out = Path(tempfile.mkdtemp(prefix="quadsafe-rviz-")) / "quadsafe.rviz"
    out.write_text(text)
    return Node(
        package="rviz2",
        executable="rviz2",
        name="rviz",
        arguments=["-d", str(out)],
        parameters=[{"use_sim_time": LaunchConfiguration("backend").perform(context) == "sim"}],
        output="screen",
    )


def generate_launch_description() -> LaunchDescription:
    config = PathJoinSubstitution([FindPackageShare(PACKAGE), "config"])
    arguments = [
        DeclareLaunchArgument(
            "backend",
            default_value="sim",
            choices=["sim", "mocap", "crazyswarm2"],
            description="sim: software-in-the-loop vehicle; mocap: motion-capture bridge; crazyswarm2: client "
            "of a running crazyflie_server (ros2 launch crazyflie launch.py)",
        ),
        DeclareLaunchArgument(
            "lab_layout",
            default_value="motion_capture_tracking",
            choices=list(LAB_LAYOUTS),
            description="backend:=crazyswarm2: poses from motion_capture_tracking's /poses, or the server's "
            "/<name>/pose (server_pose)",
        ),
        DeclareLaunchArgument("namespace", default_value="cf1", description="the vehicle's namespace"),
        DeclareLaunchArgument(
            "roster",
            default_value="",
            description="a roster file or shipped name (lab_pair): fly all its vehicles, each in /<name> "
            "(one planner and one sim for all; namespace, scenario and uri are then the roster's)",
        ),
        DeclareLaunchArgument(
            "use_sim_time",
            default_value="",
            choices=["", "true", "false"],
            description="'' = true for backend:=sim only; true beside a simulated server that publishes /clock "
            "(crazyflie launch.py backend:=sim, or sim_node server:=crazyswarm2 publish_clock:=true)",
        ),
        DeclareLaunchArgument(
            "scenario",
            default_value="",
            description="scenario file or shipped name (lab, seed_5m); '' = each params file's (else lab)",
        ),
        DeclareLaunchArgument(
            "uri",
            default_value="",
            description="the Crazyflie's cflib URI (backend:=mocap: crazyflie_link sends the commands); "
            "'' = the crazyflie_link params file's (else radio://0/80/2M/E7E7E7E7E7)",
        ),
        DeclareLaunchArgument(
            "manual_go",
            default_value="false",
            choices=["true", "false"],
            description="backend:=sim: wait for the operator's go (quadsafe go, or the go service) "
            "instead of sending it automatically; backend:=mocap always waits",
        ),
        DeclareLaunchArgument(
            "real_time_factor",
            default_value="",
            description="sim seconds per wall second (backend:=sim; 0 = as fast as possible); "
            "'' = the sim params file's (else 1.0)",
        ),
        DeclareLaunchArgument(
            "rviz",
            default_value="false",
            choices=["true", "false"],
            description="start RViz2 with this package's config/quadsafe.rviz (the plan, the vehicle, the errors)",
        ),
        DeclareLaunchArgument(
            "discovery_range",
            default_value="",
            description="ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes (OFF, LOCALHOST, SUBNET, SYSTEM_DEFAULT); "
            "'' = LOCALHOST for backend:=sim, the environment's for backend:=mocap",
        ),
        DeclareLaunchArgument(
            "enclaves",
            default_value="",
            description="SROS2 enclave prefix: each node runs in <enclaves>/<node> (e.g. /quadsafe -> "
            "/quadsafe/controller); '' = no --enclave",
        ),
    ]
    for name in NODES:
        arguments.append(
            DeclareLaunchArgument(
                f"{name}_params",
                default_value=PathJoinSubstitution([config, f"{name}.yaml"]),
                description=f"params file of the {name} node",
            )
        )
    return LaunchDescription([*arguments, OpaqueFunction(function=_nodes)])
