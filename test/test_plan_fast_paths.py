"""
plan()'s shortcuts for a single request against the general code.

``fixed_times._dense_single`` is the dense solve of ``fixed_times._dense``
for one row of segment lengths with fewer numpy calls: it must give the same
states bit for bit (the same right-hand sides and the same LAPACK solve), and
both agree with the knot-by-knot solve (``_staircase``) to round-off. For no
via point and for one via point with long segments plan() uses the
velocity-acceleration solve instead of the knot derivatives; its curve must
match the knot-derivative one to round-off, including the knots plan()
computes in Python floats for one via point.
"""

from minjerk_ros.planning import fixed_times
from minjerk_ros.trajectory import plan
import numpy as np
import pytest

pytestmark = pytest.mark.filterwarnings('error')


def _problems(seed, count):
    rng = np.random.default_rng(seed)
    for index in range(count):
        dim = int(rng.integers(1, 4))
        n = int(rng.integers(1, fixed_times.DENSE_VIA_LIMIT + 1))
        gaps = 10.0 ** rng.uniform(-3.0, 0.0, n + 1)
        if index % 3 == 0:   # crowded: one short segment
            gaps[rng.integers(n + 1)] = 10.0 ** rng.uniform(-3.0, -2.0)
        steps = gaps / gaps.sum()
        deltas = rng.uniform(-1.0, 1.0, (n + 1, dim))
        moving = index % 2
        v0 = rng.uniform(-1.0, 1.0, dim) * moving
        a0 = rng.uniform(-1.0, 1.0, dim) * moving
        yield steps, deltas, v0, a0


@pytest.mark.parametrize('seed', range(4))
def test_single_dense_solve_is_the_batched_one_bit_for_bit(seed):
    for steps, deltas, v0, a0 in _problems(seed, 50):
        single = fixed_times.knot_derivatives(steps[None], deltas, v0, a0, dense=True)
        # A batch of two takes the general dense path (_dense).
        batched = fixed_times.knot_derivatives(np.stack([steps, steps]), deltas, v0, a0,
                                               dense=True)
        np.testing.assert_array_equal(single[0], batched[0])
        np.testing.assert_array_equal(single[0], batched[1])
        staircase = fixed_times.knot_derivatives(steps[None], deltas, v0, a0, dense=False)
        # States of order k scale as 1 / h^(k-1) next to a segment h long.
        scale = np.abs(staircase).max(axis=(1, 3), keepdims=True)
        np.testing.assert_allclose(single / scale, staircase / scale, rtol=0, atol=1e-9)


def _general_curve(trajectory, start, points, goal, v0, a0):
    """Coefficients by the knot derivatives (knot-by-knot solve) for the plan's knots."""
    knots = np.asarray(trajectory.breakpoints, dtype=float)
    duration = knots[-1]
    steps = np.diff(knots) / duration
    offsets = np.concatenate([[start], points, [goal]])
    deltas = np.diff(offsets, axis=0)
    states = fixed_times.knot_derivatives(steps[None], deltas, v0 * duration,
                                          a0 * duration ** 2)
    coefficients = fixed_times.coefficients_from_derivatives(offsets, states[0], steps)
    cost = fixed_times.costs_from_derivatives(steps[None], states)[0] / duration ** 5
    return knots, coefficients, cost


@pytest.mark.parametrize('vias', [0, 1])
@pytest.mark.parametrize('fixed', [False, True])
def test_shortcut_solve_matches_the_knot_derivatives(vias, fixed):
    rng = np.random.default_rng(100 + 2 * vias + fixed)
    checked = 0
    for index in range(150):
        dim = int(rng.integers(1, 4))
        start, goal = rng.uniform(-1.0, 1.0, (2, dim))
        points = rng.uniform(-1.0, 1.0, (vias, dim))
        duration = 10.0 ** rng.uniform(-1.0, 1.0)
        v0 = rng.uniform(-1.0, 1.0, dim) * (index % 2)
        a0 = rng.uniform(-1.0, 1.0, dim) * (index % 2)
        kwargs = {'start_velocity': v0, 'start_acceleration': a0}
        if fixed and vias:
            kwargs['via_times'] = [rng.uniform(0.05, 0.95) * duration]
        trajectory = plan(start, goal, duration, points, **kwargs)
        knots, coefficients, cost = _general_curve(trajectory, start, points, goal, v0, a0)
        if vias:
            step = knots[1] / duration
            if min(step, 1.0 - step) < 0.05:
                continue   # (plan() took the knot-derivative solve itself)
            if fixed:
                assert knots[1] == kwargs['via_times'][0]
        checked += 1
        assert knots[0] == 0.0 and knots[-1] == duration
        np.testing.assert_array_equal(np.asarray(trajectory.breakpoints), knots)
        extent = np.abs(coefficients).max()
        np.testing.assert_allclose(trajectory.coefficients / extent, coefficients / extent,
                                   rtol=0, atol=1e-12)
        assert trajectory.cost() == pytest.approx(cost, rel=1e-10)
    assert checked >= 100


@pytest.mark.parametrize('seed', range(3))
def test_python_sweeps_solve_the_relations_of_the_staircase(seed):
    # fixed_times._sweep (two Riccati sweeps) and _pivoted_sweep (the
    # staircase's elimination in Python floats) against the batched
    # _staircase, with moving ends and 1 to 40 via points; segments down to
    # 1e-3, where they agree to the one-ended staircase's own error with a
    # short segment at its far end, a few 1e-12 (the 50-digit comparisons
    # in test_known_optima go down to the length limit).
    rng = np.random.default_rng(900 + seed)
    for index in range(30):
        dim, n = int(rng.integers(1, 4)), int(rng.integers(1, 41))
        gaps = 10.0 ** rng.uniform(-3.0, 0.0, n + 1)
        steps = gaps / gaps.sum()
        slopes = rng.uniform(-1.0, 1.0, (n + 1, dim)) / steps[:, None]
        start, end = rng.uniform(-1.0, 1.0, (2, 2, dim))
        relations = np.zeros((1, n + 1, 4, dim))
        relations[0, :, 3] = slopes
        expected = fixed_times._staircase(steps[None], relations, start[None], end=end[None])[0]
        peaks = np.abs(expected).max(axis=(0, 2))
        for solve in (fixed_times._sweep, fixed_times._pivoted_sweep):
            states = solve(steps, slopes, start, end)
            error = (np.abs(states - expected).max(axis=(0, 2)) / peaks).max()
            assert error <= 3e-11, (solve.__name__, index, error)
