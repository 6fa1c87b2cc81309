# sim_node parameters: a Crazyflie 2.1 (thesis 5.1; arm and torque ratio from the firmware).
/**:
  ros__parameters:
    frame_id: world
    child_frame_id: ""             # "" = the namespace's last token (cf1), else base_link
    mass: 0.033                    # [kg]
    inertia_diagonal: [2.31e-5, 2.31e-5, 4.125e-5]   # [kg m^2]
    gravity: 9.81
    arm_length: 0.046              # [m] firmware ARM_LENGTH
    torque_to_thrust: 0.0069929    # [m] firmware THRUST2TORQUE (2.1+ propellers)
    kappa_pwm: 120000.0            # PWM per newton (thesis 5.3.3)
    start_at_trajectory: true      # place the vehicle at the first trajectory's start
    initial_position: [0.0, 0.0, 0.0]   # used when start_at_trajectory is false
    initial_yaw: 0.0
    physics_rate: 500.0            # [Hz], >= 500
    pose_rate: 100.0               # [Hz], mocap-like
    command_source: thrust_torque  # thrust_torque (cmd_thrust_torque) or pwm (cmd_pwm)
    command_timeout_s: 0.5         # commands older than this: motors off (firmware watchdog)
    # Perturbations (the thesis's Webots runs had "stochastic perturbations"):
    position_noise_std: 0.0        # [m]
    attitude_noise_std: 0.0        # [rad]
    latency_s: 0.0                 # [s], pose stamped at measurement, published later
    dropout_probability: 0.0
    motor_saturation: true         # thrust/torque through the PWM clamp
    seed: 0
    # Time: publish /clock and advance in lockstep with the controller (use_sim_time elsewhere).
    publish_clock: true
    lockstep: true
    real_time_factor: 1.0          # 0 = as fast as the graph can go (lockstep only)
    lockstep_timeout_s: 1.0        # wall time to wait for the command answering a pose
    ground_z: 0.0
