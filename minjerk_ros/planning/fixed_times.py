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


def one_via_states(steps, points, v0, a0):
    """
    Return knot velocities and accelerations for one via point.

    The velocity-acceleration solve (the 2 x 2 system by Cramer's rule):
    cheaper than knot_derivatives, and as accurate when neither segment is
    short (plan() uses it for one via point with both segments >= 0.05).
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

# The derivative with respect to h of both tables' coefficients (rows of
# _LEFT then of _RIGHT, (8, 4) per segment) is (0, 1, 2h, 3h^2) @ RELATION_RATES.
RELATION_RATES = np.concatenate([_LEFT, _RIGHT], axis=1).reshape(4, 32)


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
    batch, segments = steps.shape
    dim = deltas.shape[1]
    if dense and batch == 1 and segments - 1 <= DENSE_VIA_LIMIT:
        return _dense_single(steps, deltas, v0, a0)
    relations = np.zeros((batch, segments, 4, dim))
    relations[:, :, 3] = deltas[None] / steps[:, :, None]
    start = np.broadcast_to(np.stack([v0, a0])[None], (batch, 2, dim))
    return solve_relations(steps, relations, start, dense)


def curve_derivatives(steps, deltas, v0, a0, dense=False):
    """
    Return ``knot_derivatives`` of one row (plan()'s curve), accurate beside either end.

    The knot-by-knot solves are accurate to round-off next to the knot they
    start from whatever the segment lengths, but a short segment at the far
    end loses digits (the dense solve's cost off by 1.4e-9 for a last
    segment 1e-3 long, 2e-14 for the same segment first). Without ``dense``
    (or beyond DENSE_VIA_LIMIT via points) this is _sweep, which runs from
    both ends and meets between long segments; where two adjacent segments
    are both below CLUSTER_SEGMENT, the pivoted one-ended sweep. The dense
    and the pivoted solve, where the last segment is the shorter, solve the
    movement run backwards in time (t -> T - t: the goal's rest is the
    start, the start's state the end, velocity and jerk change sign): the
    same arithmetic as the mirrored movement, exactly.
    """
    dense = dense and steps.shape[1] - 1 <= DENSE_VIA_LIMIT
    row = steps[0]
    clustered = not dense and bool((np.maximum(row[:-1], row[1:]) < CLUSTER_SEGMENT).any())
    if not (dense or clustered):
        return _in_floats(_sweep, row, deltas, v0, a0)
    if not steps[0, -1] < steps[0, 0]:
        if clustered:
            return _in_floats(_pivoted_sweep, row, deltas, v0, a0)
        return _dense_single(steps, deltas, v0, a0)
    dim = deltas.shape[1]
    backward = np.ascontiguousarray(steps[:, ::-1])
    rest = np.zeros(dim)
    if clustered:
        states = _pivoted_sweep(backward[0], -deltas[::-1] / backward[0, :, None],
                                np.zeros((2, dim)), np.stack([-v0, a0]))[None]
    else:
        states = _dense_single(backward, -deltas[::-1], rest, rest, np.stack([-v0, a0]))
    states = states[:, ::-1].copy()
    states[:, :, 0] = -states[:, :, 0]
    states[:, :, 2] = -states[:, :, 2]
    return states


def solve_relations(steps, relations, start, dense=False):
    """
    Solve the segment relations (the four above) for given right-hand sides.

    ``relations`` ``(batch, n + 1, 4, columns)`` holds each segment's four
    right-hand sides (for the curve: 0, 0, 0 and its slope), ``start``
    ``(batch, 2, columns)`` the start's velocity and acceleration; the goal's
    are zero. Returns the knot states ``(batch, n + 2, 4, columns)``.
    """
    if dense and steps.shape[1] - 1 <= DENSE_VIA_LIMIT:
        return _dense(steps, relations, start)
    return _staircase(steps, relations, start)


# Where two adjacent segments are both shorter than this (normalised),
# curve_derivatives uses the pivoted sweep: three via points along a line 1
# um and 1 us apart at 1 m/s (both segments at the length limit) come out
# of _sweep with the jerk 1.2e-11 of its peak off, of _pivoted_sweep 1.6e-12;
# from 1e-5 apart on _sweep is the more accurate (1e-13 against 8e-13).
CLUSTER_SEGMENT = 4e-6

# Up to this many via points the passage-time search may solve the whole
# system at once (LAPACK, partial pivoting): cheaper for its small batches,
# though a little less accurate than _staircase in extreme cases (relative
# errors up to ~1e-12 instead of ~1e-14), which the search does not resolve.
DENSE_VIA_LIMIT = 12


def _dense(steps, relations, start, inverse=None):
    """
    All segment relations as one (4n + 4)-square system per row of ``steps``.

    With ``inverse`` (from _dense_inverse) the system is not factorised again.
    """
    batch, segments = steps.shape
    columns = relations.shape[-1]
    size = 4 * segments
    rhs = relations.copy()
    # The start's known velocity and acceleration (columns v, a of _LEFT).
    first = steps[:, 0, None]
    v0, a0 = start[:, 0], start[:, 1]
    rhs[:, 0, 1] += a0
    rhs[:, 0, 2] += v0 + first * a0
    rhs[:, 0, 3] -= v0 + 0.5 * first * a0
    rhs = rhs.reshape(batch, size, columns)
    if inverse is None:
        unknowns = np.linalg.solve(_dense_matrix(steps), rhs)
    else:
        unknowns = inverse @ rhs
    states = np.empty((batch, segments + 1, 4, columns))
    states[:, 0, :2] = start
    flat_states = states.reshape(batch, -1, columns)
    flat_states[:, 2:-4] = unknowns[:, :-2]
    flat_states[:, -2:] = unknowns[:, -2:]
    states[:, -1, :2] = 0.0
    return states


def _dense_single(steps, deltas, v0, a0, end=None):
    """
    ``_dense`` for one row of ``steps`` (plan()'s case), with fewer numpy calls.

    The same right-hand sides, the same LAPACK solve and the same states bit
    for bit (test_plan_fast_paths.py compares the two). ``end``: the last
    knot's velocity and acceleration ``(2, dim)`` if not at rest (a movement
    run backwards, curve_derivatives).
    """
    segments = steps.shape[1]
    dim = deltas.shape[1]
    rhs = np.zeros((segments, 4, dim))
    rhs[:, 3] = deltas / steps[0, :, None]
    first = steps[0, 0]
    rhs[0, 1] += a0
    rhs[0, 2] += v0 + first * a0
    rhs[0, 3] -= v0 + 0.5 * first * a0
    if end is not None:   # (the last knot's v and a: columns of _RIGHT's rows 2 and 1)
        rhs[-1, 2] -= end[0]
        rhs[-1, 1] -= end[1]
    unknowns = np.linalg.solve(_dense_matrix(steps)[0], rhs.reshape(4 * segments, dim))
    states = np.empty((1, segments + 1, 4, dim))
    flat_states = states.reshape(-1, dim)
    flat_states[0] = v0
    flat_states[1] = a0
    flat_states[2:-4] = unknowns[:-2]
    flat_states[-4:-2] = 0.0 if end is None else end
    flat_states[-2:] = unknowns[-2:]
    return states


def _dense_matrix(steps):
    batch, segments = steps.shape
    size = 4 * segments
    flat, segment, power, value = _dense_pattern(segments)
    matrix = np.zeros((batch, size * size))
    matrix[:, flat] = (steps[:, segment] ** power) * value
    return matrix.reshape(batch, size, size)


def dense_inverse(steps):
    """Return the inverses of the dense systems of rows of segment lengths ``steps``."""
    return np.linalg.inv(_dense_matrix(steps))


def dense_derivatives(steps, deltas, v0, a0):
    """
    Return ``knot_derivatives`` by the dense solve, and the dense system's inverses.

    For few via points (the passage-time search): the inverse is reused for
    the sensitivities (``state_sensitivities(..., inverse=...)``).
    """
    batch, segments = steps.shape
    dim = deltas.shape[1]
    inverse = np.linalg.inv(_dense_matrix(steps))
    relations = np.zeros((batch, segments, 4, dim))
    relations[:, :, 3] = deltas[None] / steps[:, :, None]
    start = np.broadcast_to(np.stack([v0, a0])[None], (batch, 2, dim))
    return _dense(steps, relations, start, inverse), inverse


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


def _staircase(steps, relations, start, diagonal=None, end=None):
    """
    Eliminate the segment relations knot by knot: O(n), vectorised over the batch.

    With ``diagonal`` ``(batch, n + 1, 4, dim)`` (``relations`` and ``start``
    then unused, the start's right-hand sides zero) the right-hand sides are
    block diagonal, segment k's in columns k * dim to (k + 1) * dim: the
    sensitivities' case. The zeros are then never formed or eliminated (knot
    k's carried relations have no entries beyond column (k + 1) * dim yet).

    The relations of a segment solved for its left knot (exact, by the same
    Taylor identities read backwards; r1..r4 the right-hand sides of the
    four relations, for the curve 0, 0, 0 and the slope)::

        j_L = j_R - h (s_L + s_R) / 2                              - r1
        a_L = a_R - h j_R + h^2 (s_L + 2 s_R) / 6                  + h r1 - r2
        v_L = -h a_R / 2 + h^2 j_R / 3 - h^3 (4 s_L + 11 s_R) / 120
              + r4 + h r2 / 2 - h^2 r1 / 3

    and the one left over, on the right knot and s_L::

        v_R - h a_R / 2 + h^2 j_R / 6 - h^3 (s_L + 4 s_R) / 120
            = r3 + r4 - h r2 / 2 + h^2 r1 / 6

    Two relations on knot k are carried in (at the start v = v0, a = a0);
    substituting the first three leaves three relations in (s_k, knot k + 1);
    s_k is eliminated with partial pivoting among them, and the two left
    become the relations carried to knot k + 1 (each scaled to unit size).
    At the goal they fix its jerk and snap (v = a = 0, or ``end`` ``(batch,
    2, columns)``). Every multiplier is at most 1 in size: the growth bound
    of partial pivoting.
    """
    batch, segments = steps.shape
    if diagonal is None:
        columns = relations.shape[-1]
        fill = None
    else:
        fill = diagonal.shape[-1]
        columns = segments * fill
        relations = diagonal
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
    r1, r2, r3, r4 = (relations[:, :, i] for i in range(4))
    hh, hh2 = h[:, :, None], h2[:, :, None]
    compact = np.empty((batch, segments, 4, relations.shape[-1]))
    compact[:, :, 0] = r4 + 0.5 * hh * r2 - hh2 * r1 / 3.0    # right-hand parts of v_L,
    compact[:, :, 1] = hh * r1 - r2                            # a_L, j_L
    compact[:, :, 2] = -r1
    compact[:, :, 3] = r3 + r4 - 0.5 * hh * r2 + hh2 * r1 / 6.0   # the one left over
    rows3 = np.zeros((batch, segments, 3, 5 + columns))
    rows3[:, :, 2, 0] = -h3 / 120.0
    rows3[:, :, 2, 1] = 1.0
    rows3[:, :, 2, 2] = -0.5 * h
    rows3[:, :, 2, 3] = h2 / 6.0
    rows3[:, :, 2, 4] = -h3 / 30.0
    carry = np.zeros((batch, 2, 4 + columns))
    carry[:, 0, 0] = carry[:, 1, 1] = 1.0
    known = compact[:, :, :3]
    if fill is None:
        rows3[:, :, 2, 5:] = compact[:, :, 3]
        carry[:, :, 4:] = start
    else:
        own = np.arange(segments)
        leftover = rows3[:, :, 2, 5:].reshape(batch, segments, segments, fill)   # a view
        leftover[:, own, own] = compact[:, :, 3]
    index = np.arange(batch)[:, None]
    augmented = None
    if fill is None and columns <= 8:
        # Few columns: carry @ [[sub, -known], [0, I]] gives both parts at once.
        augmented = np.zeros((batch, segments, 4 + columns, 5 + columns))
        augmented[:, :, :4, :5] = sub
        augmented[:, :, :3, 5:] = -known
        augmented[:, :, np.arange(4, 4 + columns), np.arange(5, 5 + columns)] = 1.0
    sub_v = np.ascontiguousarray(sub[:, :, :3, 1:])      # on (v, a, j, s)_(k+1)
    sub_s = np.ascontiguousarray(sub[:, :, :3, :1])      # on s_k
    for k in range(segments):
        wide = columns if fill is None else (k + 1) * fill   # columns not yet all zero
        block = rows3[:, k, :, :5 + wide]
        # (matmul on stacks of tiny matrices, no einsum dispatch: this loop's
        # cost is the number of numpy calls, not the arithmetic)
        if augmented is not None:   # [coefficients | right-hand sides] in one product
            block[:, :2] = carry @ augmented[:, k]
        else:
            block[:, :2, :5] = carry[:, :, :4] @ sub[:, k]
        if fill is None:
            if augmented is None:
                block[:, :2, 5:] = carry[:, :, 4:] - carry[:, :, :3] @ known[:, k]
        else:   # (segment k's right-hand sides: its own columns only)
            block[:, :2, 5:] = carry[:, :, 4:4 + wide]
            block[:, :2, 5 + wide - fill:] -= carry[:, :, :3] @ known[:, k]
        # Partial pivoting: the row with the largest coefficient on s_k first.
        block = block[index, _PIVOT_ORDER[np.abs(block[:, :, 0]).argmax(1)]]
        rows3[:, k, :, :5 + wide] = block
        eliminated = block[:, 1:, 1:] - (block[:, 1:, :1] / block[:, :1, :1]) * block[:, :1, 1:]
        if k % 4 == 3 or k == segments - 1:
            # Unit-size rows (every few knots suffice against under/overflow:
            # the elimination itself is invariant to row scaling).
            eliminated /= np.abs(eliminated[:, :, :4]).max(axis=2, keepdims=True)
        if fill is None:
            carry = eliminated
        else:
            carry[:, :, :4 + wide] = eliminated
    # Back-substitution: each knot's state is an affine map of the next one's
    # and of its pivot row's right-hand side r_k (which gives s_k):
    # x_k = F_k [x_(k+1); r_k] + (known parts), F_k assembled for all knots
    # at once; r_k is stored beside x_(k+1), so the loop does one product.
    buffer = np.empty((batch, segments + 1, 5, columns))
    pivot_rows = rows3[:, :, 0]                                  # (b, k, 5 + columns)
    buffer[:, 1:, 4] = pivot_rows[:, :, 5:] / pivot_rows[:, :, :1]
    on_next = -pivot_rows[:, :, None, 1:5] / pivot_rows[:, :, None, :1]   # s_k on x_(k+1)
    maps = np.empty((batch, segments, 4, 5))
    maps[:, :, :3, :4] = sub_v + sub_s * on_next
    maps[:, :, :3, 4:] = sub_s
    maps[:, :, 3:, :4] = on_next
    maps[:, :, 3, 4] = 1.0
    if end is None:
        buffer[:, -1, :2] = 0.0
        buffer[:, -1, 2:4] = np.linalg.solve(carry[:, :, 2:4], carry[:, :, 4:])
    else:
        buffer[:, -1, :2] = end
        buffer[:, -1, 2:4] = np.linalg.solve(carry[:, :, 2:4],
                                             carry[:, :, 4:] - carry[:, :, :2] @ end)
    for k in range(segments - 1, -1, -1):
        buffer[:, k, :4] = maps[:, k] @ buffer[:, k + 1]
        if fill is None:
            buffer[:, k, :3] += known[:, k]
        else:
            buffer[:, k, :3, k * fill:(k + 1) * fill] += known[:, k]
    states = buffer[:, :, :4]
    states[:, 0, :2] = 0.0 if fill else start
    return states


def _sweep(steps, slopes, start, end=None):
    """
    Solve the curve's segment relations for one row: two Riccati sweeps in Python floats.

    ``steps`` ``(n + 1,)``, ``slopes`` ``(n + 1, dim)`` (each segment's
    position difference over its length), ``start`` ``(2, dim)`` the first
    knot's velocity and acceleration, ``end`` the last knot's (None: at
    rest). Returns the knot states ``(n + 2, 4, dim)``, as _staircase.

    Everything on one side of a knot (the end state there, the via points)
    fixes the knot's velocity and acceleration as an affine function of its
    jerk and snap (_riccati). One sweep runs from the start, one from the
    goal (the movement run backwards, where velocity and jerk change sign)
    to the interior knot whose shorter neighbouring segment is longest;
    there the two relations give its jerk and snap (a 2 x 2 solve), and
    each side is back-substituted from it. Each sweep is accurate to
    round-off next to where it starts, and a short segment at the far end
    of a single sweep costs digits (the last
    knot's 2 x 2 solve is then nearly singular): meeting between long
    segments keeps every short segment near the start of its sweep. A numpy
    call costs as much as a hundred float operations on these few numbers,
    so the sweeps run on Python floats: the coefficients once (they depend
    on the segment lengths only), then each axis's right-hand sides and
    back-substitution.
    """
    segments = steps.shape[0]
    dim = slopes.shape[1]
    ends = np.zeros((2, dim)) if end is None else end
    shorter = np.minimum(steps[:-1], steps[1:])
    meet = int(shorter.argmax()) + 1 if segments > 1 else segments
    # The substitution's coefficients per segment (see _riccati), for both sweeps.
    h2 = steps * steps
    h3 = h2 * steps
    table = list(zip((h3 / -30.0).tolist(), (-0.5 * steps).tolist(), (h2 / 3.0).tolist(),
                     (h3 * (-11.0 / 120.0)).tolist(), (h2 / 6.0).tolist(), (-steps).tolist(),
                     (h3 / -120.0).tolist()))
    left, left_back, (alpha, beta, gamma, delta) = _riccati(table[:meet])
    right, right_back, (r_alpha, r_beta, r_gamma, r_delta) = _riccati(table[:meet - 1:-1])
    # Run backwards (velocity and jerk change sign) the right side's relation
    # is (v, a) = P X P (j, s) + P r, P = diag(-1, 1).
    final = (alpha - r_alpha, beta + r_beta, gamma + r_gamma, delta - r_delta)
    forward = slopes[:meet].T.tolist()
    backward = (-slopes[:meet - 1:-1]).T.tolist()
    starts = start.T.tolist()
    goals = (ends.T * [-1.0, 1.0]).tolist()
    values = []
    for axis in range(dim):
        kept, rho, tau = _right_hand_sides(left, forward[axis], starts[axis])
        kept_, rho_, tau_ = _right_hand_sides(right, backward[axis], goals[axis])
        j, s = _solve2(final, -rho_ - rho, tau_ - tau)
        # The velocity and acceleration from the side whose terms in the
        # (possibly large) jerk and snap are the smaller: the side of the
        # shorter segment, whose coefficients are the smaller.
        if abs(alpha * j) + abs(beta * s) <= abs(r_alpha * j) + abs(r_beta * s):
            v = alpha * j + beta * s + rho
        else:
            v = r_alpha * j - r_beta * s - rho_
        if abs(gamma * j) + abs(delta * s) <= abs(r_gamma * j) + abs(r_delta * s):
            a = gamma * j + delta * s + tau
        else:
            a = r_delta * s - r_gamma * j + tau_
        # Per axis the knots' (v, a, j, s): the left side's from the meeting
        # knot back to the start, then the right side's (run backwards) after
        # the meeting knot.
        values += _back_substitute(left_back, kept, v, a, j, s)
        values += _back_substitute(right_back, kept_, -v, a, -j, s)[4:]
    # (A flat list of floats converts several times faster than nested ones.)
    states = np.fromiter(values, float, len(values)).reshape(dim, segments + 1, 4)
    states[:, :meet + 1] = states[:, meet::-1].copy()
    states[:, meet + 1:, 0::2] *= -1.0   # velocity and jerk, run backwards
    states[:, 0, :2] = start.T
    states[:, -1, :2] = ends.T
    return states.transpose(1, 2, 0)


def _riccati(table):
    """
    Return a sweep's per-knot records and its last knot's (alpha, beta, gamma, delta).

    Two record lists, each holding what one later loop unpacks: for the
    right-hand sides (inverse, e2, s2, l0), for the back-substitution
    (alpha, beta, gamma, delta, sj, ss, s2).

    ``table`` holds per segment, in the sweep's order, the coefficients of
    the substitution (below).

    Everything left of knot k (the start's state, the via points) fixes its
    velocity and acceleration as an affine function of its jerk and snap::

        v_k = alpha_k j_k + beta_k s_k + rho_k
        a_k = gamma_k j_k + delta_k s_k + tau_k

    (alpha..delta shared by the axes, rho and tau per axis; at the start
    the four are zero and rho, tau = v0, a0). The left part with its end's
    jerk and snap prescribed is a well-posed minimum-jerk problem (they are
    the natural boundary conditions of a free velocity and acceleration),
    and the coefficients are small, of the orders of h^2, h^3, h and h^2.
    Segment k (length h; its relations solved for its left knot, as in
    _staircase) gives ``(v, a, j)_k`` in terms of ``s_k`` and knot k + 1,
    and a fourth relation fixing ``v_(k+1)``; substituting into the two
    above and eliminating ``a_(k+1)`` leaves ``s_k = sj j_(k+1) + ss
    s_(k+1) + sr`` (one division per knot, no pivoting: this is the
    elimination of the positive definite velocity-acceleration system
    knot by knot, with the jerk and snap kept as unknowns), and then
    ``a_(k+1)``, ``v_(k+1)`` give knot k + 1's coefficients.
    """
    # The substitution (see _staircase's sub): v_k on (s_k, a', j', s') is
    # (-h^3/30, -h/2, h^2/3, -11 h^3/120) plus the slope, a_k is (h^2/6, 1,
    # -h, h^2/3), j_k (-h/2, 1 on j', -h/2); the relation left over is
    # (-h^3/120, 1, -h/2, h^2/6, -h^3/30) on (s_k, v', a', j', s') = slope.
    records = []     # for the right-hand sides
    record = records.append
    backward = []    # for the back-substitution
    back = backward.append
    alpha = beta = gamma = delta = 0.0
    for s0, s2, s3, s4, a0, a3, l0 in table:
        # The carried relations after the substitution, on (s_k, a', j', s'):
        # e1 s_k - h/2 a' + f1 j' + g1 s' = rho - slope, e2 s_k + a' + f2 j'
        # + g2 s' = tau.
        e1 = s0 - alpha * s2 - beta
        f1 = s3 - alpha
        g1 = s4 - alpha * s2
        e2 = a0 - gamma * s2 - delta
        f2 = a3 - gamma
        g2 = s3 - gamma * s2
        inverse = 1.0 / (e1 - s2 * e2)
        sj = (s2 * f2 - f1) * inverse
        ss = (s2 * g2 - g1) * inverse
        record((inverse, e2, s2, l0))
        back((alpha, beta, gamma, delta, sj, ss, s2))
        gamma = -e2 * sj - f2
        delta = -e2 * ss - g2
        alpha = -l0 * sj - s2 * gamma - a0
        beta = -l0 * ss - s2 * delta - s0
    return records, backward, (alpha, beta, gamma, delta)


def _right_hand_sides(records, slopes, start):
    """Return one axis's per-knot (rho, tau, sr) of a sweep and the last knot's rho, tau."""
    rho, tau = start
    kept = []
    keep = kept.append
    for (inverse, e2, s2, l0), slope in zip(records, slopes):
        sr = (rho - slope - s2 * tau) * inverse
        keep((rho, tau, sr))
        tau = tau - e2 * sr
        rho = slope - l0 * sr - s2 * tau
    return kept, rho, tau


def _back_substitute(records, kept, v, a, j, s):
    """Return one axis's knot states, from the sweep's end back, as a flat list of (v, a, j, s)."""
    out = [v, a, j, s]
    for (alpha, beta, gamma, delta, sj, ss, s2), (rho, tau, sr) in zip(
            reversed(records), reversed(kept)):
        s_new = sj * j + ss * s + sr
        j = s2 * s_new + j + s2 * s
        s = s_new
        out += (alpha * j + beta * s + rho, gamma * j + delta * s + tau, j, s)
    return out


def _solve2(matrix, x, y):
    """Solve ``[[m0, m1], [m2, m3]] (j, s) = (x, y)`` by partial pivoting."""
    m0, m1, m2, m3 = matrix
    if abs(m2) > abs(m0):
        ratio = m0 / m2
        s = (x - ratio * y) / (m1 - ratio * m3)
        return (y - m3 * s) / m2, s
    ratio = m2 / m0
    s = (y - ratio * x) / (m3 - ratio * m1)
    return (x - m1 * s) / m0, s


def _in_floats(sweep, row, deltas, v0, a0):
    """Run a Python-float sweep; NaN where its arithmetic fails (plan() then refuses)."""
    with np.errstate(divide='ignore', over='ignore', invalid='ignore'):
        slopes = deltas / row[:, None]
    try:
        return sweep(row, slopes, np.stack([v0, a0]))[None]
    except (ZeroDivisionError, OverflowError):  # (numpy would give inf or NaN)
        return np.full((1, row.shape[0] + 1, 4, deltas.shape[1]), np.nan)


def _pivoted_sweep(steps, slopes, start, end=None):
    """
    Return ``_staircase``'s states for one row and the curve's right-hand sides, in Python floats.

    ``steps`` ``(n + 1,)``, ``slopes`` ``(n + 1, dim)`` (each segment's
    position difference over its length), ``start`` ``(2, dim)`` the first
    knot's velocity and acceleration, ``end`` the last knot's (None: at
    rest). Returns the knot states ``(n + 2, 4, dim)``.

    The same elimination as _staircase (each segment's relations solved for
    its left knot, the left knot's snap eliminated by partial pivoting among
    the three relations left, two carried on, scaled to unit size every few
    knots) with the curve's right-hand sides (0, 0, 0, slope), hence the
    same error bound; in Python floats, as _sweep. curve_derivatives uses it
    for clusters of segments at the length limit (see CLUSTER_SEGMENT).
    """
    segments = steps.shape[0]
    h2 = steps * steps
    h3 = h2 * steps
    # The substitution (see _staircase's sub): v_k on (s_k, a', j', s') is
    # (-h^3/30, -h/2, h^2/3, -11 h^3/120) plus the slope, a_k is (h^2/6, 1,
    # -h, h^2/3), j_k (-h/2, 1 on j', -h/2); the relation left over is
    # (-h^3/120, 1, -h/2, h^2/6, -h^3/30) on (s_k, v', a', j', s') = slope.
    c30 = (h3 / -30.0).tolist()
    half = (-0.5 * steps).tolist()
    third = (h2 / 3.0).tolist()
    c120 = (h3 * (-11.0 / 120.0)).tolist()
    sixth = (h2 / 6.0).tolist()
    minus = (-steps).tolist()
    left0 = (h3 / -120.0).tolist()
    # Rows scaled to unit size every few knots, against under- and overflow
    # (the elimination is invariant to row scaling).
    rescale = [k % 4 == 3 for k in range(segments)]
    rescale[-1] = True
    forward = []    # per knot: pivot row, multipliers, scales, v coefficients
    backward = []   # per knot: s_k on knot k + 1's state
    pv, pa, pj, ps = 1.0, 0.0, 0.0, 0.0   # the two carried rows on (v, a, j, s)_k
    qv, qa, qj, qs = 0.0, 1.0, 0.0, 0.0
    for s0, s2, s3, s4, a0, a3, l0, scaled in zip(
            c30, half, third, c120, sixth, minus, left0, rescale):
        # Substituted rows on (s_k, v', a', j', s'); v' has coefficient 0 in both.
        p0 = pv * s0 + pa * a0 + pj * s2 + ps
        p2 = pv * s2 + pa
        p3 = pv * s3 + pa * a3 + pj
        p4 = pv * s4 + pa * s3 + pj * s2
        q0 = qv * s0 + qa * a0 + qj * s2 + qs
        q2 = qv * s2 + qa
        q3 = qv * s3 + qa * a3 + qj
        q4 = qv * s4 + qa * s3 + qj * s2
        # Partial pivoting on s_k (ties to the first row, as numpy's argmax;
        # squares order as the magnitudes do, the rows being of unit size).
        size_p = p0 * p0
        size_q = q0 * q0
        size_l = l0 * l0
        old_p, old_q = pv, qv
        if size_p >= size_q and size_p >= size_l:
            pivot, top, other = 0, (p0, p2, p3, p4), (q0, q2, q3, q4)
        elif size_q >= size_l:
            pivot, top, other = 1, (q0, q2, q3, q4), (p0, p2, p3, p4)
        else:
            pivot = 2
        if pivot < 2:  # row p or row q, the same elimination with the two swapped
            t0, t2, t3, t4 = top
            o0, o2, o3, o4 = other
            inverse = 1.0 / t0
            m1 = o0 * inverse
            m2 = l0 * inverse
            backward.append((0.0, -t2 * inverse, -t3 * inverse, -t4 * inverse))
            pv = 0.0
            pa = o2 - m1 * t2
            pj = o3 - m1 * t3
            ps = o4 - m1 * t4
            qv = 1.0
            qa = s2 - m2 * t2
            qj = a0 - m2 * t3
            qs = s0 - m2 * t4
        else:
            pivot, inverse = 2, 1.0 / l0
            m1 = p0 * inverse
            m2 = q0 * inverse
            backward.append((-inverse, -s2 * inverse, -a0 * inverse, -s0 * inverse))
            pv = -m1
            pa = p2 - m1 * s2
            pj = p3 - m1 * a0
            ps = p4 - m1 * s0
            qv = -m2
            qa = q2 - m2 * s2
            qj = q3 - m2 * a0
            qs = q4 - m2 * s0
        if scaled:
            g1 = 1.0 / max(abs(pv), abs(pa), abs(pj), abs(ps))
            g2 = 1.0 / max(abs(qv), abs(qa), abs(qj), abs(qs))
            pv *= g1
            pa *= g1
            pj *= g1
            ps *= g1
            qv *= g2
            qa *= g2
            qj *= g2
            qs *= g2
        else:
            g1 = g2 = 1.0
        forward.append((pivot, m1, m2, g1, g2, old_p, old_q, inverse))
    # The last knot's jerk and snap from the two rows carried there (its
    # velocity and acceleration known): a 2 x 2 solve with partial pivoting.
    swap = abs(qj) > abs(pj)
    if swap:
        pv, pa, pj, ps, qv, qa, qj, qs = qv, qa, qj, qs, pv, pa, pj, ps
    ratio = qj / pj
    remaining = qs - ratio * ps
    dim = slopes.shape[1]
    ends = np.zeros((2, dim)) if end is None else end
    backward = list(zip(backward[::-1], c30[::-1], half[::-1], third[::-1], c120[::-1],
                        sixth[::-1], minus[::-1]))
    states = np.empty((dim, segments + 1, 4))
    for axis in range(dim):
        slope = slopes[:, axis].tolist()
        rp, rq = start[:, axis].tolist()
        pivot_rhs = []
        for (pivot, m1, m2, g1, g2, old_p, old_q, inverse), sl in zip(forward, slope):
            xp = rp - old_p * sl
            xq = rq - old_q * sl
            if pivot == 0:
                rp = (xq - m1 * xp) * g1
                rq = (sl - m2 * xp) * g2
                pivot_rhs.append(xp * inverse)
            elif pivot == 1:
                rp = (xp - m1 * xq) * g1
                rq = (sl - m2 * xq) * g2
                pivot_rhs.append(xq * inverse)
            else:
                rp = (xp - m1 * sl) * g1
                rq = (xq - m2 * sl) * g2
                pivot_rhs.append(sl * inverse)
        v, a = ends[:, axis].tolist()
        if swap:
            rp, rq = rq, rp
        rp -= pv * v + pa * a
        rq -= qv * v + qa * a
        s = (rq - ratio * rp) / remaining
        j = (rp - ps * s) / pj
        out = [(v, a, j, s)]
        pivot_rhs.reverse()
        slope.reverse()
        for ((ov, oa, oj, os_), s0, s2, s3, s4, a0, a3), r, sl in zip(backward, pivot_rhs, slope):
            s_new = r + ov * v + oa * a + oj * j + os_ * s
            v, a, j, s = (s0 * s_new + s2 * a + s3 * j + s4 * s + sl,
                          a0 * s_new + a + a3 * j + s3 * s,
                          s2 * s_new + j + s2 * s, s_new)
            out.append((v, a, j, s))
        out.reverse()
        states[axis] = out
    states[:, 0, :2] = start.T
    return states.transpose(1, 2, 0)


# Row orders that put row p first, the others after it in order.
_PIVOT_ORDER = np.array([[0, 1, 2], [1, 0, 2], [2, 0, 1]])


def state_sensitivities(steps, deltas, states, dense=False, inverse=None):
    """
    Return the derivatives of the knot states with respect to each segment length.

    Differentiating the relations ``M(h) x = b(h)`` gives
    ``M dx/dh_k = db/dh_k - (dM/dh_k) x``, nonzero only in segment k's four
    rows: one more solve with the same matrix and (n + 1) * dim right-hand
    sides. Returns ``(batch, n + 2, 4, n + 1, dim)``: [b, knot, order, k, axis].
    """
    batch, segments = steps.shape
    dim = deltas.shape[1]
    # d/dh of h^p: p h^(p - 1)
    h = steps[:, :, None]
    rates = np.concatenate([np.zeros_like(h), np.ones_like(h), 2.0 * h, 3.0 * h * h],
                           axis=2).reshape(-1, 4)
    d_left = (rates @ _LEFT.reshape(4, 16)).reshape(batch, segments, 4, 4)
    d_right = (rates @ _RIGHT.reshape(4, 16)).reshape(batch, segments, 4, 4)
    own = -(d_left @ states[:, :-1] + d_right @ states[:, 1:])            # (b, k, 4, dim)
    own[:, :, 3] -= deltas[None] / (steps * steps)[:, :, None]
    if inverse is None and not (dense and segments - 1 <= DENSE_VIA_LIMIT):
        solution = _staircase(steps, None, None, diagonal=own)
        return solution.reshape(batch, segments + 1, 4, segments, dim)
    relations = np.zeros((batch, segments, 4, segments, dim))
    index = np.arange(segments)
    relations[:, index, :, index, :] = np.moveaxis(own, 1, 0)
    relations = relations.reshape(batch, segments, 4, -1)
    start = np.zeros((batch, 2, segments * dim))
    if inverse is not None:
        solution = _dense(steps, relations, start, inverse)
    else:
        solution = solve_relations(steps, relations, start, dense)
    return solution.reshape(batch, segments + 1, 4, segments, dim)


def cost_hessian(steps, states, sensitivities):
    """
    d^2 cost / d tau_i d tau_j ``(batch, n, n)`` from the states and their sensitivities.

    The gradient is ``g_i = 2 pi_i . v_i`` with ``pi_i = d5_i - d5_(i-1)`` and
    ``d5_k = (s_(k+1) - s_k) / h_k``; differentiate with respect to every
    h_k, then ``d/dtau_j = d/dh_(j-1) - d/dh_j``.
    """
    h = steps[:, :, None]
    snap, d_snap = states[:, :, 3], sensitivities[:, :, 3]   # [b, knot, axis], [b, knot, k, axis]
    fifth = (snap[:, 1:] - snap[:, :-1]) / h                              # (b, k, dim)
    d_fifth = (d_snap[:, 1:] - d_snap[:, :-1]) / h[:, :, :, None]         # (b, m, k, dim)
    segments = steps.shape[1]
    index = np.arange(segments)
    d_fifth[:, index, index] -= fifth / h
    jump, d_jump = fifth[:, 1:] - fifth[:, :-1], d_fifth[:, 1:] - d_fifth[:, :-1]
    velocity, d_velocity = states[:, 1:-1, 0], sensitivities[:, 1:-1, 0]
    by_gap = 2.0 * (np.einsum('bikd,bid->bik', d_jump, velocity)
                    + np.einsum('bid,bikd->bik', jump, d_velocity))       # (b, i, k)
    hessian = by_gap[:, :, :-1] - by_gap[:, :, 1:]
    return 0.5 * (hessian + np.swapaxes(hessian, 1, 2))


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


def screen_costs(steps, deltas, v0, a0):
    """
    Return costs ``(batch,)`` and via-point velocities ``(batch, n, dim)`` for a screen.

    By the velocity-acceleration solve, for the passage-time search's screen
    of many candidate timings: the unknowns
    are only the velocity and acceleration at each via point (a 2n-square
    symmetric positive definite system per row instead of the 4(n + 1)-square
    one of ``dense_derivatives``), assembled and solved with a few batched
    operations, and the cost is summed over segments from each segment's jerk
    coefficients (each segment's cost a sum of squares). That system's
    condition grows as the shortest segment shrinks, so the search uses it
    only where every segment is at least SCREEN_SEGMENT long; it is not the
    curve's solver.
    """
    batch, segments = steps.shape
    size = 2 * (segments - 1)
    system, jerks, width = _screen_pattern(segments)
    known = np.concatenate([deltas, v0[None], a0[None]])
    dim = known.shape[1]
    # Rows last (each coefficient a contiguous vector over the batch). Each
    # row's [K | G known] is linear in h^-5 .. h^-1 of each segment.
    pattern = np.concatenate([system[:, :, :size], system[:, :, size:] @ known], axis=2)
    inverse = 1.0 / steps.T                                           # (k, b)
    inverse2 = inverse * inverse
    inverse3 = inverse2 * inverse
    powers = np.stack([inverse3 * inverse2, inverse2 * inverse2, inverse3, inverse2, inverse],
                      axis=1).reshape(5 * segments, batch)
    augmented = (pattern.reshape(len(pattern), -1).T @ powers).reshape(size, size + dim, batch)
    # Gaussian elimination without pivoting (the matrix is positive definite).
    for i in range(size - 1):
        factor = augmented[i + 1:, i] / augmented[i, i]
        augmented[i + 1:, i + 1:] -= factor[:, None] * augmented[i, None, i + 1:]
    unknown = np.empty((size, dim, batch))
    for i in range(size - 1, -1, -1):
        row = augmented[i]
        total = row[size:].copy()
        for j in range(i + 1, size):
            total += row[j] * unknown[j]
        unknown[i] = total / -row[i]
    # Scaled jerk coefficients of every segment (L^T of the jerk Gram matrix
    # times c3..c5, over h^2.5): the cost is their sum of squares.
    root = np.sqrt(inverse)
    root3 = root * inverse
    half = np.stack([root3 * inverse, root3, root], axis=1).reshape(3 * segments, batch)
    matrix = (jerks.T @ half).reshape(3 * segments, width, batch)
    scaled = np.einsum('rcb,cdb->rdb', matrix[:, :size], unknown) + np.einsum(
        'rcb,cd->rdb', matrix[:, size:], known)
    cost = (scaled * scaled).sum(axis=(0, 1))
    return cost, np.moveaxis(unknown[0::2], 2, 0)


@lru_cache(maxsize=16)
def _screen_pattern(segments):
    """
    Return the screen's assembly tables for ``segments`` segments.

    Values of a row: the unknowns (v_1, a_1, ..., v_n, a_n), then the known
    deltas, v0 and a0. Segment k's ends (delta, v_L, a_L, v_R, a_R) are
    value indices ``ends[k]`` (-1: the goal's zero velocity and
    acceleration). Its cost is ``y^T C y``, C[i, j] = SEGMENT_COST entry times
    h^(e_i + e_j - 5), e = (0, 1, 2, 1, 2); its scaled jerk coefficients
    ``L^T J diag(h^(e - 2.5)) y`` (J the jerk rows of QUINTIC, L L^T =
    JERK_GRAM). Returns the system table ``(5 k, 2n, values)`` (coefficient
    of h^-(5 - p) of segment k in row p + 5 k), the jerk table ``(3 k, 3 k *
    values)`` (of h^-(2.5 - p)) and the number of values.
    """
    n = segments - 1
    size = 2 * n
    width = size + segments + 2
    ends = np.empty((segments, 5), dtype=int)
    for k in range(segments):
        left = [width - 2, width - 1] if k == 0 else [2 * (k - 1), 2 * (k - 1) + 1]
        right = [-1, -1] if k == segments - 1 else [2 * k, 2 * k + 1]
        ends[k] = [size + k] + left + right
    exponent = np.array([0, 1, 2, 1, 2])
    order = [3, 1, 2, 4, 5]   # (p_R = delta, v_L, a_L, v_R, a_R); p_L = 0
    cost = SEGMENT_COST[np.ix_(order, order)]
    system = np.zeros((5 * segments, size, width))
    for k in range(segments):
        for i in range(5):
            if not 0 <= ends[k, i] < size:
                continue   # only the unknowns' rows
            for j in range(5):
                if ends[k, j] < 0:
                    continue
                power = exponent[i] + exponent[j]          # h^(power - 5)
                system[5 * k + power, ends[k, i], ends[k, j]] += cost[i, j]
    factor = np.linalg.cholesky(JERK_GRAM).T @ QUINTIC[3:, order]  # (3, 5)
    jerks = np.zeros((3 * segments, 3 * segments, width))
    for k in range(segments):
        for j in range(5):
            if ends[k, j] < 0:
                continue
            jerks[3 * k + exponent[j], 3 * k:3 * k + 3, ends[k, j]] += factor[:, j]
    jerks = jerks.reshape(3 * segments, -1)
    for array in (system, jerks):
        array.flags.writeable = False
    return system, jerks, width
