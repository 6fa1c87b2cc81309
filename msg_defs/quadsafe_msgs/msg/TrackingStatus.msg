# Live tracking errors of the geometric controller compared against the
# certified uniform bounds (Theorem 4.3.1 and its corollaries).
#
# Frames: e_p, e_v in the world frame; e_R, e_w in the body frame (2.22).
# Only norms are carried here.

uint8 WAITING=0
uint8 ARMED=1
uint8 TRACKING=2
uint8 VIOLATION=3
uint8 FAILSAFE=4
uint8 READY=5      # a plan and a fresh pose: waiting for the operator's go (nothing flies)
uint8 ABORTING=6   # the operator's abort: hovering, then landing straight down
uint8 LANDED=7     # the abort's landing is complete: motors idle (latched)
uint8 EMERGENCY=8  # the operator's emergency: motors off (latched)

std_msgs/Header header

# Error norms (2.22): e_p = ||e_p|| [m], e_v = ||e_v|| [m/s], e_r = ||e_R|| [-],
# e_w = ||e_Omega|| [rad/s]. (ROS field names are lower case.)
float64 e_p
float64 e_v
float64 e_r
float64 e_w

# Translational and rotational Lyapunov function values V1, V2 (Ch. 4).
float64 v1
float64 v2

# Uniform position and velocity bounds L_p [m], L_v [m/s] (4.58), (4.59).
float64 l_p
float64 l_v

# The time-varying bound L(t) on ||e_p|| at this instant [m] (4.57).
float64 bound

# One of the constants above.
uint8 state

# Human-readable detail (e.g. which bound was violated).
string detail

# Time along the trajectory [s] since tracking started (the controller's
# supervisor armed at header.stamp - trajectory_time); -1 when not tracking.
float64 trajectory_time
