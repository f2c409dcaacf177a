"""Pure validators and reference-state helpers of the node (no ROS)."""

import math
import re

from minjerk_ros.motion import params, vectors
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
    ('duration', 0.0, 0.0),  # the shortest within the limits (H5)
    ('stop_duration', 0.0, 0.0),
    ('frame_id', 'base_link', 'base_link'),
    ('publish_when_idle', False, False),
    ('stream_priority', 0, 0),
    ('stream_priority', 99, 99),
    ('stream_cpu_affinity', [], ()),
    ('stream_cpu_affinity', [3, 1, 3], (1, 3)),
    ('stream_cpu_affinity', (0, 1023), (0, 1023)),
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
    ('duration', 0.005, r'duration=0.005 s: must be a finite number from 0.01 to 3600.0'),
    ('duration', math.inf, 'duration=inf s'),
    ('duration', 'fast', "duration: expected a number .*'fast'"),
    ('duration', True, 'duration: expected a number'),
    ('rate_hz', 0.5, 'rate_hz=0.5 Hz'),
    ('frame_id', '', 'frame_id=.*non-empty'),
    ('frame_id', 'my frame', 'frame_id=.*without spaces'),
    ('publish_when_idle', 1, 'publish_when_idle: expected true or false'),
    ('stream_priority', 100, r'^stream_priority=100: must be an integer from 0 to 99 '
                             r'\(0 = the normal scheduler\)$'),
    ('stream_priority', -1, 'stream_priority=-1: must be an integer from 0 to 99'),
    ('stream_priority', 50.0, 'stream_priority=50.0: must be an integer'),
    ('stream_priority', True, 'stream_priority=True: must be an integer'),
    ('stream_priority', None, 'stream_priority: cannot be unset .*an integer'),
    ('stream_cpu_affinity', [1024], r'^stream_cpu_affinity\[0\]=1024: a CPU index must be from '
                                    r'0 to 1023 \(\[\] = any CPU\)$'),
    ('stream_cpu_affinity', [0, -1], r'^stream_cpu_affinity\[1\]=-1: a CPU index'),
    ('stream_cpu_affinity', [1.0], r'^stream_cpu_affinity: expected a list of CPU indices '
                                   r'\(integer\[\]\), e\.g\. \[1\] or \[\], got 1\.0 at index 0$'),
    ('stream_cpu_affinity', [True], 'got True at index 0'),
    ('stream_cpu_affinity', 1, r'expected a list of CPU indices .*, got 1$'),
    ('stream_cpu_affinity', '[1]', r"got '\[1\]'$"),
    ('stream_cpu_affinity', None, r'stream_cpu_affinity: cannot be unset .*integer\[\]'),
    # Not set (a delete request): named as such, never as a missing decimal point.
    ('goal', None, r'goal: cannot be unset or deleted; give a list of numbers'),
    ('via_points', None, r'via_points: cannot be unset .*\[\]'),
    ('duration', None, r'duration: cannot be unset or deleted; give a number \(s\)'),
    ('frame_id', None, 'frame_id: cannot be unset'),
    ('stamped', None, 'stamped: cannot be unset .*true or false'),
    # ros2 param set sends "[0.3, 0]" as a string: the fix is spelled out.
    ('goal', '[0.3, 0]', r"got the string '\[0.3, 0\]'.*e\.g\. \[0\.3, 0\.0\]$"),
    ('via_points', '[1, -2, 0.5]', r'e\.g\. \[1\.0, -2\.0, 0\.5\]$'),
    ('goal', 0.3, r'got the single number 0\.3; write \[0\.3\]'),
    ('goal', 3, r'got the single number 3; write \[3\.0\]'),
    ('goal', [[0.0, 0.3]], r'nested list \[\[0\.0, 0\.3\]\]; write one flat list, e\.g\. '
                           r'\[0\.0, 0\.3\]'),
    ('via_points', ([0.1, 0.2], [0.3, 0.4]), r'e\.g\. \[0\.1, 0\.2, 0\.3, 0\.4\]'),
    # Control characters in frame_id (a NUL would end the string in C).
    ('frame_id', 'a\x00b', r"frame_id='a\\x00b': control characters \('\\x00'\) are not"),
    ('frame_id', 'a\x01b', r"control characters \('\\x01'\)"),
    ('frame_id', 'tab\there', r"control characters \('\\t'\)"),
    ('frame_id', 'del\x7f', r"control characters \('\\x7f'\)"),
    # Numbers as repr: the shortest text that reads back as the same double.
    ('duration', 1e308, r'^duration=1e\+308 s: must be a finite number from 0\.01 to 3600\.0'
                        r'(, or 0\.0 for the shortest duration .*)?$'),
    ('duration', 0.1 + 0.2 + 3600, r'^duration=3600\.3 s'),
    ('stop_duration', -5e-324, r'^stop_duration=-5e-324 s'),
    ('rate_hz', 2000.0000000000002, r'^rate_hz=2000\.0000000000002 Hz'),
    ('goal', [0.1, -1e308 * 10], r'^goal\[1\] is -inf'),
])
def test_invalid_values_are_named_with_value_and_rule(name, value, match):
    canonical, reason = params.check_value(name, value)
    assert canonical is None
    assert reason.startswith(name)
    assert re.search(match, reason), reason
    assert '\n' not in reason and len(reason) < 250, reason


@pytest.mark.parametrize('name, value, expected', [
    # ROS 2's YAML parser gives `[]` no type: the node is handed None.
    ('via_points', None, ((), '')),
    ('start', None, ((), '')),
    ('stream_cpu_affinity', None, ((), '')),
    ('goal', None, (None, 'goal=[]: must have 1 to 3 coordinates (x, y, z), got 0')),
    ('duration', None, (None, 'duration: got an empty list [], expected a number')),
    ('frame_id', None, (None, 'frame_id: got an empty list [], expected a frame id (string)')),
    ('rate_hz', 100, (100.0, '')),
    ('goal', [0, 3], ((0.0, 3.0), '')),
])
def test_start_up_values(name, value, expected):
    canonical, reason = params.check_initial(name, value)
    assert (canonical, reason) == expected
    assert type(canonical) is type(expected[0])  # noqa: E721 (100 -> 100.0, not 100)


@pytest.mark.parametrize('old, changes, changed, match', [
    # The case: a 1-D goal would read the 2-D via point as two 1-D points.
    ({}, {'goal': (0.3,)}, {'goal'},
     r'^goal=\[0\.3\]: changes the dimension from 2 to 1, but via_points=\[0\.1, 0\.2\] '
     r'were not given with it and hold 2-D points; set via_points \(1 value per point, or '
     r'\[\]\) in the same request'),
    ({}, {'goal': (0.1, 0.2, 0.3, 0.4)[:3], 'via_points': (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)},
     {'goal'}, 'from 2 to 3'),
    # Via points in the same request, or none stored: fine.
    ({}, {'goal': (0.3,), 'via_points': (0.1, 0.2)}, {'goal', 'via_points'}, None),
    ({}, {'goal': (0.3,), 'via_points': ()}, {'goal', 'via_points'}, None),
    ({'via_points': ()}, {'goal': (0.3,), 'via_points': ()}, {'goal'}, None),
    # Same dimension: the stored via points keep their meaning.
    ({}, {'goal': (0.2, 0.1)}, {'goal'}, None),
])
def test_dimension_change_needs_its_via_points(old, changes, changed, match):
    before = dict(params.defaults(), **old)
    after = dict(before, **changes)
    reason = params.check_dimension_change(before, after, changed)
    if match is None:
        assert reason == ''
    else:
        assert re.search(match, reason), reason


@pytest.mark.parametrize('names, match', [
    (['durration'], r"^unknown parameter 'durration' \(did you mean 'duration'\?\); this "
                    r'node has: duration, frame_id, goal'),
    (['via_point', 'xyz'], r"^unknown parameters 'via_point' \(did you mean 'via_points'\?\), "
                           r"'xyz'; this node has"),
])
def test_unknown_parameters_are_named_with_a_suggestion(names, match):
    reason = params.unknown_reason(names, list(params.SPECS))
    assert re.search(match, reason), reason


@pytest.mark.parametrize('args, expected', [
    (['prog', '-p', 'x:=1'], []),  # not a ROS argument: before --ros-args
    (['prog', '--ros-args', '-r', '__ns:=/left', '-p', 'goal:=[0.1]', '--params-file', 'a.yaml',
      '--log-level', 'debug', '--', '--params-file', 'b.yaml', '--ros-args', '--param', 'y:=2'],
     [('rule', 'goal:=[0.1]'), ('file', 'a.yaml'), ('rule', 'y:=2')]),
    (['--ros-args', '-p'], []),
])
def test_ros_arguments(args, expected):
    assert params.ros_arguments(args) == expected


def test_scan_finds_what_ros_would_silently_change(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    goal: [[0.0, 0.3]]\n'
                    '    frame_id: "a\\x00b"\n    via_points:\n      - [0.1, 0.2]\n'
                    '      - [0.3, 0.4]\n    other: [[1.0]]\n'
                    '/elsewhere:\n  ros__parameters:\n    goal: [[9.0]]\n')
    # What rcl handed the node: the flattened and cut values (test_param_files.py).
    handed = {'goal': [0.0, 0.3], 'frame_id': 'a', 'via_points': [0.1, 0.2, 0.3, 0.4],
              'start': [0.0, 0.0], 'other': [1.0]}
    reasons = params.scan_arguments(
        ['--ros-args', '--params-file', str(path), '-p', 'start:=[[0.0, 0.0]]',
         '-p', 'elsewhere:goal:=[[1.0]]'], '/minjerk', handed)
    assert len(reasons) == 4, reasons
    goal, frame, via, start = reasons
    assert goal == (f'--params-file {path} (/**): goal: [[0.0, 0.3]] is a nested list, which '
                    f'ROS 2 would silently flatten; write one flat list: goal: [0.0, 0.3]')
    assert frame == (f"--params-file {path} (/**): frame_id='a\\x00b': control characters "
                     f"('\\x00') are not allowed (ROS 2 would store 'a')")
    assert via.endswith('write one flat list: via_points: [0.1, 0.2, 0.3, 0.4]')
    assert start.startswith('-p start:=[[0.0, 0.0]]: start: [[0.0, 0.0]] is a nested list')
    # Values rcl did not hand this node, flat clean values and unreadable files: nothing.
    assert params.scan_arguments(['--ros-args', '--params-file', str(path)], '/minjerk',
                                 {'goal': [1.0]}) == []
    path.write_text('minjerk:\n  ros__parameters:\n    goal: [0.0, 0.3]\n    frame_id: map\n')
    assert params.scan_arguments(['--ros-args', '--params-file', str(path),
                                  '--params-file', str(tmp_path / 'missing.yaml')],
                                 '/minjerk', {'goal': [0.0, 0.3], 'frame_id': 'map'}) == []


@pytest.mark.parametrize('rules, handed, expected', [
    # The last rule for this node is checked as the node checks its values.
    (['-p', 'max_velocity:=0,5'], {'max_velocity': '0,5'},
     ["-p max_velocity:=0,5: max_velocity: expected a number (m/s), got '0,5'"]),
    (['-p', 'duration:=x', '-p', 'duration:=2.0'], {'duration': 2.0}, []),
    (['-p', 'other:duration:=x'], {}, []),  # another node's
    (['-p', 'minjerk:duration:=x'], {}, ['-p minjerk:duration:=x: duration: expected a number']),
    # Another type than the value handed: rcl kept another value and dropped the rule.
    (['-p', 'goal:=[0.0, 0.3]'], {'goal': 0.5},
     ['-p goal:=[0.0, 0.3]: goal: ROS 2 kept the value 0.5 (double) that a params file or '
      'another rule gives it, and dropped this one (double[]); give them one type']),
    (['-p', 'max_velocity:=2'], {'max_velocity': 2}, []),
])
def test_scan_checks_the_rules_for_this_node(rules, handed, expected):
    reasons = params.scan_arguments(['--ros-args', *rules], '/minjerk', handed)
    assert len(reasons) == len(expected), reasons
    for reason, start in zip(reasons, expected):
        assert reason.startswith(start), reason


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
    assert vectors.project(np.array([0.1, 0.2, 0.0]), 2, 'x').tolist() == [0.1, 0.2]
    with pytest.raises(ValueError, match='z=0.3 of the reference'):
        vectors.project(np.array([0.1, 0.2, 0.3]), 2, 'reference')
    assert vectors.pad3([0.5]).tolist() == [0.5, 0.0, 0.0]
