"""request_plans: what the node plans for a request, without a node (numpy only)."""

import re

from minjerk_ros import params, request_plans
from minjerk_ros.limits import Limits
from minjerk_ros.timegrid import nanoseconds, seconds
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


def test_stop_without_an_acceleration_limit_lasts_stop_duration():
    p, v, a = _moving_state()
    trajectory, reason = request_plans.stop_within_limits(
        p, v, a, Limits(max_velocity=1.0), stop_duration=0.4)
    assert reason == ''
    assert trajectory.duration == pytest.approx(0.4, abs=1e-9)
    assert trajectory.peak_speed() <= 1.0
    assert _on_grid(trajectory)
    np.testing.assert_allclose(trajectory.state(0.0), (p, v, a), rtol=1e-12, atol=1e-15)


def test_stop_with_an_acceleration_limit_is_the_shortest_within_it():
    p, v, a = _moving_state()
    limits = Limits(max_velocity=1.0, max_acceleration=6.0)
    trajectory, reason = request_plans.stop_within_limits(p, v, a, limits, stop_duration=5.0)
    assert reason == ''
    assert _on_grid(trajectory)
    assert trajectory.peak_acceleration() <= 6.0 and trajectory.peak_speed() <= 1.0
    # Independent check: the stop of a slightly shorter duration brakes harder than allowed.
    shorter = trajectory.duration * (1.0 - 1e-6)
    rest = p + v * shorter / 2.0 + a * shorter ** 2 / 12.0
    faster = plan(p, rest, shorter, start_velocity=v, start_acceleration=a)
    dense = np.linspace(0.0, shorter, 20001)
    assert np.linalg.norm(faster.acceleration(dense), axis=1).max() > 6.0 * (1.0 - 1e-9)


def test_stop_that_cannot_keep_within_the_limits_says_why():
    p, v, a = _moving_state()
    trajectory, reason = request_plans.stop_within_limits(
        p, v, a, Limits(max_velocity=0.01, max_acceleration=6.0), stop_duration=0.2)
    assert 'max_velocity' in reason, reason
    np.testing.assert_allclose(trajectory.velocity(0.0), v, rtol=1e-12)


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
