"""
Metrics of a recorded trial: the robot's velocity against the minimum-jerk reference.

Plain numpy, no ROS: the input is a :class:`minjerk_ros.tools.plotting.RecordedStream`
read from a ``minjerk_record --actual`` CSV (or arrays), the output numbers a
notebook or ``minjerk_plot`` prints. Definitions (all in the plan's time,
``t = recorded time - offset``, the offset being where the recorded reference
fits the plan):

* velocity error ``e(t_k) = v_ref(t_k) - v_robot(t_k)`` at the robot's sample
  times ``t_k``, the reference linearly interpolated between its samples (only
  where both streams have data), on the plan's axes;
* ``rms_error = sqrt(mean_k |e(t_k)|^2)`` and ``peak_error = max_k |e(t_k)|``
  over the samples inside the window, by default ``[0, 2 t_f]`` (the movement
  and as long again to settle);
* ``jerk_cost``: the robot's ``integral |d^2 v / dt^2|^2 dt`` over the window,
  estimated from its samples (resampled on a uniform grid at their median
  step, second differences; unfiltered, so measurement noise raises it), next
  to the plan's exact cost ``plan_jerk_cost`` over ``[0, t_f]`` (m^2/s^5);
* ``time_to_goal``: the first time ``t >= 0`` at which the robot's position
  is within ``goal_tolerance`` of the goal; the position is the plan's start
  plus the trapezoidal integral of the robot's velocity from its first sample
  (the robot is taken to start at the plan's start). nan if never reached.
"""

from dataclasses import dataclass
import math

import numpy as np

__all__ = ['TrialMetrics', 'error_statistics', 'jerk_cost', 'time_to_goal', 'trial_metrics',
           'velocity_error']

GOAL_TOLERANCE = 0.005


@dataclass(frozen=True)
class TrialMetrics:
    """
    The numbers of one trial (SI units) and the error curve behind them.

    ``t`` (s, plan time) and ``error`` (``(n, dim)``, m/s) are the velocity
    error at the robot's samples; ``window`` the interval the statistics
    cover; ``offset`` the recorded time at which the plan starts.
    """

    rms_error: float
    peak_error: float
    peak_error_time: float
    jerk_cost: float
    plan_jerk_cost: float
    time_to_goal: float
    goal_tolerance: float
    window: tuple
    offset: float
    t: np.ndarray
    error: np.ndarray

    def summary(self):
        """Return the metrics as one line of text."""
        ratio = self.jerk_cost / self.plan_jerk_cost if self.plan_jerk_cost > 0 else math.nan
        reached = (f'reached at {self.time_to_goal:.3f} s' if math.isfinite(self.time_to_goal)
                   else 'not reached')
        return (f'RMS |e| {self.rms_error:.4f} m/s, peak |e| {self.peak_error:.4f} m/s at '
                f'{self.peak_error_time:.3f} s, jerk cost {self.jerk_cost:.4g} m^2/s^5 '
                f'(plan {self.plan_jerk_cost:.4g}, x{ratio:.3g}), goal (within '
                f'{self.goal_tolerance * 1e3:g} mm) {reached}')


def velocity_error(reference_t, reference_v, actual_t, actual_v):
    """
    Return ``(t, e)``: ``e = v_ref - v_robot`` at the robot's sample times.

    The reference (``(n,)`` s, ``(n, dim)`` m/s) is linearly interpolated at
    the robot's times (``(m,)``, ``(m, dim)``) that lie within its own span;
    other robot samples are dropped. Both time arrays must be sorted.
    """
    reference_t = np.asarray(reference_t, dtype=float)
    actual_t = np.asarray(actual_t, dtype=float)
    reference_v = np.asarray(reference_v, dtype=float).reshape(len(reference_t), -1)
    actual_v = np.asarray(actual_v, dtype=float).reshape(len(actual_t), -1)
    if len(reference_t) == 0 or len(actual_t) == 0:
        return np.zeros(0), np.zeros((0, reference_v.shape[1]))
    inside = (actual_t >= reference_t[0]) & (actual_t <= reference_t[-1])
    t = actual_t[inside]
    reference = np.column_stack([np.interp(t, reference_t, reference_v[:, i])
                                 for i in range(reference_v.shape[1])])
    return t, reference - actual_v[inside]


def error_statistics(t, error, window):
    """Return ``(rms, peak, time of the peak)`` of ``|error|`` over samples in ``window``."""
    t = np.asarray(t, dtype=float)
    norm = np.linalg.norm(np.asarray(error, dtype=float).reshape(len(t), -1), axis=1)
    inside = (t >= window[0]) & (t <= window[1])
    if not np.any(inside):
        return math.nan, math.nan, math.nan
    norm = norm[inside]
    k = int(np.argmax(norm))
    return float(np.sqrt(np.mean(norm ** 2))), float(norm[k]), float(t[inside][k])


def jerk_cost(t, velocity, window=None):
    """
    Estimate ``integral |v''(t)|^2 dt`` from velocity samples (over ``window`` if given).

    The samples are linearly resampled on a uniform grid at their median
    step ``h``; the jerk is the second difference ``(v[k+1] - 2 v[k] +
    v[k-1]) / h^2`` (exact for a quadratic velocity) and the integral the sum
    of ``|jerk|^2 h``. nan with fewer than three samples.
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(velocity, dtype=float).reshape(len(t), -1)
    if window is not None:
        inside = (t >= window[0]) & (t <= window[1])
        t, v = t[inside], v[inside]
    if len(t) < 3:
        return math.nan
    h = float(np.median(np.diff(t)))
    if not h > 0.0:
        return math.nan
    n = int(math.floor((t[-1] - t[0]) / h + 1e-9)) + 1
    grid = t[0] + h * np.arange(n)
    if n < 3:
        return math.nan
    uniform = np.column_stack([np.interp(grid, t, v[:, i]) for i in range(v.shape[1])])
    jerk = (uniform[2:] - 2.0 * uniform[1:-1] + uniform[:-2]) / (h * h)
    return float(np.sum(jerk ** 2) * h)


def time_to_goal(t, velocity, start, goal, tolerance=GOAL_TOLERANCE):
    """
    Return the first ``t >= 0`` at which ``start + integral of velocity`` is near ``goal``.

    The position integrates the velocity samples (trapezoids) from the first
    sample, where it is ``start``; "near" is a distance <= ``tolerance`` (m).
    nan if that never happens at a sample time ``>= 0``.
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(velocity, dtype=float).reshape(len(t), -1)
    if len(t) == 0:
        return math.nan
    steps = 0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None]
    position = np.asarray(start, dtype=float) + np.vstack([np.zeros((1, v.shape[1])),
                                                           np.cumsum(steps, axis=0)])
    near = (np.linalg.norm(position - np.asarray(goal, dtype=float), axis=1) <= tolerance) \
        & (t >= 0.0)
    return float(t[np.argmax(near)]) if np.any(near) else math.nan


def trial_metrics(recorded, traj, *, offset=None, window=None,
                  goal_tolerance=GOAL_TOLERANCE):
    """
    Return the :class:`TrialMetrics` of a recorded trial against its plan.

    Parameters
    ----------
    recorded : minjerk_ros.tools.plotting.RecordedStream
        Read with ``load_recorded`` from a ``minjerk_record --actual`` CSV.
    traj : minjerk_ros.trajectory.Trajectory
        The planned movement the reference followed.
    offset : float, optional
        Recorded time (s) at which the plan starts; default: fitted to the
        recorded reference (``plotting.align_recorded``).
    window : (float, float), optional
        Plan-time interval (s) of the statistics; default ``(0, 2 t_f)``.
    goal_tolerance : float
        Distance (m) from the goal that counts as reached.

    """
    from minjerk_ros.tools.plotting import align_recorded

    if not recorded.has_actual:
        raise ValueError('the recording has no actual velocity (minjerk_record --actual)')
    dim = traj.dim
    if offset is None:
        offset = align_recorded(recorded, traj).offset
    offset = float(offset)
    duration = float(traj.duration)
    if window is None:
        window = (0.0, 2.0 * duration)
    window = (float(window[0]), float(window[1]))
    reference_t = np.asarray(recorded.time, dtype=float) - offset
    order = np.argsort(reference_t, kind='stable')
    actual_t = np.asarray(recorded.actual_time, dtype=float) - offset
    actual_order = np.argsort(actual_t, kind='stable')
    actual_t = actual_t[actual_order]
    actual_v = np.asarray(recorded.actual_velocity, dtype=float)[actual_order, :dim]
    t, error = velocity_error(reference_t[order],
                              np.asarray(recorded.velocity, dtype=float)[order, :dim],
                              actual_t, actual_v)
    rms, peak, peak_t = error_statistics(t, error, window)
    return TrialMetrics(
        rms_error=rms, peak_error=peak, peak_error_time=peak_t,
        jerk_cost=jerk_cost(actual_t, actual_v, window), plan_jerk_cost=float(traj.cost()),
        time_to_goal=time_to_goal(actual_t, actual_v, traj.start, traj.goal, goal_tolerance),
        goal_tolerance=float(goal_tolerance), window=window, offset=offset, t=t,
        error=error)
