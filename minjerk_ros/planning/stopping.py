"""
The stop: from any state to rest, never faster, never backwards, within the limits.

No ROS imports (numpy and the planning core only). ``plan_stop`` returns the
minimum-jerk stop from the state at the request; the derivation and the
reasons for the rule are in ``docs/stopping.md``. In short:

* A stop of duration T is the minimum-jerk movement with a free end
  position that ends at rest: the quartic through the start state, resting
  at ``p + v T / 2 + a0 T^2 / 12`` (``trajectory.plan`` to that goal with
  start acceleration ``a0`` gives it exactly). Velocity stays continuous;
  the start acceleration ``a0`` is the stop's freedom.
* With ``a0 = -k v / T`` the velocity is ``v (1 - u)^2 (1 + (2 - k) u)``,
  ``u = t / T``: along ``v`` only, its speed never grows and it never turns
  back exactly when ``0 <= k <= 3``. Its travel is ``|v| T (6 - k) / 12`` and
  its peak acceleration ``|v| / T * P(k)``, with ``P(k) = (3 - k)^2 / (3 (2 -
  k))`` for ``k <= 3/2`` and ``P(k) = k`` above (least, 4/3, at ``k = 1``).
  A start acceleration with a component across ``v`` travels as far along
  ``v`` for the same ``k``, and off the line besides, and accelerates no
  less: the least travel among all admissible stops of duration T is in
  this family (along ``v``).
* T is ``stop_duration`` unless ``max_acceleration`` needs longer: then the
  shortest within it, ``4 |v| / (3 max_acceleration)`` (``k = 1``). Both are
  placed on whole nanoseconds (rounded up).
* ``k`` is the largest in ``[0, 3]`` whose peak acceleration is within
  ``max_acceleration`` at that T (3 when none is set): the least travel.
  The request's acceleration is not kept: keeping it would make the travel
  depend on it (up to twice the least) and can make the speed grow or the
  direction turn.
"""

from collections import namedtuple
import math

from minjerk_ros.planning.errors import non_negative
from minjerk_ros.planning.limits import MAX_DURATION
from minjerk_ros.planning.timegrid import ceil_nanoseconds, seconds
from minjerk_ros.planning.trajectory import plan, PlanningError
import numpy as np

__all__ = ['BRAKING_MAX', 'Stop', 'braking', 'peak_factor', 'plan_stop']

# The hardest braking that never turns the velocity back: a0 = -3 v / T.
BRAKING_MAX = 3.0
# The least peak acceleration factor P(k) (at k = 1): the shortest stop within
# max_acceleration A lasts 4 |v| / (3 A).
PEAK_FACTOR_MIN = 4.0 / 3.0
# The stop is planned for max_acceleration * (1 - _MARGIN), so that round-off
# in the plan never puts its exact peak above max_acceleration.
_MARGIN = 1e-12

# The result of plan_stop: the stop (a Trajectory from the state at the
# request to rest at trajectory.goal after trajectory.duration s, or None for
# rest at once), how its duration was chosen, and why it exceeds a limit
# anyway ('' when it does not).
Stop = namedtuple('Stop', 'trajectory duration_note reason')


def peak_factor(k):
    """
    Return ``P(k)``: the stop with ``a0 = -k v / T`` peaks at ``|v| / T * P(k)`` m/s^2.

    ``k`` in ``[0, 3]``. ``P(k) = (3 - k)^2 / (3 (2 - k))`` for ``k <= 3/2``
    (the peak is inside the stop), ``P(k) = k`` above (the peak is at its
    start).
    """
    if k <= 1.5:
        return (3.0 - k) ** 2 / (3.0 * (2.0 - k))
    return k


def braking(ratio):
    """
    Return the largest ``k`` in ``[0, 3]`` with ``peak_factor(k) <= ratio``.

    ``ratio = max_acceleration * T / |v|`` (``math.inf`` without the limit).
    For ``4/3 <= ratio < 3/2`` this is the larger root of ``(3 - k)^2 = 3
    ratio (2 - k)``, for ``3/2 <= ratio`` it is ``min(ratio, 3)``. Below 4/3 no
    stop of that duration is within the limit; the result is then 1, the
    least peak, and the caller must not use it.
    """
    if ratio >= BRAKING_MAX:
        return BRAKING_MAX
    if ratio >= 1.5:
        return ratio
    root = 3.0 * ratio * (3.0 * ratio - 4.0)
    return 0.5 * ((6.0 - 3.0 * ratio) + math.sqrt(root if root > 0.0 else 0.0))


def plan_stop(position, velocity, acceleration, stop_duration, max_velocity=0.0,
              max_acceleration=0.0):
    """
    Return the stop from the state at the request.

    The stop never speeds up (its speed stays at or below ``|velocity|``),
    never turns against ``velocity``, ends at rest, and keeps within
    ``max_acceleration``. Its duration is ``stop_duration`` unless
    ``max_acceleration`` needs a longer one (then the shortest within it),
    on whole nanoseconds; its travel is the least these allow. It moves
    along ``velocity`` only; the request's ``acceleration`` is not carried
    into it (see the module docstring).

    Parameters
    ----------
    position, velocity, acceleration : sequence of float
        The state at the request (m, m/s, m/s^2), 1 to 3 coordinates each.
    stop_duration : float
        The stop's length (s, 0 to ``limits.MAX_DURATION``). 0 means at rest at once: the
        velocity steps to zero and there is no stop trajectory.
    max_velocity, max_acceleration : float
        Limits (m/s, m/s^2, finite, >= 0); 0 means not set. A stop that never
        speeds up cannot exceed ``max_velocity`` unless the request is
        already above it (a lowered limit).

    Returns
    -------
    Stop
        ``(trajectory, duration_note, reason)``: ``trajectory`` is a
        Trajectory from ``trajectory.plan`` (its ``goal`` is where the stop
        rests, its ``duration`` the stop's length), or None for rest at once;
        ``duration_note`` says whether ``stop_duration`` was used or the
        limits needed longer; ``reason`` is '' or a sentence naming a limit
        that is exceeded anyway.

    Raises
    ------
    PlanningError
        If an argument is malformed, or the stop cannot be represented.

    """
    p = _vector('position', position)
    v = _vector('velocity', velocity)
    a = _vector('acceleration', acceleration)
    if not len(p) == len(v) == len(a):
        raise PlanningError(f'position, velocity and acceleration need the same number of '
                            f'coordinates, got {len(p)}, {len(v)} and {len(a)}')
    stop_duration = non_negative('stop_duration', stop_duration, 's')
    if stop_duration > MAX_DURATION:
        raise PlanningError(f'stop_duration must be at most {MAX_DURATION!r} s, got '
                            f'{stop_duration!r}')
    v_max = non_negative('max_velocity', max_velocity, 'm/s')
    a_max = non_negative('max_acceleration', max_acceleration, 'm/s^2')
    speed = math.hypot(*v)
    if not math.isfinite(speed):
        raise PlanningError(f'the speed {speed!r} m/s of velocity {v} is not finite')
    allowed = 0.0
    if a_max and speed:
        # Planned for a little less than max_acceleration, so that the plan's
        # exact peak never exceeds it: the goal is known to the coordinates'
        # resolution only, and the quintic through a goal off by e
        # accelerates up to 5.8 |e| / T^2 more (the shape 10 u^3 - 15 u^4 +
        # 6 u^5), on top of round-off. (Half the limit is kept only where the
        # travel is a few ulps of the coordinates; there the guard lapses.)
        first = max(stop_duration, PEAK_FACTOR_MIN * (speed / a_max) / (1.0 - _MARGIN))
        resolution = 2.0 * math.ulp(max(abs(x) for x in p) + speed * first)
        guard = 6.0 * resolution / first / first if first > 0.0 else math.inf
        allowed = max(a_max * (1.0 - _MARGIN) - guard, 0.5 * a_max)
        # (Ordered so that nothing overflows or divides by zero: a limit so small that
        # the stop would outlast every movement is refused, and the caller rests at once.)
        shortest = PEAK_FACTOR_MIN * (speed / allowed) if allowed > 0.0 else math.inf
        if not max(first, shortest) <= MAX_DURATION:
            raise PlanningError(
                f'no stop from {speed!r} m/s within max_acceleration={a_max!r} m/s^2 lasts '
                f'{MAX_DURATION!r} s or less: raise max_acceleration')
    else:
        shortest = 0.0
    if stop_duration == 0.0:
        return _at_once(speed, a_max, shortest)
    count = ceil_nanoseconds(stop_duration)
    shortest_count = ceil_nanoseconds(shortest)
    if shortest_count > count:
        duration = seconds(shortest_count)
        note = (f'{duration!r} s, the shortest within max_acceleration={a_max!r} m/s^2 '
                f'(stop_duration {stop_duration!r} s is shorter)')
    else:
        duration = seconds(count)
        note = f'stop_duration {duration!r} s'
    if speed == 0.0:
        # At rest: any start acceleration would speed up. The stop holds p.
        return Stop(plan(p, p, duration), note + ', at rest at the request', '')
    k = braking(allowed * duration / speed) if allowed else BRAKING_MAX
    travel = duration * (6.0 - k) / 12.0
    goal = []
    for x, y in zip(p, v):
        end = x + y * travel
        # Rounded short of the travel, the plan would turn back by an ulp
        # just before the end: one ulp further instead.
        if (end - x) * math.copysign(1.0, y) < abs(y * travel):
            end = math.nextafter(end, math.copysign(math.inf, y))
        goal.append(end)
    braking_acceleration = [y * (-k / duration) for y in v]
    if not all(map(math.isfinite, braking_acceleration)):
        raise PlanningError(f'no stop from {speed!r} m/s in {duration!r} s can be '
                            f'represented: its acceleration overflows')
    trajectory = plan(p, goal, duration, start_velocity=v,
                      start_acceleration=braking_acceleration)
    reason = ''
    if v_max and speed > v_max:
        back = duration * _speed_fraction_time(k, v_max / speed)
        reason = (f'the speed at the request, {speed!r} m/s, already exceeds '
                  f'max_velocity={v_max!r} m/s; the stop never speeds up and is within '
                  f'it from t={back!r} s on')
    return Stop(trajectory, note, reason)


def _at_once(speed, a_max, shortest):
    """Return the Stop for stop_duration 0: at rest at once, no trajectory."""
    note = 'stop_duration 0 s: at rest at once (the velocity steps to zero, no stop trajectory)'
    reason = ''
    if speed and a_max:
        reason = (f'stopping at once steps the speed from {speed!r} m/s to zero, beyond '
                  f'max_acceleration={a_max!r} m/s^2 (the shortest stop within it lasts '
                  f'{seconds(ceil_nanoseconds(shortest))!r} s)')
    return Stop(None, note, reason)


def _speed_fraction_time(k, fraction):
    """Return u in (0, 1) where (1 - u)^2 (1 + (2 - k) u), decreasing, equals fraction."""
    if k == BRAKING_MAX:
        return 1.0 - fraction ** (1.0 / 3.0)
    low, high = 0.0, 1.0
    while True:
        middle = 0.5 * (low + high)
        if not low < middle < high:
            return high
        if (1.0 - middle) ** 2 * (1.0 + (2.0 - k) * middle) > fraction:
            low = middle
        else:
            high = middle


def _vector(name, value):
    """Return ``value`` as a list of 1 to 3 finite floats, or raise PlanningError."""
    if type(value) in (list, tuple) and 1 <= len(value) <= 3 and all(
            type(x) in (float, int) for x in value):
        values = [float(x) for x in value]   # (the common case, without numpy)
        if all(math.isfinite(x) for x in values):
            return values
        raise PlanningError(f'{name} must be finite, got {values}')
    if isinstance(value, (str, bytes)) or np.iscomplexobj(value):
        raise PlanningError(f'{name} must be 1 to 3 real numbers, got {value!r}')
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PlanningError(f'{name} must be 1 to 3 numbers, got {value!r}') from None
    if array.ndim != 1 or not 1 <= array.size <= 3:
        raise PlanningError(f'{name} must be 1 to 3 numbers, got {value!r}')
    values = array.tolist()
    if not all(math.isfinite(x) for x in values):
        raise PlanningError(f'{name} must be finite, got {values}')
    return values
