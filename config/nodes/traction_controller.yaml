# Parameters of the `traction_controller` node
#   ros2 run rover_control traction_controller --ros-args --params-file config/nodes/traction_controller.yaml
# Every parameter, its unit and range: docs/parameters.md, or the node's descriptors
# (ros2 param describe /traction_controller <name>). All but vehicle, compare_odom,
# base_frame_id and realtime_priority are live (ros2 param set); a change takes effect on the next tick and
# re-designs the LQ gains.
/**:   # any node name in any namespace (-r __ns:=/rover1 moves the node, and this file
       # still applies): this file is for the one node started with it
  ros__parameters:
    use_sim_time: true             # the plant's clock (diagnostics stamps); every age the
                                   # controller measures is on message stamps
    vehicle: rocker_bogie_6w    # read-only
    mode: lq                       # speed_pi (per-wheel speed PI, the baseline) | lq
    use_feedforward: false         # add wheel_torque_feedforward to the speed loop
    compare_odom: false            # read-only: subscribe to odom for a diagnostics comparison
    base_frame_id: base_link       # read-only: frame of the body_velocity estimate
    realtime_priority: 0           # read-only: opt-in SCHED_FIFO (README, "Scheduling")
    ground: rigid                  # read-only: set to the plant's ground (rigid or a soil preset)
    slip_setpoint: 0.0             # S*, driving slip a slipping wheel is held at (0: the ground's)
    brake_slip_setpoint: 0.2       # braking slip magnitude allowed
    q_slip: 0.008                  # LQ Q11 on (S - S*)^2 at reference_speed
    q_integral: 3.3                # LQ Q22 on the slip-error integral^2, 1/s^2
    r_torque: 1.0                  # LQ R on (tau - tau*)^2, 1/(N m)^2
    friction_slope: 0.0            # mu'(S*) the linearisation assumes; 0 = Coulomb (pybullet)
    reference_speed: 0.055         # m/s where Q applies; Q(v) = Q (v / v_ref)^2
    speed_kp: 0.2                  # N m s/rad, wheel speed PI
    speed_ki: 1.0                  # N m/rad
    integral_leak_time: 1.0        # s, decay of the speed integral's push-pull part
    torque_limit: 3.0              # N m, at most the rover config's motor limit
    tracking_time: 0.05            # s, anti-windup back-calculation
    observer_time: 0.02            # s, low-pass of the traction-torque observer
    speed_floor: 0.02              # m/s, slip-ratio denominator floor (zero-speed guard)
    max_schedule_speed: 1.0        # m/s, top of the gain schedule
    accel_noise: 0.03              # m/s^2 per sample, velocity filter
    accel_bias_walk: 0.0002        # m/s^2/sqrt(s)
    wheel_speed_noise: 0.002       # m/s, rolling-constraint noise
    slip_gate: 9.0                 # chi-square gate of a wheel's rolling row
    trust_slip: 0.1                # |S| above which the filter stops trusting a wheel
    trust_holdoff: 0.5             # s a wheel stays untrusted after slipping
    input_timeout: 0.2             # s: older wheel_setpoints / imu / joint_states stop the torques
    rejection_hold: 0.2            # s braked after a rejected joint_states / imu / wheel_setpoints
    disagreement_time: 0.25        # s every wheel may disagree alike with the velocity filter
    settled_sigma: 0.02            # m/s: after a filter reset, brake until its sigma is below this
