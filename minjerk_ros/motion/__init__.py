"""
The movement logic both nodes share, ROS-free.

The reference state machine, the parameter specs and their validators, the
plans a request asks for.
"""
