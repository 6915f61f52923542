"""The controller nodes: thin rclpy wrappers of the algorithm layers (one per executable)."""
