"""
The planned movement: an immutable piecewise quintic, evaluated at any time.

No ROS imports. ``trajectory.plan`` builds it; this module only evaluates.
"""

import numpy as np

__all__ = ['Trajectory']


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


def _frozen(array):
    array = np.array(array, dtype=float)
    array.flags.writeable = False
    return array
