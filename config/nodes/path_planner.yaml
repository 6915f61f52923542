# Parameters of the `path_planner` node
#   ros2 run rover_control path_planner --ros-args --params-file config/nodes/path_planner.yaml
# Every parameter, its unit and range: docs/parameters.md, or the node's descriptors
# (ros2 param describe /path_planner <name>). "live": settable with ros2 param set.
/**:   # any node name in any namespace (-r __ns:=/rover1 moves the node, and this file
       # still applies): this file is for the one node started with it
  ros__parameters:
    use_sim_time: true               # the plant's clock (plan and diagnostics stamps); the
                                     # odometry's age is measured on the steady clock
    vehicle: rocker_bogie_6w
    terrain_course: 'flat:30'        # read-only: the plant's course (flat + one bspline patch)
    objective: risk                  # distance | energy | risk (live)
    friction: 0.6                    # mu_long (live)
    lateral_friction: 0.0            # mu_lat, 0: equal to friction (live)
    margin: 0.1                      # a wheel may use mu (1 - margin) (live)
    steering_margin: 0.05            # rad kept from the steering bound, articulated (live)
    min_turning_radius: 0.0          # m, other vehicles; 0: turns in place (live)
    eval_step: 0.2                   # m between evaluated poses, at most (live)
    max_offset: 0.6981317007977318   # rad (40 deg): largest heading offset at a sub-goal (live)
    offset_count: 11                 # heading offsets per sub-goal (live)
    vary_goal: false                 # vary the heading at the goal too (live)
    closure: auto                    # auto | symmetry | min_friction_ratio (live)
    friction_facets: 8               # friction polygon sides, multiple of 4 (live)
    rolling_resistance: 0.0          # R / N (live)
    exhaustive: false                # refine every candidate that passes the coarse step (live)
    use_goal_heading: false          # end at the goal pose's heading (live)
    plan_spacing: 0.05               # m between the published plan's poses (live)
    odom_timeout: 1.0                # s: older odometry is stale, a goal gets no plan (live)
