"""
Parameter files and -p rules as rclpy really reads them, and the node's answers.

* What ROS 2 (rcl_yaml_param_parser 9.2.8, rclpy 7.1.6) hands a node for the
  literals a user writes, including the upstream defects the node works
  around: each such test fails once upstream fixes the defect, and then the
  workaround it names can go.
* That a start-up error rcl raises is explained in one line naming the
  parameter and the fix (real ``rclpy.init`` errors).
"""

import re

from conftest import call_future, wait_until
from minjerk_ros.motion import params
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
import yaml

pytestmark = pytest.mark.timeout(180)  # the first use of `installed` builds it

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
    # Upstream defects (params._as_rcl_stores): silently flattened and cut at the NUL.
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


def test_rcl_keeps_one_of_two_types_by_type_not_by_order():
    # Upstream defect (params.scan_arguments): of a params file's value and a later -p
    # value of another type, rcl keeps one by its type (here the double, not the
    # string), whatever their order; of the same type the later wins.
    assert _overrides_with_file('max_velocity: 1.0', ['-p', 'max_velocity:=x']) == \
        {'max_velocity': ('DOUBLE', 1.0)}
    assert _overrides_with_file('goal: 0.5', ['-p', 'goal:=[0.0, 0.3]']) == \
        {'goal': ('DOUBLE', 0.5)}
    assert _overrides_with_file('max_velocity: 1.0', ['-p', 'max_velocity:=2.0']) == \
        {'max_velocity': ('DOUBLE', 2.0)}


def _overrides_with_file(text, rules):
    import tempfile
    with tempfile.NamedTemporaryFile('w', suffix='.yaml') as stream:
        stream.write('/**:\n  ros__parameters:\n    ' + text + '\n')
        stream.flush()
        return _overrides(['prog', '--ros-args', '--params-file', stream.name, *rules])


@pytest.mark.parametrize('text, found', [
    # rcl refuses lists that mix integers and decimals (ros2/rcl#463); the line names the
    # parameter and the corrected list after rcl's own message.
    ('    duration: 1.0\n    goal: [0, 0.3]\n',
     r'line_num 4; --params-file \S+ \(/minjerk\): goal: \[0, 0\.3\] mixes integers and '
     r'decimals, which ROS 2 refuses in a list; write every number with a decimal point: '
     r'goal: \[0\.0, 0\.3\]$'),
    ('    goal: [\n      0.0,\n      1]\n', r'mixes .*goal: \[0\.0, 1\.0\]$'),
    ('    via_points:\n      - 0.1\n      - 2\n', r'mixes .*: via_points: \[0\.1, 2\.0\]$'),
    ('    goal: ["a", 1.0]\n', r"goal: \['a', 1\.0\] mixes value types"),
    ('    goal: [0.0, 0.3\n',
     r'near line 3; --params-file \S+: malformed YAML: while parsing a flow sequence .*line 3'),
    ('    goal:\n', r'Error: No value at line 3$'),
])
def test_rcl_refusals_of_a_file_are_one_line_with_the_fix(tmp_path, text, found):
    path = _write(tmp_path, HEAD + text)
    args = ['prog', '--ros-args', '--params-file', path]
    message = params.explain_startup_error(_init_error(args), args)
    assert message.startswith(f"failed to initialize rcl: Couldn't parse params file: "
                              f"'--params-file {path}'"), message
    assert re.search(found, message), message
    assert '\n' not in message and '/project/src' not in message


@pytest.mark.parametrize('args, match', [
    (['-p', 'goal:=[0, 0.3]'], r'; -p goal:=\[0, 0\.3\]: goal: \[0, 0\.3\] mixes integers and '
                               r'decimals.*: -p goal:=\[0\.0, 0\.3\]$'),
    (['-p', 'minjerk:start:=[0.0, 1]'],
     r'; -p minjerk:start:=\[0\.0, 1\]: start: .*: -p minjerk:start:=\[0\.0, 1\.0\]$'),
    (['-p', 'duration=2.0'], r'; -p duration=2\.0: not a parameter rule; write -p name:=value'),
    (['--params-file', '/nonexistent/x.yaml'],
     r"^failed to initialize rcl: Couldn't parse params file: '--params-file "
     r"/nonexistent/x\.yaml'\. Error: Error opening YAML file$"),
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
def test_a_nested_list_is_found_where_rclpy_applies_it(tmp_path, key, namespace):
    # Which section applies is rclpy's decision: the scan finds the nested list by the
    # value rclpy handed the node, in every section rule rclpy follows.
    path = _write(tmp_path, f'{key}:\n  ros__parameters:\n    goal: [[0.1, 0.3]]\n')
    args = ['prog', '--ros-args', '--params-file', path]
    handed = {name: list(value) for name, (_, value) in _overrides(args, namespace).items()}
    fqn = f'{namespace or ""}/minjerk'
    reasons = params.scan_arguments(args, fqn, handed)
    assert len(reasons) == ('goal' in handed), (handed, reasons)


def test_rclpy_writes_a_refused_type_into_the_descriptor(ros_context):
    # Upstream defect (MinJerkNode.describe_parameter): with dynamic typing rclpy writes
    # the type of a value it is asked to set into the stored descriptor, also when the
    # request is refused.
    from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
    node = Node('descriptor_check', context=ros_context)
    try:
        node.declare_parameter('x', 1.0, ParameterDescriptor(dynamic_typing=True))
        node.add_on_set_parameters_callback(lambda _: SetParametersResult(successful=False))
        (result,) = node.set_parameters([Parameter('x', value='text')])
        assert not result.successful and node.get_parameter('x').value == 1.0
        assert node.describe_parameter('x').type == Parameter.Type.STRING.value
    finally:
        node.destroy_node()


def test_rclpys_undeclared_parameter_message_loses_the_first_name(ros_context):
    # Upstream defect (node._UnknownParameters): rclpy lists the undeclared names from a
    # generator that any() has already consumed up to the first of them.
    from rclpy.exceptions import ParameterNotDeclaredException
    node = Node('undeclared_check', context=ros_context)
    try:
        with pytest.raises(ParameterNotDeclaredException) as refused:
            node.set_parameters([Parameter('durration', value=1.0)])
        assert 'durration' not in str(refused.value)
    finally:
        node.destroy_node()


# --- the node's answers ---------------------------------------------------------


class Running:
    """A MinJerkNode from command-line style arguments, a client, and a spinning executor."""

    def __init__(self, context, spin_thread, cli_args, namespace=''):
        from minjerk_ros.ros.node import MinJerkNode
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter_client import AsyncParameterClient
        self.node = MinJerkNode(context=context, cli_args=['--ros-args', *cli_args])
        self.fqn = self.node.get_fully_qualified_name()
        self.client = rclpy.create_node('param_files_client', context=context)
        self.parameters = AsyncParameterClient(self.client, self.fqn)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client)
        self.thread = spin_thread(self.executor)
        assert self.parameters.wait_for_services(timeout_sec=10.0)

    def dump(self):
        """Return what ``ros2 param dump`` prints for the node, as ros2cli builds it."""
        # ros2param/verb/dump.py (Humble and later): list_parameters, then get_parameters
        # of the sorted names, each value by ros2param.api.get_value, nested at '.',
        # under the node's full name; yaml.dump(default_flow_style=False).
        names = sorted(call_future(self.parameters.list_parameters()).result.names)
        values = call_future(self.parameters.get_parameters(names)).values
        tree = {}
        for name, value in zip(names, values):
            *parents, last = name.split('.')
            branch = tree
            for parent in parents:
                branch = branch.setdefault(parent, {})
            branch[last] = _get_value(value)
        return yaml.dump({self.fqn: {'ros__parameters': tree}}, default_flow_style=False)

    def close(self):
        self.thread.stop()
        self.executor.shutdown(timeout_sec=2.0)
        self.client.destroy_node()
        self.node.destroy_node()


def _get_value(value):
    """ros2param.api.get_value: the Python value of a ParameterValue message."""
    from rcl_interfaces.msg import ParameterType as T
    fields = {T.PARAMETER_BOOL: 'bool_value', T.PARAMETER_INTEGER: 'integer_value',
              T.PARAMETER_DOUBLE: 'double_value', T.PARAMETER_STRING: 'string_value',
              T.PARAMETER_BYTE_ARRAY: 'byte_array_value',
              T.PARAMETER_BOOL_ARRAY: 'bool_array_value',
              T.PARAMETER_INTEGER_ARRAY: 'integer_array_value',
              T.PARAMETER_DOUBLE_ARRAY: 'double_array_value',
              T.PARAMETER_STRING_ARRAY: 'string_array_value'}
    if value.type not in fields:
        return None
    got = getattr(value, fields[value.type])
    return got if value.type <= T.PARAMETER_STRING else list(got)


@pytest.fixture
def running(spin_thread):
    """Yield a factory of Running nodes, each in a context of its own; all closed after."""
    made = []

    def start(*cli_args):
        context = Context()
        rclpy.init(context=context)
        try:
            made.append((Running(context, spin_thread, cli_args), context))
        except BaseException:
            rclpy.try_shutdown(context=context)
            raise
        return made[-1][0]

    yield start
    for item, context in made:
        try:
            item.close()
        finally:
            rclpy.try_shutdown(context=context)


def _stored(node):
    """Return {name: (type name, value)} of every parameter a node holds."""
    names = node.list_parameters([], 0).names
    return {name: (node.get_parameter(name).type_.name, _plain(node.get_parameter(name).value))
            for name in names}


def _plain(value):
    return list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') else value


def _same_plan(a, b):
    return (np.array_equal(a.breakpoints, b.breakpoints) and
            np.array_equal(a.coefficients, b.coefficients))


DUMPED_CASES = {
    # Every value a dump can hold for us, including [] (which ROS 2 reads back untyped)
    # and read-only parameters given as integers.
    'defaults': [],
    'straight, empty start, integers': [
        'straight.yaml', 'minjerk:\n  ros__parameters:\n    goal: [0.25, 0.05]\n'
        '    via_points: []\n    start: []\n    duration: 2\n    rate_hz: 250\n'
        '    stop_duration: 0\n    frame_id: map\n    publish_when_idle: false\n'
        '    stamped: true\n    initial_position: [0, 0]\n'],
    '3-D with a start, namespaced': [
        'three.yaml', '/**:\n  ros__parameters:\n    goal: [0.1, 0.2, 0.3]\n'
        '    via_points: [0.05, 0.1, 0.05, 0.1, 0.15, 0.2]\n    start: [0.0, 0.0, 0.1]\n'
        '    initial_position: [0.0, 0.0, 0.0]\n    duration: 1.5\n'
        # A frame id YAML would read as a boolean unless quoted (yaml.dump quotes it).
        '    frame_id: "on"\n', '-r', '__ns:=/left'],
}


@pytest.mark.parametrize('case', DUMPED_CASES)
def test_a_dump_loads_again_and_gives_the_same_node(running, tmp_path, case):
    args = list(DUMPED_CASES[case])
    if args:
        args[:2] = ['--params-file', _write(tmp_path, args[1], args[0])]
    first = running(*args)
    dump = first.dump()
    before, plan_before = _stored(first.node), first.node.pending_trajectory
    fqn = first.fqn
    first.close()
    path = _write(tmp_path, dump, 'dump.yaml')
    # A dump is keyed by the full node name: it needs the same namespace to apply.
    namespace = ['-r', f'__ns:={fqn.rsplit("/", 1)[0]}'] if fqn.count('/') > 1 else []
    second = running('--params-file', path, *namespace)
    assert second.fqn == fqn
    assert _stored(second.node) == before, dump
    assert _same_plan(second.node.pending_trajectory, plan_before)
    # And what a dump holds is typed as the node declares it: doubles, never integers.
    loaded = yaml.safe_load(dump)[fqn]['ros__parameters']
    for name, spec in params.SPECS.items():
        if spec.kind in ('number', 'duration'):
            assert isinstance(loaded[name], float), (name, loaded[name])
    assert second.dump() == dump


@pytest.mark.parametrize('args', [
    ['--params-file', 'FILE:minjerk:\n  ros__parameters:\n    via_points: []\n    start: []\n'
     '    stream_cpu_affinity: []\n'],
    ['-p', 'via_points:=[]', '-p', 'start:=[]', '-p', 'stream_cpu_affinity:=[]'],
])
def test_empty_lists_mean_what_the_readme_says(running, tmp_path, args):
    if args[1].startswith('FILE:'):
        args[1] = _write(tmp_path, args[1][5:])
    h = running(*args)
    for name, kind in (('via_points', 'DOUBLE_ARRAY'), ('start', 'DOUBLE_ARRAY'),
                       ('stream_cpu_affinity', 'INTEGER_ARRAY')):
        stored = h.node.get_parameter(name)
        assert (stored.type_.name, list(stored.value)) == (kind, [])
    trajectory = h.node.pending_trajectory
    assert trajectory.via_times.size == 0  # straight
    assert trajectory.start.tolist() == [0.0, 0.0]  # from the reference position


@pytest.mark.parametrize('args', [
    ['--params-file', 'FILE:minjerk:\n  ros__parameters:\n    rate_hz: 100\n    duration: 2\n'
     '    stop_duration: 0\n    goal: [0, 1]\n    initial_position: [0, 0]\n'
     '    via_points: [0, 2]\n    max_velocity: 10\n    max_acceleration: 0\n'],
    ['-p', 'rate_hz:=100', '-p', 'duration:=2', '-p', 'stop_duration:=0', '-p', 'goal:=[0, 1]',
     '-p', 'initial_position:=[0, 0]', '-p', 'via_points:=[0, 2]', '-p', 'max_velocity:=10',
     '-p', 'max_acceleration:=0'],
])
def test_integers_are_stored_as_doubles(running, tmp_path, args):
    if args[1].startswith('FILE:'):
        args[1] = _write(tmp_path, args[1][5:])
    h = running(*args)
    stored = _stored(h.node)
    assert stored['rate_hz'] == ('DOUBLE', 100.0)
    assert stored['duration'] == ('DOUBLE', 2.0)
    assert stored['stop_duration'] == ('DOUBLE', 0.0)
    assert stored['goal'] == ('DOUBLE_ARRAY', [0.0, 1.0])
    assert stored['initial_position'] == ('DOUBLE_ARRAY', [0.0, 0.0])
    assert stored['via_points'] == ('DOUBLE_ARRAY', [0.0, 2.0])
    # Read-only stays read-only, and remote clients see the double too.
    assert h.node.describe_parameter('rate_hz').read_only
    (value,) = call_future(h.parameters.get_parameters(['rate_hz'])).values
    assert (value.type, value.double_value) == (Parameter.Type.DOUBLE.value, 100.0)
    (result,) = call_future(h.parameters.set_parameters(
        [Parameter('rate_hz', Parameter.Type.DOUBLE, 50.0)])).results
    assert not result.successful and 'rate_hz' in result.reason


@pytest.mark.parametrize('text, rules, match', [
    # Nested lists: ROS 2 would flatten them; refused, with the flat list to write.
    ('goal: [[0.0, 0.3]]', [],
     r'^--params-file .*\(/minjerk\): goal: \[\[0\.0, 0\.3\]\] is a nested list, which ROS 2 '
     r'would silently flatten; write one flat list: goal: \[0\.0, 0\.3\]$'),
    ('', ['-p', 'via_points:=[[0.1, 0.2]]'], r'^-p via_points:=\[\[0\.1, 0\.2\]\]: via_points: '),
    # A NUL would cut the frame id short ('a'); control characters are refused.
    ('frame_id: "a\\x00b"', [], r"frame_id='a\\x00b': control characters \('\\x00'\) are not "
                                r"allowed \(ROS 2 would store 'a'\)$"),
    ('frame_id: "a\\tb"', [], r"frame_id='a\\tb': control characters \('\\t'\)"),
    # Unknown parameters (a typo would otherwise leave the default silently).
    ('durration: 5.0', [],
     r"^unknown parameter 'durration' \(did you mean 'duration'\?\) for /minjerk, from a "
     r'params file or -p \(remove it or correct its name\); this node has: duration, '),
    ('', ['-p', 'via_point:=[0.1, 0.2]'], r"'via_point' \(did you mean 'via_points'\?\)"),
    # [] where a number is wanted.
    ('duration: []', [], r'^duration: got an empty list \[\], expected a number$'),
    # A dimension change without its via points (the defaults are 2-D).
    ('goal: [0.3]', [], r'^goal=\[0\.3\]: changes the dimension from 2 to 1, but '
                        r'via_points=\[0\.1, 0\.2\] were not given'),
])
def test_start_up_refusals_name_the_cause(ros_context, tmp_path, text, rules, match):
    from minjerk_ros.ros.node import MinJerkNode
    args = ['--ros-args', *rules]
    if text:
        args += ['--params-file', _write(tmp_path, HEAD + '    ' + text + '\n')]
    with pytest.raises(ValueError) as refused:
        MinJerkNode(context=ros_context, cli_args=args)
    assert re.search(match, str(refused.value)), str(refused.value)
    assert '\n' not in str(refused.value)


def test_a_rule_rcl_drops_for_its_type_is_refused(ros_context, tmp_path):
    from minjerk_ros.ros.node import MinJerkNode
    path = _write(tmp_path, '/**:\n  ros__parameters:\n    goal: 0.5\n')
    with pytest.raises(ValueError) as refused:
        MinJerkNode(context=ros_context,
                    cli_args=['--ros-args', '--params-file', path, '-p', 'goal:=[0.0, 0.3]'])
    assert str(refused.value) == (
        '-p goal:=[0.0, 0.3]: goal: ROS 2 kept the value 0.5 (double) that a params file or '
        'another rule gives it, and dropped this one (double[]); give them one type')


def test_cli_args_rcl_refuses_are_explained_in_one_line(ros_context, tmp_path):
    from minjerk_ros.ros.node import MinJerkNode
    path = _write(tmp_path, HEAD + '    goal: [0, 0.3]\n')
    with pytest.raises(ValueError) as refused:
        MinJerkNode(context=ros_context, cli_args=['--ros-args', '--params-file', path])
    assert str(refused.value) == (
        f"Failed to parse ROS arguments: Couldn't parse params file: '--params-file {path}'. "
        f"Error: Sequence should be of same type. Value type 'double' do not belong at "
        f'line_num 3; --params-file {path} (/minjerk): goal: [0, 0.3] mixes integers and '
        f'decimals, which ROS 2 refuses in a list; write every number with a decimal point: '
        f'goal: [0.0, 0.3]')


def test_a_dimension_change_with_its_via_points_starts(running, tmp_path):
    h = running('--params-file', _write(
        tmp_path, HEAD + '    goal: [0.3]\n    via_points: [0.1]\n    initial_position: [0.0]\n'))
    assert h.node.pending_trajectory.dim == 1
    assert h.node.pending_trajectory.via_times.size == 1


# --- requests through the parameter services ---------------------------------------


def test_unknown_and_deleted_parameters_are_named(harness):
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterValue
    from rcl_interfaces.srv import SetParameters
    h = harness()
    (result,) = h.set_params(durration=5.0)
    assert not result.successful
    assert result.reason.startswith(
        "unknown parameter 'durration' (did you mean 'duration'?); this node has: duration, ")
    result = h.set_params_atomically(goal=[0.3, 0.0], via_point=[0.2, 0.2])
    assert not result.successful
    assert result.reason.startswith("unknown parameter 'via_point' (did you mean 'via_points'?)")
    assert list(h.node.get_parameter('goal').value) == [0.0, 0.3]  # nothing stored
    # A delete request (type NOT_SET, what `ros2 param delete` sends) for our parameters.
    client = h.client.create_client(SetParameters, 'minjerk/set_parameters')
    assert client.wait_for_service(timeout_sec=20.0)
    request = SetParameters.Request(parameters=[
        ParameterMsg(name=name, value=ParameterValue(type=0)) for name in ('via_points',
                                                                           'duration')])
    via, duration = call_future(client.call_async(request)).results
    assert (via.successful, duration.successful) == (False, False)
    assert via.reason.startswith('via_points: cannot be unset or deleted; give a list')
    assert duration.reason == 'duration: cannot be unset or deleted; give a number (s)'
    assert h.node.has_parameter('via_points') and h.node.has_parameter('duration')


def test_frame_id_control_characters_and_huge_numbers_through_the_service(harness):
    h = harness()
    (result,) = h.set_params(frame_id='arm\x01base')
    assert not result.successful
    assert result.reason == ("frame_id='arm\\x01base': control characters ('\\x01') are not "
                             'allowed in a frame id')
    # (A NUL never reaches the node: rclpy's message conversion copies the string up to
    # it, so 'a\x00b' arrives as 'a', a valid frame id. Documented in the README.)
    (result,) = h.set_params(duration=1e308)
    # (rclpy checks the descriptor's range first: 'Parameter duration out of range ...'.)
    assert not result.successful
    assert 'duration' in result.reason and '1e+308' in result.reason
    assert len(result.reason) < 100, result.reason
    (result,) = h.set_params(goal=[1e308, -1e308])
    assert not result.successful and 'goal=[1e+308, -1e+308]' in result.reason
    assert len(result.reason) < 400, result.reason


def test_a_dimension_change_needs_its_via_points_in_the_same_request(harness):
    h = harness()
    (result,) = h.set_params(goal=[0.3])  # the case: via_points [0.1, 0.2] stored
    assert not result.successful
    assert result.reason.startswith('goal=[0.3]: changes the dimension from 2 to 1, but '
                                    'via_points=[0.1, 0.2] were not given with it')
    assert h.node.pending_trajectory.dim == 2
    result = h.set_params_atomically(goal=[0.3], via_points=[0.1, 0.2])  # two 1-D points
    assert result.successful, result.reason
    assert h.node.pending_trajectory.via_times.size == 2
    result = h.set_params_atomically(goal=[0.1, 0.2, 0.3], via_points=[])
    assert result.successful, result.reason
    (result,) = h.set_params(goal=[0.3, 0.1])  # no via points stored: nothing to misread
    assert result.successful, result.reason
    assert h.node.pending_trajectory.dim == 2


def test_path_is_republished_in_the_new_frame(harness):
    h = harness()
    assert wait_until(lambda: h.paths, timeout=15.0)
    before = h.paths[-1]
    assert before.header.frame_id == 'world'
    (result,) = h.set_params(frame_id='arm_base')
    assert result.successful, result.reason
    assert wait_until(lambda: h.paths[-1].header.frame_id == 'arm_base', timeout=15.0)
    after = h.paths[-1]
    assert {pose.header.frame_id for pose in after.poses} == {'arm_base'}
    # The same plan, at the same stamps: only the frame changed.
    assert after.header.stamp == before.header.stamp
    assert [p.pose.position for p in after.poses] == [p.pose.position for p in before.poses]


# --- the installed node: start-up failures are one line and status 1 ---------------


@pytest.mark.parametrize('text, extra, names', [
    # rcl refuses the file before the node exists (main() explains it).
    ('goal: [0, 0.3]', [], ('--params-file', 'line_num 3', 'goal: [0.0, 0.3]')),
    # The node refuses what rcl would change silently, or does not know.
    ('goal: [[0.0, 0.3]]', [], ('goal', 'nested list', 'goal: [0.0, 0.3]')),
    ('durration: 5.0', [], ("'durration'", "did you mean 'duration'")),
    ('duration: 1.0', ['-p', 'goal:=[0, 1.0]'], ('-p goal:=[0, 1.0]', '-p goal:=[0.0, 1.0]')),
    # -p over the file's value of the same name: checked as without the file (rcl
    # would drop a value of another type and keep the file's).
    ('max_velocity: 1.0', ['-p', 'max_velocity:=0,5'],
     ('-p max_velocity:=0,5', "max_velocity: expected a number (m/s), got '0,5'")),
    ('stop_duration: 0.2', ['-p', 'stop_duration:=0.1s'],
     ('-p stop_duration:=0.1s', "stop_duration: expected a number (s), got '0.1s'")),
    # Malformed YAML and an unknown ROS argument.
    ('goal: [0.0, 0.3', [], ('--params-file', 'malformed YAML', 'line 3')),
    ('duration: 1.0', ['--bogus'], ("unknown ROS argument(s) ['--bogus']",)),
])
def test_the_installed_node_exits_1_with_one_line(installed, tmp_path, text, extra, names):
    import subprocess
    from conftest import PACKAGE
    path = _write(tmp_path, HEAD + '    ' + text + '\n')
    executable = installed.prefix / 'lib' / PACKAGE / 'minjerk_node'
    # (Every case fails at start-up; a node that started would be ended by the timeout.)
    result = subprocess.run([str(executable), '--ros-args', '--params-file', path, *extra],
                            env=installed.env, capture_output=True, text=True, timeout=60,
                            cwd=tmp_path)
    assert result.returncode == 1, result.stderr
    lines = [line for line in (result.stderr + result.stdout).splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert 'Traceback' not in lines[0]
    for name in names:
        assert name in lines[0], lines[0]
