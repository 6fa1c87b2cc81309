"""crazyflie_link: the Crazyflie radio link (cflib) behind the controller, with the flight supervisor.

``crazyflie_link.link`` holds the logic (modes, arming, failsafes) and the cflib adapter;
``crazyflie_link.node`` the ROS node (``ros2 run quadsafe_ros crazyflie_link``).
cflib is the optional extra ``hardware``: ``pip install 'quadsafe-ros[hardware]'``.
"""
