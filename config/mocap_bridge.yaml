# mocap_bridge parameters (relay of an existing ROS 2 mocap driver).
/**:
  ros__parameters:
    source: named_pose_array       # named_pose_array (motion_capture_tracking /poses), named_pose_array_v2 (its newer NamedPoseArrayV2), pose_stamped (vrpn_mocap) or natnet (Motive; natnet_* parameters)
    topic: ""                      # "" = /poses, or /vrpn_mocap/<body_name>/pose
    body_name: ""                  # "" = the namespace's last token (cf1)
    frame_id: world
    child_frame_id: ""             # "" = body_name
    publish_tf: true               # the accepted pose on /tf: frame_id -> tf_child_frame_id
    tf_child_frame_id: ""          # "" = <body_name>_mocap (Crazyswarm2's server broadcasts <body_name> itself)
    up_axis: z_up                  # z_up (ENU) or y_up (Motive's default world; not 'y': YAML reads that as true)
    source_frame_id: ""            # frame_id the driver's poses carry ("" = the first pose's, then only that one)
    world_from_source_translation: [0.0, 0.0, 0.0]       # [m] where the mocap origin sits in frame_id
    world_from_source_rotation: [0.0, 0.0, 0.0, 1.0]     # (x, y, z, w) mocap axes in frame_id
    max_speed: 5.0                 # [m/s] faster apparent motion is a teleport: rejected
    reacquire_after_s: 0.5
    stamp_source: message          # message (the driver's stamp) or receipt (this node's clock)
    quaternion_tolerance: 1.0e-3
    stats_period_s: 5.0
    estimator_position_noise: 1.0e-3
    estimator_accel_noise: 0.5
    estimator_rate_time_constant: 0.02
