"""
Minimum-jerk problems whose optimum is known without the planner (for the tests).

* Via points on the straight minimum-jerk line from rest, at any spacing:
  the straight line passes through all of them, and no curve costs less
  than the movement without via points, so it is the optimum, with cost
  ``720 |d|^2 / T^5`` and passage times where the line's own profile
  ``10 s^3 - 15 s^4 + 6 s^5`` reaches each via point's fraction of the way.
* Via points on the quintic from a moving state to the goal at rest, at any
  times: the same argument; its cost is integrated exactly here with
  numpy's polynomial class.

Nothing here imports the package.
"""

import numpy as np
from numpy.polynomial import Polynomial

SPACINGS = ('random', 'even', 'clusters', 'pair', 'beside start', 'beside goal')


def profile_time(fraction):
    """Return s with 10 s^3 - 15 s^4 + 6 s^5 = fraction (bisection to the last bit)."""
    fraction = np.asarray(fraction, dtype=float)
    low, high = np.zeros_like(fraction), np.ones_like(fraction)
    for _ in range(80):
        middle = 0.5 * (low + high)
        below = middle ** 3 * (10.0 - 15.0 * middle + 6.0 * middle ** 2) < fraction
        low, high = np.where(below, middle, low), np.where(below, high, middle)
    return 0.5 * (low + high)


def fractions(rng, n, spacing):
    """Return ``n`` increasing numbers in (0, 1) spaced as ``spacing`` says."""
    if spacing == 'even':
        return np.linspace(0.0, 1.0, n + 2)[1:-1]
    values = rng.uniform(0.02, 0.98, n)
    if spacing == 'clusters':   # runs of three, 1e-5 to 1e-2 apart
        for first in range(0, n - 2, 3):
            values[first + 1:first + 3] = values[first] + np.cumsum(
                10.0 ** rng.uniform(-5.0, -2.0, 2))
    elif spacing == 'pair' and n >= 2:
        values[1] = values[0] + 10.0 ** rng.uniform(-5.0, -2.0)
    elif spacing == 'beside start':
        values[0] = 10.0 ** rng.uniform(-6.0, -3.0)
    elif spacing == 'beside goal':
        values[0] = 1.0 - 10.0 ** rng.uniform(-6.0, -3.0)
    return np.sort(values)


def straight_problem(rng, n, spacing, dim):
    """
    Return ``(start, goal, duration, vias, kwargs), cost, times`` on the straight line.

    The via points lie on the segment from start to goal at ``fractions``;
    ``times`` are the optimal passage times in seconds.
    """
    start, goal = rng.uniform(-0.5, 0.5, dim), rng.uniform(-0.5, 0.5, dim)
    duration = float(rng.uniform(0.5, 3.0))
    where = fractions(rng, n, spacing)
    vias = start + (goal - start) * where[:, None]
    cost = 720.0 * float(np.sum((goal - start) ** 2)) / duration ** 5
    return (start, goal, duration, vias, {}), cost, profile_time(where) * duration


def quintic_problem(rng, n, spacing, dim, speed=1.0, acceleration=3.0):
    """
    Return ``(start, goal, duration, vias, kwargs), cost, times`` on a free quintic.

    The quintic from a random moving state (velocity components up to
    ``speed``, acceleration components up to ``acceleration``) to the goal
    at rest (no via points): the via points are its positions at
    ``fractions`` of the duration, so those are the optimal passage times.
    """
    start, goal = rng.uniform(-0.5, 0.5, dim), rng.uniform(-0.5, 0.5, dim)
    duration = float(rng.uniform(0.5, 3.0))
    velocity = rng.uniform(-speed, speed, dim)
    acceleration = rng.uniform(-acceleration, acceleration, dim)
    times = fractions(rng, n, spacing) * duration
    vias = np.empty((n, dim))
    cost = 0.0
    for axis in range(dim):
        # Six conditions on the quintic in t: the start state, the goal at rest.
        rows = np.array([[_term(t, j, order) for j in range(6)]
                         for t, order in [(0.0, 0), (0.0, 1), (0.0, 2),
                                          (duration, 0), (duration, 1), (duration, 2)]])
        values = [start[axis], velocity[axis], acceleration[axis], goal[axis], 0.0, 0.0]
        curve = Polynomial(np.linalg.solve(rows, values))
        vias[:, axis] = curve(times)
        jerk = curve.deriv(3) ** 2
        cost += jerk.integ()(duration) - jerk.integ()(0.0)
    kwargs = {'start_velocity': velocity, 'start_acceleration': acceleration}
    return (start, goal, duration, vias, kwargs), float(cost), times


def _term(t, power, order):
    """Return the order-th derivative of t**power at t."""
    if power < order:
        return 0.0
    factor = 1.0
    for q in range(power - order + 1, power + 1):
        factor *= q
    return factor * t ** (power - order)


def representable(problem, times):
    """Whether every segment of the optimum is at least 2e-6 of the duration, points apart."""
    start, goal, duration, vias, _ = problem
    gaps = np.diff(np.concatenate([[0.0], times, [duration]])) / duration
    points = np.vstack([start, vias, goal])
    apart = np.linalg.norm(np.diff(points, axis=0), axis=1).min()
    return gaps.min() >= 2e-6 and apart >= 1e-8
