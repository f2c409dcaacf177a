"""
The public import of the planner: ``from minjerk_ros.trajectory import plan``.

``plan()``, ``Trajectory`` and ``PlanningError`` live in the planning core
(``minjerk_ros.planning``); this module re-exports them, so that nothing in
the core imports upwards.
"""

from minjerk_ros.planning.trajectory import COINCIDENCE_TOLERANCE, MAX_VIA_POINTS, \
    MIN_SEGMENT, plan, PlanningError, tau1_polynomial, Trajectory

__all__ = ['COINCIDENCE_TOLERANCE', 'MAX_VIA_POINTS', 'MIN_SEGMENT', 'PlanningError',
           'Trajectory', 'plan', 'tau1_polynomial']
