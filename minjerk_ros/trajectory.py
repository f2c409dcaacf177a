"""
Minimum-jerk trajectories through via points (Flash & Hogan, 1985).

The movement minimises ``M = integral of ||x'''(t)||^2 dt`` over ``[0, T]``,
starts in a given state (position, velocity, acceleration), passes through
each via point and ends at the goal at rest. This module holds the whole
planning core and imports nothing but numpy, so it can be used and tested
without ROS.

How the solution is built (each step is derived in ``docs/math.md``):

* For fixed passage times the optimum is a piecewise quintic, C4 at the via
  points, whose fifth derivative jumps there by the vector ``pi_i`` (the
  chapter's constants pi_1, pi_2). It is found by minimising the sum of the
  segment costs, each a quadratic form in the segment's end states, over the
  unknown velocity and acceleration at every via point: one small symmetric
  linear system shared by all axes.
* With free passage times the cost is minimised over the times as well; the
  stationarity condition is the chapter's Hamiltonian condition
  ``pi_i . x'(t_i) = 0`` (eq. 5.13). For one via point it is a polynomial in
  tau_1 (the chapter's eq. 5.17 for a start at rest, reduced to degree 9;
  degree 10 for a moving start), whose admissible roots are all compared by
  cost; for several via points a grid over the passage times is refined by
  Newton's method from several basins.
"""

from functools import lru_cache
from itertools import combinations

import numpy as np

__all__ = ['PlanningError', 'Trajectory', 'plan', 'tau1_polynomial']

MAX_DIM = 3

# Cost of one quintic segment on [0, 1]: the integral of p'''(s)^2 equals
# z @ _SEGMENT_COST @ z, with z = (p0, v0, a0, p1, v1, a1) the end states in
# normalised time. It is _QUINTIC.T @ G @ _QUINTIC, G the Gram matrix of the
# third derivatives of 1, s, ..., s^5 (docs/math.md); the tests recompute it
# in exact rational arithmetic.
_SEGMENT_COST = np.array([
    [720.0, 360.0, 60.0, -720.0, 360.0, -60.0],
    [360.0, 192.0, 36.0, -360.0, 168.0, -24.0],
    [60.0, 36.0, 9.0, -60.0, 24.0, -3.0],
    [-720.0, -360.0, -60.0, 720.0, -360.0, 60.0],
    [360.0, 168.0, 24.0, -360.0, 192.0, -36.0],
    [-60.0, -24.0, -3.0, 60.0, -36.0, 9.0],
])
# For a segment of length h in time the end states scale as (p, v h, a h^2),
# and the cost carries 1 / h^5: in physical end states entry (i, j) scales as
# h ** (_STATE_ORDER[i] + _STATE_ORDER[j] - 5).
_STATE_ORDER = np.array([0, 1, 2, 0, 1, 2])

# Coefficients (ascending powers of s) of the quintic on [0, 1] with end
# states z = (p0, v0, a0, p1, v1, a1): c = _QUINTIC @ z.
_QUINTIC = np.array([
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
    [-10.0, -6.0, -1.5, 10.0, -4.0, 0.5],
    [15.0, 8.0, 1.5, -15.0, 7.0, -1.0],
    [-6.0, -3.0, -0.5, 6.0, -3.0, 0.5],
])

# Grid resolution of the passage-time search, per number of via points: the
# grid points are the interior points of a uniform grid on (0, 1). (One via
# point uses the tau_1 polynomial; its grid is only a fallback should the
# root finder ever come back empty.)
_GRID_DIVISIONS = {1: 48, 2: 24, 3: 12}
_RANDOM_CANDIDATES = 1500
_BASINS = 4
_NEWTON_ITERATIONS = 40
# Two points closer than this (metres) are taken to coincide.
COINCIDENCE_TOLERANCE = 1e-9


class PlanningError(ValueError):
    """A movement request that cannot be planned; the message names why."""


class Trajectory:
    """
    A planned minimum-jerk movement; immutable, evaluated at any time.

    Evaluation methods accept a float ``t`` (result shape ``(dim,)``) or an
    array-like of times (result shape ``(len(t), dim)``), in seconds. Before
    ``t = 0`` the trajectory is evaluated at ``t = 0`` (the start state);
    after ``t = duration`` it rests at the goal: position ``goal``, all
    derivatives zero.
    """

    __slots__ = ('_knots', '_steps', '_coefficients', '_cost', '_goal',
                 '_start', '_via_points', '_start_velocity', '_start_acceleration')

    def __init__(self, knots, coefficients, cost, start, goal, via_points,
                 start_velocity, start_acceleration):
        self._knots = _frozen(knots)
        self._steps = _frozen(knots[1:] - knots[:-1])
        self._coefficients = _frozen(coefficients)
        self._cost = float(cost)
        self._start = _frozen(start)
        self._goal = _frozen(goal)
        self._via_points = _frozen(via_points)
        self._start_velocity = _frozen(start_velocity)
        self._start_acceleration = _frozen(start_acceleration)

    @property
    def duration(self):
        """Movement duration in seconds."""
        return float(self._knots[-1])

    @property
    def via_times(self):
        """Passage times of the via points in seconds, increasing."""
        return self._knots[1:-1]

    @property
    def dim(self):
        """Return the number of axes (1 to 3)."""
        return self._goal.shape[0]

    @property
    def start(self):
        """Start position in metres."""
        return self._start

    @property
    def goal(self):
        """Goal position in metres."""
        return self._goal

    @property
    def via_points(self):
        """Via points in metres, shape ``(n, dim)``."""
        return self._via_points

    @property
    def start_velocity(self):
        """Velocity at ``t = 0`` in m/s."""
        return self._start_velocity

    @property
    def start_acceleration(self):
        """Acceleration at ``t = 0`` in m/s^2."""
        return self._start_acceleration

    @property
    def breakpoints(self):
        """Segment boundaries in seconds: 0, the via times, duration."""
        return self._knots

    @property
    def coefficients(self):
        """
        Quintic coefficients per segment, shape ``(n + 1, 6, dim)``.

        Segment k is ``sum_j coefficients[k, j] * s**j`` with the segment's
        normalised time ``s = (t - breakpoints[k]) / (breakpoints[k+1] -
        breakpoints[k])`` in [0, 1] (like ``scipy.interpolate.PPoly`` but
        normalised per segment).
        """
        return self._coefficients

    def cost(self):
        """Return the exact integral of ``||jerk||^2`` over ``[0, duration]``."""
        return self._cost

    def position(self, t):
        """Return the position in metres at time(s) ``t`` in seconds."""
        return self._evaluate(t, 0)

    def velocity(self, t):
        """Return the velocity in m/s at time(s) ``t`` in seconds."""
        return self._evaluate(t, 1)

    def acceleration(self, t):
        """Return the acceleration in m/s^2 at time(s) ``t`` in seconds."""
        return self._evaluate(t, 2)

    def jerk(self, t):
        """Return the jerk in m/s^3 at time(s) ``t`` in seconds."""
        return self._evaluate(t, 3)

    def derivative(self, t, order):
        """
        Return the time derivative of the given order (0 to 5) at times ``t``.

        At a via point the fifth derivative is taken from the right.
        """
        if order not in range(6):
            raise ValueError(f'order must be an integer from 0 to 5, got {order!r}')
        return self._evaluate(t, order)

    def state(self, t):
        """Return ``(position, velocity, acceleration)`` at time ``t``."""
        return self._evaluate(t, 0), self._evaluate(t, 1), self._evaluate(t, 2)

    def _evaluate(self, t, order):
        times = np.asarray(t, dtype=float)
        scalar = times.ndim == 0
        times = np.atleast_1d(times)
        if times.ndim != 1:
            raise ValueError(f't must be a float or a 1-D array of times, got shape '
                             f'{np.shape(t)}')
        segment = np.searchsorted(self._knots, times, side='right') - 1
        segment = np.clip(segment, 0, len(self._steps) - 1)
        step = self._steps[segment]
        local = np.clip((times - self._knots[segment]) / step, 0.0, 1.0)
        # d^k/dt^k of sum_j c_j s^j with s = (t - t_k) / h_k.
        powers = np.arange(6 - order)
        falling = np.ones(6 - order)
        for i in range(order):
            falling = falling * (powers + order - i)
        coefficients = self._coefficients[segment, order:, :] * falling[None, :, None]
        result = coefficients[:, -1, :]
        for j in range(coefficients.shape[1] - 2, -1, -1):
            result = result * local[:, None] + coefficients[:, j, :]
        result = result / step[:, None] ** order
        after = times >= self._knots[-1]
        if after.any():
            result[after] = self._goal if order == 0 else 0.0
        return result[0] if scalar else result

    def __repr__(self):
        return (f'Trajectory(dim={self.dim}, duration={self.duration!r}, '
                f'via_times={self.via_times.tolist()!r}, cost={self._cost!r})')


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
    # units of the movement's extent, measured from the start. The problem is
    # then equally well scaled for any duration and size (the search runs on
    # a fixed simplex), and overflow can only happen when scaling back, where
    # the finiteness checks below catch it.
    with np.errstate(all='ignore'):
        if n:
            _check_distinct(points)
        offsets = points - start
        # (0 * inf would be nan: a start at rest stays at rest for any duration.)
        v0 = velocity0 * duration if velocity0.any() else velocity0
        a0 = acceleration0 * duration ** 2 if acceleration0.any() else acceleration0
        scale = np.abs(np.concatenate([offsets.ravel(), v0, a0])).max()
        if not np.isfinite(scale):
            raise PlanningError(
                f'start_velocity and start_acceleration are too large for duration '
                f'{float(duration)!r} s to be represented in floating point')
        scale = scale if scale > 0.0 else 1.0
        offsets, v0, a0 = offsets / scale, v0 / scale, a0 / scale
        if via_times is not None:
            taus = _via_times(via_times, n, duration) / duration
        elif n == 0:
            taus = np.empty(0)
        else:
            taus = _optimal_passage_times(offsets, v0, a0)
        knots = np.concatenate([[0.0], taus, [1.0]])
        steps = knots[1:] - knots[:-1]
        if n == 0:
            velocities = np.stack([v0, np.zeros(dim)])
            accelerations = np.stack([a0, np.zeros(dim)])
        elif n == 1:
            velocities, accelerations = _one_via_states(steps, offsets, v0, a0)
        else:
            velocities, accelerations, _ = _knot_states(steps[None, :], offsets, v0, a0,
                                                        with_cost=False)
            velocities, accelerations = velocities[0], accelerations[0]
        coefficients = _segment_coefficients(offsets, velocities, accelerations, steps)
        physical_cost = _exact_cost(coefficients, steps) * (scale / duration ** 2.5) ** 2
        coefficients *= scale
        coefficients[:, 0, :] += start
        knots = knots * duration
    if not (np.isfinite(physical_cost) and np.isfinite(coefficients).all()
            and (knots[1:] > knots[:-1]).all()):
        raise PlanningError(
            f'the movement cannot be represented in floating point '
            f'(duration={float(duration)!r}, start={start.tolist()}, goal={goal.tolist()})')
    return Trajectory(knots, coefficients, physical_cost, start, goal, vias,
                      velocity0, acceleration0)


def _frozen(array):
    array = np.array(array, dtype=float)
    array.flags.writeable = False
    return array


# --- validation --------------------------------------------------------------

def _as_float_array(name, value):
    if isinstance(value, (str, bytes)):
        raise PlanningError(f'{name} must be numbers, got {value!r}')
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise PlanningError(f'{name} must be numbers, got {value!r} ({error})') from None
    if array.dtype == object or np.iscomplexobj(array):
        raise PlanningError(f'{name} must be real numbers, got {value!r}')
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
                            f'got {value!r}')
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
        raise PlanningError(f'{name} must have {dim} components like start, got {value!r}')
    _check_finite(name, array)
    return array


def _duration(value):
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise PlanningError(f'duration must be a number of seconds, got {value!r}')
    duration = np.float64(value)  # numpy arithmetic: overflow gives inf, not an exception
    if not np.isfinite(duration) or duration <= 0.0:
        raise PlanningError(f'duration must be finite and > 0 s, got {value!r}')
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
    _check_finite('via_points', array)
    return array


def _via_times(value, n, duration):
    times = _as_float_array('via_times', value)
    if times.ndim != 1 or times.shape[0] != n:
        raise PlanningError(f'via_times must hold one time per via point ({n}), '
                            f'got {value!r}')
    _check_finite('via_times', times)
    if n and not (times[0] > 0.0 and times[-1] < duration):
        raise PlanningError(f'via_times must lie strictly inside (0, {duration}) s, '
                            f'got {times.tolist()}')
    if (times[1:] <= times[:-1]).any():
        raise PlanningError(f'via_times must be strictly increasing, got {times.tolist()}')
    return times


def _check_distinct(points):
    """Reject via points that coincide with the start, the goal or each other."""
    offsets = points[:, None, :] - points[None, :, :]
    close = ((offsets * offsets).sum(axis=-1) <= COINCIDENCE_TOLERANCE ** 2) & _pair_mask(
        len(points))
    if close.any():
        first, second = np.argwhere(close)[0]
        names = ['start'] + [f'via_points[{i}]' for i in range(len(points) - 2)] + ['goal']
        raise PlanningError(f'{names[second]} {points[second].tolist()} coincides with '
                            f'{names[first]}; via points must differ from start, goal '
                            f'and each other')


@lru_cache(maxsize=64)
def _pair_mask(count):
    mask = np.triu(np.ones((count, count), dtype=bool), k=1)
    mask[0, -1] = False  # start and goal may coincide: a round trip, or staying put
    mask.flags.writeable = False
    return mask


# --- fixed passage times -----------------------------------------------------

@lru_cache(maxsize=64)
def _system_basis(n):
    """
    Constant part of the via-state system for n via points.

    The system matrix is ``sum_k sum_e h_k^-e * basis[3 k + e - 1]`` for
    e = 1, 2, 3 (k the segment); each entry comes from a row of
    _SEGMENT_COST (docs/math.md). Unknowns are ordered (v_1, a_1, v_2, ...).
    """
    basis = np.zeros((3 * (n + 1), 2 * n, 2 * n))
    for k in range(n + 1):
        # Local state index in the segment -> unknown index, for the
        # velocity and acceleration at the segment's ends that are via points.
        unknown = {}
        if k >= 1:
            unknown.update({1: 2 * (k - 1), 2: 2 * (k - 1) + 1})
        if k <= n - 1:
            unknown.update({4: 2 * k, 5: 2 * k + 1})
        for i, row in unknown.items():
            for j, col in unknown.items():
                power = 5 - _STATE_ORDER[i] - _STATE_ORDER[j]
                basis[3 * k + power - 1, row, col] += _SEGMENT_COST[i, j]
    basis = basis.reshape(3 * (n + 1), 4 * n * n)
    basis.flags.writeable = False
    return basis


def _knot_states(steps, points, v0, a0, with_cost=True):
    """
    Solve the optimal velocity and acceleration at every knot.

    ``steps`` has shape ``(batch, n + 1)``: segment lengths in normalised time
    for ``batch`` candidate sets of passage times. Returns velocities and
    accelerations of shape ``(batch, n + 2, dim)`` and the costs ``(batch,)``
    (None unless ``with_cost``).

    The unknowns are (v_i, a_i) at the n via points; setting the derivative of
    the summed segment costs to zero gives a symmetric block-tridiagonal
    system shared by all axes (docs/math.md). The cost at the solution is
    ``c0 - y . r``, with c0 the cost of zero via velocities and accelerations.
    """
    batch, segments = steps.shape
    n = segments - 1
    dim = points.shape[1]
    delta = points[1:] - points[:-1]
    power = (1.0 / steps)[:, :, None] ** _POWERS  # h^-1 ... h^-5
    cost = None
    if with_cost:
        start_terms = (-720.0 * (delta[0] @ v0) * power[:, 0, 3]
                       - 120.0 * (delta[0] @ a0) * power[:, 0, 2]
                       + 192.0 * (v0 @ v0) * power[:, 0, 2]
                       + 72.0 * (v0 @ a0) * power[:, 0, 1] + 9.0 * (a0 @ a0) * power[:, 0, 0])
        cost = 720.0 * (power[:, :, 4] @ (delta * delta).sum(axis=1)) + start_terms
    velocity = np.zeros((batch, n + 2, dim))
    acceleration = np.zeros((batch, n + 2, dim))
    velocity[:, 0] = v0
    acceleration[:, 0] = a0
    if n:
        matrix = (power[:, :, :3].reshape(batch, -1) @ _system_basis(n)).reshape(
            batch, 2 * n, 2 * n)
        rhs = np.empty((batch, 2 * n, dim))
        by4 = power[:, :, 3, None] * delta
        by3 = power[:, :, 2, None] * delta
        rhs[:, 0::2] = 360.0 * (by4[:, :-1] + by4[:, 1:])
        rhs[:, 1::2] = 60.0 * (by3[:, 1:] - by3[:, :-1])
        rhs[:, 0] -= 168.0 * power[:, 0, 2, None] * v0 + 24.0 * power[:, 0, 1, None] * a0
        rhs[:, 1] += 24.0 * power[:, 0, 1, None] * v0 + 3.0 * power[:, 0, 0, None] * a0
        solution = _solve_spd(matrix, rhs)
        if with_cost:
            cost -= (solution * rhs).sum(axis=(1, 2))
        velocity[:, 1:-1] = solution[:, 0::2]
        acceleration[:, 1:-1] = solution[:, 1::2]
    return velocity, acceleration, cost


_POWERS = np.arange(1, 6, dtype=float)


def _one_via_states(steps, points, v0, a0):
    """
    Return knot velocities and accelerations for one via point.

    This is _knot_states for a batch of one, written out (the 2 x 2 system by
    Cramer's rule): it is on the path of every one-via plan, at a tenth of
    the cost.
    """
    g, k = 1.0 / float(steps[0]), 1.0 / float(steps[1])  # Python floats: cheaper
    g2, k2 = g * g, k * k
    vv, va, aa = 192.0 * (g2 * g + k2 * k), 36.0 * (k2 - g2), 9.0 * (g + k)
    # rv and ra are linear in (p0, p1, p2, v0, a0): one small product.
    weights = np.array([
        [-360.0 * g2 * g2, 360.0 * (g2 * g2 - k2 * k2), 360.0 * k2 * k2, -168.0 * g2 * g,
         -24.0 * g2],
        [60.0 * g2 * g, -60.0 * (g2 * g + k2 * k), 60.0 * k2 * k, 24.0 * g2, 3.0 * g]])
    determinant = vv * aa - va * va
    solve = np.array([[aa, -va], [-va, vv]]) / determinant
    state = (solve @ weights) @ np.vstack([points, v0, a0])
    velocity = np.zeros((3, v0.shape[0]))
    acceleration = np.zeros((3, v0.shape[0]))
    velocity[0], acceleration[0] = v0, a0
    velocity[1], acceleration[1] = state
    return velocity, acceleration


def _solve_spd(matrix, rhs):
    """Solve a batch of small symmetric positive definite systems."""
    if matrix.shape[1] == 2:  # one via point: Cramer's rule, much cheaper
        a, b, d = matrix[:, 0, 0, None], matrix[:, 0, 1, None], matrix[:, 1, 1, None]
        first, second = rhs[:, 0], rhs[:, 1]
        determinant = a * d - b * b
        return np.stack([(d * first - b * second) / determinant,
                         (a * second - b * first) / determinant], axis=1)
    # Symmetric diagonal scaling: states next to short segments carry much
    # larger entries than the others.
    norm = 1.0 / np.sqrt(np.diagonal(matrix, axis1=1, axis2=2))[:, :, None]
    return np.linalg.solve(matrix * norm * np.swapaxes(norm, 1, 2), rhs * norm) * norm


def _cost_gradient(steps, points, velocity, acceleration):
    """
    Return d cost / d tau_i from the jump of the fifth derivative at each via.

    The first variation of the cost with respect to a passage time is
    ``2 pi_i . v_i`` (docs/math.md), with ``pi_i`` the jump of the fifth
    derivative; it vanishes at the optimum: the chapter's Hamiltonian
    condition (eq. 5.13).
    """
    fifth = _fifth_derivatives(steps, points, velocity, acceleration)
    jump = fifth[:, 1:] - fifth[:, :-1]
    return 2.0 * (jump * velocity[:, 1:-1]).sum(axis=-1)


def _fifth_derivatives(steps, points, velocity, acceleration):
    """Constant fifth derivative on each segment, shape ``(batch, n + 1, dim)``."""
    inverse = (1.0 / steps)[:, :, None]
    delta = points[1:] - points[:-1]
    return inverse ** 3 * (720.0 * inverse * inverse * delta
                           - 360.0 * inverse * (velocity[:, :-1] + velocity[:, 1:])
                           + 60.0 * (acceleration[:, 1:] - acceleration[:, :-1]))


def _segment_coefficients(points, velocities, accelerations, steps):
    """Quintic coefficients per segment in the segment's normalised time."""
    h = steps[:, None]
    ends = np.empty((len(steps), 6, points.shape[1]))
    ends[:, 0] = points[:-1]
    ends[:, 1] = velocities[:-1] * h
    ends[:, 2] = accelerations[:-1] * (h * h)
    ends[:, 3] = points[1:]
    ends[:, 4] = velocities[1:] * h
    ends[:, 5] = accelerations[1:] * (h * h)
    return _QUINTIC @ ends


def _exact_cost(coefficients, steps):
    """Integral of the squared jerk, summed over segments and axes."""
    cubic = coefficients[:, 3:, :]
    return float(np.vdot(cubic / (steps ** 5)[:, None, None], _JERK_GRAM @ cubic))


# Gram matrix of the third derivatives of s^3, s^4, s^5 on [0, 1]:
# integral of (6 c3 + 24 c4 s + 60 c5 s^2)^2 ds = c @ _JERK_GRAM @ c.
_JERK_GRAM = np.array([[36.0, 72.0, 120.0], [72.0, 192.0, 360.0], [120.0, 360.0, 720.0]])


# --- free passage times ------------------------------------------------------

def _evaluate_times(taus, points, v0, a0):
    """Costs and d cost / d tau for a batch of passage-time vectors."""
    batch = taus.shape[0]
    steps = _gaps(taus)
    velocity, acceleration, cost = _knot_states(steps, points, v0, a0)
    return cost, _cost_gradient(steps, points, velocity, acceleration).reshape(batch, -1)


def _gaps(taus):
    """Segment lengths for rows of passage times in (0, 1)."""
    steps = np.empty((taus.shape[0], taus.shape[1] + 1))
    steps[:, 0] = taus[:, 0]
    steps[:, 1:-1] = taus[:, 1:] - taus[:, :-1]
    steps[:, -1] = 1.0 - taus[:, -1]
    return steps


def _optimal_passage_times(points, v0, a0):
    n = len(points) - 2
    if n == 1:
        roots = _tau1_roots(tau1_polynomial(points[0], points[2], points[1], v0, a0))
        if roots.size == 1:
            return roots
        if roots.size:
            cost, _ = _evaluate_times(roots[:, None], points, v0, a0)
            return roots[[np.argmin(cost)]]
    candidates = _candidate_times(points)
    cost, _ = _evaluate_times(candidates, points, v0, a0)
    starts = _distinct_best(candidates, cost)
    if not len(starts):
        raise PlanningError('no finite-cost passage times exist for this movement '
                            '(the request is beyond floating-point range)')
    refined, cost = _newton(starts, points, v0, a0)
    return refined[np.argmin(cost)]


def _candidate_times(points):
    n = len(points) - 2
    divisions = _GRID_DIVISIONS.get(n)
    if divisions is not None:
        return _simplex_grid(n, divisions)
    # Too many dimensions for a grid: a fixed pseudo-random sample of the
    # simplex (so plans are deterministic), plus uniform and chord-length
    # timings.
    rng = np.random.default_rng(20261213)
    gaps = rng.dirichlet(np.ones(n + 1), size=_RANDOM_CANDIDATES)
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    seeds = [np.ones(n + 1), chords, np.sqrt(chords)]
    gaps = np.vstack([gaps] + [s / s.sum() for s in seeds])
    return np.cumsum(gaps, axis=1)[:, :-1]


@lru_cache(maxsize=8)
def _simplex_grid(n, divisions):
    grid = np.array(list(combinations(range(1, divisions), n)), dtype=float) / divisions
    grid.flags.writeable = False
    return grid


def _distinct_best(candidates, cost):
    """Pick up to _BASINS low-cost candidates that lie apart from each other."""
    spacing = 1.5 / _GRID_DIVISIONS.get(candidates.shape[1], 8)
    remaining = cost.copy()
    chosen = []
    while len(chosen) < _BASINS:
        best = int(np.argmin(remaining))
        if not np.isfinite(remaining[best]):
            break
        chosen.append(best)
        near = np.abs(candidates - candidates[best]).max(axis=1) <= spacing
        remaining[near] = np.inf
    return candidates[chosen]


def _newton(starts, points, v0, a0):
    """
    Refine passage-time vectors to local minima of the cost.

    Newton steps on the analytic gradient with a central-difference Hessian
    (made positive definite), with backtracking that keeps the times inside
    the open simplex and never accepts a cost increase. The starts run in
    one batch, one batched evaluation per iteration; a start is dropped when
    its step is negligible or it has joined another start's basin. Returns
    the refined vectors and their costs.
    """
    count, n = starts.shape
    eye = _PROBE * np.eye(n)
    anchor = starts.copy()
    anchor_cost = np.full(count, np.inf)
    anchor_step = np.zeros((count, n))
    factor = np.ones(count)
    trial = starts.copy()
    active = np.arange(count)
    for _ in range(_NEWTON_ITERATIONS):
        x = trial[active]
        probes = np.concatenate([x[:, None], x[:, None] + eye, x[:, None] - eye], axis=1)
        cost, grad = _evaluate_times(probes.reshape(-1, n), points, v0, a0)
        cost = cost.reshape(len(active), -1)[:, 0]
        grad = grad.reshape(len(active), 2 * n + 1, n)
        hessian = (grad[:, 1:n + 1] - grad[:, n + 1:]) / (2.0 * _PROBE)
        step = _descent_step(0.5 * (hessian + np.swapaxes(hessian, 1, 2)), grad[:, 0])
        accepted = cost <= anchor_cost[active]
        moved = active[accepted]
        anchor[moved] = x[accepted]
        anchor_cost[moved] = cost[accepted]
        anchor_step[moved] = step[accepted]
        factor[moved] = 1.0
        factor[active[~accepted]] *= 0.25
        # Quadratic convergence: once the next step is this small, taking it
        # unchecked leaves the times accurate to round-off.
        done = accepted & (np.abs(step).max(axis=1) < _STEP_TOLERANCE)
        anchor[active[done]] -= step[done]
        done |= factor[active] < 1e-6
        done |= _joined_other_basin(anchor, anchor_cost, active)
        active = active[~done]
        if not active.size:
            break
        trial[active] = _feasible_trial(anchor[active], anchor_step[active], factor[active])
    return anchor, anchor_cost


def _joined_other_basin(anchor, cost, active):
    """Tell for each active start whether another start nearby has a lower cost."""
    gaps = np.abs(anchor[active, None, :] - anchor[None, :, :]).max(axis=-1)
    lower = cost[None, :] < cost[active, None]
    return ((gaps < 1e-3) & lower).any(axis=1)


_STEP_TOLERANCE = 1e-8
_PROBE = 1e-7


def _feasible_trial(anchor, step, factor):
    """Return anchor - factor * step, shortened until well inside the simplex."""
    factor = factor.copy()
    for _ in range(60):
        trial = anchor - factor[:, None] * step
        gaps = _gaps(trial)
        inside = gaps.min(axis=1) > 4.0 * _PROBE
        if inside.all():
            break
        factor[~inside] *= 0.5
    return np.where(inside[:, None], trial, anchor)


def _descent_step(hessian, grad):
    """Newton step with the Hessian's eigenvalues made positive."""
    eigenvalues, eigenvectors = np.linalg.eigh(hessian)
    magnitude = np.abs(eigenvalues)
    floor = 1e-8 * magnitude.max(axis=1, keepdims=True) + 1e-300
    eigenvalues = np.maximum(magnitude, floor)
    projected = np.einsum('bji,bj->bi', eigenvectors, grad) / eigenvalues
    step = np.einsum('bij,bj->bi', eigenvectors, projected)
    # At most 0.1 of the duration per step: a start mostly stays in its basin.
    largest = np.abs(step).max(axis=1, keepdims=True)
    return step * np.minimum(1.0, _MAX_STEP / np.maximum(largest, 1e-300))


_MAX_STEP = 0.1


# --- the chapter's closed form for one via point ----------------------------

def tau1_polynomial(start, goal, via, start_velocity=None, start_acceleration=None,
                    duration=1.0):
    """
    Return the polynomial whose roots in (0, 1) are the stationary tau_1; ascending.

    One via point, goal reached at rest; any start state, any number of
    axes. With ``f = goal - start``, ``v = via - start``, ``u = v0 T`` and
    ``w = a0 T^2`` (T the duration), the Hamiltonian condition
    ``pi . x'(t_1) = 0`` (eq. 5.13) becomes ``sum over axes of V(tau) P(tau)``,
    where V is proportional to the velocity at the via point and P to the
    jump pi of the fifth derivative, each a quintic linear in (f, v, u, w)
    (docs/math.md). Divided by 20 so that, for a start at rest, it is the
    chapter's polynomial (eq. 5.17) reduced: that degree-17 polynomial
    ``A3 (sum A2^2) + tau^3 A4 (sum A1 A2)`` factors as
    ``-36000 tau^4 (tau - 1)^4 Q(tau)`` with::

        Q = |f|^2 tau^6 (6 tau^3 - 27 tau^2 + 40 tau - 20)
            + 2 (f . v) tau^3 (6 tau^3 - 18 tau^2 + 17 tau - 4)
            + |v|^2 (1 - 2 tau)

    Its value is |v|^2 > 0 at 0 and -|f - v|^2 < 0 at 1 whatever the start
    state, so there is always an admissible root.
    """
    start = np.asarray(start, dtype=float)
    data = np.zeros((4, start.shape[0]))
    data[0] = np.asarray(goal, dtype=float) - start
    data[1] = np.asarray(via, dtype=float) - start
    if start_velocity is not None:
        data[2] = np.asarray(start_velocity, dtype=float) * duration
    if start_acceleration is not None:
        data[3] = np.asarray(start_acceleration, dtype=float) * duration ** 2
    velocity = _VIA_VELOCITY @ data
    jump = _VIA_JUMP @ data
    product = np.convolve(velocity[:, 0], jump[:, 0])
    for axis in range(1, data.shape[1]):
        product += np.convolve(velocity[:, axis], jump[:, axis])
    return product / 20.0


# Rows: powers of tau 0..5; columns: f, v, u, w.
_VIA_VELOCITY = np.array([
    [0, 10, 0, 0], [0, -20, -6, 0], [0, 0, 16, -1],
    [20, 0, -12, 3], [-10, 0, 0, -3], [0, 0, 2, 1]], dtype=float)
_VIA_JUMP = np.array([
    [0, 2, 0, 0], [0, 0, -2, 0], [0, 0, 0, -1],
    [-20, 0, 12, 3], [30, 0, -16, -3], [-12, 0, 6, 1]], dtype=float)


def _tau1_roots(coefficients):
    """
    Real roots in (0, 1) of a ``tau1_polynomial``, sorted.

    The chapter says only one root is admissible. For a start at rest a scan
    of the two shape invariants (f . v and |v|^2 relative to |f|^2) found no
    geometry with more, but that is not a proof (and a moving start can have
    several), so this finds every root: one by Newton bisection (the
    polynomial changes sign on (0, 1)), then a certificate that the deflated
    polynomial has no root in (0, 1) (all its Bernstein coefficients of one
    sign); only without that certificate all roots are computed as
    companion-matrix eigenvalues.
    """
    values = coefficients.tolist()
    root = _bracketed_root(values)
    # Synthetic division by (tau - root), highest power first.
    quotient = []
    carry = 0.0
    for c in reversed(values[1:]):
        carry = carry * root + c
        quotient.append(carry)
    bernstein = _BERNSTEIN_9 @ np.array(quotient[::-1])
    if (bernstein > 0.0).all() or (bernstein < 0.0).all():
        return np.array([root])
    roots = np.polynomial.polynomial.polyroots(np.trim_zeros(coefficients, 'b'))
    real = roots[np.abs(roots.imag) <= 1e-7].real
    return np.sort(real[(real > 0.0) & (real < 1.0)])


def _bracketed_root(coefficients):
    """Return a root in (0, 1) of a polynomial (ascending coefficients), p(0) > 0 > p(1)."""
    low, high = 0.0, 1.0
    tau = 0.5
    for _ in range(100):
        value = slope = 0.0
        for c in reversed(coefficients):
            slope = slope * tau + value
            value = value * tau + c
        if value > 0.0:
            low = tau
        elif value < 0.0:
            high = tau
        else:
            return tau
        step = tau - value / slope if slope != 0.0 else low - 1.0
        if abs(step - tau) <= 4e-16 * tau:
            return tau  # Newton has converged (tau > 0 inside the bracket)
        # Newton inside the bracket, else bisection.
        tau = step if low < step < high else 0.5 * (low + high)
        if high - low <= 4e-16:
            break
    return tau


def _bernstein_matrix(degree):
    """Map ascending power coefficients to Bernstein coefficients on [0, 1]."""
    from math import comb
    matrix = np.zeros((degree + 1, degree + 1))
    for k in range(degree + 1):
        for i in range(k + 1):
            matrix[k, i] = comb(k, i) / comb(degree, i)
    return matrix


_BERNSTEIN_9 = _bernstein_matrix(9)
