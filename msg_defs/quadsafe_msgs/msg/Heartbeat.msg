# A node's heartbeat (issue 12, liveness): published on <ns>/heartbeat at a fixed rate
# (10 Hz) on a wall-clock (steady) timer, so it keeps coming when sim time stops.
# Receivers time it by their own steady clock, never by the stamp: a peer not heard for
# its timeout [s] is silent (quadsafe_ros.control.liveness has the per-pair rules).
# QoS: reliable, volatile, keep-last 1 (only the latest matters; reliable so that any
# reader, reliable or best-effort, matches).

# header.stamp: the sender's ROS time [s] (sim time freezes when /clock stops: informative
# only); header.frame_id is unused (no frame).
std_msgs/Header header

# The sender's role: "sim", "link", "controller" or "monitor".
string role

# Fully qualified node name, e.g. "/cf1/controller".
string node

# The sender's mode: a quadsafe_msgs/TrackingStatus state constant (255: none).
uint8 state

# Counts up by one per heartbeat from 0 (a gap shows lost ones).
uint32 sequence
