# crazyflie_link parameters (crazyflie_link/link.py; README.md "Flying a real Crazyflie" explains each mode).
/**:
  ros__parameters:
    uri: radio://0/80/2M/E7E7E7E7E7   # cflib URI: radio://<dongle>/<channel>/<rate>/<address>, usb://0, udp://127.0.0.1:19850
    mode: onboard                     # onboard (stock firmware: ctrlLee + full-state setpoints), pwm (modified firmware), motor_power_set (bench only)
    scenario: lab                     # the vehicle model and certificate the trajectory must match (same as the controller's)
    frame_id: world
    rate_hz: 100.0                    # setpoint stream [Hz]
    forward_pose: true                # mocap pose -> the Crazyflie's estimator (extpose), as Crazyswarm2
    # failsafes
    pose_timeout_s: 0.2               # no mocap pose for this long -> failsafe
    status_timeout_s: 0.5             # no controller_status for this long while flying -> failsafe
    command_timeout_s: 0.1            # pwm modes: no cmd_pwm for this long -> failsafe
    link_timeout_s: 0.5               # nothing heard from the vehicle for this long -> failsafe
    link_quality_min: 0.0             # radio link quality [%] below this -> failsafe (0 = off)
    failsafe_on_violation: true       # a monitor VIOLATION (||e|| beyond a certified bound) -> failsafe
    failsafe_action: land             # land (high-level commander) or stop (motors off: the vehicle falls)
    land_height: 0.0                  # [m]
    land_duration_s: 2.5              # [s]
    # arming: approach from the pose at arming to the trajectory's start (then hover until the gate holds)
    approach_speed: 0.25              # peak speed [m/s]
    approach_min_s: 3.0               # [s]
    # onboard: ctrlLee error clamps (refused unless above the certified L_p, L_v)
    position_error_limit: 100.0       # ctrlLee.Kpos_P_limit [m]
    velocity_error_limit: 100.0       # ctrlLee.Kpos_D_limit [m/s]
    # pwm: only with a firmware patched to decode the legacy PWM packet
    i_have_modified_firmware: false
    pwm_packet_type: 240              # generic-commander packet type your patched firmware decodes
    # motor_power_set: bench tests only (vehicle held down, propellers clear)
    bench_test: false
    bench_thrust_fraction: 0.5        # collective thrust cap, fraction of m g (< 1: cannot lift off)
    bench_max_lift_m: 0.05            # mocap z rising more than this -> motors off [m]
    motor_power_rate_hz: 10.0         # motorPowerSet writes take ~15 ms each
    connect_timeout_s: 20.0
    quaternion_tolerance: 1.0e-3
    # pose plausibility (as the controller's): implausible poses are not forwarded to the estimator
    pose_future_tolerance_s: 0.03  # [s] a pose stamped later than the clock + this is implausible (dropped)
    pose_position_noise_m: 0.01    # [m] allowed on top of the jump the dynamics can make between two poses
    max_implausible_poses: 10      # implausible poses in a row while flying: failsafe (fewer: dropped, counted)
