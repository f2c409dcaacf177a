"""
The plan a request asks for: a snapshot's movement within the limits.

ROS-free (floor 1): the node hands a parameter snapshot (``params``) and a
state here, and runs what comes back. Every plan the node runs has its
breakpoints on whole nanoseconds, the resolution of ROS time, so that
``~/plan`` carries it exactly (``timegrid``, ``messages``).
"""

from minjerk_ros.motion import params
from minjerk_ros.planning.limits import Limits, shortest_duration, violation
from minjerk_ros.planning.timegrid import ceil_nanoseconds, on_nanosecond_grid, seconds, \
    shortest_on_grid
from minjerk_ros.trajectory import plan

__all__ = ['chosen_duration_note', 'describe_limits', 'limits_of', 'movement_within_limits',
           'plan_on_grid']


def plan_on_grid(*args, **kwargs):
    """Return ``trajectory.plan(*args, **kwargs)`` with its breakpoints on whole nanoseconds."""
    return on_nanosecond_grid(plan(*args, **kwargs))


def limits_of(values):
    """Return the ``Limits`` of a parameter snapshot."""
    return Limits(values['max_velocity'], values['max_acceleration'])


def describe_limits(limits):
    """Return the limits that are set, as text (``max_velocity=1.0 m/s and ...``)."""
    return ' and '.join(f'{name}={value!r} {unit}' for name, value, unit in (
        ('max_velocity', limits.max_velocity, 'm/s'),
        ('max_acceleration', limits.max_acceleration, 'm/s^2')) if value)


def movement_within_limits(values, start, velocity=None, acceleration=None):
    """
    Plan the movement of ``values`` from a state, on the nanosecond grid, within limits.

    ``duration`` 0 = the shortest duration within the limits; otherwise a
    movement whose exact peak exceeds a limit raises ValueError with the
    reason (limits.violation: the limit, the peak and when) and the
    shortest duration on the grid within all limits (one the node accepts).
    """
    goal, via = values['goal'], params.via_point_list(values)
    limits = limits_of(values)

    via_times = list(values.get('via_times', ())) or None

    def make(duration):
        return plan_on_grid(start, goal, duration, via, start_velocity=velocity,
                            start_acceleration=acceleration, via_times=via_times)

    def shortest():
        return shortest_on_grid(make, shortest_duration(
            start, goal, via, limits=limits, start_velocity=velocity,
            start_acceleration=acceleration), limits)

    if values['duration'] == 0.0:
        trajectory = shortest()
        floor = 2.0 / values['rate_hz']  # the shortest movement that can be streamed
        return trajectory if trajectory.duration >= floor else make(
            seconds(ceil_nanoseconds(floor)))
    trajectory = make(values['duration'])
    reason = violation(trajectory, limits) if limits.active else ''
    if reason:
        marker = 'the shortest duration within the limits is '
        head, found, tail = reason.partition(marker)
        if found:
            try:
                reason = f'{head}{marker}{shortest().duration!r} s{tail.partition(" s")[2]}'
            except ValueError:  # PlanningError: keep the reason as it is
                pass
        raise ValueError(reason)
    return trajectory


def chosen_duration_note(values):
    """Return what a start response adds when the node chose the duration ('' otherwise)."""
    if values['duration'] != 0.0:
        return ''
    return f' (duration 0: the shortest within {describe_limits(limits_of(values))})'
