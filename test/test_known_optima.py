"""
plan() against answers known without trusting it, at scale.

Free passage times: via points on an unconstrained optimum (the straight
line from rest, the quintic from a moving state), at every spacing the
issue names, 1 to 100 via points, 1 to 3 axes; symmetric problems (scaled,
translated, rotated, slowed down, run backwards) whose costs are related
exactly. Fixed passage times: scipy's ``make_interp_spline(k=5)`` with the
end derivatives (the same piecewise quintic, C4 at the via points), and
mirror pairs beside the start and beside the goal against the 50-digit
solve. Deterministic: numpy generators with fixed seeds.
"""

import known_optima
from known_optima import quintic_problem, representable, SPACINGS, straight_problem
from minjerk_ros.planning import passage_times
from minjerk_ros.trajectory import plan, PlanningError
import numpy as np
from numpy.polynomial import Polynomial
import pytest
from reference_solver import evaluate_mp, solve_fixed_mp
from scipy.interpolate import make_interp_spline

pytestmark = pytest.mark.filterwarnings('error')

# Round-off in the cost: the planner's optimum may cost no more than this
# (relative) above the known one, and never measurably less.
COST_TOLERANCE = 1e-9
COUNTS = (1, 2, 3, 4, 5, 7, 10, 20)


def _fast_quintic_problem(rng, n, spacing, dim):
    # Faster starts: velocity up to 2 and acceleration up to 5 (1 m box, 1 s).
    return quintic_problem(rng, n, spacing, dim, speed=2.0, acceleration=5.0)


FAMILIES = {'straight': straight_problem, 'quintic': quintic_problem,
            'fast quintic': _fast_quintic_problem}


def _problems(family, seed, count):
    make = FAMILIES[family]
    rng = np.random.default_rng(seed)
    made = 0
    while made < count:
        n = int(rng.choice(COUNTS))
        spacing = SPACINGS[made % len(SPACINGS)]
        problem, cost, times = make(rng, n, spacing, int(rng.integers(1, 4)))
        if representable(problem, times):
            yield f'{family} #{made} n={n} {spacing}', problem, cost, times
            made += 1


def _miss(label, problem, cost, times):
    """Return why plan() misses the known optimum, or None if it reaches it."""
    start, goal, duration, vias, kwargs = problem
    try:
        traj = plan(start, goal, duration, vias, **kwargs)
    except PlanningError as error:
        return f'refused ({error})'
    ratio = traj.cost() / cost - 1.0
    if ratio < -COST_TOLERANCE:
        return f'cost {ratio:.3g} below the optimum'
    if np.abs(traj.position(traj.via_times) - vias).max() > 1e-12:
        return 'misses a via point'
    if ratio <= COST_TOLERANCE:
        return None
    # Next to a very short segment the optimum's own passage times, rounded
    # to doubles, cost measurably more (a gap of 2e-6 beside a moving start:
    # 1e-7 more): compare with plan()'s fixed-time curve there (whose
    # accuracy the tests below check against scipy and 50 digits).
    floor = plan(start, goal, duration, vias, via_times=times, **kwargs).cost()
    if traj.cost() <= floor * (1.0 + COST_TOLERANCE):
        return None
    return f'cost {ratio:.3g} above the optimum ({floor / cost - 1.0:.3g} at its times)'


# The cases of the families below that plan() still misses (label, seed):
# the test fails when one is no longer missed (remove it here) or another
# is. None at present; see docs/math.md, "What is guaranteed".
KNOWN_MISSES = set()


def _check_family(family, seed, count=40):
    misses = {}
    for label, problem, cost, times in _problems(family, seed, count):
        why = _miss(label, problem, cost, times)
        if why is not None:
            misses[label] = why
    unexpected = {label: why for label, why in misses.items()
                  if (label, seed) not in KNOWN_MISSES}
    fixed = [label for label, known in KNOWN_MISSES if known == seed and label not in misses]
    assert not unexpected and not fixed, (unexpected, fixed)


@pytest.mark.parametrize('seed', range(6))
def test_via_points_on_the_straight_line_cost_the_straight_line(seed):
    _check_family('straight', 100 + seed)


@pytest.mark.parametrize('seed', range(6))
def test_via_points_on_the_free_quintic_of_a_moving_start_cost_that_quintic(seed):
    _check_family('quintic', 200 + seed)


@pytest.mark.parametrize('seed', range(4))
def test_via_points_on_the_free_quintic_of_a_fast_moving_start_cost_that_quintic(seed):
    _check_family('fast quintic', 600 + seed)


@pytest.mark.parametrize('family, seed', [
    ('straight', 100), ('quintic', 200), ('quintic', 204), ('fast quintic', 600),
    ('fast quintic', 601)])
def test_the_search_reaches_the_known_optima_without_the_lower_bound_shortcut(
        family, seed, monkeypatch):
    # Via points on the movement without via points are answered by the
    # lower-bound certificate before any search; with it disabled the same
    # requests go through the Newton search (the free quintic's timing one
    # of its starts), which must reach the same optima.
    monkeypatch.setattr(passage_times, '_BOUND_TOLERANCE', -1.0)
    _check_family(family, seed)


def test_via_points_beside_a_turning_point_get_their_passages_on_the_free_quintic():
    # A 1-D quintic from a moving start that turns back, via points 1e-5 to
    # 9e-4 of the duration before and after its peak (values passed twice,
    # close together, and after the peak in decreasing order) and on the way
    # back: the search's start from that quintic passes each of them there
    # (the grid refined around the turning point separates the passages).
    rng = np.random.default_rng(7)
    checked = 0
    rows = np.array([[known_optima._term(t, j, order) for j in range(6)]
                     for t, order in [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)]])
    while checked < 20:
        velocity, acceleration = rng.uniform(0.3, 1.0), rng.uniform(-1.0, 1.0)
        curve = Polynomial(np.linalg.solve(rows, [0.0, velocity, acceleration, 0.1, 0.0, 0.0]))
        peaks = [r.real for r in curve.deriv().roots() if abs(r.imag) < 1e-9 and 0 < r.real < 0.9]
        if not peaks:
            continue
        peak = min(peaks)
        offsets = np.array([-3e-4, -1e-5, 2e-5, 2.5e-4]) * rng.uniform(1.0, 3.0)
        times = np.concatenate([[0.5 * peak], peak + offsets, [0.5 * (peak + 1.0)]])
        points = np.concatenate([[0.0], curve(times), [0.1]])[:, None]
        coefficients, _ = passage_times._free_curve(
            points, np.array([velocity]), np.array([acceleration]))
        gaps, apart = passage_times._free_timing(points, coefficients)
        assert apart <= 1e-28
        np.testing.assert_allclose(curve(np.cumsum(gaps[0])[:-1]), points[1:-1, 0],
                                   rtol=0, atol=1e-14)
        checked += 1


@pytest.mark.parametrize('family, count, spacing', [
    ('straight', 50, 'even'), ('straight', 100, 'random'), ('straight', 100, 'clusters'),
    ('quintic', 50, 'beside start'), ('quintic', 100, 'even'), ('quintic', 100, 'random')])
def test_long_runs_of_via_points_on_known_optima(family, count, spacing):
    make = FAMILIES[family]
    rng = np.random.default_rng(count)
    problem, cost, times = make(rng, count, spacing, 2)
    assert representable(problem, times)
    assert _miss(f'{family} n={count} {spacing}', problem, cost, times) is None


def test_the_issue_cases_reach_their_known_optima():
    # Ten collinear via points from 0 to 1: the straight line, 720.
    traj = plan([0.0], [1.0], 1.0, [[0.06], [0.13], [0.21], [0.53], [0.54], [0.55], [0.77],
                                    [0.8], [0.87], [0.98]])
    assert traj.cost() == pytest.approx(720.0, rel=COST_TOLERANCE)
    # A via point beside the goal: the straight line too.
    for offset in (1e-6, 1e-8):
        traj = plan([0.0], [1.0], 1.0, [[1.0 - offset]])
        assert traj.cost() == pytest.approx(720.0, rel=COST_TOLERANCE)
    # Evenly spaced along a line, 100 of them: the straight line.
    line = np.linspace(0.0, 1.0, 102)[1:-1, None] * np.array([[1.0, 0.5]])
    traj = plan([0.0, 0.0], [1.0, 0.5], 2.0, line)
    assert traj.cost() == pytest.approx(720.0 * 1.25 / 2.0 ** 5, rel=COST_TOLERANCE)


# --- symmetries -------------------------------------------------------------------

def _random_problem(rng, n, dim, moving):
    start, goal = rng.uniform(-0.5, 0.5, dim), rng.uniform(-0.5, 0.5, dim)
    vias = rng.uniform(-0.5, 0.5, (n, dim))
    kwargs = {}
    if moving:
        kwargs = {'start_velocity': rng.uniform(-0.5, 0.5, dim),
                  'start_acceleration': rng.uniform(-2.0, 2.0, dim)}
    return start, goal, float(rng.uniform(0.5, 3.0)), vias, kwargs


@pytest.mark.parametrize('seed', range(4))
def test_scaled_translated_rotated_and_slowed_copies_cost_exactly_as_much_more(seed):
    # x -> a R x + b, t -> lam t: the cost scales by a^2 / lam^5 and the
    # passage times by lam, whatever the optimum is.
    rng = np.random.default_rng(300 + seed)
    for case in range(12):
        dim = 1 + case % 3
        start, goal, duration, vias, kwargs = _random_problem(rng, 2 + case % 4, dim,
                                                              case % 2 == 1)
        try:
            base = plan(start, goal, duration, vias, **kwargs)
        except PlanningError:
            continue   # (a segment below 1e-6: checked elsewhere)
        size, lam = float(rng.uniform(0.3, 3.0)), float(rng.uniform(0.3, 3.0))
        rotation = np.linalg.qr(rng.normal(size=(dim, dim)))[0]
        shift = rng.uniform(-2.0, 2.0, dim)

        def moved(points):
            return size * np.asarray(points) @ rotation.T + shift

        moved_kwargs = {key: size * np.asarray(value) @ rotation.T
                        / lam ** (1 if key == 'start_velocity' else 2)
                        for key, value in kwargs.items()}
        copy = plan(moved(start), moved(goal), lam * duration, moved(vias), **moved_kwargs)
        assert copy.cost() == pytest.approx(base.cost() * size ** 2 / lam ** 5,
                                            rel=COST_TOLERANCE)


@pytest.mark.parametrize('seed', range(3))
def test_a_movement_run_backwards_costs_the_same(seed):
    # From rest to rest, t -> T - t maps the optimum through the via points
    # to the optimum through them in reverse order.
    rng = np.random.default_rng(400 + seed)
    for case in range(10):
        start, goal, duration, vias, _ = _random_problem(rng, 2 + case % 5, 1 + case % 3, False)
        try:
            forward = plan(start, goal, duration, vias)
        except PlanningError:
            continue
        backward = plan(goal, start, duration, vias[::-1])
        assert backward.cost() == pytest.approx(forward.cost(), rel=COST_TOLERANCE)
        np.testing.assert_allclose(backward.via_times, duration - forward.via_times[::-1],
                                   rtol=0, atol=1e-6 * duration)


# --- fixed passage times -----------------------------------------------------------

def _spline(traj):
    """Return scipy's quintic interpolating spline with the plan's end derivatives."""
    knots = traj.breakpoints
    points = np.vstack([traj.start, traj.via_points, traj.goal])
    rest = np.zeros(traj.dim)
    return make_interp_spline(knots, points, k=5, bc_type=(
        [(1, traj.start_velocity), (2, traj.start_acceleration)], [(1, rest), (2, rest)]))


@pytest.mark.parametrize('seed', range(4))
def test_fixed_times_are_scipys_quintic_interpolating_spline(seed):
    rng = np.random.default_rng(500 + seed)
    for case in range(25):
        n, dim = int(rng.integers(1, 30)), int(rng.integers(1, 4))
        start, goal, duration, vias, kwargs = _random_problem(rng, n, dim, case % 2 == 0)
        gaps = rng.uniform(0.2, 1.0, n + 1)
        times = np.cumsum(gaps / gaps.sum())[:-1] * duration
        traj = plan(start, goal, duration, vias, via_times=times, **kwargs)
        reference = _spline(traj)
        t = np.linspace(0.0, duration, 401)[:-1]   # (from the end on it rests)
        for order in range(4):
            exact = reference(t, order)
            error = np.abs(traj.derivative(t, order) - exact).max() / np.abs(exact).max()
            assert error <= 1e-9, (case, order, error)


@pytest.mark.parametrize('fraction', [1e-3, 1e-2, 0.04, 0.1])
def test_fixed_times_beside_the_goal_are_as_accurate_as_beside_the_start(fraction):
    # The mirror pair: a via point 'fraction' of the duration after the start
    # and before the goal, each against the same problem in 50 digits.
    errors = []
    for time in (fraction, 1.0 - fraction):
        traj = plan([0.0], [1.0], 1.0, [[2.0]], via_times=[time])
        knots, coefficients, cost = solve_fixed_mp([0.0], [1.0], [[2.0]], [time], 1.0)
        worst = 0.0
        for k in range(2):
            t0, t1 = traj.breakpoints[k], traj.breakpoints[k + 1]
            for order in range(4):
                s = np.linspace(1e-3, 1 - 1e-3, 7)
                exact = np.array([evaluate_mp(knots, coefficients, k, x, order)[0] for x in s])
                mine = traj.derivative(t0 + (t1 - t0) * s, order)[:, 0]
                scale = max(abs(evaluate_mp(knots, coefficients, j, x, order)[0])
                            for j in range(2) for x in (0.0, 0.5, 1.0))
                worst = max(worst, np.abs(mine - exact).max() / scale)
        assert traj.cost() == pytest.approx(float(cost), rel=3e-14)
        errors.append(worst)
    assert max(errors) <= 2e-13, errors


def _awkward_problem(rng, n, layout):
    """Return a fixed-time request with segments as short as plan() allows, in ``layout``."""
    dim = int(rng.integers(1, 4))
    scale = 10.0 ** rng.choice([-3.0, 0.0, 6.0])
    duration = 10.0 ** rng.uniform(-2.0, 2.0)
    gaps = rng.uniform(0.2, 1.0, n + 1)
    if layout in ('short first', 'moving, short first'):
        gaps[0] = 10.0 ** rng.uniform(-6.0, -3.0) * gaps[1:].sum()
    elif layout == 'short last':
        gaps[-1] = 1e-3 * gaps[:-1].sum()
    elif layout == 'both ends':
        gaps[0] = gaps[-1] = 1e-3 * gaps[1:-1].sum()
    elif layout == 'tiny inside':
        gaps[rng.integers(1, n)] = 1.01e-6 * gaps.sum()
    elif layout == 'many short':
        for index in rng.integers(0, n + 1, max(1, n // 5)):
            gaps[index] = 10.0 ** rng.uniform(-6.0, -3.0) * gaps.sum()
    times = np.cumsum(gaps)[:-1] / gaps.sum() * duration
    points = scale * rng.uniform(-1.0, 1.0, (n + 2, dim))
    kwargs = {}
    if layout.startswith('moving'):
        kwargs = {'start_velocity': scale / duration * rng.uniform(-1.0, 1.0, dim),
                  'start_acceleration': scale / duration ** 2 * rng.uniform(-3.0, 3.0, dim)}
    return points[0], points[-1], duration, points[1:-1], times, kwargs


@pytest.mark.parametrize('n', [2, 3, 5, 8, 11])
@pytest.mark.parametrize('layout', ['short first', 'moving, short first', 'short last',
                                    'both ends', 'tiny inside', 'many short'])
def test_fixed_times_with_short_segments_match_50_digit_solution(n, layout):
    # Velocity to snap at every knot (the goal's from the left) against the
    # 50-digit solve, relative to each derivative's peak, and the cost.
    # Wherever a segment is short this is fixed_times._sweep; short
    # segments at both ends are each at the start of one of its two sweeps.
    rng = np.random.default_rng(700 + 10 * n + len(layout))
    start, goal, duration, vias, times, kwargs = _awkward_problem(rng, n, layout)
    traj = plan(start, goal, duration, vias, via_times=times, **kwargs)
    knots, coefficients, cost = solve_fixed_mp(
        start, goal, vias, times, duration, kwargs.get('start_velocity'),
        kwargs.get('start_acceleration'))
    for order in range(1, 5):
        exact = np.array([evaluate_mp(knots, coefficients, k, 0.0, order) for k in range(n + 1)]
                         + [evaluate_mp(knots, coefficients, n, 1.0, order)])
        mine = np.vstack([traj.derivative(traj.breakpoints[:-1], order),
                          _left_limit(traj, order)])
        error = np.abs(mine - exact).max() / np.abs(exact).max()
        assert error <= 3e-14, (order, error)
    assert traj.cost() == pytest.approx(float(cost), rel=3e-14)


def _left_limit(traj, order):
    """Return the order-th derivative at the goal from the last segment's polynomial."""
    t0, t1 = traj.breakpoints[-2], traj.breakpoints[-1]
    coefficients = traj.coefficients[-1]   # (6, dim) in the segment's normalised time
    h = t1 - t0
    total = np.zeros(coefficients.shape[1])
    for j in range(order, 6):
        factor = np.prod(np.arange(j - order + 1, j + 1))
        total = total + factor * coefficients[j]
    return total / h ** order


@pytest.mark.parametrize('moving', [False, True])
def test_a_hundred_fixed_via_points_are_scipys_quintic_interpolating_spline(moving):
    rng = np.random.default_rng(800 + moving)
    for case in range(4):
        dim = 1 + case % 3
        start, goal, duration, vias, kwargs = _random_problem(rng, 100, dim, moving)
        gaps = rng.uniform(0.2, 1.0, 101)
        times = np.cumsum(gaps / gaps.sum())[:-1] * duration
        traj = plan(start, goal, duration, vias, via_times=times, **kwargs)
        reference = _spline(traj)
        t = np.linspace(0.0, duration, 2001)[:-1]
        for order in range(4):
            exact = reference(t, order)
            error = np.abs(traj.derivative(t, order) - exact).max() / np.abs(exact).max()
            assert error <= 1e-9, (case, order, error)
