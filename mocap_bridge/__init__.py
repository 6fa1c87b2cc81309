"""mocap_bridge: motion capture in, the sim_node output contract (pose, odom) out.

The node is :class:`mocap_bridge.node.MocapBridge` with pluggable sources (``SOURCES``);
``ros2 run quadsafe_ros mocap_bridge`` and ``quadsafe node mocap_bridge`` run
:func:`mocap_bridge.node.main`. Topics and parameters: ros/quadsafe_ros/README.md.
"""
