"""monitor_node: live tracking errors and Lyapunov values against the certified bounds.

The node is :class:`monitor_node.node.MonitorNode`; ``ros2 run quadsafe_ros monitor_node`` and
``quadsafe node monitor`` run :func:`monitor_node.node.main`. Topics and parameters:
ros/quadsafe_ros/README.md.
"""
