"""quadsafe_ros: formally guaranteed reach-avoid flight for Crazyflie quadrotors.

The top-level package is the ROS-free core (numpy/scipy): vehicle model,
geometric controller, differential flatness, simulator, uniform bounds and
autotuning, safe tube and Bezier planning. ``quadsafe_ros.transport`` holds the
ROS 2 interface layer (rclpy or Cyclone DDS); the node packages sit on top.
"""

__version__ = "0.1.0"
