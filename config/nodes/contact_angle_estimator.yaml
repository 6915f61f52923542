# Parameters of the `contact_angle_estimator` node
#   ros2 run rover_control contact_angle_estimator --ros-args --params-file config/nodes/contact_angle_estimator.yaml
# Every parameter, its unit and range: docs/parameters.md, or the node's descriptors
# (ros2 param describe /contact_angle_estimator <name>). All but vehicle are live
# (ros2 param set); a change applies on the next joint_states, the filter state is kept.
/**:   # any node name in any namespace (-r __ns:=/rover1 moves the node, and this file
       # still applies): this file is for the one node started with it
  ros__parameters:
    use_sim_time: true              # the plant's clock (diagnostics stamps); the estimator
                                    # itself times everything on message stamps
    vehicle: rocker_bogie_6w     # read-only
    estimator: filter               # filter (per-side EKF) | closed_form (seed 002 eqs. 1-5)
    imu_timeout: 0.2                # s, an imu further from the joint_states stamp is stale
    # sensor noise the estimator assumes (the plant's defaults, PlantConfig)
    gyro_noise: 0.002               # rad/s, 1 sigma
    joint_velocity_noise: 0.005     # rad/s, every encoder rate
    attitude_noise: 0.002           # rad, IMU attitude
    speed_noise_fraction: 0.02      # unmodelled rolling-speed error / speed
    # terrain model and filter tuning
    terrain_slope_sigma: 0.1        # rad, contact angle spread about the chord (start, restarts)
    terrain_slope_rate: 0.4         # rad/sqrt(m), contact-angle random walk per distance rolled
    chord_sigma: 0.05               # rad, chord measurement error of a two-wheel side
    chord_sigma_min: 0.01           # rad, floor of the estimated chord error
    chord_length: 0.03              # m, distance over which chord errors are correlated
    speed_process_noise: 0.05       # m/s^1.5, rolling-speed state random walk
    gate_probability: 0.999         # chi-square innovation gate
    reset_after: 10                 # rejected updates in a row before a side restarts
    iterations: 1                   # Gauss-Newton iterations per update (restarts use 3)
    # output fusion with the quadratic-ground relations (adaptive, covariance matching)
    shape_sigma_min: 0.002          # rad, floor of their estimated error
    shape_window: 0.03              # m, distance their error is estimated over
    shape_prior_distance: 0.01      # m, rolling the start-up guess (chord_sigma) is worth
    shape_raise_probability: 0.99   # chi-square: a larger innovation raises their error at once
    # what counts as observed
    observed_sigma: 0.05236         # rad (3 deg), largest 1-sigma flagged observed
    min_speed: 0.01                 # m/s, slower wheels are not observed
    stall_angle_rate: 0.3           # rad/sqrt(s), angle random walk while a wheel stalls
    stall_speed_fraction: 0.5       # slower than this fraction of its recent speed: stalling
    speed_average_time: 0.2         # s, time constant of that recent speed
    angle_limit: 1.570796           # rad, physical bound +- (90 deg)
    fallback_hold_distance: 0.0     # m, closed form: hold the last observed value this far
