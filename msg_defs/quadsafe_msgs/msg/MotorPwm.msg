# Motor commands for a Crazyflie, converted from ThrustTorque through the
# mixer and the thrust-to-PWM map (kappa_pwm).
#
# Motor order as the Crazyflie firmware numbers them (power_distribution_quadrotor.c):
# pwm[0] = M1 front-right, pwm[1] = M2 back-right, pwm[2] = M3 back-left,
# pwm[3] = M4 front-left, in the body frame (x forward, y left, z up).

# stamp: when the command was computed; frame_id: the vehicle's body frame (e.g. "cf1").
std_msgs/Header header

# PWM duty per motor, 0..65535 [-].
uint16[4] pwm

# True when at least one motor command was clipped to [0, 65535] (the
# commanded thrust/torque could not be met exactly).
bool saturated
