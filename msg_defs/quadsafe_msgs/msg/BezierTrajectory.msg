# A piecewise Bezier reference trajectory (thesis Ch. 3) fitted through a
# SafeTube by linear programming, with the controller gains and the uniform
# bounds (Theorem 4.3.1, (4.58)-(4.60)) it was planned and certified for.
#
# Frame: control points are in header.frame_id (the world frame, z up), in
# metres (and radians for a yaw row). Time along the trajectory starts at
# start_time; segment k spans durations[k] seconds.

std_msgs/Header header

# Time at which the trajectory starts (t = 0 of segment 0), on the ROS clock.
builtin_interfaces/Time start_time

# Duration of each segment [s]; length num_segments, every entry > 0.
float64[] durations

# Number of segments and of control points per segment (Bezier degree + 1).
uint32 num_segments
uint32 points_per_segment

# Coordinates per control point: 3 (x, y, z [m]) or 4 (x, y, z [m], yaw psi [rad]).
uint32 dimension

# Control points flattened in row-major order of shape
# (num_segments, points_per_segment, dimension) [m] (yaw in rad).
float64[] control_points

# Controller gains (2.23) the bounds were computed for (ROS field names are
# lower case: kr is the thesis' k_R, kw its k_omega):
# kp [N/m], kv [N s/m], kr [N m], kw [N m s].
float64 kp
float64 kv
float64 kr
float64 kw

# Lyapunov weights gamma1, gamma2 in (0, 1) (c1, c2 of the certificate) [-].
float64 gamma1
float64 gamma2

# Uniform bounds it was planned for (l_p is the thesis' L_p, etc.): position
# L_p [m] (4.58), velocity L_v [m/s] (4.59), force L_f [N] (4.60).
float64 l_p
float64 l_v
float64 l_f

# Levels V1_bar, V2_bar of the translational and rotational Lyapunov
# functions the initial condition must satisfy (4.62), and the decay rate
# beta [1/s] (4.52).
float64 v1_bar
float64 v2_bar
float64 beta
