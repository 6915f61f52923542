"""Controllers: rocker-bogie kinematics (inverse kinematics, command shaping, forward
kinematics and odometry) and traction control (slip, the body-velocity filter, LQ slip
limiters, the wheel loop, the supervisor). Imports rover_control.model and .estimation."""
