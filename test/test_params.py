"""Pure validators and reference-state helpers of the node (no ROS)."""

import math
import re

from minjerk_ros import motion, params
from minjerk_ros.trajectory import plan
import numpy as np
import pytest


@pytest.mark.parametrize('name, value, expected', [
    ('goal', [0.0, 0.3], (0.0, 0.3)),
    ('goal', [1, 2, 3], (1.0, 2.0, 3.0)),
    ('via_points', [], ()),
    ('via_points', (0.1, 0.2, 0.3, 0.4), (0.1, 0.2, 0.3, 0.4)),
    ('start', [], ()),
    ('start', [0.5], (0.5,)),
    ('duration', 2, 2.0),
    ('duration', 0.01, 0.01),
    ('stop_duration', 0.0, 0.0),
    ('frame_id', 'base_link', 'base_link'),
    ('publish_when_idle', False, False),
])
def test_valid_values_become_canonical(name, value, expected):
    assert params.check_value(name, value) == (expected, '')


@pytest.mark.parametrize('name, value, match', [
    ('goal', [], r'goal=\[\]: must have 1 to 3 coordinates'),
    ('goal', [0.0] * 4, 'goal=.*got 4'),
    ('goal', '[0.3, 0]', 'goal: expected a list of numbers .*decimal point'),
    ('goal', [0.1, math.nan], r'goal\[1\] is nan; every coordinate must be finite'),
    ('goal', [True, 0.0], 'goal: expected a list of numbers'),
    ('via_points', [0.1, -math.inf], r'via_points\[1\] is -inf'),
    ('via_points', 0.5, 'via_points: expected a list'),
    ('start', [0.0] * 5, 'start=.*1 to 3 coordinates'),
    ('duration', 0.0, r'duration=0.0 s: must be a finite number from 0.01 to 3600.0'),
    ('duration', math.inf, 'duration=inf s'),
    ('duration', 'fast', "duration: expected a number .*'fast'"),
    ('duration', True, 'duration: expected a number'),
    ('rate_hz', 0.5, 'rate_hz=0.5 Hz'),
    ('frame_id', '', 'frame_id=.*non-empty'),
    ('frame_id', 'my frame', 'frame_id=.*without spaces'),
    ('publish_when_idle', 1, 'publish_when_idle: expected true or false'),
])
def test_invalid_values_are_named_with_value_and_rule(name, value, match):
    canonical, reason = params.check_value(name, value)
    assert canonical is None
    assert reason.startswith(name)
    assert re.search(match, reason), reason


@pytest.mark.parametrize('changes, match', [
    ({'via_points': (0.1, 0.2, 0.3)}, 'via_points=.*not a multiple of len.goal.=2'),
    ({'goal': (0.1, 0.2, 0.3)}, 'via_points=.*not a multiple of len.goal.=3'),
    ({'start': (0.1,)}, 'start=.*1 coordinates but goal has 2'),
])
def test_cross_parameter_rules(changes, match):
    values = dict(params.defaults(), **changes)
    assert re.search(match, params.check_snapshot(values))


def test_defaults_are_valid_and_split_into_points():
    values = params.defaults()
    assert params.check_snapshot(values) == ''
    assert params.via_point_list(values) == [(0.1, 0.2)]
    assert params.via_point_list(dict(values, via_points=())) == []
    assert set(params.MOVEMENT) <= set(params.SPECS)


def test_project_refuses_to_drop_a_nonzero_axis():
    assert motion.project(np.array([0.1, 0.2, 0.0]), 2, 'x').tolist() == [0.1, 0.2]
    with pytest.raises(ValueError, match='z=0.3 of the reference'):
        motion.project(np.array([0.1, 0.2, 0.3]), 2, 'reference')
    assert motion.pad3([0.5]).tolist() == [0.5, 0.0, 0.0]


@pytest.mark.parametrize('v, a', [([0.4, -0.2], [1.5, 0.3]), ([0.0, 0.6], [-2.0, 0.0])])
def test_stop_goal_gives_the_free_end_minimum_jerk_stop(v, a):
    p, duration = np.array([0.05, 0.1]), 0.2
    goal = motion.stop_goal(p, v, a, duration)
    stop = plan(p, goal, duration, start_velocity=v, start_acceleration=a)
    t = np.linspace(0.0, duration, 51)
    assert stop.velocity(t[-1]) == pytest.approx([0.0, 0.0], abs=1e-12)
    assert stop.acceleration(duration * (1 - 1e-12)) == pytest.approx([0.0, 0.0], abs=1e-6)
    # A quartic (the free end's natural condition x''''' = 0): the jerk is linear in t.
    jerk = stop.jerk(t[:-1])
    assert np.diff(jerk, 2, axis=0) == pytest.approx(np.zeros((48, 2)), abs=1e-6)
    # Any other rest point costs more.
    for shift in ([0.001, 0.0], [0.0, -0.001]):
        other = plan(p, goal + shift, duration, start_velocity=v, start_acceleration=a)
        assert other.cost() > stop.cost()


def test_plan_summary():
    curved = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    assert motion.plan_summary(curved) == (
        'duration=1 s, tau1=0.5531, tau=[0.5531], passage times=[0.5531] s')
    straight = plan([0.0], [0.3], 2.0)
    assert motion.plan_summary(straight) == 'duration=2 s, straight (no via points)'
