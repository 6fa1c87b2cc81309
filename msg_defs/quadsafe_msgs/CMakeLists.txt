cmake_minimum_required(VERSION 3.8)
project(quadsafe_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

# The same .msg files are parsed by quadsafe_ros.transport.types (rosbags) for the
# Cyclone DDS backend and the bag writer: keep this list equal to msg/*.msg.
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/BezierTrajectory.msg"
  "msg/Heartbeat.msg"
  "msg/MotorPwm.msg"
  "msg/OperatorCommand.msg"
  "msg/SafeTube.msg"
  "msg/ThrustTorque.msg"
  "msg/TrackingStatus.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
