"""
Minimum-jerk reference trajectories and a ROS 2 node that publishes them.

Importing the package imports nothing from ROS: ``minjerk_ros.trajectory``
(the planning core) works without rclpy; ``minjerk_ros.ros.node`` is the node.
"""

__version__ = '0.1.0'
