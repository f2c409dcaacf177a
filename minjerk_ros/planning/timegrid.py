"""
Whole nanoseconds: the resolution of ROS time, and plans whose breakpoints lie on it.

No ROS imports (floor 1). ``builtin_interfaces`` times are whole nanoseconds;
a plan whose passage times and duration are whole nanoseconds can be sent
in a message (``messages.plan_message``) and rebuilt exactly, and its passage
instants are exact ROS times. ``on_nanosecond_grid`` makes any plan so.
"""

import math

from minjerk_ros.planning.errors import PlanningError
from minjerk_ros.planning.limits import excess
from minjerk_ros.planning.trajectory import plan
import numpy as np

__all__ = ['ceil_nanoseconds', 'nanoseconds', 'on_nanosecond_grid', 'seconds',
           'shortest_on_grid']

# A breakpoint within this many ulps of a whole nanosecond counts as on the grid
# (plan() computes knots as (t / T) * T, which may be an ulp off t).
_GRID_ULPS = 8


def nanoseconds(time_s):
    """Return a time in seconds rounded to the nearest whole nanosecond (int)."""
    return int(round(float(time_s) * 1e9))


def seconds(time_ns):
    """Return whole nanoseconds as seconds: the nearest float (exact below 2**53 ns)."""
    return time_ns / 1e9


def _on_grid(knots):
    grid = np.array([seconds(nanoseconds(k)) for k in knots])
    return bool(np.all(np.abs(knots - grid) <= _GRID_ULPS * np.spacing(np.abs(knots))))


def on_nanosecond_grid(trajectory):
    """
    Return ``trajectory`` with its breakpoints on the nanosecond grid.

    A trajectory already on the grid (all breakpoints whole nanoseconds, to a
    few ulps) is returned as it is. Otherwise the duration and the passage
    times are rounded to the nearest nanosecond and the movement is planned
    again with those passage times fixed (``plan(..., via_times=...)``, same
    start state, via points and goal): each moves by at most 0.5 ns, the
    cost changes at second order only.

    Raises
    ------
    PlanningError
        If rounding makes two breakpoints coincide (closer than 1 ns).

    """
    knots = trajectory.breakpoints
    if _on_grid(knots):
        return trajectory
    grid_ns = [nanoseconds(k) for k in knots]
    if any(b <= a for a, b in zip(grid_ns, grid_ns[1:])):
        raise PlanningError(f'passage times {knots.tolist()} s are closer than 1 ns '
                            f'to each other or to the start or end; they cannot be '
                            f'represented in ROS time')
    times = [seconds(t) for t in grid_ns]
    return plan(trajectory.start, trajectory.goal, times[-1], trajectory.via_points,
                via_times=times[1:-1], start_velocity=trajectory.start_velocity,
                start_acceleration=trajectory.start_acceleration)


def ceil_nanoseconds(time_s):
    """Return the fewest whole nanoseconds ``n`` with ``seconds(n) >= time_s``."""
    count = int(math.ceil(float(time_s) * 1e9))
    while count > 0 and seconds(count - 1) >= time_s:
        count -= 1
    while seconds(count) < time_s:
        count += 1
    return count


def shortest_on_grid(make, duration, limits, attempts=48):
    """
    Return ``make(T)`` for the shortest ``T >= duration`` on the grid tried within limits.

    ``make(T)`` plans the movement of duration ``T`` (s) on the nanosecond
    grid; ``duration`` is the shortest one within ``limits`` off the grid
    (``limits.shortest_duration``). Rounding the duration up to whole
    nanoseconds, and the passage times to the nearest, moves the peaks by
    about 1e-9 relative, either way: ``T`` starts at ``duration`` rounded up
    and grows by 1, 2, 4, ... ns until the plan is within the limits (the
    check ``limits.excess`` makes, strictly).

    Raises
    ------
    PlanningError
        If no ``T`` tried (``attempts`` steps, the last ``2**(attempts - 1)``
        ns beyond ``duration``) keeps within the limits.

    """
    count, step = ceil_nanoseconds(duration), 1
    for _ in range(attempts):
        trajectory = make(seconds(count))
        if excess(trajectory, limits) <= 1.0:
            return trajectory
        count, step = count + step, step * 2
    raise PlanningError(f'no duration on the nanosecond grid from {duration!r} s on keeps '
                        f'the movement within the limits')
