"""
Parameter files and -p rules as rclpy really reads them, and the node's answers.

* What ROS 2 (rcl_yaml_param_parser, rclpy 7.1.6) hands a node for the
  literals a user writes, and that params.py's explanations of the errors rcl
  raises name the parameter and the fix (real ``rclpy.init`` errors).
* params.node_pattern_matches agrees with rclpy on which section applies.
"""

import re

from minjerk_ros import params
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node

pytestmark = pytest.mark.timeout(60)

HEAD = 'minjerk:\n  ros__parameters:\n'


def _write(tmp_path, text, name='params.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _init_error(args):
    """Return the exception rclpy.init raises for ``args`` (the test fails if none)."""
    context = Context()
    try:
        rclpy.init(args=args, context=context)
    except Exception as error:  # RCLError, UnknownROSArgsError: what main() must explain
        return error
    finally:
        rclpy.try_shutdown(context=context)
    pytest.fail(f'rclpy.init accepted {args}')


def _overrides(args, namespace=None):
    """Return {name: (type, value)} that rclpy gives the node /[namespace/]minjerk."""
    context = Context()
    rclpy.init(args=args, context=context)
    try:
        node = Node('minjerk', namespace=namespace, context=context)
        try:
            # rclpy keeps the params-file and -p values here until they are declared.
            return {name: (p.type_.name, p.value) for name, p in node._parameter_overrides.items()}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('text, expected', [
    # `[]` has no type for rcl: the node is handed "not set".
    ('start: []', {'start': ('NOT_SET', None)}),
    ('via_points: []', {'via_points': ('NOT_SET', None)}),
    # Integers stay integers.
    ('rate_hz: 100', {'rate_hz': ('INTEGER', 100)}),
    ('goal: [0, 3]', {'goal': ('INTEGER_ARRAY', [0, 3])}),
    # Silently flattened and truncated: the node cannot see these (scan_arguments can).
    ('goal: [[0.0, 0.3]]', {'goal': ('DOUBLE_ARRAY', [0.0, 0.3])}),
    ('frame_id: "a\\x00b"', {'frame_id': ('STRING', 'a')}),
])
def test_what_rclpy_hands_the_node(tmp_path, text, expected):
    path = _write(tmp_path, HEAD + '    ' + text + '\n')
    assert _overrides(['prog', '--ros-args', '--params-file', path]) == expected


@pytest.mark.parametrize('rule, expected', [
    ('via_points:=[]', {'via_points': ('NOT_SET', None)}),
    ('rate_hz:=100', {'rate_hz': ('INTEGER', 100)}),
    ('goal:=[[0.0, 0.3]]', {'goal': ('DOUBLE_ARRAY', [0.0, 0.3])}),
])
def test_what_rclpy_hands_the_node_from_the_command_line(rule, expected):
    assert _overrides(['prog', '--ros-args', '-p', rule]) == expected


@pytest.mark.parametrize('text, line', [
    # rcl refuses lists that mix integers and decimals; the reason names the parameter,
    # the line and the corrected list.
    ('    duration: 1.0\n    goal: [0, 0.3]\n',
     r', line 4: goal: \[0, 0\.3\] mixes integers and decimals, which ROS 2 refuses in a '
     r'list; write every number with a decimal point: goal: \[0\.0, 0\.3\]$'),
    ('    goal: [\n      0.0,\n      1]\n',
     r', line 5: goal: \[0\.0, 1\] mixes .*goal: \[0\.0, 1\.0\]$'),
    ('    via_points:\n      - 0.1\n      - 2\n',
     r', line 5: via_points: \[0\.1, 2\] mixes .*: via_points: \[0\.1, 2\.0\]$'),
    ('    goal: ["a", 1.0]\n', r", line 3: goal: \['a', 1\.0\] mixes value types"),
    ('    goal: [0.0, 0.3\n', r': malformed YAML: while parsing a flow sequence .*line 3'),
    ('    goal:\n', r': No value at line 3 \(a params file maps a node name, or /\*\* for any '
                    r'node, to ros__parameters: name: value\)$'),
])
def test_rcl_refusals_of_a_file_are_one_line_with_the_fix(tmp_path, text, line):
    path = _write(tmp_path, HEAD + text)
    args = ['prog', '--ros-args', '--params-file', path]
    message = params.explain_startup_error(_init_error(args), args)
    assert message.startswith(f'--params-file {path}')
    assert re.search(line, message), message
    assert '\n' not in message and '/project/src' not in message


@pytest.mark.parametrize('args, match', [
    (['-p', 'goal:=[0, 0.3]'], r'^-p goal:=\[0, 0\.3\]: goal: \[0, 0\.3\] mixes integers and '
                               r'decimals.*: goal: \[0\.0, 0\.3\]$'),
    (['-p', 'minjerk:start:=[0.0, 1]'],
     r'^-p minjerk:start:=\[0\.0, 1\]: start: .*\[0\.0, 1\.0\]$'),
    (['-p', 'duration=2.0'], r'^-p duration=2\.0: not a parameter rule; write -p name:=value'),
    (['--params-file', '/nonexistent/x.yaml'],
     r'^--params-file /nonexistent/x\.yaml: cannot open the file'),
    (['--durration', '2'], r"^unknown ROS argument\(s\) \['--durration', '2'\]"),
])
def test_rcl_refusals_of_arguments_are_one_line(args, match):
    args = ['prog', '--ros-args', *args]
    message = params.explain_startup_error(_init_error(args), args)
    assert re.search(match, message), message
    assert '\n' not in message and '/project/src' not in message


@pytest.mark.parametrize('key', ['/**', 'minjerk', '/minjerk', '/*', '/**/minjerk', '/*/minjerk',
                                 '/left/minjerk', '/left/*', '/right/minjerk'])
@pytest.mark.parametrize('namespace', [None, '/left', '/a/b'])
def test_section_matching_agrees_with_rclpy(tmp_path, key, namespace):
    path = _write(tmp_path, f'{key}:\n  ros__parameters:\n    duration: 2.5\n')
    applied = 'duration' in _overrides(['prog', '--ros-args', '--params-file', path], namespace)
    fqn = f'{namespace or ""}/minjerk'
    assert params.node_pattern_matches(key, fqn) is applied
