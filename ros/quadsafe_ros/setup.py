"""ament_python package ``quadsafe_ros``: ``ros2 run quadsafe_ros <node>`` and ``ros2 launch quadsafe_ros ...``.

colcon never finds a package nested inside another, so the repository root is not a
package and this directory reaches the sources through relative symlinks
(quadsafe_ros, the node packages, msg_defs, launch, config -> ../../...);
setuptools follows them. The other colcon package is msg_defs/quadsafe_msgs (ament_cmake).
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "quadsafe_ros"
NODE_PACKAGES = ["planner_node", "sim_node", "controller_node", "monitor_node", "mocap_bridge", "crazyflie_link"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*", "msg_defs", *NODE_PACKAGES]),
    package_data={
        PACKAGE: ["scenarios/*.yaml", "scenarios/rosters/*.yaml", "py.typed"],
        "msg_defs": ["quadsafe_msgs/msg/*.msg", "third_party/*/msg/*.msg"],
    },
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.py"))),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml") + glob("config/*.rviz") + glob("config/*.json"))),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="quadsafe developers",
    maintainer_email="quadsafe@example.org",
    description="quadsafe node suite: planner, sim, controller, monitor and mocap bridge",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "planner_node = planner_node.node:main",
            "sim_node = sim_node.node:main",
            "controller_node = controller_node.node:main",
            "monitor_node = monitor_node.node:main",
            "mocap_bridge = mocap_bridge.node:main",
            "crazyflie_link = crazyflie_link.node:main",
            "quadsafe = quadsafe_ros.cli:main",
        ],
    },
)
