"""
An independent minimum-jerk solver for the tests (numpy + scipy).

It shares no code with ``minjerk_ros.trajectory``: for fixed passage times it
solves the piecewise-quintic boundary-value problem directly as one linear
system in the polynomial coefficients (physical time, no normalisation):
start state, goal at rest, every via point met from both sides and the
first four derivatives continuous there (the Euler-Lagrange conditions of
Flash & Hogan). The cost is integrated exactly with numpy's polynomial
class. Free passage times are found by a dense search plus Nelder-Mead
polishing in an unconstrained softmax parametrisation.
"""

from itertools import combinations

import numpy as np
from numpy.polynomial import Polynomial
from scipy.optimize import minimize


def solve_fixed(start, goal, vias, times, duration, v0=None, a0=None):
    """Return (pieces, cost): pieces[k] is a list of Polynomial per axis in t - t_k."""
    start = np.asarray(start, float)
    dim = start.size
    points = np.vstack([start, np.reshape(vias, (-1, dim)), goal])
    knots = np.concatenate([[0.0], times, [duration]])
    m = len(knots) - 1
    v0 = np.zeros(dim) if v0 is None else np.asarray(v0, float)
    a0 = np.zeros(dim) if a0 is None else np.asarray(a0, float)
    size = 6 * m

    def row(k, s, order):
        """Coefficients of the order-th derivative of segment k at local time s."""
        r = np.zeros(size)
        for j in range(order, 6):
            factor = np.prod(np.arange(j - order + 1, j + 1))
            r[6 * k + j] = factor * s ** (j - order)
        return r

    rows, rhs = [], []
    for order, value in enumerate([points[0], v0, a0]):
        rows.append(row(0, 0.0, order))
        rhs.append(value)
    h_last = knots[-1] - knots[-2]
    for order, value in enumerate([points[-1], np.zeros(dim), np.zeros(dim)]):
        rows.append(row(m - 1, h_last, order))
        rhs.append(value)
    for i in range(1, m):
        h = knots[i] - knots[i - 1]
        rows.append(row(i - 1, h, 0))
        rhs.append(points[i])
        rows.append(row(i, 0.0, 0))
        rhs.append(points[i])
        for order in range(1, 5):
            rows.append(row(i - 1, h, order) - row(i, 0.0, order))
            rhs.append(np.zeros(dim))
    coefficients = np.linalg.solve(np.array(rows), np.array(rhs))
    pieces, cost = [], 0.0
    for k in range(m):
        h = knots[k + 1] - knots[k]
        axes = [Polynomial(coefficients[6 * k:6 * k + 6, d]) for d in range(dim)]
        pieces.append(axes)
        for poly in axes:
            squared = poly.deriv(3) ** 2
            antiderivative = squared.integ()
            cost += antiderivative(h) - antiderivative(0.0)
    return pieces, cost


def optimal_cost(start, goal, vias, duration, v0=None, a0=None, grid=24):
    """Least cost over the passage times, and those times (seconds)."""
    vias = np.reshape(vias, (-1, np.size(start)))
    n = len(vias)

    def cost_of_fractions(fractions):
        times = np.cumsum(fractions)[:-1] * duration
        return solve_fixed(start, goal, vias, times, duration, v0, a0)[1]

    def cost_of_logits(z):
        w = np.exp(np.concatenate([[0.0], z]) - np.max(np.concatenate([[0.0], z])))
        return cost_of_fractions(w / w.sum())

    grid = {1: 60, 2: grid, 3: 14}.get(n, 8)
    candidates = []
    for cut in combinations(range(1, grid), n):
        fractions = np.diff(np.concatenate([[0], cut, [grid]])) / grid
        candidates.append((cost_of_fractions(fractions), fractions))
    candidates.sort(key=lambda item: item[0])
    best_cost, best_times = np.inf, None
    for _, fractions in candidates[:5]:
        z0 = np.log(fractions[1:] / fractions[0])
        result = minimize(cost_of_logits, z0, method='Nelder-Mead',
                          options={'xatol': 1e-11, 'fatol': 1e-13 * candidates[0][0],
                                   'maxiter': 20000, 'maxfev': 20000})
        if result.fun < best_cost:
            w = np.exp(np.concatenate([[0.0], result.x]))
            best_cost = result.fun
            best_times = np.cumsum(w / w.sum())[:-1] * duration
    return best_cost, best_times
