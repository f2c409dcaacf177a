"""
The passage-time search's fast paths against the general ones, on awkward cases.

For two and three via points the search screens its starting grid by the
velocity-acceleration solve (``fixed_times.screen_costs``), computes the
Hessian from the dense system's inverse (``passage_times._dense_hessian``),
and does not solve even and chord-length timing again when the optimum is
far cheaper than their screened costs. Each is compared here with the
general code (the knot-by-knot solve, ``fixed_times.state_sensitivities``
and ``cost_hessian``) or with the independent solver of
``reference_solver`` (also the Newton model in the search's coordinates,
against differences of its cost), on crowded, beside-the-start,
back-and-forth and moving-start geometry.
"""

from crowding import crowded_points, KINDS
from hypothesis import assume, given, HealthCheck, settings, strategies as st
from minjerk_ros.planning import fixed_times, passage_times
from minjerk_ros.trajectory import plan, PlanningError
import numpy as np
import pytest
from reference_solver import fixed_cost

pytestmark = pytest.mark.filterwarnings('error')


@st.composite
def awkward_problems(draw, vias=(2, 3)):
    """Normalised search problems: (deltas, v0, a0), via points crowding or not."""
    dim = draw(st.integers(1, 3))
    n = draw(st.sampled_from(vias))
    points, _, _ = crowded_points(draw, dim, n, ('ordinary',) + KINDS)
    deltas = np.diff(points, axis=0)
    v0 = np.zeros(dim)
    a0 = np.zeros(dim)
    if draw(st.booleans()):
        v0 = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=dim, max_size=dim)))
        a0 = np.array(draw(st.lists(st.floats(-3.0, 3.0), min_size=dim, max_size=dim)))
    return points, deltas, v0, a0


def _candidates(deltas, v0):
    """Return the search's candidates as plan() computes them (in np.errstate(all='ignore'))."""
    with np.errstate(all='ignore'):   # (a subnormal start velocity overflows the ballistic row)
        candidates = passage_times._candidates(deltas, v0)
    return candidates[np.isfinite(candidates).all(axis=1)]


SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])


@SETTINGS
@given(awkward_problems())
def test_screen_costs_match_the_knot_by_knot_solve_and_the_reference(problem):
    points, deltas, v0, a0 = problem
    candidates = _candidates(deltas, v0)
    long = candidates[candidates.min(axis=1) >= passage_times.SCREEN_SEGMENT]
    assume(len(long))
    cost, velocity = fixed_times.screen_costs(long, deltas, v0, a0)
    states = fixed_times.knot_derivatives(long, deltas, v0, a0)   # the staircase
    general = fixed_times.costs_from_derivatives(long, states)
    np.testing.assert_allclose(cost, general, rtol=1e-10, atol=0)
    scale = np.abs(states[:, :, 0]).max(axis=(1, 2))[:, None, None]
    assert (np.abs(velocity - states[:, 1:-1, 0]) <= 1e-9 * scale).all()
    # And an independent assembly (reference_solver), for a few rows.
    for row in range(0, len(long), max(1, len(long) // 4)):
        assert cost[row] == pytest.approx(fixed_cost(points, long[row], v0, a0), rel=1e-9)


@SETTINGS
@given(awkward_problems(vias=(2, 3, 5, 12)), st.integers(0, 2 ** 32 - 1))
def test_dense_hessian_matches_the_general_path(problem, seed):
    _, deltas, v0, a0 = problem
    rng = np.random.default_rng(seed)
    candidates = _candidates(deltas, v0)
    rows = candidates[rng.choice(len(candidates), size=min(3, len(candidates)), replace=False)]
    rows = rows * np.exp(rng.normal(scale=0.3, size=rows.shape))
    z = np.log(rows / rows.sum(axis=1, keepdims=True))   # (log gaps of a timing)
    gaps, states, cost, gradient, inverse = passage_times._evaluate(z, deltas, v0, a0)
    assume(gaps.min() >= passage_times.MIN_GAP)
    # States, cost and gradient against fixed_times' dense solve (the same
    # inverse) and, where no segment is extremely short (the dense solve's
    # accuracy there is what the search resolves, not the curve's), the
    # knot-by-knot solve.
    dense, _ = fixed_times.dense_derivatives(gaps, deltas, v0, a0)
    scale = np.abs(dense).max(axis=(1, 2, 3))[:, None, None, None]
    assert (np.abs(states - dense) <= 1e-14 * scale).all()
    np.testing.assert_array_equal(cost, fixed_times.costs_from_derivatives(gaps, states))
    np.testing.assert_array_equal(gradient, fixed_times.gradient_from_derivatives(gaps, states))
    ordinary = gaps.min(axis=1) >= 1e-3
    general = fixed_times.knot_derivatives(gaps[ordinary], deltas, v0, a0)
    np.testing.assert_allclose(cost[ordinary],
                               fixed_times.costs_from_derivatives(gaps[ordinary], general),
                               rtol=1e-9, atol=0)
    hessian = passage_times._dense_hessian(gaps, deltas, states, inverse)
    reference = fixed_times.cost_hessian(
        gaps, states, fixed_times.state_sensitivities(gaps, deltas, states, inverse=inverse))
    scale = np.abs(reference).max(axis=(1, 2))[:, None, None]
    assert (np.abs(hessian - reference) <= 1e-11 * scale).all()


@SETTINGS
@given(awkward_problems(vias=(2, 3, 5)), st.integers(0, 2 ** 32 - 1))
def test_newton_step_is_the_newton_step_of_the_reference_cost(problem, seed):
    # The search's coordinates are the log gaps but the largest (the slack,
    # what the others leave of the duration). Its gradient and Hessian there
    # (chain rule from d/dtau) against central differences of the reference
    # solver's cost, which shares no code with the package; the slack's
    # step must be zero.
    points, deltas, v0, a0 = problem
    rng = np.random.default_rng(seed)
    gaps = rng.dirichlet(np.ones(len(deltas)) * 3.0)
    assume(gaps.min() >= 0.05)
    gaps, states, cost, gradient, inverse = passage_times._evaluate(np.log(gaps)[None], deltas,
                                                                    v0, a0)
    slack = np.argmax(gaps, axis=1)
    captured = {}
    descent = passage_times._descent_step

    def capture(hessian, grad):
        captured.update(hessian=hessian[0], gradient=grad[0])
        return descent(hessian, grad)

    passage_times._descent_step = capture
    try:
        step, _, _ = passage_times._newton_step(gaps, states, gradient, deltas, slack, cost,
                                                inverse)
    finally:
        passage_times._descent_step = descent
    free = [k for k in range(gaps.shape[1]) if k != slack[0]]

    def cost(z):
        h = np.exp(z)
        h[slack[0]] = 1.0 - (h.sum() - h[slack[0]])
        return fixed_cost(points, h, v0, a0)

    z = np.log(gaps[0])
    e = 1e-4
    unit = np.eye(len(z)) * e
    numeric_gradient = np.zeros(len(z))
    numeric_hessian = np.zeros((len(z), len(z)))
    for i in free:
        numeric_gradient[i] = (cost(z + unit[i]) - cost(z - unit[i])) / (2 * e)
        for j in free:
            numeric_hessian[i, j] = (cost(z + unit[i] + unit[j]) - cost(z + unit[i] - unit[j])
                                     - cost(z - unit[i] + unit[j])
                                     + cost(z - unit[i] - unit[j])) / (4 * e * e)
    scale = np.abs(numeric_hessian).max()
    np.testing.assert_allclose(captured['gradient'], numeric_gradient, rtol=0, atol=1e-6 * scale)
    model = captured['hessian'].copy()
    model[slack[0], slack[0]] = 0.0
    np.testing.assert_allclose(model, numeric_hessian, rtol=0, atol=1e-5 * scale)
    assert step[0, slack[0]] == 0.0


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(awkward_problems(), st.floats(0.5, 3.0))
def test_the_plan_is_never_costlier_than_even_or_chord_timing(problem, duration):
    # The search returns its optimum without solving even and chord-length
    # timing again when it is far cheaper than their screened costs: check
    # against the fixed-time plans of those timings.
    points, _, v0, a0 = problem
    kwargs = {'start_velocity': v0 / duration, 'start_acceleration': a0 / duration ** 2}
    try:
        free = plan(points[0], points[-1], duration, points[1:-1], **kwargs).cost()
    except PlanningError as error:
        assert 'below 1e-06 of the duration' in str(error)
        return
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    for weights in (np.ones(len(chords)), chords):
        times = np.cumsum(weights / weights.sum())[:-1] * duration
        try:
            spaced = plan(points[0], points[-1], duration, points[1:-1], via_times=times,
                          **kwargs).cost()
        except PlanningError:
            continue   # a segment below the representable limit
        assert free <= spaced * (1.0 + 1e-12)


def _distinct_best_reference(candidates, cost, count):
    """Select as first written: the argmin, then drop everything within 0.5."""
    logs = np.log(candidates)
    remaining = cost.copy()
    chosen = []
    while len(chosen) < count:
        best = int(np.argmin(remaining))
        if not np.isfinite(remaining[best]):
            break
        chosen.append(best)
        remaining[np.abs(logs - logs[best]).max(axis=1) <= 0.5] = np.inf
    return chosen


@pytest.mark.parametrize('seed', range(20))
def test_distinct_best_matches_the_first_selection(seed):
    rng = np.random.default_rng(seed)
    width = int(rng.integers(3, 6))
    candidates = rng.dirichlet(np.ones(width), size=int(rng.integers(5, 300)))
    cost = np.round(rng.uniform(0, 3, len(candidates)), 1)   # ties
    cost[rng.random(len(cost)) < 0.1] = np.inf
    for count in (1, 3, 4, 10):
        assert passage_times._distinct_best(np.log(candidates), cost, count) == \
            _distinct_best_reference(candidates, cost, count)
