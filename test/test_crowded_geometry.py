"""
Crowded geometry: via points close to each other or to the start or the goal.

The fixed-time curve is compared with the same boundary-value problem solved
in 50-digit arithmetic (``reference_solver.solve_fixed_mp``, which shares no
code with the package), the free passage times with a multi-start search by
scipy over the passage times; the refusals below the representable limit are
checked for their reason.
"""

from crowding import crowded_points
from hypothesis import assume, example, given, HealthCheck, settings, strategies as st
from minjerk_ros.trajectory import MIN_SEGMENT, plan, PlanningError
import numpy as np
import pytest
from reference_solver import evaluate_mp, hamiltonian_residual_mp, search_passage_times, \
    solve_fixed_mp, stationary_gain_mp

pytestmark = pytest.mark.filterwarnings('error')

# Relative to the peak of each derivative over the movement (position,
# velocity, acceleration, jerk), and for the cost.
CURVE_TOLERANCE = 1e-9
COST_TOLERANCE = 1e-9


def curve_errors(traj, v0=None, a0=None):
    """Worst error of orders 0-3 relative to their peaks, and the cost's relative error."""
    knots, coefficients, cost = solve_fixed_mp(
        traj.start, traj.goal, traj.via_points, traj.via_times, traj.duration, v0, a0)
    fractions = np.linspace(0.0, 1.0, 9)
    worst, peak = np.zeros(4), np.zeros(4)
    for k in range(len(knots) - 1):
        t0, t1 = traj.breakpoints[k], traj.breakpoints[k + 1]
        # Inside the segment, so that evaluation picks this segment's polynomial.
        times = t0 + (t1 - t0) * np.clip(fractions, 1e-3, 1 - 1e-3)
        for order in range(4):
            exact = np.array([evaluate_mp(knots, coefficients, k, (t - t0) / (t1 - t0), order)
                              for t in times])
            mine = traj.derivative(times, order)
            worst[order] = max(worst[order], np.abs(mine - exact).max())
            peak[order] = max(peak[order], np.abs(exact).max())
    return worst / peak, abs(traj.cost() - float(cost)) / float(cost)


# (start, goal, via points, passage times as fractions, v0, a0): one segment
# r of the duration long, r down to MIN_SEGMENT.
def crowded_cases():
    rng = np.random.default_rng(20261214)
    cases = []
    for r in (1e-2, 1e-4, 1e-5, MIN_SEGMENT):
        # A pair of via points, the second where a smooth path would be, and
        # one 1 cm off it.
        points = rng.uniform(-0.5, 0.5, (4, 2))
        for offset in (r, 1e-2):
            pair = points.copy()
            pair[2] = pair[1] + offset * rng.uniform(-1, 1, 2)
            cases.append((f'pair {offset:g} m, r={r:g}', pair, [0.3, 0.3 + r], None, None))
        # A via point beside a moving start, and one beside the goal.
        beside = rng.uniform(-0.5, 0.5, (4, 2))
        beside[1] = beside[0] + r * rng.uniform(-1, 1, 2)
        cases.append((f'beside start, r={r:g}', beside, [r, 0.5], rng.normal(size=2),
                      rng.normal(size=2)))
        end = rng.uniform(-0.5, 0.5, (4, 1))
        end[2] = end[3] + r * rng.uniform(-1, 1, 1)
        cases.append((f'beside goal, r={r:g}', end, [0.5, 1 - r], None, None))
    return cases


@pytest.mark.parametrize('label, points, fractions, v0, a0', crowded_cases(),
                         ids=[case[0] for case in crowded_cases()])
def test_fixed_times_curve_and_cost_match_50_digit_solution(label, points, fractions, v0, a0):
    duration = 1.7
    traj = plan(points[0], points[-1], duration, points[1:-1],
                via_times=np.array(fractions) * duration, start_velocity=v0,
                start_acceleration=a0)
    errors, cost_error = curve_errors(traj, v0, a0)
    assert errors.max() <= CURVE_TOLERANCE, errors
    assert cost_error <= COST_TOLERANCE


def test_three_via_points_a_micrometre_apart_match_50_digit_solution():
    # Recorded-demonstration style: via points along a smooth path, 1 um and
    # 1 us apart at 1 m/s, between ordinary ones.
    start, goal = np.array([0.0, 0.0]), np.array([0.4, 0.1])
    vias = np.array([[0.1, 0.05], [0.1 + 1e-6, 0.05], [0.1 + 2e-6, 0.05], [0.3, 0.2]])
    times = np.array([0.25, 0.25 + 1e-6, 0.25 + 2e-6, 0.7])
    traj = plan(start, goal, 1.0, vias, via_times=times)
    errors, cost_error = curve_errors(traj)
    assert errors.max() <= CURVE_TOLERANCE, errors
    assert cost_error <= COST_TOLERANCE


@pytest.mark.parametrize('times, shortest', [
    ([0.4, 0.4 + 0.9e-6], 1),
    ([0.5e-6, 0.5], 0),
    ([0.5, 1.0 - 0.2e-6], 2),
])
def test_segments_shorter_than_the_limit_are_refused(times, shortest):
    vias = [[0.1, 0.2], [0.1 + 1e-7, 0.2]] if shortest == 1 else [[1e-7, 0.0], [0.2, 0.2]]
    if shortest == 2:
        vias = [[0.1, 0.2], [0.3, 0.3 - 1e-8]]
    with pytest.raises(PlanningError, match=rf'^via_times must leave every segment at least '
                                            rf'1e-06 of the duration .*; segment {shortest} '
                                            rf'lasts .* \(via_times=\['):
        plan([0.0, 0.0], [0.3, 0.3], 1.0, vias, via_times=times)


def test_segments_at_the_limit_are_planned():
    traj = plan([0.0, 0.0], [0.3, 0.3], 1.0, [[0.1, 0.2], [0.1 + 1e-7, 0.2]],
                via_times=[0.4, 0.4 + 1.0001e-6])
    assert np.isfinite(traj.cost())
    np.testing.assert_allclose(traj.position(traj.via_times), traj.via_points, atol=1e-13)


# --- free passage times ------------------------------------------------------------

def test_a_pair_ten_micrometres_apart_reaches_the_optimum():
    # A grid search over tau ends far from the optimum here (tau = 0.5036, cost 4218.7).
    traj = plan([-0.441042, 0.467337], [-0.395669, -0.305497], 0.794052,
                [[-0.301283, 0.055875], [-0.301292, 0.055843]],
                start_velocity=[0.004844, 0.085974], start_acceleration=[1.409054, 0.168268])
    assert traj.via_times[0] / 0.794052 == pytest.approx(0.5567, abs=1e-4)
    assert traj.cost() == pytest.approx(3523.4, abs=0.05)
    residual, exact = hamiltonian_residual_mp(traj.start, traj.goal, traj.via_points,
                                              traj.via_times, traj.duration,
                                              traj.start_velocity, traj.start_acceleration)
    assert traj.cost() == pytest.approx(exact, rel=COST_TOLERANCE)
    assert residual <= 1e-6


def test_a_via_point_beside_a_moving_start_reaches_the_optimum():
    # A grid search ends far from the optimum here (tau = [0.1400, 0.5023], cost 0.19139).
    traj = plan([0.016459], [-0.404801], 9.973413, [[0.016572], [0.476664]],
                start_velocity=[0.034545], start_acceleration=[-0.011796])
    np.testing.assert_allclose(traj.via_times / 9.973413, [0.000328, 0.42754], atol=1e-5)
    assert traj.cost() == pytest.approx(0.077174, abs=5e-7)
    residual, exact = hamiltonian_residual_mp(traj.start, traj.goal, traj.via_points,
                                              traj.via_times, traj.duration,
                                              traj.start_velocity, traj.start_acceleration)
    assert traj.cost() == pytest.approx(exact, rel=COST_TOLERANCE)
    assert residual <= 1e-6


def test_a_via_point_beside_a_moving_start_costs_no_more_than_its_fixed_time_plan():
    # The case: the next via point 5.4e-5 from a start moving
    # towards it at 2.1 m/s. The search returned 36392.7 where plan()'s own
    # fixed-time solve at the passage times below gives 1178.87.
    request = ([-0.3197990580066644], [0.1402475270238972], 1.0,
               [[-0.31985276034667703], [-0.5994862657278892]])
    state = {'start_velocity': [-2.1405513919097237],
             'start_acceleration': [3.0990390901836653]}
    fixed = plan(*request, via_times=[2.5088542951799353e-05, 0.327287585698088], **state)
    free = plan(*request, **state)
    assert free.cost() <= fixed.cost() * (1.0 + 1e-12)
    residual, exact = hamiltonian_residual_mp(free.start, free.goal, free.via_points,
                                              free.via_times, free.duration,
                                              free.start_velocity, free.start_acceleration)
    assert free.cost() == pytest.approx(exact, rel=COST_TOLERANCE)
    oracle, _ = search_passage_times(*request[:1], request[1], request[3], request[2],
                                     state['start_velocity'], state['start_acceleration'])
    assert free.cost() <= oracle * (1.0 + 1e-9)


@st.composite
def crowded_movements(draw):
    """
    Generate movements whose via points crowd.

    A pair 1e-5..1e-2 m apart, a via point beside the start or the goal, or a
    path back and forth between two nearby places; 2 or 3 via points, 1-3
    axes, start at rest or moving.
    """
    dim = draw(st.integers(1, 3))
    n = draw(st.integers(2, 3))
    points, distance, gaps = crowded_points(draw, dim, n)
    # Everything that is not meant to crowd stays apart.
    crowded = gaps < 2.5 * distance
    assume((gaps[~crowded] >= 0.05).all())
    duration = draw(st.floats(0.5, 3.0))
    v0 = a0 = None
    if draw(st.booleans()):
        v0 = np.array(draw(st.lists(st.floats(-0.5, 0.5), min_size=dim, max_size=dim)))
        a0 = np.array(draw(st.lists(st.floats(-2.0, 2.0), min_size=dim, max_size=dim)))
    return points[0], points[-1], duration, points[1:-1], v0, a0


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(crowded_movements())
# Found by this test: a path back and forth 10 um apart from a start that
# accelerates away (was refused for the search's budget), and a via point
# 0.1 mm ahead of a moving start (refused; now planned with a Hamiltonian
# residual of 4.4e-6, in a valley where moving that passage time gains
# nothing).
@example(movement=(np.array([0.0, 0.0]), np.array([0.0, 0.0]), 1.0,
                   np.array([[0.0, 0.5], [1e-5, 0.5], [1e-5, 0.0]]), np.array([0.0, 0.0]),
                   np.array([-1.0, 0.0])))
@example(movement=(np.array([0.0]), np.array([0.0]), 2.0, np.array([[1e-4], [0.5]]),
                   np.array([0.5]), np.array([0.0])))
def test_crowded_geometry_reaches_the_least_cost_stationary_point(movement):
    start, goal, duration, vias, v0, a0 = movement
    oracle_cost, oracle_times = search_passage_times(start, goal, vias, duration, v0, a0)
    try:
        traj = plan(start, goal, duration, vias, start_velocity=v0, start_acceleration=a0)
    except PlanningError as error:
        # Refused only where the optimum needs a segment below the limit.
        assert 'below 1e-06 of the duration' in str(error)
        gaps = np.diff(np.concatenate([[0.0], oracle_times, [duration]]))
        assert gaps.min() < 3 * MIN_SEGMENT * duration
        return
    residual, exact = hamiltonian_residual_mp(start, goal, vias, traj.via_times, duration,
                                              v0, a0)
    assert traj.cost() == pytest.approx(exact, rel=COST_TOLERANCE)
    # Stationary: the Hamiltonian residual small, or (in a stiff valley,
    # where it stays large) no passage time's own move gaining anything.
    assert residual <= 1e-6 or stationary_gain_mp(start, goal, vias, traj.via_times, duration,
                                                  v0, a0) <= 1e-12
    if oracle_cost < exact * (1.0 - 1e-9):
        # The independent search claims less: settle it in 50 digits (its
        # double-precision cost is inexact for very short segments).
        _, oracle_exact = hamiltonian_residual_mp(start, goal, vias, oracle_times, duration,
                                                  v0, a0)
        assert oracle_exact >= exact * (1.0 - 1e-9)


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(crowded_movements())
def test_stopping_costlier_starts_early_loses_nothing(movement):
    # Once a start is certified, the search stops every start that costs more
    # at that moment (passage_times._ABANDON_FROM); refining every start to
    # the end must not have found anything cheaper.
    from minjerk_ros.planning import passage_times

    start, goal, duration, vias, v0, a0 = movement
    costs = []
    for abandon_from in (passage_times._ABANDON_FROM, passage_times.MAX_VIA_POINTS + 1):
        saved = passage_times._ABANDON_FROM
        passage_times._ABANDON_FROM = abandon_from
        try:
            costs.append(plan(start, goal, duration, vias, start_velocity=v0,
                              start_acceleration=a0).cost())
        except PlanningError as error:
            costs.append(str(error))
        finally:
            passage_times._ABANDON_FROM = saved
    if isinstance(costs[0], str) or isinstance(costs[1], str):
        assert costs[0] == costs[1]
    else:
        assert costs[0] <= costs[1] * (1.0 + 1e-9)


# --- many via points ---------------------------------------------------------------

def spaced_costs(start, goal, duration, vias, **kwargs):
    """Costs of evenly spaced and of chord-length passage times (fixed-time plans)."""
    points = np.vstack([start, vias, goal])
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    costs = []
    for weights in (np.ones(len(chords)), chords):
        times = np.cumsum(weights / weights.sum())[:-1] * duration
        costs.append(plan(start, goal, duration, vias, via_times=times, **kwargs).cost())
    return costs


@pytest.mark.parametrize('count, box, seed', [(4, 0.5, 1), (7, 0.3, 2), (12, 1.0, 3),
                                              (25, 0.5, 4), (60, 1.0, 5)])
def test_many_via_points_never_cost_more_than_even_or_chord_timing(count, box, seed):
    # The case: 60 random via points within +-1 m, 2-D, 1 s (it took
    # 26.8 s and cost 4e10 times the evenly spaced timing).
    rng = np.random.default_rng(seed)
    start, goal = rng.uniform(-box, box, 2), rng.uniform(-box, box, 2)
    vias = rng.uniform(-box, box, (count, 2))
    traj = plan(start, goal, 1.0, vias)
    assert traj.cost() <= min(spaced_costs(start, goal, 1.0, vias))
    # A stationary point: the Hamiltonian condition from the published curve
    # (via times inside, and the left and right fifth derivatives there).
    knots = traj.breakpoints
    fifth = traj.coefficients[:, 5] * 120.0 / np.diff(knots)[:, None] ** 5
    velocity = traj.coefficients[1:, 1] / np.diff(knots)[1:, None]
    gradient = 2.0 * ((fifth[1:] - fifth[:-1]) * velocity).sum(axis=1)
    shorter = np.minimum(np.diff(knots)[:-1], np.diff(knots)[1:])
    assert (np.abs(gradient) * shorter).max() <= 1e-6 * traj.cost()


def test_a_recorded_path_sampled_every_millimetre_is_planned():
    # 80 via points 1 mm apart on a circle arc, passed in about 1.4 s.
    angles = np.linspace(0.0, 0.08 / 0.1, 82)
    points = 0.1 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    traj = plan(points[0], points[-1], 1.5, points[1:-1])
    assert traj.cost() <= min(spaced_costs(points[0], points[-1], 1.5, points[1:-1]))
    np.testing.assert_allclose(traj.position(traj.via_times), points[1:-1], atol=1e-12)


def test_more_via_points_than_the_limit_are_refused_before_any_work():
    from minjerk_ros.trajectory import MAX_VIA_POINTS

    vias = np.random.default_rng(0).uniform(-1, 1, (MAX_VIA_POINTS + 1, 2))
    with pytest.raises(PlanningError, match=rf'via_points has {MAX_VIA_POINTS + 1} points, '
                                            rf'more than the {MAX_VIA_POINTS} plan\(\) accepts'):
        plan([0.0, 0.0], [0.3, 0.1], 1.0, vias)
    # 300 via points would need gigabytes for the dense solve: the same clear refusal.
    with pytest.raises(PlanningError, match='more than the'):
        plan([0.0, 0.0], [0.3, 0.1], 1.0, np.random.default_rng(1).uniform(-1, 1, (300, 2)))
