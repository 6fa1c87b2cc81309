# A lab's parameters for flying one Crazyflie with OptiTrack (README.md, "Flying a real Crazyflie").
# Use it as the params file of every node:
#   ros2 launch quadsafe_ros quadsafe.launch.py backend:=mocap \
#     mocap_bridge_params:=hardware_example.yaml controller_params:=hardware_example.yaml ...
# Node names match the launch file's (namespace /cf1). Change the marked values for your lab.
/**/mocap_bridge:
  ros__parameters:
    source: natnet
    body_name: cf1                    # CHANGE: the rigid body's name in Motive (or natnet_body_id)
    natnet_body_id: -1                # -1: pick by body_name through Motive's model definitions
    natnet_server_address: 192.168.10.1   # CHANGE: the Motive PC (thesis 5.3.4: 192.168.10.1)
    natnet_local_address: 192.168.10.4    # CHANGE: this PC on the mocap network (thesis: 192.168.10.4)
    natnet_multicast: true            # Motive: Streaming > Transmission Type Multicast (or false for Unicast)
    natnet_multicast_group: 239.255.42.99
    natnet_command_port: 1510
    natnet_data_port: 1511
    natnet_version: ""                # "" = ask Motive; or "3.1" (quoted) when the command port is blocked
    up_axis: y_up                     # Motive's default Up Axis is Y; z_up if you set Z up in Motive
    max_speed: 3.0                    # [m/s] faster apparent motion is rejected as a teleport
    stamp_source: message             # Motive's frame time on this PC's clock
/**/controller:
  ros__parameters:
    scenario: lab
    pose_timeout_s: 0.1               # the mocap runs at 100-120 Hz
/**/crazyflie_link:
  ros__parameters:
    uri: radio://0/80/2M/E7E7E7E7E7   # CHANGE: your Crazyflie's radio address
    mode: onboard
    scenario: lab
    rate_hz: 100.0
    pose_timeout_s: 0.2
    failsafe_action: land
    land_duration_s: 2.5
