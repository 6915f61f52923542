"""Planning: seed 001's path planner (Ben Amar et al. 1993, section 6), the geometry of the
nominal path through the sub-goals, its deformations by heading offsets and the steering check
of each candidate (``paths.py``). Pure numpy/scipy: never imports rclpy. Imports
rover_control.model, .vehicles and .control (the steering law)."""
