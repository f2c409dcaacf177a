"""
An independent minimum-jerk solver for the tests (numpy + scipy).

It shares no code with ``minjerk_ros.trajectory``: for fixed passage times it
solves the piecewise-quintic boundary-value problem directly as one linear
system in the polynomial coefficients (physical time, no normalisation):
start state, goal at rest, every via point met from both sides and the
first four derivatives continuous there (the Euler-Lagrange conditions of
Flash & Hogan). The cost is integrated exactly with numpy's polynomial
class (``solve_fixed``) or from the jerk coefficients' Gram matrix
(``fixed_cost``, the same system assembled faster, for the searches). Free
passage times are found by a dense search plus Nelder-Mead polishing in an
unconstrained softmax parametrisation; ``solve_fixed_mp`` solves the same
system in 50 digits to settle disputes.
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

    points = np.vstack([np.reshape(start, (1, -1)), vias, np.reshape(goal, (1, -1))])

    def cost_of_fractions(fractions):
        return fixed_cost(points, np.asarray(fractions) * duration, v0, a0)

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


def solve_fixed_mp(start, goal, vias, times, duration, v0=None, a0=None, digits=50):
    """
    Solve the boundary-value problem of ``solve_fixed`` in ``digits``-digit arithmetic.

    The inputs are taken as the exact binary numbers they are. Returns
    ``(knots, coefficients, cost)`` as mpmath numbers: ``coefficients[k][d]``
    lists the six coefficients of segment k, axis d, in powers of
    ``t - knots[k]`` (seconds); ``cost`` is the exact integral of the squared
    jerk.
    """
    import mpmath

    with mpmath.workdps(digits):
        mpf = mpmath.mpf
        dim = np.size(start)
        points = np.vstack([np.reshape(start, (1, dim)), np.reshape(vias, (-1, dim)),
                            np.reshape(goal, (1, dim))])
        knots = [mpf(0)] + [mpf(float(t)) for t in times] + [mpf(float(duration))]
        m = len(knots) - 1
        v0 = np.zeros(dim) if v0 is None else np.asarray(v0, float)
        a0 = np.zeros(dim) if a0 is None else np.asarray(a0, float)

        def row(k, s, order):
            r = [mpf(0)] * (6 * m)
            for j in range(order, 6):
                factor = mpf(1)
                for q in range(j - order + 1, j + 1):
                    factor *= q
                r[6 * k + j] = factor * s ** (j - order)
            return r

        coefficients = [[None] * dim for _ in range(m)]
        cost = mpf(0)
        for d in range(dim):
            equations = [(row(0, 0, 0), points[0, d]), (row(0, 0, 1), v0[d]),
                         (row(0, 0, 2), a0[d])]
            last = knots[-1] - knots[-2]
            equations += [(row(m - 1, last, 0), points[-1, d]), (row(m - 1, last, 1), 0.0),
                          (row(m - 1, last, 2), 0.0)]
            for i in range(1, m):
                h = knots[i] - knots[i - 1]
                equations.append((row(i - 1, h, 0), points[i, d]))
                equations.append((row(i, 0, 0), points[i, d]))
                for order in range(1, 5):
                    equations.append(([a - b for a, b in zip(row(i - 1, h, order),
                                                             row(i, 0, order))], 0.0))
            matrix = mpmath.matrix([r for r, _ in equations])
            rhs = mpmath.matrix([mpf(float(value)) for _, value in equations])
            solution = mpmath.lu_solve(matrix, rhs)
            for k in range(m):
                c = [solution[6 * k + j] for j in range(6)]
                coefficients[k][d] = c
                h = knots[k + 1] - knots[k]
                jerk = [6 * c[3], 24 * c[4], 60 * c[5]]  # in powers of (t - t_k)
                cost += sum(jerk[i] * jerk[j] * h ** (i + j + 1) / (i + j + 1)
                            for i in range(3) for j in range(3))
        return knots, coefficients, cost


def evaluate_mp(knots, coefficients, k, s, order):
    """Evaluate the order-th time derivative of segment k at local time fraction s, as floats."""
    import mpmath

    with mpmath.workdps(50):
        h = knots[k + 1] - knots[k]
        t = mpmath.mpf(float(s)) * h
        values = []
        for c in coefficients[k]:
            total = mpmath.mpf(0)
            for j in range(order, 6):
                factor = 1
                for q in range(j - order + 1, j + 1):
                    factor *= q
                total += factor * c[j] * t ** (j - order)
            values.append(float(total))
        return np.array(values)


def fixed_cost(points, gaps, v0=None, a0=None):
    """
    Cost of the fixed-time optimum: ``solve_fixed``'s linear system, assembled faster.

    ``points`` ``(m + 1, dim)`` (start, via points, goal), ``gaps`` the m
    segment durations in seconds. The cost of each segment is the exact
    quadratic form of its jerk coefficients (Gram matrix of 6, 24 t, 60 t^2).
    """
    m = len(gaps)
    dim = points.shape[1]
    v0 = np.zeros(dim) if v0 is None else np.asarray(v0, float)
    a0 = np.zeros(dim) if a0 is None else np.asarray(a0, float)
    size = 6 * m
    matrix = np.zeros((size, size))
    rhs = np.zeros((size, dim))
    falling = np.array([[np.prod(np.arange(j - order + 1, j + 1)) if j >= order else 0.0
                         for j in range(6)] for order in range(6)])

    def at(h, order):
        powers = np.array([h ** (j - order) if j >= order else 0.0 for j in range(6)])
        return falling[order] * powers

    row = 0
    for order, value in enumerate([points[0], v0, a0]):
        matrix[row, :6] = at(0.0, order)
        rhs[row] = value
        row += 1
    for order, value in enumerate([points[-1], np.zeros(dim), np.zeros(dim)]):
        matrix[row, -6:] = at(gaps[-1], order)
        rhs[row] = value
        row += 1
    for i in range(1, m):
        h = gaps[i - 1]
        left, right = slice(6 * (i - 1), 6 * i), slice(6 * i, 6 * i + 6)
        matrix[row, left] = at(h, 0)
        rhs[row] = points[i]
        matrix[row + 1, right] = at(0.0, 0)
        rhs[row + 1] = points[i]
        row += 2
        for order in range(1, 5):
            matrix[row, left] = at(h, order)
            matrix[row, right] = -at(0.0, order)
            row += 1
    coefficients = np.linalg.solve(matrix, rhs).reshape(m, 6, dim)
    cost = 0.0
    for k, h in enumerate(gaps):
        gram = np.array([[36 * h, 72 * h ** 2, 120 * h ** 3],
                         [72 * h ** 2, 192 * h ** 3, 360 * h ** 4],
                         [120 * h ** 3, 360 * h ** 4, 720 * h ** 5]])
        c = coefficients[k, 3:]
        cost += float(np.sum(c * (gram @ c)))
    return cost


def search_passage_times(start, goal, vias, duration, v0=None, a0=None, seed=0, starts=16,
                         polish=3):
    """
    Least cost over the passage times by multi-start Nelder-Mead; (cost, times in s).

    Independent of the package's search: the cost is ``solve_fixed``'s, the
    coordinates are log segment lengths (softmax, so that gaps down to 1e-7
    of the duration are reachable), the starts are evenly spaced and
    chord-length timings and ``starts`` log-uniformly random ones (fixed
    seed), of which the ``polish`` cheapest are refined.
    """
    dim = np.size(start)
    vias = np.reshape(vias, (-1, dim))
    points = np.vstack([np.reshape(start, (1, dim)), vias, np.reshape(goal, (1, dim))])
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    m = len(chords)
    rng = np.random.default_rng(seed)
    candidates = [np.ones(m), chords, np.sqrt(chords), np.cbrt(chords)]
    candidates += list(10.0 ** rng.uniform(-6.0, 0.0, (starts, m)))

    def cost_of_logs(z):
        w = np.exp(z - z.max())
        gaps = w / w.sum()
        if gaps.min() < 1e-8:
            return np.inf
        return fixed_cost(points, gaps * duration, v0, a0)

    scored = sorted(((cost_of_logs(np.log(c)), np.log(c)) for c in candidates),
                    key=lambda item: item[0])
    best_cost, best_z = scored[0]
    for _, z0 in scored[:polish]:
        result = minimize(cost_of_logs, z0, method='Nelder-Mead',
                          options={'xatol': 1e-10, 'fatol': 1e-14 * scored[0][0],
                                   'maxfev': 3000})
        if result.fun < best_cost:
            best_cost, best_z = result.fun, result.x
    w = np.exp(best_z - best_z.max())
    return best_cost, np.cumsum(w / w.sum())[:-1] * duration


def hamiltonian_residual_mp(start, goal, vias, times, duration, v0=None, a0=None):
    """
    Return max_i |dJ/dt_i| min(neighbouring gaps) / J at the given times, in 50 digits.

    dJ/dt_i = 2 pi_i . x'(t_i), pi_i the jump of the fifth derivative.
    """
    knots, coefficients, cost = solve_fixed_mp(start, goal, vias, times, duration, v0, a0)
    worst = 0.0
    for i in range(1, len(knots) - 1):
        gradient = 2 * sum(120 * (coefficients[i][d][5] - coefficients[i - 1][d][5])
                           * coefficients[i][d][1] for d in range(len(coefficients[i])))
        shorter = min(knots[i] - knots[i - 1], knots[i + 1] - knots[i])
        worst = max(worst, float(abs(gradient) * shorter / cost))
    return worst, float(cost)


def stationary_gain_mp(start, goal, vias, times, duration, v0=None, a0=None):
    """
    Return the most one passage time's own Newton step could still gain, relative, in 50 digits.

    For each via point the cost at its passage time and 1e-9 of its shorter
    neighbouring gap to either side (a stiff valley is too narrow for a
    wider parabola; 50 digits resolve the change) gives d J / d t_i and
    d^2 J / d t_i^2; the gain of moving t_i to the parabola's minimum is
    (dJ/dt_i)^2 / (2 d^2J/dt_i^2). In a stiff valley the Hamiltonian
    residual stays large at a point where no representable move gains
    anything: this measures the gain itself.
    """
    times = np.asarray(times, dtype=float)
    knots = np.concatenate([[0.0], times, [duration]])
    _, _, centre = solve_fixed_mp(start, goal, vias, times, duration, v0, a0)
    worst = 0.0
    for i in range(len(times)):
        delta = 1e-9 * min(knots[i + 1] - knots[i], knots[i + 2] - knots[i + 1])
        values = []
        for sign in (-1.0, 1.0):
            moved = times.copy()
            moved[i] += sign * delta
            values.append(solve_fixed_mp(start, goal, vias, moved, duration, v0, a0)[2])
        slope = (values[1] - values[0]) / (2 * delta)
        curvature = (values[1] - 2 * centre + values[0]) / delta ** 2
        gain = float(slope ** 2 / (2 * curvature)) if curvature > 0 else float('inf')
        worst = max(worst, gain / float(centre))
    return worst
