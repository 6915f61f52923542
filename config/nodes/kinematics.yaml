# Parameters of the `kinematics` node
#   ros2 run rover_control kinematics --ros-args --params-file config/nodes/kinematics.yaml
# Every parameter, its unit and range: docs/parameters.md, or the node's descriptors
# (ros2 param describe /kinematics <name>). "live": settable with ros2 param set.
/**:   # any node name in any namespace (-r __ns:=/rover1 moves the node, and this file
       # still applies): this file is for the one node started with it
  ros__parameters:
    use_sim_time: true               # the plant's clock (diagnostics stamps); the cycle
                                     # itself times everything on the joint_states stamps
    vehicle: rocker_bogie_6w
    use_stamped_cmd_vel: true        # cmd_vel is TwistStamped; false: plain Twist
    max_linear_speed: 0.5            # m/s (live); the wheels top out at 15 rad/s = 0.9 m/s
    max_angular_speed: 1.5           # rad/s (live)
    max_linear_accel: 1.0            # m/s^2 (live)
    max_angular_accel: 3.0           # rad/s^2 (live)
    cmd_timeout: 0.5                 # s without cmd_vel -> decelerate to zero (live)
    reject_factor: 10.0              # refuse |cmd| > 10 x limit as absurd (live)
    steering_settle_threshold: 0.15  # rad: hold the drive until the corners are this close
    use_gyro: true                   # fuse the gyro into the forward kinematics (live)
    use_contact_angles: true         # use contact_angles when fresh (live)
    heading_source: imu              # imu | fk
    wheel_rate_noise: 0.005          # rad/s, 1 sigma (live)
    joint_rate_noise: 0.005          # rad/s, 1 sigma (live)
    gyro_noise: 0.002                # rad/s, 1 sigma (live)
    orientation_noise: 0.002         # rad, 1 sigma (live)
    residual_correlation_time: 1.0   # s a wheel disagreement persists: odometry covariance (live)
    velocity_source: estimate        # odometry velocity: estimate (traction's body_velocity) | wheels (live)
    velocity_timeout: 0.1            # s: an older body_velocity is not integrated (live)
    input_timeout: 0.5               # s: older imu / contact_angles are not used (live)
    odom_frame_id: odom
    base_frame_id: base_link
