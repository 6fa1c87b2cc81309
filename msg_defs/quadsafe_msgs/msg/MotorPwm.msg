# Motor commands for a Crazyflie, converted from ThrustTorque through the
# mixer and the thrust-to-PWM map (kappa_pwm).
#
# Motor order as the Crazyflie firmware numbers them: M1..M4.

std_msgs/Header header

# PWM duty per motor, 0..65535 [-].
uint16[4] pwm

# True when at least one motor command was clipped to [0, 65535] (the
# commanded thrust/torque could not be met exactly).
bool saturated
