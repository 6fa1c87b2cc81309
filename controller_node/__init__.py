"""controller_node: the geometric controller (2.23) behind the arming gate and the failsafes.

The node is :class:`controller_node.node.ControllerNode`; ``ros2 run quadsafe_ros controller_node``
and ``quadsafe node controller`` run :func:`controller_node.node.main`. Topics and parameters:
ros/quadsafe_ros/README.md.
"""
