"""Minimum-jerk trajectories through via points (Flash & Hogan, 1985).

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
  ``pi_i . x'(t_i) = 0`` (eq. 5.13). For one via point and a start at rest it
  reduces to the chapter's polynomial in tau_1 (eq. 5.17), whose admissible
  roots are all compared by cost; otherwise a grid over the passage times is
  refined by Newton's method from several basins.
"""

from itertools import combinations

import numpy as np

__all__ = ['PlanningError', 'Trajectory', 'plan']

MAX_DIM = 3

# Cost of one quintic segment on [0, 1]: integral of p'''(s)^2 equals
# z @ _SEGMENT_COST @ z with z = (p0, v0, a0, p1, v1, a1) the end states in
# normalised time. Derivation: p = sum c_j s^j, c = _QUINTIC @ z, and the Gram
# matrix of the third derivatives of s^3, s^4, s^5 is 36, 72, 120 / 192, 360 /
# 720 ... (see docs/math.md; test_trajectory recomputes it independently).
_SEGMENT_COST = np.array([
    [720.0, 360.0, 60.0, -720.0, 360.0, -60.0],
    [360.0, 192.0, 36.0, -360.0, 168.0, -24.0],
    [60.0, 36.0, 9.0, -60.0, 24.0, -3.0],
    [-720.0, -360.0, -60.0, 720.0, -360.0, 60.0],
    [360.0, 168.0, 24.0, -360.0, 192.0, -36.0],
    [-60.0, -24.0, -3.0, 60.0, -36.0, 9.0],
])
# For a segment of length h in time the end states scale as (p, v h, a h^2),
# and the cost carries 1 / h^5: entry (i, j) scales as h ** _COST_EXPONENT.
_STATE_ORDER = np.array([0, 1, 2, 0, 1, 2])
_COST_EXPONENT = _STATE_ORDER[:, None] + _STATE_ORDER[None, :] - 5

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
# grid points are the interior points of a uniform grid on (0, 1).
_GRID_DIVISIONS = {1: 48, 2: 28, 3: 16}
_RANDOM_CANDIDATES = 1500
_BASINS = 6
_NEWTON_ITERATIONS = 40
_LINE_SEARCH = np.array([1.0, 0.5, 0.25, 0.125, 1.0 / 16, 1.0 / 64, 0.0])
# Two points closer than this (metres) are taken to coincide.
COINCIDENCE_TOLERANCE = 1e-9


class PlanningError(ValueError):
    """A movement request that cannot be planned; the message names why."""


class Trajectory:
    """A planned minimum-jerk movement; immutable, evaluated at any time.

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
        self._steps = _frozen(np.diff(knots))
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
        """Number of axes (1 to 3)."""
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
        """Return the ``order``-th time derivative (0 to 5) at time(s) ``t``.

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
        if np.any(after):
            result[after] = self._goal if order == 0 else 0.0
        return result[0] if scalar else result

    def __repr__(self):
        return (f'Trajectory(dim={self.dim}, duration={self.duration!r}, '
                f'via_times={self.via_times.tolist()!r}, cost={self._cost!r})')


def plan(start, goal, duration, via_points=(), *, via_times=None,
         start_velocity=None, start_acceleration=None):
    """Plan the minimum-jerk movement from ``start`` to ``goal``.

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
    _check_distinct(start, goal, vias)
    points = np.vstack([start, vias, goal])
    n = len(vias)
    # Work in normalised time (duration 1): the problem is then well scaled
    # whatever the duration, and the time search runs on a fixed simplex.
    v0 = velocity0 * duration
    a0 = acceleration0 * duration ** 2
    with np.errstate(all='ignore'):
        if via_times is not None:
            taus = _via_times(via_times, n, duration) / duration
        elif n == 0:
            taus = np.empty(0)
        else:
            taus = _optimal_passage_times(points, v0, a0)
        steps = np.diff(np.concatenate([[0.0], taus, [1.0]]))
        velocities, accelerations, cost, _ = _knot_states(steps[None, :], points, v0, a0)
        velocities, accelerations, cost = velocities[0], accelerations[0], cost[0]
        coefficients = _segment_coefficients(points, velocities, accelerations, steps)
        knots = np.concatenate([[0.0], taus, [1.0]]) * duration
        physical_cost = cost / duration ** 5
    if not (np.isfinite(physical_cost) and np.all(np.isfinite(coefficients))
            and np.all(np.diff(knots) > 0.0)):
        raise PlanningError(
            f'the movement cannot be represented in floating point '
            f'(duration={duration!r}, start={start.tolist()}, goal={goal.tolist()})')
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
    bad = np.argwhere(~np.isfinite(array))
    if len(bad):
        index = ''.join(f'[{i}]' for i in bad[0])
        raise PlanningError(f'{name}{index} is {array[tuple(bad[0])]}; '
                            f'coordinates must be finite')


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
    if isinstance(value, (bool, np.bool_)) or not np.isscalar(value):
        raise PlanningError(f'duration must be a number of seconds, got {value!r}')
    try:
        duration = float(value)
    except (TypeError, ValueError):
        raise PlanningError(f'duration must be a number of seconds, got {value!r}') from None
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
    if np.any(np.diff(times) <= 0.0):
        raise PlanningError(f'via_times must be strictly increasing, got {times.tolist()}')
    return times


def _check_distinct(start, goal, vias):
    named = [('start', start)] + [(f'via_points[{i}]', p) for i, p in enumerate(vias)]
    named.append(('goal', goal))
    for (name_a, a), (name_b, b) in combinations(named, 2):
        if name_a == 'start' and name_b == 'goal':
            continue  # a round trip (or staying put) is a valid movement
        if np.linalg.norm(a - b) <= COINCIDENCE_TOLERANCE:
            raise PlanningError(f'{name_b} {b.tolist()} coincides with {name_a}; '
                                f'via points must differ from start, goal and each other')


# --- fixed passage times -----------------------------------------------------

def _knot_states(steps, points, v0, a0, gradient=False):
    """Solve the optimal velocity and acceleration at every knot.

    ``steps`` has shape ``(batch, n + 1)``: segment lengths in normalised time
    for ``batch`` candidate sets of passage times. Returns velocities and
    accelerations of shape ``(batch, n + 2, dim)``, the costs ``(batch,)`` and,
    if asked, d cost / d step of shape ``(batch, n + 1)`` (envelope theorem:
    the knot states are optimal, so only the explicit dependence counts).
    """
    batch, segments = steps.shape
    knots = segments + 1
    dim = points.shape[1]
    size = 3 * knots
    scale = steps[:, :, None, None] ** _COST_EXPONENT
    blocks = _SEGMENT_COST * scale
    hessian = np.zeros((batch, size, size))
    for k in range(segments):
        hessian[:, 3 * k:3 * k + 6, 3 * k:3 * k + 6] += blocks[:, k]
    states = np.zeros((batch, size, dim))
    states[:, 0::3, :] = points
    states[:, 1, :] = v0
    states[:, 2, :] = a0
    free = np.array([3 * i + j for i in range(1, knots - 1) for j in (1, 2)], dtype=int)
    if free.size:
        fixed = np.setdiff1d(np.arange(size), free)
        lhs = hessian[:, free[:, None], free[None, :]]
        rhs = -hessian[:, free[:, None], fixed[None, :]] @ states[:, fixed, :]
        # Symmetric diagonal scaling: velocities and accelerations next to
        # short segments carry much larger entries than the others.
        norm = 1.0 / np.sqrt(np.abs(np.diagonal(lhs, axis1=1, axis2=2)))
        lhs = lhs * norm[:, :, None] * norm[:, None, :]
        states[:, free, :] = np.linalg.solve(lhs, rhs * norm[:, :, None]) * norm[:, :, None]
    cost = np.einsum('bid,bij,bjd->b', states, hessian, states)
    grad = None
    if gradient:
        segment_states = np.stack([states[:, 3 * k:3 * k + 6, :] for k in range(segments)],
                                  axis=1)
        d_blocks = _SEGMENT_COST * _COST_EXPONENT * (
            steps[:, :, None, None] ** (_COST_EXPONENT - 1))
        grad = np.einsum('bkid,bkij,bkjd->bk', segment_states, d_blocks, segment_states)
    return states[:, 1::3, :], states[:, 2::3, :], cost, grad


def _segment_coefficients(points, velocities, accelerations, steps):
    """Quintic coefficients per segment in the segment's normalised time."""
    h = steps[:, None]
    ends = np.stack([
        points[:-1], velocities[:-1] * h, accelerations[:-1] * h ** 2,
        points[1:], velocities[1:] * h, accelerations[1:] * h ** 2,
    ], axis=1)
    return np.einsum('ij,kjd->kid', _QUINTIC, ends)


# --- free passage times ------------------------------------------------------

def _costs(taus, points, v0, a0, gradient=False):
    """Costs (and d cost / d tau) for a batch of passage-time vectors."""
    batch = taus.shape[0]
    steps = np.diff(np.concatenate([np.zeros((batch, 1)), taus, np.ones((batch, 1))],
                                   axis=1), axis=1)
    _, _, cost, grad = _knot_states(steps, points, v0, a0, gradient)
    if gradient:
        # tau_i ends segment i - 1 and begins segment i.
        grad = grad[:, :-1] - grad[:, 1:]
    return cost, grad


def _optimal_passage_times(points, v0, a0):
    n = len(points) - 2
    if n == 1 and not np.any(v0) and not np.any(a0):
        roots = _tau1_roots(points[0], points[2], points[1])
        if roots.size:
            candidates = _newton(roots[:, None], points, v0, a0)
            cost, _ = _costs(candidates, points, v0, a0)
            return candidates[np.argmin(cost)]
    candidates = _candidate_times(points)
    cost, _ = _costs(candidates, points, v0, a0)
    starts = _distinct_best(candidates, cost)
    refined = _newton(starts, points, v0, a0)
    cost, _ = _costs(refined, points, v0, a0)
    return refined[np.argmin(cost)]


def _candidate_times(points):
    n = len(points) - 2
    divisions = _GRID_DIVISIONS.get(n)
    if divisions is not None:
        grid = np.array(list(combinations(range(1, divisions), n)), dtype=float)
        return grid / divisions
    # Too many dimensions for a grid: a fixed pseudo-random sample of the
    # simplex (deterministic plans), plus uniform and chord-length timing.
    rng = np.random.default_rng(20261213)
    gaps = rng.dirichlet(np.ones(n + 1), size=_RANDOM_CANDIDATES)
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    seeds = [np.ones(n + 1), chords, np.sqrt(chords)]
    gaps = np.vstack([gaps] + [s / s.sum() for s in seeds])
    return np.cumsum(gaps, axis=1)[:, :-1]


def _distinct_best(candidates, cost):
    """Pick up to _BASINS low-cost candidates that lie apart from each other."""
    order = np.argsort(cost)
    spacing = 1.5 / _GRID_DIVISIONS.get(candidates.shape[1], 8)
    chosen = []
    for index in order:
        point = candidates[index]
        if all(np.max(np.abs(point - other)) > spacing for other in chosen):
            chosen.append(point)
            if len(chosen) == _BASINS:
                break
    return np.array(chosen)


def _newton(taus, points, v0, a0):
    """Refine passage-time vectors to a stationary point of the cost.

    Newton steps on the analytic gradient with a finite-difference Hessian,
    damped by a batched backtracking line search that keeps the times in
    the open simplex and never increases the cost. Runs all starts at once.
    """
    taus = taus.copy()
    batch, n = taus.shape
    eye = np.eye(n)
    epsilon = 1e-6
    cost, grad = _costs(taus, points, v0, a0, gradient=True)
    for _ in range(_NEWTON_ITERATIONS):
        probes = np.concatenate([taus[:, None, :] + epsilon * eye,
                                 taus[:, None, :] - epsilon * eye], axis=1)
        _, probe_grad = _costs(probes.reshape(-1, n), points, v0, a0, gradient=True)
        probe_grad = probe_grad.reshape(batch, 2 * n, n)
        hessian = (probe_grad[:, :n] - probe_grad[:, n:]) / (2 * epsilon)
        hessian = 0.5 * (hessian + np.swapaxes(hessian, 1, 2))
        step = _descent_step(hessian, grad)
        trials = taus[:, None, :] - _LINE_SEARCH[None, :, None] * step[:, None, :]
        feasible = _in_simplex(trials)
        safe = np.where(feasible[..., None], trials, taus[:, None, :])
        trial_cost, trial_grad = _costs(safe.reshape(-1, n), points, v0, a0, gradient=True)
        trial_cost = np.where(feasible, trial_cost.reshape(batch, -1), np.inf)
        best = np.argmin(trial_cost, axis=1)
        rows = np.arange(batch)
        moved = np.max(np.abs(safe[rows, best] - taus), axis=1)
        taus = safe[rows, best]
        cost = trial_cost[rows, best]
        grad = trial_grad.reshape(batch, -1, n)[rows, best]
        if np.all(moved < 1e-13):
            break
    return taus


def _descent_step(hessian, grad):
    """Newton step where the Hessian is positive definite, else gradient."""
    n = grad.shape[1]
    eigenvalues, eigenvectors = np.linalg.eigh(hessian)
    floor = 1e-8 * np.max(np.abs(eigenvalues), axis=1, keepdims=True) + 1e-300
    eigenvalues = np.maximum(np.abs(eigenvalues), floor)
    projected = np.einsum('bji,bj->bi', eigenvectors, grad) / eigenvalues
    step = np.einsum('bij,bj->bi', eigenvectors, projected)
    # Never jump further than a tenth of the simplex in one step.
    largest = np.max(np.abs(step), axis=1, keepdims=True)
    limit = 0.1 if n else 1.0
    return step * np.minimum(1.0, limit / np.maximum(largest, 1e-300))


def _in_simplex(taus):
    lower = np.concatenate([np.zeros(taus.shape[:-1] + (1,)), taus], axis=-1)
    upper = np.concatenate([taus, np.ones(taus.shape[:-1] + (1,))], axis=-1)
    return np.all(upper - lower > 0.0, axis=-1)


# --- the chapter's closed form for one via point ----------------------------

def tau1_polynomial(start, goal, via):
    """Return the chapter's tau_1 polynomial (eq. 5.17), reduced; ascending coefficients.

    For a movement at rest at both ends through one via point, in any number
    of axes and from any start (the chapter takes x0 = 0; its A1 and A2
    depend only on differences to the start, f = goal - start and
    v = via - start). The chapter's polynomial
    ``A3 (sum A2^2) + tau^3 A4 (sum A1 A2)`` of degree 17 factors as
    ``-36000 tau^4 (tau - 1)^4 Q(tau)`` with the degree-9 polynomial::

        Q = |f|^2 tau^6 (6 tau^3 - 27 tau^2 + 40 tau - 20)
            + 2 (f . v) tau^3 (6 tau^3 - 18 tau^2 + 17 tau - 4)
            + |v|^2 (1 - 2 tau)

    so the admissible passage times are the roots of Q in (0, 1). Q(0) =
    |v|^2 > 0 and Q(1) = -|f - v|^2 < 0, so there is always at least one.
    """
    d_goal = np.asarray(goal, dtype=float) - np.asarray(start, dtype=float)
    d_via = np.asarray(via, dtype=float) - np.asarray(start, dtype=float)
    return (d_goal @ d_goal * _Q_GOAL + 2.0 * (d_goal @ d_via) * _Q_CROSS
            + d_via @ d_via * _Q_VIA)


_Q_GOAL = np.array([0, 0, 0, 0, 0, 0, -20, 40, -27, 6], dtype=float)
_Q_CROSS = np.array([0, 0, 0, -4, 17, -18, 6, 0, 0, 0], dtype=float)
_Q_VIA = np.array([1, -2, 0, 0, 0, 0, 0, 0, 0, 0], dtype=float)


def _tau1_roots(start, goal, via):
    """Real roots of ``tau1_polynomial`` in (0, 1), sorted.

    The chapter says only one root is admissible. A scan of the two shape
    invariants (f . v and |v|^2 relative to |f|^2) found no geometry with
    more, but that is not a proof, so the planner compares the cost of all.
    """
    coefficients = np.trim_zeros(tau1_polynomial(start, goal, via), 'b')
    roots = np.polynomial.polynomial.polyroots(coefficients)
    real = roots[np.abs(roots.imag) <= 1e-7].real
    return np.sort(real[(real > 0.0) & (real < 1.0)])
