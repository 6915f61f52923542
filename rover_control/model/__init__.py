"""The vehicle and its physics bounds: the description file (YAML -> RoverModel), its URDF,
the config lookup, plain-float 3x3 maths, and what the vehicle can physically do (input
plausibility). The lowest layer: imports nothing else of rover_control."""
