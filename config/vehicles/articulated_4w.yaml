# Four-wheel vehicle with an articulated front axle (seed 001, Ben Amar et al. 1993: modelling
# and motion planning of planetary vehicles). Two axles, four driven wheels; the front axle joins
# the platform by two revolute joints with orthogonal axes: a steering joint (theta, about the
# platform's z, position controlled, bounded) and below it a passive roll joint (gamma, about
# the axle's x) that keeps all four wheels on the ground. The rear axle is rigid on the platform.
#
# Same file format as rocker_bogie_6w.yaml (its header explains the keys). SI units, REP 103.
# Scale: the paper gives no dimensions, only a planetary rover's speed of about 0.1 m/s; this is
# a small rover of that kind: 0.20 m wheels, axle distance l = 0.50 m, track 0.44 m, 12.6 kg.
#
# base_link's origin is the rear axle's midpoint, at the wheel centres' height (0.10 m above
# flat ground): the rear axle rolls without side slip, so the instantaneous centre of rotation
# lies on its line (rover_control/vehicles/articulated.py), and a cmd_vel twist of base_link
# has no lateral velocity. The steering joint sits on the centre line l ahead of it, above the
# front axle's midpoint: the front point of seed 001's steering law d(theta)/ds = k - sin(theta)/l
# (rover_control/control/steering.py). Turning the whole axle keeps both front wheels square to
# the radius from the turning centre at any theta (no Ackermann linkage needed); |theta| <= 0.60
# rad gives a smallest turning radius of l / tan(0.60) = 0.73 m at the rear axle.

name: articulated_4w
description: four-wheel vehicle, steered and rolling front axle (seed 001)
layout: articulated     # rover_control/vehicles/articulated.py

wheel:
  radius: 0.100         # m
  width: 0.060          # m
  mass: 0.40            # kg
  max_speed: 6.0        # rad/s (0.6 m/s at the rim)
  torque_limit: 6.0     # N*m, motor limit, both directions: 60 N at the rim, about twice a
                        # wheel's share of the weight (31 N), as the other rovers' motors
  rotor_inertia: 0.005  # kg*m^2, gear motor rotor reflected to the axle
  collision: sphere

steering:
  rate_limit: 0.8       # rad/s
  torque_limit: 20.0    # N*m: the steering joint turns the whole front axle
  position_gain: 0.3

links:
  - name: base_link
    mass: 10.0
    shapes:
      - box: {size: [0.66, 0.30, 0.10], xyz: [0.25, 0.0, 0.12]}
      # the rear axle beam, just above the wheel centres (0.105 m of ground clearance)
      - box: {size: [0.05, 0.36, 0.03], xyz: [0.0, 0.0, 0.02]}

  # Steering joint theta (z), on the centre line above the front axle's midpoint.
  - name: front_turntable
    parent: base_link
    joint: {name: front_steering_joint, kind: steering, xyz: [0.50, 0.0, 0.06],
            axis: [0, 0, 1], lower: -0.60, upper: 0.60}
    mass: 0.40
    shapes:
      - cylinder: {radius: 0.05, length: 0.02, xyz: [0.0, 0.0, 0.0]}

  # Roll joint gamma (x), on the turntable; the front axle beam hangs from it.
  - name: front_axle
    parent: front_turntable
    joint: {name: front_roll_joint, kind: passive, xyz: [0.0, 0.0, -0.02], axis: [1, 0, 0],
            lower: -0.35, upper: 0.35, damping: 0.05}
    mass: 0.60
    shapes:
      - box: {size: [0.05, 0.36, 0.03], xyz: [0.0, 0.0, -0.02]}

  - name: front_left_wheel
    mirror: true
    parent: front_axle
    joint: {name: front_left_wheel_joint, kind: wheel, xyz: [0.0, 0.22, -0.04],
            axis: [0, 1, 0]}
    wheel: true

  - name: rear_left_wheel
    mirror: true
    parent: base_link
    joint: {name: rear_left_wheel_joint, kind: wheel, xyz: [0.0, 0.22, 0.0], axis: [0, 1, 0]}
    wheel: true

# The order of every per-wheel array on every topic (seed 001 numbering: 1-2 front, 3-4 rear).
# Both front wheels name the one steering joint: steering_cmd carries one angle for it, named
# after the joint (front_steering_joint).
wheels:
  - {name: front_left, link: front_left_wheel, joint: front_left_wheel_joint,
     steering: front_steering_joint}
  - {name: front_right, link: front_right_wheel, joint: front_right_wheel_joint,
     steering: front_steering_joint}
  - {name: rear_left, link: rear_left_wheel, joint: rear_left_wheel_joint}
  - {name: rear_right, link: rear_right_wheel, joint: rear_right_wheel_joint}
