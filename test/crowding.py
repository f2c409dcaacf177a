"""Crowded via-point geometry for Hypothesis strategies (shared by the search tests)."""

from hypothesis import assume, strategies as st
import numpy as np

KINDS = ('pair', 'beside start', 'beside goal', 'back and forth')


def crowded_points(draw, dim, n, kinds=KINDS):
    """
    Draw start, ``n`` via points and goal (rows of ``dim``) and how close they crowd.

    Returns ``(points, distance)``: for ``kind`` 'pair' two neighbouring via
    points ``distance`` (1e-5..1e-2) apart, 'beside start' / 'beside goal' a
    via point that close to an end, 'back and forth' via points alternating
    between two places that close, 'ordinary' none. No other two points
    (start and goal aside) are closer than half of ``distance``.
    """
    coordinate = st.floats(-0.5, 0.5, allow_nan=False)
    points = np.array(draw(st.lists(st.lists(coordinate, min_size=dim, max_size=dim),
                                    min_size=n + 2, max_size=n + 2)))
    kind = draw(st.sampled_from(list(kinds)))
    distance = 10.0 ** draw(st.floats(-5.0, -2.0))
    direction = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=dim, max_size=dim)))
    assume(np.linalg.norm(direction) > 0.1)
    offset = distance * direction / np.linalg.norm(direction)
    if kind == 'pair':
        i = draw(st.integers(1, n - 1))
        points[i + 1] = points[i] + offset
    elif kind == 'beside start':
        points[1] = points[0] + offset
    elif kind == 'beside goal':
        points[n] = points[n + 1] + offset
    elif kind == 'back and forth':  # via points alternate between two places
        for i in range(2, n + 1):
            points[i] = points[i - 2] + offset
    apart = np.linalg.norm(points[:, None] - points[None, :], axis=-1)
    np.fill_diagonal(apart, np.inf)
    apart[0, -1] = apart[-1, 0] = np.inf
    assume(apart.min() >= 0.5 * distance)
    return points, distance, apart
