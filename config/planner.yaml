# planner_node parameters (ROS 2 params file; /** applies to the node in any namespace).
/**:
  ros__parameters:
    roster: ""                     # a roster (several vehicles): plan them as a fleet, each published in /<name>
    scenario: lab                  # scenario file or shipped name (lab, seed_5m); the plan is verified against it
    gains_file: ""                 # GAINS.json from `quadsafe tune` ("" = tune now, thesis 4.63)
    plan_file: ""                  # PLAN.json from `quadsafe plan` ("" = plan now)
    frame_id: world                # ENU world frame of the tube, trajectory, path and markers
    path_samples_per_segment: 20   # nav_msgs/Path poses per Bezier segment
    start_delay_s: 0.0             # earliest tracking start after publishing [s] (0: as soon as the gate holds)
