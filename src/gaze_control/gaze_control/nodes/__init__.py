"""The rclpy nodes of the suite and their parameter schemas: thin adapters around `core` (never `gaze_sim`)."""
