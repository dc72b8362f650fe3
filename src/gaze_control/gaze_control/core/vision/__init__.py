"""The head as a vision system (ROS-free): camera kinematics, target motion, gaze events."""
