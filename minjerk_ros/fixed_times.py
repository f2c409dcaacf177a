"""
Minimum-jerk curves for fixed passage times: the via-state solve and the exact cost.

For fixed passage times the optimum is a piecewise quintic, C4 at the via
points, whose fifth derivative jumps there by the vector ``pi_i`` (the
chapter's constants pi_1, pi_2). It is found by minimising the sum of the
segment costs, each a quadratic form in the segment's end states, over the
unknown velocity and acceleration at every via point: one small symmetric
linear system shared by all axes (docs/math.md). Everything here works in
normalised time (the movement lasts 1) and normalised lengths.
"""

from functools import lru_cache

import numpy as np

# Cost of one quintic segment on [0, 1]: the integral of p'''(s)^2 equals
# z @ SEGMENT_COST @ z, with z = (p0, v0, a0, p1, v1, a1) the end states in
# normalised time. It is QUINTIC.T @ G @ QUINTIC, G the Gram matrix of the
# third derivatives of 1, s, ..., s^5 (docs/math.md); the tests recompute it
# in exact rational arithmetic.
SEGMENT_COST = np.array([
    [720.0, 360.0, 60.0, -720.0, 360.0, -60.0],
    [360.0, 192.0, 36.0, -360.0, 168.0, -24.0],
    [60.0, 36.0, 9.0, -60.0, 24.0, -3.0],
    [-720.0, -360.0, -60.0, 720.0, -360.0, 60.0],
    [360.0, 168.0, 24.0, -360.0, 192.0, -36.0],
    [-60.0, -24.0, -3.0, 60.0, -36.0, 9.0],
])
# For a segment of length h in time the end states scale as (p, v h, a h^2),
# and the cost carries 1 / h^5: in physical end states entry (i, j) scales as
# h ** (STATE_ORDER[i] + STATE_ORDER[j] - 5).
STATE_ORDER = np.array([0, 1, 2, 0, 1, 2])

# Coefficients (ascending powers of s) of the quintic on [0, 1] with end
# states z = (p0, v0, a0, p1, v1, a1): c = QUINTIC @ z.
QUINTIC = np.array([
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
    [-10.0, -6.0, -1.5, 10.0, -4.0, 0.5],
    [15.0, 8.0, 1.5, -15.0, 7.0, -1.0],
    [-6.0, -3.0, -0.5, 6.0, -3.0, 0.5],
])


@lru_cache(maxsize=64)
def _system_basis(n):
    """
    Constant part of the via-state system for n via points.

    The system matrix is ``sum_k sum_e h_k^-e * basis[3 k + e - 1]`` for
    e = 1, 2, 3 (k the segment); each entry comes from a row of
    SEGMENT_COST (docs/math.md). Unknowns are ordered (v_1, a_1, v_2, ...).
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
                power = 5 - STATE_ORDER[i] - STATE_ORDER[j]
                basis[3 * k + power - 1, row, col] += SEGMENT_COST[i, j]
    basis = basis.reshape(3 * (n + 1), 4 * n * n)
    basis.flags.writeable = False
    return basis


def knot_states(steps, points, v0, a0, with_cost=True):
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


def one_via_states(steps, points, v0, a0):
    """
    Return knot velocities and accelerations for one via point.

    This is knot_states for a batch of one, written out (the 2 x 2 system by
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


def cost_gradient(steps, points, velocity, acceleration):
    """
    Return d cost / d tau_i from the jump of the fifth derivative at each via.

    The first variation of the cost with respect to a passage time is
    ``2 pi_i . v_i`` (docs/math.md), with ``pi_i`` the jump of the fifth
    derivative; it vanishes at the optimum: the chapter's Hamiltonian
    condition (eq. 5.13).
    """
    fifth = fifth_derivatives(steps, points, velocity, acceleration)
    jump = fifth[:, 1:] - fifth[:, :-1]
    return 2.0 * (jump * velocity[:, 1:-1]).sum(axis=-1)


def fifth_derivatives(steps, points, velocity, acceleration):
    """Constant fifth derivative on each segment, shape ``(batch, n + 1, dim)``."""
    inverse = (1.0 / steps)[:, :, None]
    delta = points[1:] - points[:-1]
    return inverse ** 3 * (720.0 * inverse * inverse * delta
                           - 360.0 * inverse * (velocity[:, :-1] + velocity[:, 1:])
                           + 60.0 * (acceleration[:, 1:] - acceleration[:, :-1]))


def segment_coefficients(points, velocities, accelerations, steps):
    """Quintic coefficients per segment in the segment's normalised time."""
    h = steps[:, None]
    ends = np.empty((len(steps), 6, points.shape[1]))
    ends[:, 0] = points[:-1]
    ends[:, 1] = velocities[:-1] * h
    ends[:, 2] = accelerations[:-1] * (h * h)
    ends[:, 3] = points[1:]
    ends[:, 4] = velocities[1:] * h
    ends[:, 5] = accelerations[1:] * (h * h)
    return QUINTIC @ ends


def exact_cost(coefficients, steps):
    """Integral of the squared jerk, summed over segments and axes."""
    cubic = coefficients[:, 3:, :]
    return float(np.vdot(cubic / (steps ** 5)[:, None, None], JERK_GRAM @ cubic))


# Gram matrix of the third derivatives of s^3, s^4, s^5 on [0, 1]:
# integral of (6 c3 + 24 c4 s + 60 c5 s^2)^2 ds = c @ JERK_GRAM @ c.
JERK_GRAM = np.array([[36.0, 72.0, 120.0], [72.0, 192.0, 360.0], [120.0, 360.0, 720.0]])


# --- the well-conditioned solve: the knot derivatives up to the fourth ---------
#
# The curve is C4, so velocity, acceleration, jerk and snap are shared by the
# two segments meeting at a knot. Taking all four as unknowns (not only the
# velocity and acceleration) makes every segment's equations exact Taylor
# relations between its end states with O(1) coefficients for any length
# h <= 1, and a short segment a regular perturbation (its two knots merge).
# The jerk and snap, hence the cost and the Hamiltonian condition, come out
# of the solve directly instead of as a difference of large numbers
# (docs/math.md, "Conditioning"). On a segment of length h, with
# d5 = (s_R - s_L) / h its constant fifth derivative:
#   j_R - j_L                           = (s_L + s_R) h / 2
#   a_R - a_L - j_L h                   = (2 s_L + s_R) h^2 / 6
#   v_R - v_L - a_L h - j_L h^2 / 2     = (3 s_L + s_R) h^3 / 24
#   v_L + a_L h / 2 + j_L h^2 / 6 + (4 s_L + s_R) h^3 / 120 = (p_R - p_L) / h
# As tables for the dense solve: [power of h, row, column of (v, a, j, s)]
# for the left knot (_LEFT) and the right knot (_RIGHT).
_LEFT = np.zeros((4, 4, 4))
_RIGHT = np.zeros((4, 4, 4))
for _row, _col, _power, _value in [
        (0, 2, 0, -1.0), (0, 3, 1, -0.5),
        (1, 1, 0, -1.0), (1, 2, 1, -1.0), (1, 3, 2, -1.0 / 3.0),
        (2, 0, 0, -1.0), (2, 1, 1, -1.0), (2, 2, 2, -0.5), (2, 3, 3, -0.125),
        (3, 0, 0, 1.0), (3, 1, 1, 0.5), (3, 2, 2, 1.0 / 6.0), (3, 3, 3, 1.0 / 30.0)]:
    _LEFT[_power, _row, _col] = _value
for _row, _col, _power, _value in [
        (0, 2, 0, 1.0), (0, 3, 1, -0.5), (1, 1, 0, 1.0), (1, 3, 2, -1.0 / 6.0),
        (2, 0, 0, 1.0), (2, 3, 3, -1.0 / 24.0), (3, 3, 3, 1.0 / 120.0)]:
    _RIGHT[_power, _row, _col] = _value


def knot_derivatives(steps, deltas, v0, a0, dense=False):
    """
    Solve velocity, acceleration, jerk and snap at every knot.

    ``steps`` has shape ``(batch, n + 1)`` (normalised segment lengths),
    ``deltas`` ``(n + 1, dim)`` the position differences between consecutive
    knots. Returns ``(batch, n + 2, 4, dim)``: for each knot (start, via
    points, goal) the derivatives of order 1 to 4. Velocity and acceleration
    are given at the start (v0, a0) and zero at the goal.

    The data enter only as ``deltas / steps``: pass differences computed
    from the original positions and times (exact for close points), not
    differences of already rounded offsets, since a short segment's
    derivatives are that sensitive to its end points. ``dense`` allows the
    dense solve for small systems (see DENSE_VIA_LIMIT).
    """
    slopes = deltas[None] / steps[:, :, None]
    if dense and steps.shape[1] - 1 <= DENSE_VIA_LIMIT:
        return _dense(steps, slopes, v0, a0)
    return _staircase(steps, slopes, v0, a0)


# Up to this many via points the passage-time search may solve the whole
# system at once (LAPACK, partial pivoting): cheaper for its small batches,
# though a little less accurate than _staircase in extreme cases (relative
# errors up to ~1e-12 instead of ~1e-14), which the search does not resolve.
DENSE_VIA_LIMIT = 12


def _dense(steps, slopes, v0, a0):
    """All segment relations as one (4n + 4)-square system per row of ``steps``."""
    batch, segments = steps.shape
    dim = slopes.shape[-1]
    size = 4 * segments
    flat, segment, power, value = _dense_pattern(segments)
    matrix = np.zeros((batch, size * size))
    matrix[:, flat] = (steps[:, segment] ** power) * value
    rhs = np.zeros((batch, segments, 4, dim))
    rhs[:, :, 3] = slopes
    first = steps[:, 0, None]
    rhs[:, 0, 1] += a0
    rhs[:, 0, 2] += v0 + first * a0
    rhs[:, 0, 3] -= v0 + 0.5 * first * a0
    unknowns = np.linalg.solve(matrix.reshape(batch, size, size), rhs.reshape(batch, size, dim))
    states = np.empty((batch, segments + 1, 4, dim))
    states[:, 0, 0], states[:, 0, 1] = v0, a0
    flat_states = states.reshape(batch, -1, dim)
    flat_states[:, 2:-4] = unknowns[:, :-2]
    flat_states[:, -2:] = unknowns[:, -2:]
    states[:, -1, :2] = 0.0
    return states


@lru_cache(maxsize=32)
def _dense_pattern(segments):
    """Nonzeros of the dense system: flat index, segment, power of h, coefficient."""
    size = 4 * segments
    entries = []
    for table, offset in ((_LEFT, 0), (_RIGHT, 4)):
        for p, r, c in zip(*np.nonzero(table)):
            for k in range(segments):
                column = 4 * k + offset + c - 2   # knot 0's v, a are known
                if column < 0 or size - 2 <= column < size:
                    continue  # known: the start's v, a; the goal's v = a = 0
                if column >= size:
                    column -= 2
                entries.append(((4 * k + r) * size + column, k, p, table[p, r, c]))
    flat, segment, power, value = (np.array(x) for x in zip(*entries))
    return flat, segment, power.astype(float), value


def _staircase(steps, slopes, v0, a0):
    """
    Eliminate the segment relations knot by knot: O(n), vectorised over the batch.

    The relations of a segment solved for its left knot (exact, by the same
    Taylor identities read backwards)::

        j_L = j_R - h (s_L + s_R) / 2
        a_L = a_R - h j_R + h^2 (s_L + 2 s_R) / 6
        v_L = slope - h a_R / 2 + h^2 j_R / 3 - h^3 (4 s_L + 11 s_R) / 120

    and the one left over, on the right knot and s_L::

        v_R - h a_R / 2 + h^2 j_R / 6 - h^3 (s_L + 4 s_R) / 120 = slope

    Two relations on knot k are carried in (at the start v = v0, a = a0);
    substituting the first three leaves three relations in (s_k, knot k + 1);
    s_k is eliminated with partial pivoting among them, and the two left
    become the relations carried to knot k + 1 (each scaled to unit size).
    At the goal they fix its jerk and snap (v = a = 0). Every multiplier is
    at most 1 in size: the growth bound of partial pivoting.
    """
    batch, segments = steps.shape
    dim = slopes.shape[-1]
    h = steps
    h2, h3 = h * h, h * h * h
    # Substitution: coefficients on (v, a, j, s)_k -> on (s_k, v, a, j, s)_{k+1}.
    sub = np.zeros((batch, segments, 4, 5))
    sub[:, :, 0, 0] = -h3 / 30.0
    sub[:, :, 0, 2] = -0.5 * h
    sub[:, :, 0, 3] = h2 / 3.0
    sub[:, :, 0, 4] = -11.0 * h3 / 120.0
    sub[:, :, 1, 0] = h2 / 6.0
    sub[:, :, 1, 2] = 1.0
    sub[:, :, 1, 3] = -h
    sub[:, :, 1, 4] = h2 / 3.0
    sub[:, :, 2, 0] = -0.5 * h
    sub[:, :, 2, 3] = 1.0
    sub[:, :, 2, 4] = -0.5 * h
    sub[:, :, 3, 0] = 1.0
    rows3 = np.zeros((batch, segments, 3, 5 + dim))
    rows3[:, :, 2, 0] = -h3 / 120.0
    rows3[:, :, 2, 1] = 1.0
    rows3[:, :, 2, 2] = -0.5 * h
    rows3[:, :, 2, 3] = h2 / 6.0
    rows3[:, :, 2, 4] = -h3 / 30.0
    rows3[:, :, 2, 5:] = slopes
    carry = np.zeros((batch, 2, 4 + dim))
    carry[:, 0, 0] = carry[:, 1, 1] = 1.0
    carry[:, 0, 4:], carry[:, 1, 4:] = v0, a0
    index = np.arange(batch)
    for k in range(segments):
        block = rows3[:, k]
        block[:, :2, :5] = carry[:, :, :4] @ sub[:, k]
        block[:, :2, 5:] = carry[:, :, 4:] - carry[:, :, :1] * slopes[:, k, None]
        pivot = np.argmax(np.abs(block[:, :, 0]), axis=1)
        chosen = block[index, pivot]
        block[index, pivot] = block[:, 0]
        block[:, 0] = chosen
        block[:, 1:] -= (block[:, 1:, :1] / chosen[:, None, :1]) * chosen[:, None]
        carry = block[:, 1:, 1:]
        carry = carry / np.abs(carry[:, :, :4]).max(axis=2, keepdims=True)
    states = np.empty((batch, segments + 1, 4, dim))
    states[:, -1, :2] = 0.0
    states[:, -1, 2:] = np.linalg.solve(carry[:, :, 2:4], carry[:, :, 4:])
    for k in range(segments - 1, -1, -1):
        after = states[:, k + 1]
        pivot_row = rows3[:, k, 0]
        snap = (pivot_row[:, 5:] - np.einsum('bi,bid->bd', pivot_row[:, 1:5], after)) \
            / pivot_row[:, :1]
        terms = sub[:, k, :3, 1:] @ after + sub[:, k, :3, :1] * snap[:, None]
        states[:, k, 0] = terms[:, 0] + slopes[:, k]
        states[:, k, 1:3] = terms[:, 1:]
        states[:, k, 3] = snap
    states[:, 0, 0], states[:, 0, 1] = v0, a0
    return states


def coefficients_from_derivatives(points, states, steps):
    """Per-segment quintic coefficients (normalised time, ascending) from knot states."""
    h = steps[:, None]
    h2 = h * h
    start = states[:-1]
    coefficients = np.empty((len(steps), 6, points.shape[1]))
    coefficients[:, 0] = points[:-1]
    coefficients[:, 1] = start[:, 0] * h
    coefficients[:, 2] = start[:, 1] * (0.5 * h2)
    coefficients[:, 3] = start[:, 2] * (h2 * h / 6.0)
    coefficients[:, 4] = start[:, 3] * (h2 * h2 / 24.0)
    coefficients[:, 5] = (states[1:, 3] - start[:, 3]) * (h2 * h2 / 120.0)
    return coefficients


def costs_from_derivatives(steps, states):
    """
    Integral of the squared jerk for each batch entry, ``(batch,)``.

    On a segment the jerk is ``j + s u + d u^2`` in ``u = t / h`` with
    ``s = s_L h`` and ``d = (s_R - s_L) h / 2``; its squared integral is a
    positive semidefinite form, so the result is never negative.
    """
    h = steps[:, :, None]
    jerk = states[:, :-1, 2]
    slope = states[:, :-1, 3] * h
    curve = (states[:, 1:, 3] - states[:, :-1, 3]) * (0.5 * h)
    density = (jerk * (jerk + slope + (2.0 / 3.0) * curve) + slope * (slope / 3.0 + 0.5 * curve)
               + curve * curve / 5.0)
    return (density.sum(axis=2) * steps).sum(axis=1)


def gradient_from_derivatives(steps, states):
    """Return d cost / d tau_i = 2 pi_i . v_i (Hamiltonian condition), ``(batch, n)``."""
    fifth = (states[:, 1:, 3] - states[:, :-1, 3]) / steps[:, :, None]
    jump = fifth[:, 1:] - fifth[:, :-1]
    return 2.0 * (jump * states[:, 1:-1, 0]).sum(axis=-1)
