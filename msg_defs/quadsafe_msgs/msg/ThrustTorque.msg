# The geometric controller's output (thesis (2.23)): collective thrust along
# the body z axis and the body-frame torque.
#
# Frame: torque in the body frame (header.frame_id, e.g. "cf1"; x forward,
# y left, z up, FLU).

std_msgs/Header header

# Collective thrust f along body +z [N], >= 0.
float64 thrust

# Body torque M = (M_x, M_y, M_z) [N m], body frame.
geometry_msgs/Vector3 torque
