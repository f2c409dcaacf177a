"""
Speed and acceleration limits: checks and the shortest duration within them.

No ROS imports (numpy and the planning core only). The limits bound the
reference point's speed ``||v(t)||`` and acceleration magnitude ``||a(t)||``
over the whole movement, using the exact peaks of ``Trajectory.peak``.

Durations are found as follows.

* A start at rest scales in time: the least-cost passage times do not
  depend on the duration (``plan`` solves in units of the duration), so
  ``peak_speed(T) = peak_speed(1) / T`` and ``peak_acceleration(T) =
  peak_acceleration(1) / T**2``; the shortest duration is a closed form from
  one plan at ``T = 1``.
* From a moving state (a re-plan) nothing scales and feasibility
  need not be monotone in ``T``. The durations ``L * 1.02**k`` are tried
  from a lower bound ``L`` that every movement within the limits must
  respect (path length / max_velocity, start speed / max_acceleration, ...)
  up to the first feasible one, and the step before it is bisected to a
  relative 1e-9. Guaranteed: the result is within the limits (checked on
  the returned plan, exactly as ``violation`` checks it), every tried
  duration below it is not, and the result is the left end of its feasible
  interval to 1e-9. Not guaranteed: a feasible window narrower than 2 %
  lying between two tried durations below the result is not found.

Every check is strict (a peak equal to the limit is within it); results are
verified on the very plan they describe, so a duration returned here plans
to a movement that ``violation`` accepts.
"""

from collections import namedtuple
import math

from minjerk_ros.planning.errors import non_negative
from minjerk_ros.planning.trajectory import plan, PlanningError
import numpy as np

__all__ = ['Limits', 'excess', 'shortest_duration', 'violation']

# Geometric step of the duration scan from a moving state, and the relative
# width to which the step before the first feasible duration is bisected.
SCAN_RATIO = 1.02
BISECTION_TOLERANCE = 1e-9
# The node's duration range (s): the defaults of the searches below.
MIN_DURATION = 0.01
MAX_DURATION = 3600.0
MAX_STOP_DURATION = 10.0


class Limits(namedtuple('Limits', 'max_velocity max_acceleration')):
    """
    Limits on the reference point: ``max_velocity`` (m/s), ``max_acceleration`` (m/s^2).

    Each is a finite number >= 0; 0 means no limit. Immutable.
    """

    __slots__ = ()

    def __new__(cls, max_velocity=0.0, max_acceleration=0.0):
        """Validate and store the limits; raise PlanningError naming a bad one."""
        return super().__new__(
            cls, non_negative('max_velocity', max_velocity, 'm/s', ' (0 = no limit)'),
            non_negative('max_acceleration', max_acceleration, 'm/s^2', ' (0 = no limit)'))

    @property
    def active(self):
        """Return True when at least one limit is set."""
        return self.max_velocity > 0.0 or self.max_acceleration > 0.0


def excess(trajectory, limits):
    """
    Return how far the trajectory's exact peaks reach into the limits.

    The largest of ``peak_speed / max_velocity`` and ``peak_acceleration /
    max_acceleration`` over the limits that are set (0 when none is): the
    movement is within the limits when this is <= 1.
    """
    limits = _limits(limits)
    ratio = 0.0
    if limits.max_velocity:
        ratio = trajectory.peak_speed() / limits.max_velocity
    if limits.max_acceleration:
        ratio = max(ratio, trajectory.peak_acceleration() / limits.max_acceleration)
    return ratio


def violation(trajectory, limits, *, fixed_via_times=False):
    """
    Return '' when the trajectory is within the limits, else the reason it is not.

    The reason names each limit exceeded, the exact peak reached and when,
    and the shortest duration that satisfies all limits for the same request
    (the trajectory's start state, via points and goal; with
    ``fixed_via_times`` its passage times kept as fractions of the duration,
    otherwise chosen by the planner), or why no duration does. For example::

        duration=0.01 s: peak speed 56.25 m/s at t=0.005 s exceeds
        max_velocity=1.0 m/s; the shortest duration within the limits is
        0.5625 s
    """
    limits = _limits(limits)
    parts = []
    if limits.max_velocity:
        speed, when = trajectory.peak(1)
        if speed > limits.max_velocity:
            parts.append(f'peak speed {speed!r} m/s at t={when!r} s exceeds '
                         f'max_velocity={limits.max_velocity!r} m/s')
    if limits.max_acceleration:
        acceleration, when = trajectory.peak(2)
        if acceleration > limits.max_acceleration:
            parts.append(f'peak acceleration {acceleration!r} m/s^2 at t={when!r} s exceeds '
                         f'max_acceleration={limits.max_acceleration!r} m/s^2')
    if not parts:
        return ''
    taus = trajectory.via_times / trajectory.duration if fixed_via_times else None
    try:
        shortest = shortest_duration(
            trajectory.start, trajectory.goal, trajectory.via_points, limits=limits,
            start_velocity=trajectory.start_velocity,
            start_acceleration=trajectory.start_acceleration, via_taus=taus)
        tail = f'the shortest duration within the limits is {shortest!r} s'
    except PlanningError as error:
        tail = f'no duration satisfies the limits: {error}'
    return f'duration={trajectory.duration!r} s: {" and ".join(parts)}; {tail}'


def shortest_duration(start, goal, via_points=(), *, limits, start_velocity=None,
                      start_acceleration=None, via_taus=None, min_duration=MIN_DURATION,
                      max_duration=MAX_DURATION):
    """
    Return the shortest duration (s) whose plan keeps within ``limits``.

    Parameters
    ----------
    start, goal, via_points, start_velocity, start_acceleration
        As for ``trajectory.plan``.
    limits : Limits
        At least one limit must be set.
    via_taus : sequence of float, optional
        Passage times as fractions of the duration (kept for every duration
        tried); by default the planner chooses them.
    min_duration, max_duration : float
        The range searched (s); ``min_duration`` is returned when it is
        already within the limits.

    Returns
    -------
    float
        ``plan(start, goal, result, via_points, ...)`` is within the limits.
        From rest this is the exact shortest duration (closed form); from a
        moving start see the module's docstring for what is guaranteed.

    Raises
    ------
    PlanningError
        If no limit is set, the request cannot be planned, or no duration in
        ``[min_duration, max_duration]`` satisfies the limits (the reason says
        which limit, and why when the start state itself exceeds it).

    """
    limits = _limits(limits)
    if not limits.active:
        raise PlanningError('the shortest duration needs a limit: max_velocity and '
                            'max_acceleration are both 0 (no limit)')
    min_duration, max_duration = _range(min_duration, max_duration)
    probe = _planner(start, goal, via_points, start_velocity, start_acceleration, via_taus)
    first = probe(1.0)  # validates the request (PlanningError names the bad argument)
    v0 = float(np.linalg.norm(first.start_velocity))
    a0 = float(np.linalg.norm(first.start_acceleration))
    _check_start_state(v0, a0, limits, 'start')

    def ratio(duration):
        try:
            return excess(probe(duration), limits)
        except PlanningError:
            return math.inf

    if v0 == 0.0 and a0 == 0.0:
        # Peaks scale as 1 / T and 1 / T^2 (module docstring).
        needed = 0.0
        if limits.max_velocity:
            needed = first.peak_speed() / limits.max_velocity
        if limits.max_acceleration:
            needed = max(needed, math.sqrt(first.peak_acceleration() / limits.max_acceleration))
        duration = max(needed, min_duration)
        # Round-off can put the peaks of plan(duration) a few ulps above the
        # limit; step up by ulps until the plan itself is within.
        for k in range(40):
            if duration > max_duration:
                break
            if ratio(duration) <= 1.0:
                return duration
            duration *= 1.0 + 2.0 ** (k - 52)
        raise PlanningError(_out_of_range('the movement', needed, max_duration, limits))
    lower = max(min_duration, _lower_bound(first, limits))
    if lower > max_duration:
        raise PlanningError(_out_of_range('the movement', lower, max_duration, limits))
    duration, best = _first_feasible(ratio, lower, max_duration)
    if duration is None:
        raise PlanningError(
            f'no duration from {lower!r} s to {max_duration!r} s keeps the movement from its '
            f'moving start within {_describe(limits)}; the least excess is a factor '
            f'{best[1]!r} at duration={best[0]!r} s')
    return duration


# --- helpers -------------------------------------------------------------------

def _limits(limits):
    if isinstance(limits, Limits):
        return limits
    try:
        return Limits(*limits)
    except TypeError:
        raise PlanningError(f'limits must be Limits(max_velocity, max_acceleration), '
                            f'got {limits!r}') from None


def _range(low, high):
    for name, value in (('min_duration', low), ('max_duration', high)):
        if not (isinstance(value, (int, float, np.integer, np.floating))
                and math.isfinite(value) and value > 0.0):
            raise PlanningError(f'{name} must be finite and > 0 s, got {value!r}')
    if high < low:
        raise PlanningError(f'max_duration {high!r} s is below min_duration {low!r} s')
    return float(low), float(high)


def _planner(start, goal, via_points, start_velocity, start_acceleration, via_taus):
    taus = None if via_taus is None else np.asarray(via_taus, dtype=float)

    def planned(duration):
        return plan(start, goal, duration, via_points, start_velocity=start_velocity,
                    start_acceleration=start_acceleration,
                    via_times=None if taus is None else taus * duration)
    return planned


def _check_start_state(speed, magnitude, limits, what):
    """Raise PlanningError when the state itself exceeds a limit (no duration helps)."""
    if limits.max_velocity and speed > limits.max_velocity:
        raise PlanningError(f'the {what} speed {speed!r} m/s already exceeds '
                            f'max_velocity={limits.max_velocity!r} m/s')
    if limits.max_acceleration and magnitude > limits.max_acceleration:
        raise PlanningError(f'the {what} acceleration {magnitude!r} m/s^2 already exceeds '
                            f'max_acceleration={limits.max_acceleration!r} m/s^2')


def _lower_bound(trajectory, limits):
    """Return a duration below which no movement of this request is within the limits."""
    points = np.concatenate([trajectory.start[None], trajectory.via_points,
                             trajectory.goal[None]])
    bound = 0.0
    if limits.max_velocity:
        # The path passes the points in order: its length is at least the polyline's.
        length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
        bound = length / limits.max_velocity
    if limits.max_acceleration:
        amax = limits.max_acceleration
        v0 = float(np.linalg.norm(trajectory.start_velocity))
        # The velocity falls from v0 to 0: v0 <= amax T.
        bound = max(bound, v0 / amax)
        # Each point is reached by t <= T: |p - p0| <= v0 T + amax T^2 / 2.
        reach = float(np.linalg.norm(points - points[0], axis=1).max())
        bound = max(bound, (math.sqrt(v0 * v0 + 2.0 * amax * reach) - v0) / amax)
    return bound * (1.0 - 1e-12)


def _first_feasible(ratio, lower, upper):
    """Return (shortest T with ratio(T) <= 1 as in the module docstring or None, best)."""
    duration, previous = lower, None
    best = (lower, math.inf)
    while True:
        value = ratio(duration)
        if value <= 1.0:
            break
        if value < best[1]:
            best = (duration, value)
        if duration >= upper:
            return None, best
        previous, duration = duration, min(duration * SCAN_RATIO, upper)
    if previous is None:
        return duration, (duration, value)
    low, high = previous, duration
    while high - low > BISECTION_TOLERANCE * high:
        middle = 0.5 * (low + high)
        if ratio(middle) <= 1.0:
            high = middle
        else:
            low = middle
    return high, (high, ratio(high))


def _describe(limits):
    parts = []
    if limits.max_velocity:
        parts.append(f'max_velocity={limits.max_velocity!r} m/s')
    if limits.max_acceleration:
        parts.append(f'max_acceleration={limits.max_acceleration!r} m/s^2')
    return ' and '.join(parts)


def _out_of_range(what, needed, max_duration, limits):
    return (f'{what} needs at least {needed!r} s to keep within {_describe(limits)}, more '
            f'than max_duration={max_duration!r} s')
