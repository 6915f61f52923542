# Five-wheel rover with a four-bar front fork per side and a sprung back leg (seed 000, Eathakota
# et al.: a new five-wheeled rover). 0.10 m wheels, all five driven, no steering joints: it turns
# by skid steering (the wheels' speeds differ side to side and the wheels slide sideways).
#
# Same file format as rocker_bogie_6w.yaml (its header explains the keys). SI units, REP 103.
# base_link's origin is 0.20 m above the ground on flat ground at the standing pose (the wheel
# centres 0.15 m below it), above the middle wheels' axle: the rover skid-turns about that line
# (rover_control/vehicles/four_bar_fork.py), so a cmd_vel twist of base_link has no lateral
# velocity. The chassis box is centred 0.024 m ahead of it.
#
# Track 0.60 m (wheels at y = +-0.30): narrower, the rover could not skid-turn at all (at
# +-0.19 m it turned at 0.05 rad/s when asked for 0.8, its wheels spinning; at +-0.30 m about
# 0.2 rad/s; docs/design.md, "The five-wheel rover").
#
# Per side (left given, right mirrored), in the side plane x-z, the fork of
# rover_control/vehicles/four_bar.py (FORK; docs/design.md, "The five-wheel rover"):
#   A  crank pivot on the chassis        (0.1237, -0.0880)   joint *_crank_joint (input p)
#   B  crank-coupler pivot               (0.0000, -0.0352)   joint *_coupler_joint (q)
#   D  rocker pivot on the chassis       (0.1237, 0.1924)    joint *_rocker_joint (s)
#   C  coupler-rocker pivot: the loop is closed here by a point constraint (*_fork_loop)
#   X  front wheel axle, on the coupler with BX = 2 BC   (0.4345, -0.1501)
# Every joint angle is 0 at the standing pose p0 = -66.90 deg (q0 = 171.71, s0 = 161.84 deg):
# the fork's zero is its pose there, as the plant's spawn and the models assume. The middle
# wheel hangs under B on a strut of the crank, so the fork is a one-degree-of-freedom bogie:
# when the front wheel rises (p decreases) the middle wheel goes down, and the two share the
# side's load about 1.07 : 1 (middle : front) on level ground (0.88 : 1 from the lever arms,
# the links' own weight on top). The crank's limits are the mechanical stops of
# four_bar.stops(): p in [-145, -15] deg, the 0.20 m stroke [-145, -55] and 40 deg of droop past
# it (FORK_DROOP), so the middle wheel can rise up to 0.127 m above the front wheel when it
# follows it up an obstacle; the angle at C stays in [-97.7, -30.1] deg (singularity margin
# >= 0.50; this crank-rocker has no singular pose at all). B and D get limits 2 deg wider than
# the loop lets them reach, so only the crank's stop acts.
#
# The back leg carries the fifth wheel on the centre line; its pivot is a torsion spring (the
# seed's compliant joint): torque -stiffness (q - rest), rest chosen so that on level ground
# the spring holds the leg at q = 0 (test_five_wheel.py checks it against the quasi-static
# load).

name: four_bar_fork_5w
description: five-wheel rover, four-bar front forks, sprung back leg, skid steering (seed 000)
layout: four_bar_fork   # rover_control/vehicles/four_bar_fork.py

wheel:
  radius: 0.050         # m (seed 000: wheel diameter about 0.10 m)
  width: 0.040          # m
  mass: 0.30            # kg
  max_speed: 10.0       # rad/s (0.5 m/s at the rim)
  torque_limit: 4.0     # N*m, the seed's motor limit
  rotor_inertia: 0.003  # kg*m^2, gear motor rotor reflected to the axle
  collision: sphere

links:
  - name: base_link
    mass: 5.0
    shapes:
      - box: {size: [0.40, 0.46, 0.10], xyz: [0.02372, 0.0, 0.0]}
      # the fork posts carrying A and D on each side
      - bar: {from: [0.12372, 0.27, -0.088], to: [0.12372, 0.27, 0.1924], size: [0.020, 0.030]}
      - bar: {from: [0.12372, -0.27, -0.088], to: [0.12372, -0.27, 0.1924], size: [0.020, 0.030]}

  # Crank AB (a1 = 0.1345 m), with the middle wheel's strut below B.
  - name: left_crank
    mirror: true
    parent: base_link
    joint: {name: left_crank_joint, kind: passive, xyz: [0.12372, 0.30, -0.0880],
            axis: [0, 1, 0], lower: -1.3630, upper: 0.9059, damping: 0.02}
    mass: 0.25
    shapes:
      - bar: {from: [0.0, 0.0, 0.0], to: [-0.12372, 0.0, 0.05276], size: [0.015, 0.020]}
      - bar: {from: [-0.12372, 0.0, 0.05276], to: [-0.12372, 0.0, -0.06206],
              size: [0.015, 0.020]}

  # Coupler BX (BC = a2 = 0.2247 m, BX = 0.4494 m).
  - name: left_coupler
    mirror: true
    parent: left_crank
    joint: {name: left_coupler_joint, kind: passive, xyz: [-0.12372, 0.0, 0.05276],
            axis: [0, 1, 0], lower: -0.7444, upper: 0.6070, damping: 0.02}
    mass: 0.30
    shapes:
      - bar: {from: [0.0, 0.0, 0.0], to: [0.43448, 0.0, -0.11482], size: [0.015, 0.020]}

  # Rocker DC (a3 = 0.3000 m); D is a4 = 0.2804 m above A.
  - name: left_rocker
    mirror: true
    parent: base_link
    joint: {name: left_rocker_joint, kind: passive, xyz: [0.12372, 0.30, 0.1924],
            axis: [0, 1, 0], lower: -0.3084, upper: 0.0472, damping: 0.02}
    mass: 0.20
    shapes:
      - bar: {from: [0.0, 0.0, 0.0], to: [0.09352, 0.0, -0.28505], size: [0.015, 0.020]}

  - name: front_left_wheel
    mirror: true
    parent: left_coupler
    joint: {name: front_left_wheel_joint, kind: wheel, xyz: [0.43448, 0.0, -0.11482],
            axis: [0, 1, 0]}
    wheel: true

  - name: middle_left_wheel
    mirror: true
    parent: left_crank
    joint: {name: middle_left_wheel_joint, kind: wheel, xyz: [-0.12372, 0.0, -0.06206],
            axis: [0, 1, 0]}
    wheel: true

  # Back leg on the torsion spring, the fifth wheel on the centre line.
  - name: back_leg
    parent: base_link
    joint: {name: back_leg_joint, kind: passive, xyz: [-0.17636, 0.0, -0.06], axis: [0, 1, 0],
            lower: -0.50, upper: 0.50, damping: 1.0, stiffness: 100.0, rest: -0.0249}
    mass: 0.30
    shapes:
      - bar: {from: [0.0, 0.0, 0.0], to: [-0.12, 0.0, -0.0901], size: [0.020, 0.025]}

  - name: back_wheel
    parent: back_leg
    joint: {name: back_wheel_joint, kind: wheel, xyz: [-0.12, 0.0, -0.0901], axis: [0, 1, 0]}
    wheel: true

# The order of every per-wheel array on every topic (seed 000 numbering: 1-2 left, 3-4 right,
# 5 the back wheel).
wheels:
  - {name: front_left, link: front_left_wheel, joint: front_left_wheel_joint}
  - {name: middle_left, link: middle_left_wheel, joint: middle_left_wheel_joint}
  - {name: front_right, link: front_right_wheel, joint: front_right_wheel_joint}
  - {name: middle_right, link: middle_right_wheel, joint: middle_right_wheel_joint}
  - {name: back, link: back_wheel, joint: back_wheel_joint}

constraints:
  # The four-bar loops, closed at C: C on the coupler (from B) is C on the rocker (from D).
  - {name: left_fork_loop, kind: point, links: [left_coupler, left_rocker],
     point_a: [0.21724, 0.0, -0.05741], point_b: [0.09352, 0.0, -0.28505]}
  - {name: right_fork_loop, kind: point, links: [right_coupler, right_rocker],
     point_a: [0.21724, 0.0, -0.05741], point_b: [0.09352, 0.0, -0.28505]}
