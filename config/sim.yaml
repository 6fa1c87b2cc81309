# sim_node parameters. The vehicle and the loop as flown (pose rate, latency, mocap noise, gyro,
# firmware rate, onboard/offboard) default to the scenario's (its vehicle: and loop: sections;
# the lab's loop is the hardware default: onboard, the firmware's Lee at 500 Hz on a gyro).
# Set any of the commented parameters to override the scenario.
/**:
  ros__parameters:
    roster: ""                     # a roster (several vehicles): simulate them all here, on one /clock
    scenario: lab                  # the launch file passes its scenario argument
    frame_id: world
    child_frame_id: ""             # "" = the namespace's last token (cf1), else base_link
    publish_tf: true               # the true pose on /tf: world -> child_frame_id (RViz, Foxglove)
    # mass: 0.033                  # [kg]                      (default: the scenario's vehicle)
    # inertia_diagonal: [2.31e-5, 2.31e-5, 4.125e-5]   # [kg m^2]
    # gravity: 9.81
    # arm_length: 0.046            # [m] firmware ARM_LENGTH
    # torque_to_thrust: 0.0069929  # [m] firmware THRUST2TORQUE (2.1+ propellers)
    # kappa_pwm: 120000.0          # PWM per newton (thesis 5.3.3)
    start_at_trajectory: true      # place the vehicle at the first trajectory's start
    initial_position: [0.0, 0.0, 0.0]   # used when start_at_trajectory is false
    initial_yaw: 0.0
    # physics_rate: 500.0          # [Hz], >= 500 and >= firmware_rate
    # pose_rate: 100.0             # [Hz]                      (default: loop.pose_rate)
    # command_source: full_state   # full_state (cmd_full_state, onboard firmware), thrust_torque
    #                              # (cmd_thrust_torque) or pwm (cmd_pwm)   (default: from loop.mode)
    # firmware_rate: 500.0         # [Hz] onboard Lee          (default: loop.firmware_rate)
    # gyro_noise: 0.01             # [rad/s] error bound       (default: loop.gyro_noise)
    gyro_bias_random_walk: 0.0     # [rad/s/sqrt(s)] (0: a constant bias)
    command_timeout_s: 0.5         # commands older than this: motors off (firmware watchdog)
    # Perturbations (the thesis's Webots runs had "stochastic perturbations"):
    # position_noise: 0.0005       # [m] per axis              (default: loop.position_noise)
    # attitude_noise: 0.002        # [rad] angle               (default: loop.attitude_noise)
    noise_distribution: truncated_normal  # inside those bounds (the loop bounds' assumption); uniform; gaussian (beyond)
    # latency_s: 0.02              # [s], exact: pose stamped at measurement, published later (default: loop.latency)
    dropout_probability: 0.0
    motor_saturation: true         # thrust/torque (and the firmware's) through the PWM clamp
    seed: 0
    # Time: publish /clock and advance in lockstep with the controller (use_sim_time elsewhere).
    publish_clock: true
    lockstep: true
    real_time_factor: 1.0          # 0 = as fast as the graph can go (lockstep only)
    lockstep_timeout_s: 1.0        # wall time to wait for the command answering a pose
    ground_z: 0.0
    # Crazyswarm2 stand-in (issue 13): also play crazyflie_server (services, parameters, status, /poses).
    server: ""                     # "crazyswarm2": the firmware's gains and controller come from the client
