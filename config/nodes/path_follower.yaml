# Parameters of the `path_follower` node
#   ros2 run rover_control path_follower --ros-args --params-file config/nodes/path_follower.yaml
# Every parameter, its unit and range: docs/parameters.md, or the node's descriptors
# (ros2 param describe /path_follower <name>). "live": settable with ros2 param set.
/**:   # any node name in any namespace (-r __ns:=/rover1 moves the node, and this file
       # still applies): this file is for the one node started with it
  ros__parameters:
    use_sim_time: true               # the plant's clock (cmd_vel and diagnostics stamps); the
                                     # rate and the odometry's age are on the steady clock
    vehicle: rocker_bogie_6w
    use_stamped_cmd_vel: true        # cmd_vel is TwistStamped; false: plain Twist (as kinematics)
    rate: 20.0                       # Hz: cmd_vel rate (live)
    speed: 0.1                       # m/s on a straight path (live)
    lookahead: 0.3                   # m: pure pursuit lookahead (live)
    max_lateral_accel: 0.01          # m/s^2: slows for curvature (live)
    min_speed: 0.02                  # m/s floor until arrival (live)
    slowdown_distance: 0.3           # m: speed ramp-down before the goal (live)
    goal_tolerance: 0.1              # m: arrived within this of the goal (live)
    turn_angle: 1.5707963267948966   # rad: turn in place beyond this bearing (live)
    heading_tolerance: 0.15          # rad: an in-place turn ends within this bearing (live)
    turn_gain: 1.0                   # 1/s: in-place yaw rate per rad of bearing (live)
    max_yaw_rate: 0.5                # rad/s (live)
    odom_timeout: 0.5                # s: older odometry stops the rover (live)
    search_window: 1.0               # m of path searched ahead for the nearest point (live)
