# monitor_node parameters.
/**:
  ros__parameters:
    scenario: lab
    frame_id: world
    pose_source: odom              # odom (the sim's ground truth / the bridge's estimate) or pose
    attitude: minimal              # must equal the controller's
    violation_tolerance: 0.0       # relative slack on every bound
    time_varying_slack: 0.01       # [m] absolute slack on norm_p L(V1(0), V2(0), t) only
    quaternion_tolerance: 1.0e-3
