<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quadsafe_ros</name>
  <version>0.1.0</version>
  <description>Formally guaranteed reach-avoid flight for Crazyflie quadrotors: planner, software-in-the-loop sim, geometric controller, bound monitor and mocap bridge nodes.</description>
  <maintainer email="quadsafe@example.org">quadsafe developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>quadsafe_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <!-- services: the operator's Trigger services, remote parameters (transport/remote_parameters.py) -->
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- Third-party interfaces the nodes use (copies in msg_defs/third_party serve the DDS
       backend; under rclpy the real packages provide the types): motion_capture_tracking's
       /poses for mocap_bridge, Crazyswarm2's FullState for the onboard mode. -->
  <exec_depend>motion_capture_tracking_interfaces</exec_depend>
  <exec_depend>crazyflie_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- The planner's LP needs cvxpy, which has no rosdep key: pip install cvxpy (or the
       repository: pip install -e .) into the Python that runs rclpy. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
