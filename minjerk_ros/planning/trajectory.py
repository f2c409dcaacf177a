"""
Minimum-jerk trajectories through via points (Flash & Hogan, 1985).

The movement minimises ``M = integral of ||x'''(t)||^2 dt`` over ``[0, T]``,
starts in a given state (position, velocity, acceleration), passes through
each via point and ends at the goal at rest. ``plan()`` validates a request,
normalises it and hands it to the modules beside this one; all of them import
nothing but numpy, so the core is used and tested without ROS:

* ``fixed_times``: the curve for fixed passage times (the via-state solve,
  coefficients and the exact cost);
* ``passage_times``: the least-cost passage times (Hamiltonian condition,
  eq. 5.13), with ``tau1`` the chapter's closed form for one via point;
* ``curve``: ``Trajectory``, the immutable result, evaluated at any time.

Derivations are in ``docs/math.md``.
"""

from functools import lru_cache
from math import frexp, inf, isfinite, ldexp

from minjerk_ros.planning.curve import Trajectory
from minjerk_ros.planning.errors import PlanningError, shown
from minjerk_ros.planning.fixed_times import coefficients_from_derivatives, \
    costs_from_derivatives, curve_derivatives, exact_cost, one_via_states, segment_coefficients
from minjerk_ros.planning.passage_times import MAX_VIA_POINTS, optimal_passage_times
from minjerk_ros.planning.tau1 import tau1_polynomial
import numpy as np

__all__ = ['MAX_VIA_POINTS', 'MIN_SEGMENT', 'PlanningError', 'Trajectory', 'plan',
           'tau1_polynomial']

MAX_DIM = 3
# Two points closer than this (metres) are taken to coincide.
COINCIDENCE_TOLERANCE = 1e-9
# Shortest segment, as a fraction of the duration, that plan() represents;
# the curve is verified to round-off down to it (docs/math.md,
# "Conditioning"). Shorter passage-time gaps are refused.
MIN_SEGMENT = 1e-6
# One via point with both segments at least this long takes the 2 x 2
# velocity-acceleration solve (cheaper, and as accurate there).
_SHORTCUT_SEGMENT = 0.05
_DENSE_SEGMENT = 1e-3
_DENSE_END = 0.05
# (A gap given as exactly MIN_SEGMENT of the duration may come out a few
# ulps shorter after division by the duration.)
_MIN_STEP = MIN_SEGMENT * (1.0 - 1e-9)


def plan(start, goal, duration, via_points=(), *, via_times=None,
         start_velocity=None, start_acceleration=None):
    """
    Plan the minimum-jerk movement from ``start`` to ``goal``.

    Parameters
    ----------
    start, goal : sequence of float
        Positions in metres, 1 to 3 coordinates, the same number for both.
    duration : float
        Movement time in seconds, finite and > 0.
    via_points : sequence of sequence of float, optional
        Points to pass through, in order, each with as many coordinates as
        ``start``. Shape ``(n, dim)``; empty for a straight movement.
    via_times : sequence of float, optional
        Fixed passage times in seconds, strictly increasing in
        ``(0, duration)``. When omitted the passage times are chosen to
        minimise the total cost (the globally least-cost stationary point).
    start_velocity, start_acceleration : sequence of float, optional
        State at ``t = 0`` in m/s and m/s^2 (default at rest), for re-planning
        from a moving reference. The goal is always reached at rest.

    Returns
    -------
    Trajectory

    Raises
    ------
    PlanningError
        If any argument is malformed or the request cannot be represented.

    """
    if via_times is None and (via_points is None or (
            type(via_points) in (tuple, list) and not via_points) or (
            type(via_points) is np.ndarray and via_points.size == 0)):
        straight = _straight(start, goal, duration, start_velocity, start_acceleration)
        if straight is not None:
            return straight
    start = _point('start', start)
    dim = start.shape[0]
    goal = _point('goal', goal, dim)
    duration = _duration(duration)
    vias = _via_points(via_points, dim)
    velocity0 = _optional_vector('start_velocity', start_velocity, dim)
    acceleration0 = _optional_vector('start_acceleration', start_acceleration, dim)
    points = np.concatenate([start[None], vias, goal[None]])
    n = len(vias)
    # Solve in normalised units: time in units of the duration and lengths in
    # units of the movement's extent (a power of two, so that scaling is
    # exact), measured from the start. The problem is then equally well
    # scaled for any duration and size (the search runs on a fixed simplex),
    # and overflow can only happen when scaling back, where the finiteness
    # checks below catch it. The curve depends on the data only through
    # position differences over time differences; both are taken from the
    # inputs directly (exact for close points and close times), because a
    # short segment's derivatives are as sensitive as that.
    with np.errstate(all='ignore'):
        if n:
            _check_distinct(points)
        offsets = points - start
        # (0 * inf would be nan: a start at rest stays at rest for any duration.)
        v0 = velocity0 * duration if velocity0.any() else velocity0
        a0 = acceleration0 * duration ** 2 if acceleration0.any() else acceleration0
        scale = float(np.abs(np.concatenate([offsets.ravel(), v0, a0])).max())
        if not isfinite(scale):
            raise PlanningError(
                f'start_velocity and start_acceleration are too large for duration '
                f'{float(duration)!r} s to be represented in floating point')
        if scale > 0.0:
            # (2**1024 is past the largest double: inf, as np.ldexp gives, whose
            # non-finite results the checks below refuse.)
            exponent = frexp(scale)[1]
            scale = ldexp(1.0, exponent) if exponent < 1024 else inf
        else:
            scale = 1.0
        offsets, v0, a0 = offsets / scale, v0 / scale, a0 / scale
        if n == 0:
            if via_times is not None:
                _via_times(via_times, n, duration)   # (only an empty one is accepted)
            knots = np.array([0.0, duration])
            steps = np.ones(1)   # (duration / duration, exactly)
        else:
            deltas = (points[1:] - points[:-1]) / scale
            if via_times is not None:
                times = _via_times(via_times, n, duration)
                knots = np.concatenate([[0.0], times, [duration]])
            elif n == 1:
                tau = float(optimal_passage_times(offsets, deltas, v0, a0)[0])
                knots = np.array([0.0, tau * float(duration), duration])
            else:
                taus = optimal_passage_times(offsets, deltas, v0, a0)
                knots = np.concatenate([[0.0], taus * duration, [duration]])
            if n == 1:   # (the same arithmetic in Python floats: cheaper)
                duration_s, time = float(duration), float(knots[1])
                steps = np.array([time / duration_s, (duration_s - time) / duration_s])
                shortest = min(steps.tolist())
            else:
                steps = (knots[1:] - knots[:-1]) / duration
                shortest = float(steps.min())
            if via_times is not None and shortest < _MIN_STEP:
                _refuse_short_segment(via_times, steps, duration)
            if not shortest > 0.0:  # (a duration of a few ulps: the passage times collapse)
                raise _unrepresentable(duration, start, goal)
        if n == 0:
            coefficients, cost = _straight_coefficients(offsets[1], v0, a0)
        elif n == 1 and shortest >= _SHORTCUT_SEGMENT:
            velocities, accelerations = one_via_states(steps, offsets, v0, a0)
            coefficients = segment_coefficients(offsets, velocities, accelerations, steps)
            cost = exact_cost(coefficients, steps)
        else:
            # (LAPACK's dense solve where no segment is short and the far end's
            # is long: cheaper for few via points, and as accurate there. Its
            # error grows as the far end segment's length cubed shrinks: 1e-12
            # of the cost at 0.02 of the duration, 1e-9 at 1e-3, where the
            # knot-by-knot solve stays at 1e-15.)
            states = curve_derivatives(steps[None], deltas, v0, a0, dense=(
                shortest >= _DENSE_SEGMENT and max(float(steps[0]), float(steps[-1]))
                >= _DENSE_END))
            coefficients = coefficients_from_derivatives(offsets, states[0], steps)
            cost = float(costs_from_derivatives(steps[None], states)[0])
        physical_cost = cost * (scale / duration ** 2.5) ** 2
        coefficients *= scale
        coefficients[:, 0, :] = points[:-1]
    if not (np.isfinite(physical_cost) and np.isfinite(coefficients).all()
            and (knots[1:] > knots[:-1]).all()):
        raise _unrepresentable(duration, start, goal)
    return Trajectory(knots, coefficients, physical_cost, start, goal, vias,
                      velocity0, acceleration0)


def _unrepresentable(duration, start, goal):
    return PlanningError(
        f'the movement cannot be represented in floating point '
        f'(duration={float(duration)!r}, start={shown(start)}, goal={shown(goal)})')


# --- no via points: closed form ------------------------------------------------

def _straight_coefficients(distance, u, w):
    """
    Return the quintic's coefficients ``(1, 6, dim)`` on [0, 1] and its cost there.

    From position 0 with velocity ``u`` and acceleration ``w`` (in units of
    the duration) to ``distance`` at rest: c = (0, u, w/2, 10 d - 6 u - 3w/2,
    -15 d + 8 u + 3w/2, 6 d - 3 u - w/2). Its cost, the integral of
    (6 c3 + 24 c4 s + 60 c5 s^2)^2, is the sum of squares of the jerk
    Gram matrix's Cholesky factor times (c3, c4, c5) (6 c3 + 12 c4 + 20 c5
    = -w, 2 c4 + 5 c5 = u + w/2): w^2 + 12 (u + w/2)^2 + 20 (6 d - 3 u -
    w/2)^2, with no cancellation (720 d^2 at rest).
    """
    half = 0.5 * w
    c5 = 6.0 * distance - 3.0 * u - half
    coefficients = np.stack([np.zeros_like(u), u, half, 10.0 * distance - 6.0 * u - 3.0 * half,
                             -15.0 * distance + 8.0 * u + 3.0 * half, c5])[None]
    slope = u + half
    return coefficients, float((w * w + 12.0 * slope * slope + 20.0 * c5 * c5).sum())


def _clean_floats(value):
    """Return ``value`` as a list of 1 to MAX_DIM finite floats, or None if it is anything else."""
    kind = type(value)
    if kind is list or kind is tuple:
        if not 1 <= len(value) <= MAX_DIM:
            return None
        for x in value:
            if type(x) is not float and type(x) is not int:
                return None
        try:
            numbers = [float(x) for x in value]
        except OverflowError:   # (an int beyond the doubles: the general path names it)
            return None
    elif kind is np.ndarray and value.dtype == np.float64 and value.ndim == 1 \
            and 1 <= value.shape[0] <= MAX_DIM:
        numbers = value.tolist()
    else:
        return None
    for x in numbers:
        if not -_PLAIN < x < _PLAIN:
            return None
    return numbers


def _straight(start, goal, duration, start_velocity, start_acceleration):
    """
    Plan a movement without via points in closed form; None to leave it to plan()'s checks.

    Only plain inputs (lists, tuples or float arrays of finite numbers of
    moderate size, a duration between 1e-30 and 1e30 s): every other input,
    valid or not, takes the general path, which validates it. The curve and
    cost are the general path's (_straight_coefficients) in Python floats.
    """
    if type(duration) is not float and type(duration) is not int:
        return None
    duration = float(duration)
    if not 1e-30 < duration < 1e30:
        return None
    p0, p1 = _clean_floats(start), _clean_floats(goal)
    if p0 is None or p1 is None or len(p1) != len(p0):
        return None
    dim = len(p0)
    v0 = [0.0] * dim if start_velocity is None else _clean_floats(start_velocity)
    a0 = [0.0] * dim if start_acceleration is None else _clean_floats(start_acceleration)
    if v0 is None or a0 is None or len(v0) != dim or len(a0) != dim:
        return None
    t2 = duration * duration
    rows = [[], [], [], [], [], []]
    cost = 0.0
    for x0, x1, v, a in zip(p0, p1, v0, a0):
        d, u, w = x1 - x0, v * duration, a * t2
        half = 0.5 * w
        c5 = 6.0 * d - 3.0 * u - half
        slope = u + half
        cost += w * w + 12.0 * slope * slope + 20.0 * c5 * c5
        rows[0].append(x0)
        rows[1].append(u)
        rows[2].append(half)
        rows[3].append(10.0 * d - 6.0 * u - 3.0 * half)
        rows[4].append(-15.0 * d + 8.0 * u + 3.0 * half)
        rows[5].append(c5)
    cost /= t2 * t2 * duration
    if not isfinite(cost):
        return None
    return Trajectory._owned(np.array([0.0, duration]), np.array([duration]), np.array([rows]),
                             cost, np.array(p0), np.array(p1), np.empty((0, dim)),
                             np.array(v0), np.array(a0))


# (Inputs beyond this size take the general path, whose normalisation keeps
# their squares and products representable.)
_PLAIN = 1e100


# --- validation --------------------------------------------------------------

def _as_float_array(name, value):
    if isinstance(value, (str, bytes)):
        raise PlanningError(f'{name} must be numbers, got {shown(value)}')
    # Before the conversion: numpy casts a complex array to float by dropping the
    # imaginary part (with a warning only).
    try:
        complex_input = np.iscomplexobj(value)
    except (TypeError, ValueError):  # ragged: the conversion below names it
        complex_input = False
    if complex_input:
        raise PlanningError(f'{name} must be real numbers, got {shown(value)}')
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise PlanningError(f'{name} must be numbers, got {shown(value)} ({error})') from None
    if array.dtype == object:
        raise PlanningError(f'{name} must be real numbers, got {shown(value)}')
    return array


def _check_finite(name, array):
    finite = np.isfinite(array)
    if not finite.all():
        bad = tuple(np.argwhere(~finite)[0])
        index = ''.join(f'[{i}]' for i in bad)
        raise PlanningError(f'{name}{index} is {array[bad]}; coordinates must be finite')


def _point(name, value, dim=None):
    array = _as_float_array(name, value)
    if array.ndim != 1 or not 1 <= array.shape[0] <= MAX_DIM:
        raise PlanningError(f'{name} must be a point with 1 to {MAX_DIM} coordinates, '
                            f'got {shown(value)}')
    if dim is not None and array.shape[0] != dim:
        raise PlanningError(f'{name} has {array.shape[0]} coordinates but start has '
                            f'{dim}; all points need the same number')
    _check_finite(name, array)
    return array


def _optional_vector(name, value, dim):
    if value is None:
        return np.zeros(dim)
    array = _as_float_array(name, value)
    if array.shape != (dim,):
        raise PlanningError(f'{name} must have {dim} components like start, got {shown(value)}')
    _check_finite(name, array)
    return array


def _duration(value):
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise PlanningError(f'duration must be a number of seconds, got {shown(value)}')
    duration = np.float64(value)  # numpy arithmetic: overflow gives inf, not an exception
    if not np.isfinite(duration) or duration <= 0.0:
        raise PlanningError(f'duration must be finite and > 0 s, got {shown(value)}')
    return duration


def _via_points(value, dim):
    if value is None:
        return np.empty((0, dim))
    array = _as_float_array('via_points', value)
    if array.size == 0:
        return np.empty((0, dim))
    if array.ndim != 2 or array.shape[1] != dim:
        raise PlanningError(f'via_points must be a sequence of points with {dim} '
                            f'coordinates each (shape (n, {dim})), got shape {array.shape}')
    if array.shape[0] > MAX_VIA_POINTS:
        raise PlanningError(f'via_points has {array.shape[0]} points, more than the '
                            f'{MAX_VIA_POINTS} plan() accepts')
    _check_finite('via_points', array)
    return array


def _via_times(value, n, duration):
    times = _as_float_array('via_times', value)
    if times.ndim != 1 or times.shape[0] != n:
        raise PlanningError(f'via_times must hold one time per via point ({n}), '
                            f'got {shown(value)}')
    _check_finite('via_times', times)
    if n and not (times[0] > 0.0 and times[-1] < duration):
        raise PlanningError(f'via_times must lie strictly inside (0, {duration}) s, '
                            f'got {shown(times)}')
    if (times[1:] <= times[:-1]).any():
        later = int(np.argmax(times[1:] <= times[:-1])) + 1
        raise PlanningError(f'via_times must be strictly increasing; via_times[{later}] = '
                            f'{float(times[later])!r} s follows {float(times[later - 1])!r} s '
                            f'(got {shown(times)})')
    return times


def _refuse_short_segment(via_times, steps, duration):
    shortest = int(np.argmin(steps))
    raise PlanningError(
        f'via_times must leave every segment at least {MIN_SEGMENT} of the duration '
        f'({float(MIN_SEGMENT * duration)!r} s), the shortest segment plan() represents '
        f'accurately; segment {shortest} lasts {float(steps[shortest] * duration)!r} s '
        f'(via_times={shown(np.asarray(via_times, dtype=float))})')


def _check_distinct(points):
    """Reject via points that coincide with the start, the goal or each other."""
    # Two points within the tolerance are within it along any unit direction,
    # so where no two projections onto one (sorted) are that close, no two
    # points are, and the all-pairs check (O(n^2): 0.3 ms for 100 via
    # points) is not needed. The direction is a fixed one unlikely to be
    # perpendicular to a row of points; the margin covers the projections'
    # rounding.
    if len(points) > 8:
        along = np.sort(points @ _DIRECTIONS[points.shape[1]])
        margin = 2.0 * COINCIDENCE_TOLERANCE + 4e-15 * float(np.abs(points).max())
        if float(np.diff(along).min()) > margin:
            return
    offsets = points[:, None, :] - points[None, :, :]
    close = ((offsets * offsets).sum(axis=-1) <= COINCIDENCE_TOLERANCE ** 2) & _pair_mask(
        len(points))
    if close.any():
        first, second = np.argwhere(close)[0]
        names = ['start'] + [f'via_points[{i}]' for i in range(len(points) - 2)] + ['goal']
        raise PlanningError(f'via points must differ from start, goal and each other: '
                            f'{names[second]} {shown(points[second])} coincides with '
                            f'{names[first]}')


# A unit direction per number of axes for _check_distinct's projection.
_DIRECTIONS = {dim: direction / np.linalg.norm(direction) for dim, direction in (
    (1, np.ones(1)), (2, np.array([1.0, 0.6180339887])),
    (3, np.array([1.0, 0.6180339887, 0.3819660113])))}


@lru_cache(maxsize=64)
def _pair_mask(count):
    mask = np.triu(np.ones((count, count), dtype=bool), k=1)
    mask[0, -1] = False  # start and goal may coincide: a round trip, or staying put
    mask.flags.writeable = False
    return mask
