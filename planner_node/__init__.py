"""planner_node: plans the reach-avoid mission (or loads PLAN.json), verifies it, publishes it latched.

The node is :class:`planner_node.node.PlannerNode`; ``ros2 run quadsafe_ros planner_node`` and
``quadsafe node planner`` run :func:`planner_node.node.main` (with ``roster``: a fleet, each vehicle's
plan in ``/<name>``). Topics and parameters:
ros/quadsafe_ros/README.md.
"""
