"""
Whole nanoseconds: the resolution of ROS time, and plans whose breakpoints lie on it.

No ROS imports (floor 1). ``builtin_interfaces`` times are whole nanoseconds;
a plan whose passage times and duration are whole nanoseconds can be sent
in a message (``messages.plan_message``) and rebuilt exactly, and its passage
instants are exact ROS times. ``on_nanosecond_grid`` makes any plan so.
"""

from minjerk_ros.errors import PlanningError
from minjerk_ros.trajectory import plan
import numpy as np

__all__ = ['nanoseconds', 'on_nanosecond_grid', 'seconds']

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
