"""ROS plumbing without algorithms: parameter declarations and diagnostics, per-wheel message
helpers, the lean executor. Imports rover_control.model only, so the plant may use it."""
