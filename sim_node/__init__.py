"""sim_node: the software-in-the-loop Crazyflie (pose, odom, /clock; lockstep with the controller).

The node is :class:`sim_node.node.SimNode`; ``ros2 run quadsafe_ros sim_node`` and
``quadsafe node sim`` run :func:`sim_node.node.main`; with ``roster`` it is
:class:`sim_node.fleet.FleetSim` (every vehicle of a roster, one /clock). Topics and parameters:
ros/quadsafe_ros/README.md.
"""
