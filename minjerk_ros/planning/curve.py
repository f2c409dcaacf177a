"""
The planned movement: an immutable piecewise quintic, evaluated at any time.

No ROS imports. ``trajectory.plan`` builds it; this module evaluates it and
finds its exact peaks.

Everything evaluation needs is computed once, at the first evaluation (not
in ``__init__``: searches that plan many candidate movements and only look
at their peaks never pay for it): for each derivative order k (0 to 5) the
coefficients of ``s**m`` in each segment's normalised time ``s = (t -
t_seg) / h_seg``, already multiplied by the falling factorials and divided
by ``h_seg**k`` (one division at a time, so nothing overflows that the
value itself would not), plus one extra "rest" segment after the end (the
goal, all derivatives zero). A time is then evaluated by one Horner
recurrence in ``s``: in Python floats for one time (``sample``,
``state_at`` and the float case of every method), in numpy over all times
at once for arrays (each time's coefficients selected by a product with a
one-hot matrix, or ``take`` for very large arrays). Both paths perform the
same floating-point operations in the same order, so a time gives
bit-identical results either way. Array results are ``(n, dim)`` views of
a ``(dim, n)`` buffer (Fortran order); the values are what they always were.
"""

from bisect import bisect_right
from functools import lru_cache
from operator import attrgetter

import numpy as np

__all__ = ['Trajectory']

# Above this many (segments x samples) the array path gathers each sample's
# coefficients with take() instead of a product with a one-hot matrix.
_ONE_HOT_LIMIT = 1 << 16
_POWERS = np.arange(6)
_POWERS_16 = np.arange(16.0)
# _FALLING[k, j] = j! / (j - k)!: d^k/du^k u^j = _FALLING[k, j] u^(j - k).
_FALLING = np.array([[float(np.prod(np.arange(j - k + 1, j + 1))) if j >= k else 0.0
                      for j in range(6)] for k in range(6)])
# _SHIFT[6 k + m, j] = _FALLING[k, j] when j = m + k: coefficient j of a
# polynomial to coefficient m of its k-th derivative.
_SHIFT = np.zeros((36, 6))
for _k in range(6):
    for _m in range(6 - _k):
        _SHIFT[6 * _k + _m, _m + _k] = _FALLING[_k, _m + _k]


def _read_only(attribute, doc):
    """Return a read-only property that gives ``attribute`` (an array the class froze)."""
    return property(attrgetter(attribute), doc=doc)


class Trajectory:
    """
    A planned minimum-jerk movement; immutable, evaluated at any time.

    Evaluation methods accept a float ``t`` (result shape ``(dim,)``) or an
    array-like of times (result shape ``(len(t), dim)``), in seconds. Before
    ``t = 0`` the trajectory is evaluated at ``t = 0`` (the start state);
    from ``t = duration`` on it rests at the goal: position ``goal``, all
    derivatives zero. At a via point the segment that starts there is used
    (only the fifth derivative differs from the left).

    One time is a Python or numpy number or a 0-d array. For the per-tick
    path ``sample(t)`` and ``state_at(t)`` return tuples of Python floats
    for one time, without numpy arrays. ``peak(order)``,
    ``peak_speed()`` and ``peak_acceleration()`` give exact maxima over the
    movement. The object is safe to share between threads (its lazily
    built tables and cached peaks are written once, whole).
    """

    __slots__ = ('_knots', '_steps', '_coefficients', '_cost', '_goal',
                 '_start', '_via_points', '_start_velocity', '_start_acceleration',
                 '_end', '_inner', '_via_list', '_seg_starts', '_seg_steps', '_local', '_rows',
                 '_rest', '_tables', '_peaks')

    def __init__(self, knots, coefficients, cost, start, goal, via_points,
                 start_velocity, start_acceleration):
        self._knots = _frozen(knots)
        self._steps = _frozen(self._knots[1:] - self._knots[:-1])
        self._coefficients = _frozen(coefficients)
        self._cost = float(cost)
        self._start = _frozen(start)
        self._goal = _frozen(goal)
        self._via_points = _frozen(via_points)
        self._start_velocity = _frozen(start_velocity)
        self._start_acceleration = _frozen(start_acceleration)
        self._end = float(self._knots[-1])
        self._peaks = {}
        self._rows = None     # evaluation tables, built at the first evaluation
        self._tables = None

    @classmethod
    def _owned(cls, knots, steps, coefficients, cost, start, goal, via_points,
               start_velocity, start_acceleration):
        """
        Build from float arrays that nothing else refers to, without copying them.

        For ``trajectory.plan``'s closed-form straight movement, whose whole
        cost is a few microseconds: the arrays are made read-only, not copied.
        """
        self = cls.__new__(cls)
        for array in (knots, steps, coefficients, start, goal, via_points, start_velocity,
                      start_acceleration):
            array.flags.writeable = False
        self._knots, self._steps, self._coefficients = knots, steps, coefficients
        self._cost = cost
        self._start, self._goal, self._via_points = start, goal, via_points
        self._start_velocity, self._start_acceleration = start_velocity, start_acceleration
        self._end = float(knots[-1])
        self._peaks = {}
        self._rows = None
        self._tables = None
        return self

    def _build_tables(self):
        """Build the Python-float tables; return rows (see the module docstring)."""
        knots, steps, dim = self._knots, self._steps, self._goal.shape[0]
        segments = len(steps)
        self._inner = _frozen(knots[1:])               # via times and the end
        self._via_list = tuple(knots[1:-1].tolist())
        # Segment starts and lengths; the rest segment starts at the end.
        self._seg_starts = tuple(knots.tolist())
        self._seg_steps = tuple(steps.tolist()) + (1.0,)
        # position[j, seg, axis] = coefficient of s**j; the last segment is the rest.
        position = np.zeros((6, segments + 1, dim))
        position[:, :-1] = np.swapaxes(self._coefficients, 0, 1)
        position[0, -1] = self._goal
        # local[order, m, seg, axis] = coefficient of s**m of the order-th time
        # derivative (zero for m > 5 - order): the falling factorials by one
        # exact product (a single term each), then divided by h order times
        # (one division at a time: no h**order to overflow).
        with np.errstate(over='ignore', invalid='ignore'):
            local = (_SHIFT @ position.reshape(6, -1)).reshape(6, 6, segments + 1, dim)
            for order in range(1, 6):
                local[order:, :, :-1] /= steps[None, None, :, None]
            if not np.isfinite(local).all():
                # Near the largest doubles the factorial product can overflow before
                # the divisions by h bring it back: there, divide first.
                for order in range(1, 6):
                    for m in range(6 - order):
                        value = position[m + order, :-1]
                        for _ in range(order):
                            value = value / steps[:, None]
                        value = value * _FALLING[order, m + order]
                        slot = local[order, m, :-1]
                        slot[~np.isfinite(slot)] = value[~np.isfinite(slot)]
        self._local = local
        self._rest = tuple(tuple(values) for values in local[:, 0, -1].tolist())
        # rows[order][seg][axis] = the six coefficients as Python floats.
        rows = self._rows = local.transpose(0, 2, 3, 1).tolist()
        return rows

    def _array_tables(self):
        """Return (table per order, position-velocity-acceleration table); built once."""
        tables = self._tables
        if tables is None:
            if self._rows is None:
                self._build_tables()
            local = self._local
            columns, dim = local.shape[2], local.shape[3]
            per_order = []
            for order in range(6):
                # Rows 0 to dim - 1: the segment start (once per axis), rows
                # dim to 2 dim - 1 its length; then row 2 dim + m * dim + axis:
                # the coefficient of s**m.
                table = np.empty(((8 - order) * dim, columns))
                table[:dim] = self._seg_starts
                table[dim:2 * dim] = self._seg_steps
                table[2 * dim:] = np.swapaxes(local[order, :6 - order], 1, 2).reshape(
                    -1, columns)
                per_order.append(_frozen(table))
            combined = _frozen(np.concatenate([per_order[0], per_order[1][2 * dim:],
                                               per_order[2][2 * dim:]]))
            tables = self._tables = (tuple(per_order), combined)
        return tables

    duration = _read_only('_end', 'Movement duration in seconds.')
    start = _read_only('_start', 'Start position in metres.')
    goal = _read_only('_goal', 'Goal position in metres.')
    via_points = _read_only('_via_points', 'Via points in metres, shape ``(n, dim)``.')
    start_velocity = _read_only('_start_velocity', 'Velocity at ``t = 0`` in m/s.')
    start_acceleration = _read_only('_start_acceleration',
                                    'Acceleration at ``t = 0`` in m/s^2.')
    breakpoints = _read_only('_knots',
                             'Segment boundaries in seconds: 0, the via times, duration.')

    @property
    def via_times(self):
        """Passage times of the via points in seconds, increasing."""
        return self._knots[1:-1]

    @property
    def dim(self):
        """Return the number of axes (1 to 3)."""
        return self._goal.shape[0]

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
        if type(t) is float:  # (the one-time case, without the dispatch below)
            return np.array(self._scalar(t, 0))
        return self._evaluate(t, 0)

    def velocity(self, t):
        """Return the velocity in m/s at time(s) ``t`` in seconds."""
        if type(t) is float:
            return np.array(self._scalar(t, 1))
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
        """Return ``(position, velocity, acceleration)`` at time(s) ``t`` (arrays)."""
        if _is_one_time(t):
            return tuple(np.array(values) for values in self.state_at(t))
        local, rows = self._gather(self._array_tables()[1], t)
        dim = local.shape[0]
        return (_horner(rows[:6 * dim], local), _horner(rows[6 * dim:11 * dim], local),
                _horner(rows[11 * dim:], local))

    def sample(self, t):
        """
        Return ``(position, velocity)`` at time(s) ``t`` (s): the per-tick path.

        For one time (a Python or numpy float, or an int) each is a tuple of
        ``dim`` Python floats (m, m/s), computed without creating numpy
        arrays. For an array of times each is an array ``(len(t), dim)``,
        both from one gather of the segments' coefficients. Values are
        bit-identical to ``position(t)`` and ``velocity(t)``.
        """
        if not _is_one_time(t):
            local, rows = self._gather(self._array_tables()[1], t)
            dim = local.shape[0]
            return _horner(rows[:6 * dim], local), _horner(rows[6 * dim:11 * dim], local)
        return self._state_of_one(float(t), False)

    def state_at(self, t):
        """
        Return ``(position, velocity, acceleration)`` at one time ``t`` (s).

        Tuples of ``dim`` Python floats (m, m/s, m/s^2), bit-identical to
        ``position(t)``, ``velocity(t)`` and ``acceleration(t)``: the state
        a re-plan starts from.
        """
        return self._state_of_one(float(t), True)

    def _state_of_one(self, t, with_acceleration):
        """Position and velocity (and acceleration) at one time, in Python floats."""
        rows, segment, u = self._locate(t)
        if segment is None:
            return self._rest[:3] if with_acceleration else self._rest[:2]
        position = tuple(_derivative_at(rows, 0, segment, u))
        velocity = tuple(_derivative_at(rows, 1, segment, u))
        if not with_acceleration:
            return position, velocity
        return position, velocity, tuple(_derivative_at(rows, 2, segment, u))

    def _locate(self, t):
        """Return ``(rows, segment, u)`` at one time ``t`` (s); ``segment`` None from the end."""
        rows = self._rows or self._build_tables()
        if t >= self._end:
            return rows, None, 0.0
        if t < 0.0:
            t = 0.0
        segment = bisect_right(self._via_list, t)
        return rows, segment, (t - self._seg_starts[segment]) / self._seg_steps[segment]

    # --- exact peaks -----------------------------------------------------------

    def peak_speed(self):
        """Return the exact maximum of ``||velocity(t)||`` over ``[0, duration]`` in m/s."""
        return self.peak(1)[0]

    def peak_acceleration(self):
        """Return the exact maximum of ``||acceleration(t)||`` over ``[0, duration]``, m/s^2."""
        return self.peak(2)[0]

    def peak(self, order):
        """
        Return ``(value, time)``: the maximum over ``[0, duration]`` of the norm.

        ``value`` is the exact maximum of the Euclidean norm of the
        ``order``-th derivative (0 to 5; 1 = speed in m/s, 2 = acceleration
        magnitude in m/s^2), ``time`` (s) the first time it is reached
        (within 1e-12 of the value: ties are decided by time, not by
        round-off, so every CPU gives the same instant). Per
        segment the squared norm is a polynomial in the segment's normalised
        time; its maximum lies at an end of the segment or at a real root of
        its derivative (companion-matrix roots refined by a Newton step), and
        the norm is evaluated there. Not a maximum over samples. Each segment
        counts on its closed interval: for the jerk and higher orders, which
        need not vanish at the goal, a peak reached as ``t`` approaches the
        end (where evaluation switches to the rest) or a via point from the
        left (order 5) counts. Computed once and cached.
        """
        if order not in range(6):
            raise ValueError(f'order must be an integer from 0 to 5, got {order!r}')
        cached = self._peaks.get(order)
        if cached is None:
            # Speed and acceleration are found together (one eigenvalue batch):
            # limits need both.
            orders = (1, 2) if order in (1, 2) else (order,)
            for k, found in zip(orders, _peaks(self._coefficients, self._knots, orders)):
                self._peaks[k] = found
            cached = self._peaks[order]
        return cached

    # --- arrays ----------------------------------------------------------------

    def _evaluate(self, t, order):
        if _is_one_time(t):
            return np.array(self._scalar(float(t), order))
        local, rows = self._gather(self._array_tables()[0][order], t)
        return _horner(rows, local)

    def _scalar(self, t, order):
        rows, segment, u = self._locate(t)
        if segment is None:
            return self._rest[order]
        return _derivative_at(rows, order, segment, u)

    def _gather(self, table, t):
        """
        Return ``(local, rows)`` for the times ``t`` (an array-like).

        ``rows`` holds ``table``'s column of each time's segment (times clamped
        to [0, duration], a time at or after the end in the rest segment),
        ``local`` (shape ``(dim, len(t))``) each time's normalised time in its
        segment. Sorted times take runs of columns, others a one-hot product
        (or ``take`` for very large arrays); the columns are exact copies either
        way.
        """
        times = np.asarray(t, dtype=float)
        if times.ndim != 1:
            if times.ndim > 1:
                raise ValueError(f't must be a float or a 1-D array of times, got shape '
                                 f'{np.shape(t)}')
            times = times.reshape(-1)
        segments, count = table.shape[1], times.shape[0]
        # (count_nonzero and the searchsorted method: a third of the call's fixed
        # cost went to numpy's reduction and function wrappers.)
        if count > 1 and np.count_nonzero(times[1:] >= times[:-1]) == count - 1:
            # Sorted (the usual case: a grid; not with nan): each segment's
            # times are one run, and its column is repeated over the run.
            if times[0] < 0.0 or times[-1] > self._end:
                times = np.minimum(np.maximum(times, 0.0), self._end)
            bounds = times.searchsorted(self._inner, side='left').tolist()
            runs = [end - begin for begin, end in zip([0] + bounds, bounds + [count])]
            gathered = table.repeat(runs, axis=1)
        else:
            times = np.maximum(times, 0.0)
            np.minimum(times, self._end, out=times)
            if segments * count > _ONE_HOT_LIMIT:
                gathered = table.take(self._inner.searchsorted(times, side='right'), axis=1)
            else:
                # One-hot selection as a matrix product (exact: one term is
                # x * 1, the others x * 0, all finite). at_or_after[j] = times
                # >= inner[j].
                at_or_after = times >= self._inner[:, None]
                one_hot = np.empty((segments, count), dtype=bool)
                np.logical_not(at_or_after[0], out=one_hot[0])
                if segments > 2:
                    np.greater(at_or_after[:-1], at_or_after[1:], out=one_hot[1:-1])
                one_hot[-1] = at_or_after[-1]
                gathered = table @ one_hot.astype(float)   # (a float product: BLAS)
        dim = self._goal.shape[0]
        local = gathered[:dim]
        np.subtract(times, local, out=local)
        local /= gathered[dim:2 * dim]
        return local, gathered[2 * dim:]

    def __repr__(self):
        return (f'Trajectory(dim={self.dim}, duration={self.duration!r}, '
                f'via_times={self.via_times.tolist()!r}, cost={self._cost!r})')


def _is_one_time(t):
    """Return True for a Python or numpy real number or a 0-d array (one time)."""
    return isinstance(t, (float, int, np.number)) or (isinstance(t, np.ndarray) and t.ndim == 0)


def _derivative_at(rows, order, segment, u):
    """
    Return the ``order``-th derivative in ``segment`` at its normalised time ``u``.

    One list of Python floats per axis, Horner's rule on the segment's rows
    (orders 0 to 2 written out: the stream's per-sample path).
    """
    if order == 0:
        return [((((c5 * u + c4) * u + c3) * u + c2) * u + c1) * u + c0
                for c0, c1, c2, c3, c4, c5 in rows[0][segment]]
    if order == 1:
        return [(((c4 * u + c3) * u + c2) * u + c1) * u + c0
                for c0, c1, c2, c3, c4, _ in rows[1][segment]]
    if order == 2:
        return [((c3 * u + c2) * u + c1) * u + c0 for c0, c1, c2, c3, _, _ in rows[2][segment]]
    values = []
    for axis in rows[order][segment]:
        value = axis[5 - order]
        for c in reversed(axis[:5 - order]):
            value = value * u + c
        values.append(value)
    return values


def _horner(rows, local):
    """
    Evaluate rows ``m * dim + axis`` (coefficients of s**m) at ``local`` (dim, n).

    Returns the ``(n, dim)`` transpose of the ``(dim, n)`` result (a view).
    """
    dim = local.shape[0]
    degree = rows.shape[0] // dim - 1
    if degree == 0:
        return rows.T.copy()
    result = rows[degree * dim:] * local
    for m in range(degree - 1, 0, -1):
        result += rows[m * dim:(m + 1) * dim]
        result *= local
    result += rows[:dim]
    return result.T


def _peaks(coefficients, knots, orders):
    """Return [(max norm of the k-th derivative, a time it is reached)] for k in orders."""
    steps = knots[1:] - knots[:-1]
    count, dim = coefficients.shape[0], coefficients.shape[2]
    top = 5 - min(orders)            # the highest degree among the orders
    # d[row, m, axis], rows order by order: the order-th derivative in
    # normalised time s, times h**order; zero above its degree.
    d = np.zeros((len(orders), count, top + 1, dim))
    for block, order in enumerate(orders):
        d[block, :, :6 - order] = coefficients[:, order:, :] * _FALLING[order, order:, None]
    d = d.reshape(-1, top + 1, dim)
    candidates = np.empty((d.shape[0], 2 * top + 1 if top else 2))
    candidates[:, 0] = 0.0
    candidates[:, 1] = 1.0
    if top > 0:
        scale = np.abs(d).max(axis=(1, 2), keepdims=True)
        unit = d / np.where(scale > 0.0, scale, 1.0)
        outer = np.einsum('rid,rjd->rij', unit, unit).reshape(len(orders), count, -1)
        # slope: the derivative of the squared norm, times s**(2 (top - degree))
        # so that every order has the same length (extra roots at 0).
        slope = np.concatenate([outer[block] @ _slope_matrix(top, 5 - order)
                                for block, order in enumerate(orders)])
        roots = np.minimum(np.maximum(_real_parts_of_roots(slope), 0.0), 1.0)
        candidates[:, 2:] = _newton(slope, roots)
    # values[row, candidate, axis], then the norms divided by h**order.
    powers = candidates[:, :, None] ** _POWERS_16[:top + 1]
    values = np.einsum('rcm,rmd->rcd', powers, d)
    norms = np.sqrt((values * values).sum(axis=2)).reshape(len(orders), count, -1)
    result = []
    for block, order in enumerate(orders):
        norm = norms[block]
        with np.errstate(over='ignore'):
            for _ in range(order):
                norm /= steps[:, None]
        largest = float(norm.max())
        # Ties (a straight movement's two acceleration peaks, mirror images)
        # differ only by round-off, whose sign varies with the CPU's
        # eigenvalue and BLAS kernels: every candidate within _TIE of the
        # largest counts as reached, and the earliest of them is returned.
        tied = norm >= largest * (1.0 - _TIE)
        times = knots[:-1, None] + candidates[block * count:(block + 1) * count] * steps[:, None]
        result.append((largest, float(times[tied].min())))
    return result


# Relative difference below which two candidate peaks are the same value.
_TIE = 1e-12


def _real_parts_of_roots(slope):
    """
    Return the real parts of all roots of each row (ascending coefficients).

    Rows whose leading coefficients are round-off (below 1e-12 of the row's
    largest) are trimmed first. Missing roots are filled with 0.0 (a segment
    end, which is a candidate anyway).
    """
    count, size = slope.shape
    magnitude = np.abs(slope)
    significant = magnitude > 1e-12 * magnitude.max(axis=1, keepdims=True)
    full = significant[:, -1]
    if full.all():
        # Companion matrices of the monic polynomials, all rows at once.
        base = _companion_base(size - 1)
        companion = np.array(np.broadcast_to(base, (count,) + base.shape))
        companion[:, :, -1] = -slope[:, :-1] / slope[:, -1:]
        return np.linalg.eigvals(companion).real
    result = np.zeros((count, size - 1))
    if full.any():
        result[full] = _real_parts_of_roots(slope[full])
    for row in np.flatnonzero(~full):
        top = np.flatnonzero(significant[row])
        if top.size and top[-1] > 0:
            roots = np.polynomial.polynomial.polyroots(slope[row, :top[-1] + 1]).real
            result[row, :roots.size] = roots
    return result


@lru_cache(maxsize=None)
def _companion_base(size):
    """Return the companion matrix of size ``size`` without its last column (ones below)."""
    base = np.zeros((size, size))
    base[1:, :-1] = np.eye(size - 1)
    base.flags.writeable = False
    return base


@lru_cache(maxsize=None)
def _slope_matrix(top, degree):
    """
    Return M with ``outer.ravel() @ M`` = the shifted derivative of the squared norm.

    ``outer[i, j]`` (i, j up to ``top``) holds the products of the coefficients
    of s**i and s**j of a polynomial of ``degree`` (zero above it); entry
    ``n - 1 + 2 (top - degree)`` of the result is ``n`` times the coefficient
    of s**n of its squared norm.
    """
    matrix = np.zeros(((top + 1) ** 2, 2 * top))
    shift = 2 * (top - degree)
    for i in range(degree + 1):
        for j in range(degree + 1):
            if i + j >= 1:
                matrix[i * (top + 1) + j, i + j - 1 + shift] = i + j
    matrix.flags.writeable = False
    return matrix


def _newton(slope, points):
    """One Newton step on each row's roots ``points`` (kept in [0, 1]) unless it worsens one."""
    size = slope.shape[1]
    powers = points[:, :, None] ** _POWERS_16[:size]
    value = np.einsum('skn,sn->sk', powers, slope)
    curvature = np.einsum('skn,sn->sk', powers[:, :, :-1], slope[:, 1:] * _POWERS_16[1:size])
    with np.errstate(divide='ignore', invalid='ignore'):
        trial = np.minimum(np.maximum(points - value / curvature, 0.0), 1.0)
    trial_value = np.einsum('skn,sn->sk', trial[:, :, None] ** _POWERS_16[:size], slope)
    better = np.abs(trial_value) < np.abs(value)   # (False for nan)
    return np.where(better, trial, points)


def _frozen(array):
    array = np.array(array, dtype=float)
    array.flags.writeable = False
    return array
