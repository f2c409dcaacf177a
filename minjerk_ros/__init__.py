"""Minimum-jerk reference trajectories for ROS 2 (planning core is ROS-free)."""
