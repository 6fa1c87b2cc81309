"""The quadsafe node suite for one vehicle: ``ros2 launch quadsafe_ros quadsafe.launch.py``.

``backend:=sim`` (default) starts sim_node, which publishes /clock and runs in lockstep
with the controller (every node then uses sim time) and flies the scenario's loop (by
default the hardware's: the controller streams full-state setpoints, the sim runs the
Crazyflie firmware's Lee controller on a gyro and the delayed, noisy mocap poses); ``backend:=mocap`` starts
mocap_bridge instead (wall-clock time). Both publish the same ``pose`` and ``odom``
topics, so the planner, controller and monitor do not change. Everything runs in the
vehicle's ``namespace`` (topics /cf1/pose, /cf1/trajectory, ...; /clock stays global).

Arguments: backend (sim|mocap), namespace (cf1), scenario (lab, seed_5m or a file),
real_time_factor (sim only; 0 = as fast as possible), and one params file per node
(defaults: this package's config/<node>.yaml).
"""

from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import EqualsSubstitution, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = "quadsafe_ros"
NODES = ("planner", "sim", "controller", "monitor", "mocap_bridge", "crazyflie_link")


def generate_launch_description() -> LaunchDescription:
    backend = LaunchConfiguration("backend")
    namespace = LaunchConfiguration("namespace")
    scenario = LaunchConfiguration("scenario")
    is_sim = EqualsSubstitution(backend, "sim")
    use_sim_time = ParameterValue(is_sim, value_type=bool)
    config = PathJoinSubstitution([FindPackageShare(PACKAGE), "config"])

    arguments = [
        DeclareLaunchArgument(
            "backend",
            default_value="sim",
            choices=["sim", "mocap"],
            description="sim: software-in-the-loop vehicle; mocap: motion-capture bridge",
        ),
        DeclareLaunchArgument("namespace", default_value="cf1", description="the vehicle's namespace"),
        DeclareLaunchArgument(
            "scenario", default_value="lab", description="scenario file or shipped name (lab, seed_5m)"
        ),
        DeclareLaunchArgument(
            "uri",
            default_value="radio://0/80/2M/E7E7E7E7E7",
            description="the Crazyflie's cflib URI (backend:=mocap: crazyflie_link sends the commands)",
        ),
        DeclareLaunchArgument(
            "real_time_factor",
            default_value="1.0",
            description="sim seconds per wall second (backend:=sim; 0 = as fast as possible)",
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

    def params(name: str, **extra: object) -> list:
        return [LaunchConfiguration(f"{name}_params"), {"use_sim_time": use_sim_time, **extra}]

    nodes = [
        Node(
            package=PACKAGE,
            executable="planner_node",
            name="planner",
            namespace=namespace,
            parameters=params("planner", scenario=scenario),
            output="screen",
        ),
        Node(
            package=PACKAGE,
            executable="sim_node",
            name="sim",
            namespace=namespace,
            parameters=[
                LaunchConfiguration("sim_params"),
                {
                    "scenario": scenario,
                    "real_time_factor": ParameterValue(LaunchConfiguration("real_time_factor"), value_type=float),
                },
            ],
            condition=IfCondition(is_sim),
            output="screen",
        ),
        Node(
            package=PACKAGE,
            executable="mocap_bridge",
            name="mocap_bridge",
            namespace=namespace,
            parameters=params("mocap_bridge"),
            condition=IfCondition(EqualsSubstitution(backend, "mocap")),
            output="screen",
        ),
        Node(
            package=PACKAGE,
            executable="crazyflie_link",
            name="crazyflie_link",
            namespace=namespace,
            parameters=params("crazyflie_link", scenario=scenario, uri=LaunchConfiguration("uri")),
            condition=IfCondition(EqualsSubstitution(backend, "mocap")),
            output="screen",
        ),
        Node(
            package=PACKAGE,
            executable="controller_node",
            name="controller",
            namespace=namespace,
            parameters=params("controller", scenario=scenario),
            output="screen",
        ),
        Node(
            package=PACKAGE,
            executable="monitor_node",
            name="monitor",
            namespace=namespace,
            parameters=params("monitor", scenario=scenario),
            output="screen",
        ),
    ]
    return LaunchDescription(arguments + nodes)
