"""request_plans: what the node plans for a request, without a node (numpy only)."""

import re

from minjerk_ros.motion import params, request_plans
from minjerk_ros.planning.limits import Limits
from minjerk_ros.planning.timegrid import nanoseconds, seconds
from minjerk_ros.trajectory import plan
import numpy as np
import pytest


def _snapshot(**changes):
    values = params.defaults()
    values.update(changes)
    return values


def _on_grid(trajectory):
    return all(seconds(nanoseconds(t)) == t for t in trajectory.breakpoints)


def _moving_state():
    # The chapter's first example at 0.3 s: well inside 1 m/s and 6 m/s^2.
    running = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    return running.state(0.3)


def test_a_movement_shorter_than_two_sample_periods_is_refused():
    # 0.3 m in 0.015 s at 100 Hz: one sample between zeros; refused with the reason.
    reason = params.check_snapshot(_snapshot(goal=(0.3, 0.0), via_points=(), duration=0.015))
    assert 'shorter than two sample periods at rate_hz=100.0 Hz (0.02 s)' in reason, reason
    assert params.check_snapshot(_snapshot(duration=0.02)) == ''
    assert 'two sample periods' in params.check_snapshot(_snapshot(duration=0.0019,
                                                                   rate_hz=1000.0))
    assert params.check_snapshot(_snapshot(duration=0.002, rate_hz=1000.0)) == ''


def test_the_shortest_duration_is_never_below_two_sample_periods():
    # A 1 um movement: within the limits in microseconds, streamed in two periods.
    trajectory = request_plans.movement_within_limits(
        _snapshot(goal=(1e-6, 0.0), via_points=(), duration=0.0), [0.0, 0.0])
    assert trajectory.duration == 0.02
    assert _on_grid(trajectory)
    assert trajectory.peak_speed() <= 1.0 and trajectory.peak_acceleration() <= 6.0


def test_the_defaults_limit_the_movement():
    # No params file: the limits of config/minjerk.yaml, so 0.3 m in 0.1 s is refused.
    values = params.defaults()
    assert (values['max_velocity'], values['max_acceleration']) == (1.0, 6.0)
    with pytest.raises(ValueError, match='max_velocity'):
        request_plans.movement_within_limits(
            _snapshot(goal=(0.3, 0.0), via_points=(), duration=0.1), [0.0, 0.0])


def test_refusal_names_the_shortest_duration_that_the_limits_allow():
    values = _snapshot(duration=0.3, max_velocity=1.0, max_acceleration=6.0)
    with pytest.raises(ValueError, match='exceeds') as refused:
        request_plans.movement_within_limits(values, [0.0, 0.0])
    shortest = float(re.search(r'the shortest duration within the limits is (\S+) s',
                               str(refused.value)).group(1))
    chosen = request_plans.movement_within_limits(_snapshot(
        duration=shortest, max_velocity=1.0, max_acceleration=6.0), [0.0, 0.0])
    assert chosen.peak_speed() <= 1.0 and chosen.peak_acceleration() <= 6.0
    # Duration 0 chooses exactly that one.
    zero = request_plans.movement_within_limits(
        _snapshot(duration=0.0, max_velocity=1.0, max_acceleration=6.0), [0.0, 0.0])
    assert zero.duration == shortest
    assert 'duration 0: the shortest within max_velocity=1.0 m/s and ' \
        'max_acceleration=6.0 m/s^2' in request_plans.chosen_duration_note(
            _snapshot(duration=0.0, max_velocity=1.0, max_acceleration=6.0))
    assert request_plans.chosen_duration_note(_snapshot()) == ''


def test_describe_limits_names_only_the_limits_set():
    assert request_plans.describe_limits(Limits(max_velocity=0.5)) == 'max_velocity=0.5 m/s'
    assert request_plans.describe_limits(Limits(0.0, 2.0)) == 'max_acceleration=2.0 m/s^2'


def test_via_times_fix_the_passage_times():
    values = _snapshot(goal=(0.0, 0.3), via_points=(0.1, 0.2), via_times=(0.3,), duration=1.0,
                       max_velocity=0.0, max_acceleration=0.0)
    assert params.check_snapshot(values) == ''
    trajectory = request_plans.movement_within_limits(values, [0.0, 0.0])
    assert trajectory.via_times.tolist() == [0.3]
    # The curve through the via point at 0.3 s: scipy's quintic interpolating spline
    # with the end derivatives (zero velocity and acceleration at both ends).
    from scipy.interpolate import make_interp_spline
    knots = [0.0, 0.3, 1.0]
    points = [[0.0, 0.0], [0.1, 0.2], [0.0, 0.3]]
    spline = make_interp_spline(knots, points, k=5,
                                bc_type=([(1, [0.0, 0.0]), (2, [0.0, 0.0])],
                                         [(1, [0.0, 0.0]), (2, [0.0, 0.0])]))
    times = np.linspace(0.0, 1.0, 201)
    np.testing.assert_allclose(trajectory.position(times), spline(times), rtol=0.0, atol=1e-12)


@pytest.mark.parametrize('changes, match', [
    ({'via_points': (0.1, 0.2, 0.2, 0.1), 'via_times': (0.3,)}, 'has 1 times for 2 via points'),
    ({'via_times': (0.3,), 'duration': 0.0}, 'need a duration in seconds'),
])
def test_via_times_that_do_not_fit_are_refused_with_the_reason(changes, match):
    assert match in params.check_snapshot(_snapshot(**changes))


def test_via_times_values_are_checked_like_every_list():
    assert params.check_value('via_times', [0.2, 0.5]) == ((0.2, 0.5), '')
    assert 'expected a list of numbers' in params.check_value('via_times', 'abc')[1]
    assert 'finite' in params.check_value('via_times', [float('nan')])[1]
    with pytest.raises(ValueError, match='via_times'):  # the planner's own rule
        request_plans.movement_within_limits(_snapshot(via_times=(1.5,), duration=1.0,
                                                       max_velocity=0.0,
                                                       max_acceleration=0.0), [0.0, 0.0])
