"""
The chapter's closed form for one via point: the tau_1 polynomial and its roots.

No ROS imports; derivations in docs/math.md.
"""

from math import comb

import numpy as np

__all__ = ['tau1_polynomial', 'tau1_polynomial_from_goal', 'tau1_roots']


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
    data = _data(start, goal, np.asarray(via, dtype=float) - start, start_velocity,
                 start_acceleration, duration)
    return _product(_VIA_VELOCITY, _VIA_JUMP, data) / 20.0


def tau1_polynomial_from_goal(start, goal, via, start_velocity=None, start_acceleration=None,
                              duration=1.0):
    """
    Return ``tau1_polynomial`` in ``sigma = 1 - tau``, negated: roots in (0, 1) are 1 - tau_1.

    For a via point beside the goal. There ``via - start`` and ``goal -
    start`` nearly coincide, and ``tau1_polynomial``'s coefficients, each a
    sum of products of the two, cancel to the size of ``|via - goal|^2``:
    the root near 1 is lost (for a via point 1e-6 from the goal of a 1 m
    movement the passage time came out 4e-6 off; 1e-8 from it, no root was
    found). Here the data are ``f`` and ``e = via - goal`` (taken from the
    inputs directly), ``v = f + e`` substituted in V and P, and ``tau = 1 -
    sigma`` in their coefficients, both in exact integer arithmetic: the
    polynomial's low-order coefficients come from ``e`` itself. Negated so
    that, like ``tau1_polynomial``, it is positive at 0 (``20 |e|^2``) and
    negative at 1 (``-20 |via - start|^2``); divided by 20 likewise.
    """
    start = np.asarray(start, dtype=float)
    data = _data(start, goal, np.asarray(via, dtype=float) - np.asarray(goal, dtype=float),
                 start_velocity, start_acceleration, duration)
    return _product(_GOAL_VELOCITY, _GOAL_JUMP, data) / -20.0


def _data(start, goal, second, start_velocity, start_acceleration, duration):
    """Return the columns f = goal - start, ``second``, u = v0 T, w = a0 T^2 (rows: axes)."""
    data = np.zeros((4, start.shape[0]))
    data[0] = np.asarray(goal, dtype=float) - start
    data[1] = second
    if start_velocity is not None:
        data[2] = np.asarray(start_velocity, dtype=float) * duration
    if start_acceleration is not None:
        data[3] = np.asarray(start_acceleration, dtype=float) * duration ** 2
    return data


def _product(velocity_rows, jump_rows, data):
    """Return sum over axes of the product polynomial V(tau) P(tau) (powers ascending)."""
    velocity = velocity_rows @ data
    jump = jump_rows @ data
    product = np.convolve(velocity[:, 0], jump[:, 0])
    for axis in range(1, data.shape[1]):
        product += np.convolve(velocity[:, axis], jump[:, axis])
    return product


# Rows: powers of tau 0..5; columns: f, v, u, w.
_VIA_VELOCITY = np.array([
    [0, 10, 0, 0], [0, -20, -6, 0], [0, 0, 16, -1],
    [20, 0, -12, 3], [-10, 0, 0, -3], [0, 0, 2, 1]], dtype=float)
_VIA_JUMP = np.array([
    [0, 2, 0, 0], [0, 0, -2, 0], [0, 0, 0, -1],
    [-20, 0, 12, 3], [30, 0, -16, -3], [-12, 0, 6, 1]], dtype=float)


def _from_goal(table):
    """Rows: powers of sigma = 1 - tau; columns: f, e = v - f, u, w (exact integers)."""
    reflect = np.array([[comb(k, j) * (-1.0) ** j for k in range(6)] for j in range(6)])
    substitute = np.eye(4)
    substitute[1, 0] = 1.0   # v = f + e
    return reflect @ table @ substitute


_GOAL_VELOCITY = _from_goal(_VIA_VELOCITY)
_GOAL_JUMP = _from_goal(_VIA_JUMP)


def tau1_roots(coefficients):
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
    matrix = np.zeros((degree + 1, degree + 1))
    for k in range(degree + 1):
        for i in range(k + 1):
            matrix[k, i] = comb(k, i) / comb(degree, i)
    return matrix


_BERNSTEIN_9 = _bernstein_matrix(9)
