# controller_node parameters.
/**:
  ros__parameters:
    scenario: lab                  # the vehicle model, a_max and certificate the trajectory's bounds must match
    frame_id: world
    child_frame_id: ""             # body frame of the commands ("" = namespace name)
    pose_source: pose              # pose (PoseStamped + own velocity estimate) or odom (Odometry)
    # mode: onboard                # onboard (cmd_full_state setpoints: the firmware's Lee flies) or
    #                              # offboard (cmd_thrust_torque / cmd_pwm)  (default: the scenario's loop.mode)
    # control_rate: 100.0          # [Hz] onboard setpoint refresh           (default: loop.control_rate)
    # setpoint_lead_s: 0.02        # [s] setpoints are for the pose stamp + this (default: loop.latency)
    attitude: minimal              # desired attitude: minimal (2.28) or yaw (2.45)
    # Supervisor (failsafe: descent at failsafe_thrust_ratio m g, zero torque, then motors off;
    # onboard: a landing straight down over failsafe_descent_s or longer, then idle on the floor).
    pose_timeout_s: 0.1
    arm_hold_s: 0.5
    arm_timeout_s: 60.0            # the gate has not held this long after arming (approach included): failsafe (land)
    hover_failsafe: true           # a diverging hover (||e_p|| > L_p or Psi > Psi_bar) before tracking: failsafe
    failsafe_on_violation: true
    failsafe_thrust_ratio: 0.8
    failsafe_descent_s: 2.0
    # Arming gate (thesis 5.2, Webots); (4.62) for the trajectory's bounds is always required too.
    gate_v1_max: 1.0e-4
    gate_psi_max: 2.0e-3
    gate_ew_energy_max: 3.0e-5
    watchdog_rate_hz: 50.0
    # Operator control and liveness (issue 12). auto_go is for simulation only: the launch file
    # sets it for backend:=sim (unless manual_go:=true) and forces it false for backend:=mocap.
    auto_go: false                 # arm without the operator's go (quadsafe go / the go service)
    abort_hover_s: 1.0             # [s] an abort hovers where it is, then lands straight down
    monitor_timeout_s: 1.0         # [s, wall] no monitor heartbeat: abort a flight, refuse go (0: no monitor)
    real_time_factor: 1.0          # the sim's pace (0: unpaced); the wall-clock pose timeout is
    wall_pose_timeout_min_s: 0.5   # [s] pose_timeout_s / min(1, real_time_factor), at least this
    pwm_cap: clip                  # clip (each motor) or firmware (shift down, keep torque)
    quaternion_tolerance: 1.0e-3
    # Trust (issue 12): received trajectories and poses, the monitor's VIOLATIONs.
    max_trajectory_segments: 1000  # more: refused before verification (also capped by planner.max_vertices - 1)
    pose_future_tolerance_s: 0.03  # [s] a pose stamped later than the clock + this is implausible (dropped)
    pose_position_noise_m: 0.01    # [m] allowed on top of the jump the dynamics can make between two poses
    max_implausible_poses: 10      # implausible poses in a row while flying: failsafe (fewer: dropped, counted)
    violation_window_s: 0.1        # [s] own errors this close to a VIOLATION's stamp corroborate it (>= 0.9 of a bound)
    violation_persist_s: 0.3       # [s] else VIOLATIONs uninterrupted this long act
    # Velocity estimator (pose_source: pose).
    estimator_position_noise: 1.0e-3
    estimator_accel_noise: 0.5
    estimator_rate_time_constant: 0.02
    # Crazyswarm2 client mode (issue 13; backend:=crazyswarm2 sets server and pose_source).
    server: ""                     # "crazyswarm2": configure and fly through a running crazyflie_server
    server_node: crazyflie_server  # the server node holding <name>.params.<group>.<param>
    server_timeout_s: 2.0          # [s] a server call unanswered this long fails (no setpoint streamed)
    server_arm: true               # call arm after the parameters (Crazyflie 2.1 Brushless)
    vehicle_name: ""               # the name at the server and in /poses ('' = the namespace's last token)
    poses_topic: /poses            # pose_source named_pose_array: motion_capture_tracking's NamedPoseArray
