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
