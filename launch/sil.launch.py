"""Software-in-the-loop: quadsafe.launch.py with backend:=sim (every other argument passes through)."""

from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    main = PathJoinSubstitution([FindPackageShare("quadsafe_ros"), "launch", "quadsafe.launch.py"])
    return LaunchDescription(
        [IncludeLaunchDescription(PythonLaunchDescriptionSource(main), launch_arguments={"backend": "sim"}.items())]
    )
