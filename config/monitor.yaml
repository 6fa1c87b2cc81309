# monitor_node parameters.
/**:
  ros__parameters:
    scenario: lab
    frame_id: world
    pose_source: odom              # odom (the sim's ground truth / the bridge's estimate) or pose
    attitude: minimal              # must equal the controller's
    violation_tolerance: 0.0       # relative slack on every bound
    time_varying_slack: 0.01       # [m] absolute slack on norm_p L(V1(0), V2(0), t) only
    enforce_time_varying_bound: false  # true: ||e_p|| > norm_p L(t) + slack is a VIOLATION (failsafe); false: a warning
    quaternion_tolerance: 1.0e-3
    controller_timeout_s: 1.0      # [s, wall] no controller heartbeat: logged and said in every status
    max_trajectory_segments: 1000  # more: refused before verification (also capped by planner.max_vertices - 1)
    pose_future_tolerance_s: 0.03  # [s] a sample stamped later than the clock + this is dropped
    pose_position_noise_m: 0.01    # [m] allowed on top of the jump the dynamics can make between two poses
    # Velocity estimator (pose_source: pose), as the controller's.
    estimator_position_noise: 1.0e-3
    estimator_accel_noise: 0.5
    estimator_rate_time_constant: 0.02
