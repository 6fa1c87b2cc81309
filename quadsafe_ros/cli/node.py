"""``quadsafe node <planner|sim|controller|monitor|mocap_bridge> [--ros-args ...]``: one node, no ROS needed.

Runs the same ``main(argv)`` as ``ros2 run quadsafe_ros <name>_node``: the arguments after
the node name are the node's command line (``--ros-args -p name:=value``, ``--params-file``,
``-r __ns:=/cf1``...). The transport is rclpy when it can be imported, else Cyclone DDS
(``QUADSAFE_TRANSPORT=dds|rclpy`` forces one).
"""

from __future__ import annotations

import argparse
import importlib

# node name -> module whose main(argv) runs it (the ros2 run executables of ros/quadsafe_ros/setup.py).
NODES: dict[str, str] = {
    "planner": "planner_node.node",
    "sim": "sim_node.node",
    "controller": "controller_node.node",
    "monitor": "monitor_node.node",
    "mocap_bridge": "mocap_bridge.node",
    "crazyflie_link": "crazyflie_link.node",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", choices=sorted(NODES), help="which node to run")
    parser.add_argument(
        "node_args",
        nargs=argparse.REMAINDER,
        metavar="...",
        help="the node's arguments, e.g. --ros-args -p scenario:=lab",
    )


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(NODES[args.name])
    return int(module.main([f"quadsafe-node-{args.name}", *args.node_args]))
