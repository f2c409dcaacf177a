"""
The ROS adapters.

The planner node, the stream node, message and parameter conversions, the
client.
"""
