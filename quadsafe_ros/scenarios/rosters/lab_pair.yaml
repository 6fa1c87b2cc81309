# Two Crazyflies in the lab of thesis 5.3.1 (scenario lab: the 2 m x 2 m x 1.5 m room with one pillar),
# each on its own side of the pillar. `quadsafe sil --roster lab_pair --bag DIR` flies both;
# `ros2 launch quadsafe_ros quadsafe.launch.py roster:=lab_pair backend:=sim` too.
#
# The fleet planner (quadsafe_ros/planning/fleet.py) plans cf1 first, then cf2 around cf1's tube
# inflated by both margins (each about 0.21 m with the lab's tuned gains): the tubes end up at
# least m_cf1 + m_cf2 + clearance apart, a static separation (whenever each vehicle flies).

name: lab_pair
scenario: lab            # the room, the vehicle, the loop: shared by both
clearance: 0.05          # [m] beyond the summed margins: the Crazyflies' own size
vehicles:
  - name: cf1
    uri: radio://0/80/2M/E7E7E7E701
    start: [-0.6, -0.6, 1.0]
    target: {lower: [0.3, -0.85, 0.8], upper: [0.85, -0.3, 1.4]}
  - name: cf2
    uri: radio://0/80/2M/E7E7E7E702
    start: [0.6, 0.6, 1.0]
    target: {lower: [-0.85, 0.3, 0.8], upper: [-0.3, 0.85, 1.4]}
