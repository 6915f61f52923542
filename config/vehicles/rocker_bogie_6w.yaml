# Six-wheel rocker-bogie rover sized like "Lonotech 10" (seed 002: 480 x 640 x 480 mm,
# three wheels a side, four steered corner wheels, a differential between the rockers).
#
# This file is the single source of truth for the rover: rover_control.model.description reads it into the
# kinematic model the controllers use, and rover_control.model.urdf turns the same model into the URDF
# the pybullet plant loads.
#
# Conventions: SI units (m, kg, rad, N*m). REP 103 axes: x forward, y left, z up.
# base_link's origin is the differential pivot, midway between the two rocker pivots; on flat
# ground with level rockers it is 0.20 m above the ground.
#
# A rover is a tree of links joined by joints, plus loop-closing constraints:
#   joint kinds: passive (free revolute, e.g. rocker, bogie), steering (position controlled),
#                wheel (torque-controlled continuous axle), fixed. A passive joint may carry a
#                torsion spring: stiffness (N*m/rad) and rest (rad), torque -stiffness (q - rest).
#   layout: the module of rover_control/vehicles/ that knows the vehicle's structure.
#   constraint kinds: gear (two joints held at q_a = ratio * q_b), point (a point fixed in one
#                link coincides with a point fixed in another; closes a four-bar loop).
# A joint origin is the child frame's pose in the parent frame (xyz in m, rpy in rad), as in URDF;
# 'axis' is in the child frame. 'mirror: true' also creates the right-hand twin of a left-hand
# link: every 'left' in its names becomes 'right' and the y of its origin changes sign (axes are
# kept, so a positive angle means the same thing on both sides).
#
# Shapes give collision, visual and inertia: the link's mass is spread over its shapes by volume.
#   box: {size: [lx, ly, lz], xyz, rpy}      cylinder: {radius, length, xyz, rpy} (axis = local z)
#   bar: {from: [x, y, z], to: [x, y, z], size: [width_y, thickness]} (a box between two points)

name: rocker_bogie_6w
description: six-wheel rocker-bogie, four steered corners, rocker differential (seed 002)
layout: rocker_bogie    # rover_control/vehicles/rocker_bogie.py

wheel:
  radius: 0.060         # m
  width: 0.050          # m
  mass: 0.35            # kg
  max_speed: 15.0       # rad/s, joint velocity limit
  torque_limit: 3.0     # N*m, motor torque limit, both directions
  # Gear motor rotor inertia reflected to the wheel axle (gear ratio^2 * rotor inertia; e.g.
  # 50:1 and 2e-6 kg m^2). Without it a 0.35 kg wheel (6e-4 kg m^2) would spin up to full speed
  # in 3 ms at full torque, faster than any 100 Hz wheel loop can follow.
  rotor_inertia: 0.005  # kg*m^2
  # Contact shape in the plant: 'sphere' (one contact point per wheel, as the contact-angle
  # model assumes; 2-3x faster in pybullet) or 'cylinder' (pybullet keeps up to four manifold
  # points on the rim, which adds spurious rolling resistance). The visual is a cylinder.
  collision: sphere

steering:
  rate_limit: 1.5       # rad/s
  torque_limit: 6.0     # N*m
  position_gain: 0.3    # pybullet position-motor gain (dimensionless)

links:
  - name: base_link
    mass: 8.0
    shapes:
      - box: {size: [0.40, 0.34, 0.24], xyz: [0.0, 0.0, 0.10]}
      - box: {size: [0.08, 0.08, 0.06], xyz: [0.0, 0.0, 0.25]}   # pan-tilt head

  # Rocker: pivots on the body; carries the bogie pivot ahead and the rear steering fork behind.
  - name: left_rocker
    mirror: true
    parent: base_link
    joint: {name: left_rocker_joint, kind: passive, xyz: [0.0, 0.215, 0.0], axis: [0, 1, 0],
            lower: -0.60, upper: 0.60, damping: 0.05}
    mass: 0.60
    shapes:
      - bar: {from: [0.0, 0.0, 0.0], to: [-0.26, 0.0, -0.06], size: [0.020, 0.030]}
      - bar: {from: [0.0, 0.0, 0.0], to: [0.13, 0.0, -0.08], size: [0.020, 0.030]}

  # Bogie: pivots on the rocker; front steering fork ahead, fixed middle wheel behind.
  - name: left_bogie
    mirror: true
    parent: left_rocker
    joint: {name: left_bogie_joint, kind: passive, xyz: [0.13, 0.0, -0.08], axis: [0, 1, 0],
            lower: -0.90, upper: 0.90, damping: 0.05}
    mass: 0.40
    shapes:
      - bar: {from: [0.0, 0.0, 0.0], to: [0.13, 0.0, 0.02], size: [0.020, 0.025]}
      - bar: {from: [0.0, 0.0, 0.0], to: [-0.13, 0.0, -0.06], size: [0.020, 0.025]}

  - name: front_left_fork
    mirror: true
    parent: left_bogie
    joint: {name: front_left_steering_joint, kind: steering, xyz: [0.13, 0.0, 0.02],
            axis: [0, 0, 1], lower: -1.60, upper: 1.60}
    mass: 0.15
    shapes:
      - bar: {from: [0.0, 0.0, 0.0], to: [0.0, 0.0, -0.05], size: [0.020, 0.020]}

  - name: rear_left_fork
    mirror: true
    parent: left_rocker
    joint: {name: rear_left_steering_joint, kind: steering, xyz: [-0.26, 0.0, -0.06],
            axis: [0, 0, 1], lower: -1.60, upper: 1.60}
    mass: 0.15
    shapes:
      - bar: {from: [0.0, 0.0, 0.0], to: [0.0, 0.0, -0.05], size: [0.020, 0.020]}

  - name: front_left_wheel
    mirror: true
    parent: front_left_fork
    joint: {name: front_left_wheel_joint, kind: wheel, xyz: [0.0, 0.0, -0.08], axis: [0, 1, 0]}
    wheel: true

  - name: middle_left_wheel
    mirror: true
    parent: left_bogie
    joint: {name: middle_left_wheel_joint, kind: wheel, xyz: [-0.13, 0.0, -0.06],
            axis: [0, 1, 0]}
    wheel: true

  - name: rear_left_wheel
    mirror: true
    parent: rear_left_fork
    joint: {name: rear_left_wheel_joint, kind: wheel, xyz: [0.0, 0.0, -0.08], axis: [0, 1, 0]}
    wheel: true

# The order of every per-wheel array on every topic (seed 002 numbering: 1-3 left, 4-6 right).
wheels:
  - {name: front_left, link: front_left_wheel, joint: front_left_wheel_joint,
     steering: front_left_steering_joint}
  - {name: middle_left, link: middle_left_wheel, joint: middle_left_wheel_joint}
  - {name: rear_left, link: rear_left_wheel, joint: rear_left_wheel_joint,
     steering: rear_left_steering_joint}
  - {name: front_right, link: front_right_wheel, joint: front_right_wheel_joint,
     steering: front_right_steering_joint}
  - {name: middle_right, link: middle_right_wheel, joint: middle_right_wheel_joint}
  - {name: rear_right, link: rear_right_wheel, joint: rear_right_wheel_joint,
     steering: rear_right_steering_joint}

constraints:
  # The differential: the rockers turn equal and opposite relative to the body, so the body
  # pitch is the mean of the two rocker pitches.
  - {name: differential, kind: gear, joints: [left_rocker_joint, right_rocker_joint], ratio: -1.0}
