"""
Parameters of the minjerk node: specifications and pure validators.

No ROS imports: every function here takes plain Python values and is tested
without a node. Validators return ``(value, '')`` with the value converted to
its canonical Python type, or ``(None, reason)`` where the reason names the
parameter, the value and the rule it breaks (as in
generate_parameter_library).
"""

from collections import namedtuple
import difflib
import math
import re

from minjerk_ros.limits import MAX_DURATION, MAX_STOP_DURATION, MIN_DURATION
import yaml

MAX_DIM = 3
MAX_CPU = 1023  # the largest CPU index in Linux's default affinity mask (CPU_SETSIZE 1024)

# A parameter: kind, how its value is checked (point, optional_point, points,
# number, duration (a number, or 0 for the shortest), integer, priority (an
# integer, 0 = the normal scheduler), cpus, bool, choice, node_name, frame);
# unit, for descriptions; limits, inclusive (low, high) for numbers and
# integers, the allowed values of a choice, None otherwise. Every node of the
# package describes its parameters with a table of these.
Spec = namedtuple('Spec', 'kind default read_only unit limits description')

SPECS = {
    'goal': Spec(
        'point', (0.0, 0.3), False, 'm', None,
        'Goal position of the movement, 1 to 3 coordinates (x, y, z) in metres.'),
    'via_points': Spec(
        'points', (0.1, 0.2), False, 'm', None,
        'Via points as a flat list, len(goal) values per point, in metres; '
        'empty for a straight movement. Passage times are chosen by the planner.'),
    'duration': Spec(
        'duration', 1.0, False, 's', (0.0, MAX_DURATION),
        'Movement time t_f in seconds, from 0.01 to 3600; 0 = the shortest duration '
        'within max_velocity and max_acceleration.'),
    'start': Spec(
        'optional_point', (), False, 'm', None,
        'Start position in metres; empty = continue from the current reference position. '
        'Used when ~/start is called at rest (a running movement is always re-planned '
        'from its current state).'),
    'initial_position': Spec(
        'point', (0.0, 0.0), True, 'm', None,
        'Where the reference rests at startup, 1 to 3 coordinates in metres.'),
    'rate_hz': Spec(
        'number', 100.0, True, 'Hz', (1.0, 2000.0),
        'Publishing rate of reference_velocity and reference_pose in Hz.'),
    'frame_id': Spec(
        'frame', 'world', False, '', None,
        'Frame of reference_pose, ~/path and the TwistStamped header.'),
    'publish_when_idle': Spec(
        'bool', True, False, '', None,
        'Keep publishing (zero velocity, resting pose) at rate_hz while no movement runs.'),
    'stamped': Spec(
        'bool', False, True, '', None,
        'Publish geometry_msgs/TwistStamped instead of geometry_msgs/Twist.'),
    'stop_duration': Spec(
        'number', 0.2, False, 's', (0.0, MAX_STOP_DURATION),
        'Length in seconds of the minimum-jerk stop that ~/stop performs; '
        '0 = set the velocity to zero at once.'),
    'max_velocity': Spec(
        'number', 1.0, False, 'm/s', (0.0, 1000.0),
        'Limit on the reference speed |v| in m/s: a movement whose exact peak speed '
        'exceeds it is refused (the reason gives the shortest duration within all limits); '
        '0 = no limit.'),
    'max_acceleration': Spec(
        'number', 6.0, False, 'm/s^2', (0.0, 100000.0),
        'Limit on the reference acceleration |a| in m/s^2: a movement whose exact peak '
        'exceeds it is refused; 0 = no limit.'),
    'stream_priority': Spec(
        'priority', 50, True, '', (0, 99),
        'SCHED_FIFO priority (1 to 99) of the process that publishes reference_velocity '
        'and reference_pose; 0 = the normal scheduler. Where the system refuses it (no '
        'rtprio limit or CAP_SYS_NICE) the node warns and streams at normal priority.'),
    'stream_cpu_affinity': Spec(
        'cpus', (), True, '', (0, MAX_CPU),
        'CPUs (indices from 0) the process that publishes reference_velocity and '
        'reference_pose may run on; empty = any CPU. Where one of them is not available to '
        'the node the node warns and streams on any CPU.'),
    'stream_node': Spec(
        'node_name', '', True, '', None,
        'Name of the stream node that runs the plans: empty = start one, <node>_stream, as '
        'a process of its own; otherwise a minjerk_stream already running (e.g. on the '
        "robot's computer), its plan topic remapped to this node's ~/plan."),
    'stream_transport': Spec(
        'choice', 'udp', True, '', ('udp', 'default'),
        'DDS transport of the stream process this node starts: udp = Fast DDS over UDP '
        'only (no shared memory: opening its port can stall a publisher 333 ms, Fast-DDS '
        'issue 6535); default = the middleware as configured.'),
}

LIMITS = ('max_velocity', 'max_acceleration')

# Parameters whose change needs a new plan (the limits: checked against it again).
MOVEMENT = ('goal', 'via_points', 'duration', 'start', 'max_velocity', 'max_acceleration')


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _show(value):
    if isinstance(value, (str, bool)) or value is None:
        return repr(value)
    try:
        return repr([float(v) if _is_number(v) else v for v in value])
    except TypeError:
        return repr(value)


def _flatten(items):
    flat = []
    for item in items:
        flat.extend(_flatten(item) if isinstance(item, (list, tuple)) else [item])
    return flat


def _with_points(text):
    """Rewrite the integers of a list literal with a decimal point: '[0.3, 0]' -> '[0.3, 0.0]'."""
    return re.sub(r'(?<![\w.])([-+]?\d+)(?![\w.])', r'\1.0', text)


def _control_characters(text):
    return sorted({c for c in text if ord(c) < 0x20 or ord(c) == 0x7F})


_EXAMPLE = {'goal': '[0.0, 0.3]', 'via_points': '[0.1, 0.2] or []', 'start': '[0.0, 0.0] or []',
            'initial_position': '[0.0, 0.0]'}


def _numbers(name, value):
    """Return ``(tuple_of_floats, '')`` or ``(None, reason)`` for an array value."""
    wanted = f'{name}: expected a list of numbers (double[])'
    if value is None:
        return None, (f'{name}: cannot be unset or deleted; give a list of numbers '
                      f'(double[]), e.g. {_EXAMPLE.get(name, "[0.3, 0.0]")}')
    if isinstance(value, str) and value.strip().startswith('['):
        # ros2 param set sends a list mixing integers and decimals as a string.
        return None, (f'{wanted}, got the string {value!r}: a list that mixes integers '
                      f'and decimals arrives as a string; write every number with a '
                      f'decimal point, e.g. {_with_points(value)}')
    if _is_number(value):
        return None, f'{wanted}, got the single number {value!r}; write [{float(value)!r}]'
    if isinstance(value, (str, bytes, bool)):
        return None, f'{wanted}, got {value!r}'
    try:
        items = list(value)
    except TypeError:
        return None, f'{wanted}, got {value!r}'
    if any(isinstance(v, (list, tuple)) for v in items):
        return None, (f'{wanted}, got the nested list {items!r}; write one flat list, '
                      f'e.g. {_show(_flatten(items))}')
    if not all(_is_number(v) for v in items):
        return None, f'{wanted}, got {_show(items)}'
    floats = tuple(float(v) for v in items)
    for i, v in enumerate(floats):
        if not math.isfinite(v):
            return None, f'{name}[{i}] is {v!r}; every coordinate must be finite'
    return floats, ''


_WHAT = {'number': 'a number', 'duration': 'a number', 'bool': 'true or false',
         'frame': 'a frame id (string)', 'integer': 'an integer', 'priority': 'an integer',
         'choice': 'one of its values', 'node_name': 'a node name (string)',
         'cpus': 'a list of CPU indices (integer[]), e.g. [1] or []'}
LISTS = ('point', 'optional_point', 'points', 'cpus')


def _cpus(name, value, spec):
    """Return ``(sorted tuple of CPU indices, '')`` or ``(None, reason)``."""
    low, high = spec.limits
    wanted = f'{name}: expected a list of CPU indices (integer[]), e.g. [1] or []'
    if isinstance(value, (str, bytes, bool)) or _is_number(value):
        return None, f'{wanted}, got {value!r}'
    try:
        items = list(value)
    except TypeError:
        return None, f'{wanted}, got {value!r}'
    for i, cpu in enumerate(items):
        if not (isinstance(cpu, int) and not isinstance(cpu, bool)):
            return None, f'{wanted}, got {cpu!r} at index {i}'
        if not low <= cpu <= high:
            return None, (f'{name}[{i}]={cpu!r}: a CPU index must be from {low!r} to {high!r}'
                          f' ([] = any CPU)')
    return tuple(sorted(set(items))), ''


def check_value(name, value, specs=SPECS):
    """Validate one parameter of ``specs`` on its own; return ``(canonical_value, reason)``."""
    spec = specs[name]
    if spec.kind in ('point', 'optional_point', 'points'):
        numbers, reason = _numbers(name, value)
        if reason:
            return None, reason
        if spec.kind == 'points' or (spec.kind == 'optional_point' and not numbers):
            return numbers, ''
        if not 1 <= len(numbers) <= MAX_DIM:
            return None, (f'{name}={_show(numbers)}: must have 1 to {MAX_DIM} coordinates '
                          f'(x, y, z), got {len(numbers)}')
        return numbers, ''
    if value is None:
        unit = f' ({spec.unit})' if spec.unit else ''
        return None, f'{name}: cannot be unset or deleted; give {_WHAT[spec.kind]}{unit}'
    if spec.kind in ('number', 'duration'):
        if not _is_number(value):
            return None, f'{name}: expected a number ({spec.unit}), got {value!r}'
        number = float(value)
        low, high = spec.limits
        if spec.kind == 'duration':
            if number == 0.0:
                return 0.0, ''  # the shortest within the limits (check_snapshot)
            low = MIN_DURATION
        if not (math.isfinite(number) and low <= number <= high):
            unit = f' {spec.unit}' if spec.unit else ''
            return None, (f'{name}={number!r}{unit}: must be a finite number '
                          f'from {low!r} to {high!r}'
                          + (', or 0.0 for the shortest duration within max_velocity and '
                             'max_acceleration' if spec.kind == 'duration' else ''))
        return number, ''
    if spec.kind in ('integer', 'priority'):
        low, high = spec.limits
        if not (isinstance(value, int) and not isinstance(value, bool) and
                low <= value <= high):
            return None, (f'{name}={value!r}: must be an integer from {low!r} to {high!r}'
                          + (' (0 = the normal scheduler)' if spec.kind == 'priority' else ''))
        return value, ''
    if spec.kind == 'cpus':
        return _cpus(name, value, spec)
    if spec.kind == 'bool':
        if not isinstance(value, bool):
            return None, f'{name}: expected true or false, got {value!r}'
        return value, ''
    if spec.kind == 'choice':
        if value not in spec.limits:
            return None, (f'{name}={value!r}: must be one of '
                          f'{", ".join(map(repr, spec.limits))}')
        return value, ''
    if spec.kind == 'node_name':
        if not isinstance(value, str) or not re.fullmatch(r'(/?[A-Za-z_][A-Za-z0-9_]*)*', value):
            return None, (f'{name}={value!r}: must be empty or a node name (letters, digits '
                          f'and underscores, namespaces separated by /)')
        return value, ''
    if spec.kind == 'frame':
        if not isinstance(value, str) or not value:
            return None, f'{name}={value!r}: must be a non-empty string without spaces'
        control = _control_characters(value)
        if control:
            return None, (f'{name}={value!r}: control characters '
                          f'({", ".join(map(repr, control))}) are not allowed in a frame id')
        if any(c.isspace() for c in value):
            return None, f'{name}={value!r}: must be a non-empty string without spaces'
        return value, ''
    raise AssertionError(f'unknown kind {spec.kind!r}')


def check_initial(name, value, specs=SPECS):
    """
    Validate the start-up value of a parameter (from a params file or ``-p``).

    ROS 2's YAML parser gives an empty list ``[]`` no type: the node sees it
    as "not set" (``None``). For list parameters that is the empty list, as
    the README says (``via_points: []``, ``start: []``,
    ``stream_cpu_affinity: []``, which ``ros2 param dump`` writes); for the
    others it is a refusal naming the empty list.
    """
    if value is None:
        if specs[name].kind in LISTS:
            value = ()
        else:
            return None, f'{name}: got an empty list [], expected {_WHAT[specs[name].kind]}'
    return check_value(name, value, specs)


def check_snapshot(values):
    """Cross-parameter checks on a complete, individually valid snapshot; '' if fine."""
    dim = len(values['goal'])
    via = values['via_points']
    if len(via) % dim:
        return (f'via_points={_show(via)}: has {len(via)} values, not a multiple of '
                f'len(goal)={dim} (flat list, {dim} values per via point; set goal and '
                f'via_points together with set_parameters_atomically to change dimension)')
    start = values['start']
    if start and len(start) != dim:
        return (f'start={_show(start)}: has {len(start)} coordinates but goal has {dim}; '
                f'give {dim} values or [] to continue from the current reference position')
    duration, rate = values['duration'], values['rate_hz']
    if 0.0 < duration < 2.0 / rate:
        return (f'duration={duration!r} s: shorter than two sample periods at '
                f'rate_hz={rate!r} Hz ({2.0 / rate!r} s), it cannot be streamed; give at least '
                f'{2.0 / rate!r} s, or 0.0 for the shortest duration within the limits')
    if values['duration'] == 0.0 and not any(values[name] for name in LIMITS):
        return ('duration=0.0 s asks for the shortest duration within max_velocity and '
                'max_acceleration, but both are 0.0 (no limit); set a limit, or a duration '
                f'from {MIN_DURATION!r} to {MAX_DURATION!r} s')
    return ''


def via_point_list(values):
    """Return the flat via_points of a snapshot as a list of points."""
    dim = len(values['goal'])
    via = values['via_points']
    return [via[i:i + dim] for i in range(0, len(via), dim)]


def defaults():
    """Return the default snapshot (the chapter's first curved example)."""
    return {name: spec.default for name, spec in SPECS.items()}


def check_dimension_change(old, new, changed):
    """
    Refuse a change of dimension that would reinterpret the stored via points.

    ``old`` and ``new`` are snapshots, ``changed`` the names set in the same
    request (at start-up: the defaults and the names given by the params
    files and ``-p``). A goal of another dimension must come with its via
    points in the same request, or the via points must be ``[]``.
    """
    old_dim, dim = len(old['goal']), len(new['goal'])
    if dim == old_dim or 'via_points' in changed or not new['via_points']:
        return ''
    return (f'goal={_show(new["goal"])}: changes the dimension from {old_dim} to {dim}, but '
            f'via_points={_show(new["via_points"])} were not given with it and hold '
            f'{old_dim}-D points; set via_points ({dim} value{"s" if dim > 1 else ""} per point, '
            f'or []) in the same '
            f'request (set_parameters_atomically, or the same params file)')


def unknown_reason(names, known, where=''):
    """Name parameters this node does not have, each with the closest known name."""
    shown = []
    for name in sorted(names):
        close = difflib.get_close_matches(name, known, n=1)
        shown.append(f'{name!r}' + (f' (did you mean {close[0]!r}?)' if close else ''))
    return (f'unknown parameter{"s" if len(shown) > 1 else ""} {", ".join(shown)}{where}; '
            f'this node has: {", ".join(sorted(known))}')


# --- start-up arguments -------------------------------------------------------
#
# ROS 2's YAML parser (rcl_yaml_param_parser) silently flattens nested lists
# ([[0.0, 0.3]] becomes [0.0, 0.3]) and copies strings as C strings ('a\x00b'
# becomes 'a'), so the node cannot see either in the values it is given. These
# functions read the same params files and -p rules with PyYAML to find them,
# and explain the errors rcl reports for files it refuses (mixed lists,
# malformed YAML) in one line that names the parameter and the fix.

_TAKES_VALUE = ('-r', '--remap', '-e', '--enclave', '--log-level', '--log-config-file',
                '--log-file-name')


def ros_arguments(args):
    """Return ``[('file', path) | ('rule', text)]``: params files and ``-p`` rules in args."""
    found = []
    inside = False
    items = iter(args or ())
    for arg in items:
        if arg == '--ros-args':
            inside = True
        elif not inside:
            continue
        elif arg == '--':
            inside = False
        elif arg == '--params-file':
            found.append(('file', next(items, None)))
        elif arg in ('-p', '--param'):
            found.append(('rule', next(items, None)))
        elif arg in _TAKES_VALUE:
            next(items, None)
    return [(kind, text) for kind, text in found if text is not None]


def node_pattern_matches(pattern, node_fqn):
    """Whether a params-file node key applies to a node, as rclpy decides it."""
    # rclpy (_populate_node_parameters_from_rcl_params): a leading '/' is added,
    # '/*' becomes '(/\w+)' (so '/**' becomes '(/\w+)*'), then a full match.
    pattern = str(pattern)
    if not pattern.startswith('/'):
        pattern = '/' + pattern
    try:
        return re.fullmatch(pattern.replace('/*', r'(/\w+)'), node_fqn) is not None
    except re.error:
        return False


def _sections(tree, prefix=''):
    """Yield ``(node_key, ros__parameters dict)`` of a loaded params file."""
    if not isinstance(tree, dict):
        return
    for key, value in tree.items():
        if key == 'ros__parameters':
            yield prefix or '/', value
        elif isinstance(value, dict):
            yield from _sections(value, f'{prefix}/{str(key).strip("/")}')


def _flat_parameters(tree, prefix=''):
    """Yield ``(dotted_name, value)`` of a ros__parameters mapping."""
    if not isinstance(tree, dict):
        return
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            yield from _flat_parameters(value, name + '.')
        else:
            yield name, value


def _raw_problem(name, value):
    """Return what ROS 2's parser would silently change in one raw YAML value, or ''."""
    if isinstance(value, list) and any(isinstance(v, list) for v in value):
        return (f'{name}: {value!r} is a nested list, which ROS 2 would silently flatten; '
                f'write one flat list: {name}: {_show(_flatten(value))}')
    strings = [value] if isinstance(value, str) else (
        [v for v in value if isinstance(v, str)] if isinstance(value, list) else [])
    for text in strings:
        control = _control_characters(text)
        if control:
            kept = text.split('\x00', 1)[0]
            return (f'{name}={text!r}: control characters ({", ".join(map(repr, control))}) '
                    f'are not allowed' + (f' (ROS 2 would store {kept!r})' if '\x00' in text
                                          else ''))
    return ''


def scan_arguments(args, node_fqn, names=None):
    """
    Find values that ROS 2 would silently change before the node sees them.

    Looks in the params files and ``-p`` rules of ``args`` that apply to the
    node ``node_fqn`` for nested lists and control characters in the
    parameters ``names`` (default: ours), and checks every ``-p`` value as
    the node checks its own.

    Return a list of one-line reasons, each naming where the value comes from.
    A file PyYAML cannot read is left to rcl, which reads it first.
    """
    names = set(SPECS if names is None else names)
    reasons = []
    for kind, text in ros_arguments(args):
        if kind == 'file':
            try:
                with open(text, encoding='utf-8') as stream:
                    tree = yaml.safe_load(stream)
            except (OSError, UnicodeDecodeError, yaml.YAMLError):
                continue
            for key, section in _sections(tree):
                if not node_pattern_matches(key, node_fqn):
                    continue
                for name, value in _flat_parameters(section):
                    problem = name in names and _raw_problem(name, value)
                    if problem:
                        reasons.append(f'--params-file {text} ({key}): {problem}')
        else:
            target, separator, value_text = text.partition(':=')
            node, _, name = target.rpartition(':')
            if not separator or (node and not node_pattern_matches(node, node_fqn)):
                continue
            try:
                value = yaml.safe_load(value_text)
            except yaml.YAMLError:
                continue
            problem = name in names and _raw_problem(name, value)
            if not problem and name in names and name in SPECS:
                # rcl drops a -p value whose type differs from a params file's value of
                # the same name (Jazzy), so the node would never see it: checked here.
                problem = check_initial(name, value)[1]
            if problem:
                reasons.append(f'-p {text}: {problem}')
    return reasons


_RCL_LOCATION = re.compile(r',? at /\S+:\d+')
_MIXED = re.compile(r"Sequence should be of same type\. Value type '(\w+)' do not belong "
                    r'at line_num (\d+)')
_LINE = re.compile(r'(?:near line|at line|line_num|Error at line) (\d+)')


def _clean_rcl(message):
    text = _RCL_LOCATION.sub('', ' '.join(message.split()))
    for prefix in ('failed to initialize rcl: ', 'Failed to parse ROS arguments: '):
        if text.startswith(prefix):
            text = text[len(prefix):]
    return text.strip()


def _plain(node):
    """Return a list item as rcl types it: int, then double (strtod), else as YAML."""
    if not isinstance(node, yaml.ScalarNode):
        return yaml.safe_load(yaml.serialize(node))
    if node.style is None:
        for convert in (int, float):
            try:
                return convert(node.value)
            except ValueError:
                pass
    return node.value if node.style else yaml.safe_load(node.value)


def _key_at_line(path, line):
    """Return ``(dotted parameter name, value)`` of the list that spans ``line`` (1-based)."""
    try:
        with open(path, encoding='utf-8') as stream:
            text = stream.read()
        root = yaml.compose(text)
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None, None
    best = (None, None)

    def walk(node, names):
        nonlocal best
        if not isinstance(node, yaml.MappingNode):
            return
        for key, value in node.value:
            inner = names + [str(key.value)]
            if isinstance(value, yaml.SequenceNode) and \
                    value.start_mark.line + 1 <= line <= value.end_mark.line + 1:
                after = inner[inner.index('ros__parameters') + 1:] \
                    if 'ros__parameters' in inner else inner[-1:]
                best = ('.'.join(after), [_plain(item) for item in value.value])
            walk(value, inner)

    walk(root, [])
    return best


def _mixed_fix(name, items, written=None):
    """Return the reason and fix for a list that rcl refuses because it mixes types."""
    if isinstance(items, list) and all(_is_number(v) for v in items):
        return (f'{name}: {items!r} mixes integers and decimals, which ROS 2 refuses in a '
                f'list; write every number with a decimal point: '
                f'{written or name + ": "}{_show(items)}')
    return (f'{name}: {items!r} mixes value types, which ROS 2 refuses in a list; give values '
            f'of one type' + (' (numbers with a decimal point)' if name in SPECS and
                              SPECS[name].kind != 'frame' else ''))


def explain_startup_error(error, args=()):
    """
    Return one line for an exception from ``rclpy.init`` or ``Node()`` at start-up.

    ``args`` is the command line the exception came from; the line names the
    params file or ``-p`` rule, the parameter and the fix.
    """
    kind = type(error).__name__
    message = str(error)
    if kind == 'UnknownROSArgsError':
        return (f'unknown ROS argument(s) {message}; after --ros-args use -p name:=value, '
                f'--params-file FILE, -r from:=to, --log-level LEVEL')
    text = _clean_rcl(message)
    mixed = _MIXED.search(text)
    match = re.search(r"Couldn't parse params file: '--params-file (.*?)'\. Error: (.*)$", text)
    if match:
        path, detail = match.groups()
        if 'Error opening YAML file' in detail:
            return f'--params-file {path}: cannot open the file (missing or unreadable)'
        if mixed:
            name, items = _key_at_line(path, int(mixed.group(2)))
            if name:
                return f'--params-file {path}, line {mixed.group(2)}: ' + _mixed_fix(name, items)
        try:
            with open(path, encoding='utf-8') as stream:
                yaml.safe_load(stream)
        except yaml.YAMLError as yaml_error:
            return f'--params-file {path}: malformed YAML: {" ".join(str(yaml_error).split())}'
        except (OSError, UnicodeDecodeError):
            pass
        return (f'--params-file {path}: {detail} (a params file maps a node name, or /** for '
                f'any node, to ros__parameters: name: value)')
    match = re.search(r"Couldn't parse parameter override rule: '(?:-p|--param) (.*?)'\. "
                      r'Error: (.*)$', text)
    if match:
        rule, detail = match.groups()
        target, separator, raw = rule.partition(':=')
        name = target.rpartition(':')[2]
        if mixed and separator:
            try:
                items = yaml.safe_load(raw)
            except yaml.YAMLError:
                items = raw
            return f'-p {rule}: ' + _mixed_fix(name, items, f'-p {target}:=')
        if not separator:
            return f'-p {rule}: not a parameter rule; write -p name:=value, e.g. -p duration:=2.0'
        return f'-p {rule}: {detail}'
    return text
