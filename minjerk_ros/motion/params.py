"""
Parameters of the package's nodes: specifications, pure validators, start-up arguments.

No ROS imports: every function here takes plain Python values and is tested
without a node. ``SPECS`` is the planner's table (the stream node uses part
of it); any table of ``Spec`` is declared by ``ros/declare.py`` and checked
here. Validators return ``(value, '')`` with the value converted to its
canonical Python type, or ``(None, reason)`` where the reason names the
parameter, the value and the rule it breaks (as in
generate_parameter_library). The start-up section reads the command line
again only where rcl loses what the user wrote, and to explain what rcl
refuses.
"""

from collections import namedtuple
import difflib
import math
import re

from minjerk_ros.planning.limits import MAX_DURATION, MAX_STOP_DURATION, MIN_DURATION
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
    'via_times': Spec(
        'times', (), False, 's', None,
        'Fixed passage times of the via points in seconds from the start of the '
        'movement, one per via point, increasing; empty = chosen by the planner (the '
        'minimum-jerk optimum).'),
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
MOVEMENT = ('goal', 'via_points', 'via_times', 'duration', 'start', 'max_velocity',
            'max_acceleration')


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
LISTS = ('point', 'optional_point', 'points', 'times', 'cpus')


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
    if spec.kind in ('point', 'optional_point', 'points', 'times'):
        numbers, reason = _numbers(name, value)
        if reason:
            return None, reason
        if spec.kind in ('points', 'times') or (spec.kind == 'optional_point' and not numbers):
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
    times = values.get('via_times', ())
    if times and len(times) != len(via) // dim:
        return (f'via_times={_show(times)}: has {len(times)} times for {len(via) // dim} via '
                f'points (one passage time per via point, or [] to have them chosen; set '
                f'via_points and via_times together with set_parameters_atomically)')
    if times and values['duration'] == 0.0:
        return (f'via_times={_show(times)}: fixed passage times need a duration in seconds, '
                f'not 0.0 (the shortest duration); set duration, or via_times to []')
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
# rcl parses the command line and the params files, and rclpy decides which
# values apply to the node. What follows reads the same arguments again only
# where rcl loses what the user wrote (each such place names the defect), and
# to explain in one line what rcl refuses; rcl's own messages are not parsed.

_TAKES_VALUE = ('-r', '--remap', '-e', '--enclave', '--log-level', '--log-config-file',
                '--log-file-name')


def ros_argument_sections(argv):
    """Return the tokens of every ``--ros-args`` section of a command line, in order."""
    tokens, inside = [], False
    for token in argv or ():
        if token == '--ros-args':
            inside = True
        elif token == '--':
            inside = False
        elif inside:
            tokens.append(token)
    return tokens


def ros_arguments(args):
    """Return ``[('file', path) | ('rule', text)]``: params files and ``-p`` rules in args."""
    found = []
    items = iter(ros_argument_sections(args))
    for arg in items:
        if arg == '--params-file':
            found.append(('file', next(items, None)))
        elif arg in ('-p', '--param'):
            found.append(('rule', next(items, None)))
        elif arg in _TAKES_VALUE:
            next(items, None)
    return [(kind, text) for kind, text in found if text is not None]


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


def _file_values(path):
    """Yield ``(node_key, name, value)`` of every parameter of every section of a params file."""
    with open(path, encoding='utf-8') as stream:
        tree = yaml.safe_load(stream)
    for key, section in _sections(tree):
        for name, value in _flat_parameters(section):
            yield key, name, value


def _rule(text):
    """Return ``(node, name, value)`` of a ``-p`` rule, or None if it is not ``name:=YAML``."""
    target, separator, value_text = text.partition(':=')
    if not separator:
        return None
    node, _, name = target.rpartition(':')
    try:
        return node, name, yaml.safe_load(value_text)
    except yaml.YAMLError:
        return None


def _entries(args):
    """Yield ``(where, node_key, name, value)`` of every parameter the arguments give."""
    for kind, text in ros_arguments(args):
        if kind == 'file':
            try:
                for key, name, value in list(_file_values(text)):
                    yield f'--params-file {text} ({key})', key, name, value
            except (OSError, UnicodeDecodeError, yaml.YAMLError):
                continue  # rcl reads the file first and refuses it
        else:
            rule = _rule(text)
            if rule is not None:
                yield f'-p {text}', rule[0], rule[1], rule[2]


def _type_name(value):
    """Return the ROS 2 parameter type of a YAML value (None for [] and null)."""
    if isinstance(value, (list, tuple)):
        items = {_type_name(v) for v in value}
        return f'{items.pop()}[]' if len(items) == 1 and None not in items else None
    for kind, name in ((bool, 'bool'), (int, 'integer'), (float, 'double'), (str, 'string')):
        if isinstance(value, kind):
            return name
    return None


def _as_rcl_stores(value):
    """Return what rcl hands the node for a YAML value it changes silently, else None."""
    if isinstance(value, list) and any(isinstance(v, list) for v in value):
        # No upstream issue found; observed with Jazzy rcl 9.2.8: nested lists flattened.
        return _flatten(value)
    strings = [value] if isinstance(value, str) else value if isinstance(value, list) else []
    if any(isinstance(v, str) and '\x00' in v for v in strings):
        # No upstream issue found; observed with Jazzy rcl 9.2.8: a string ends at a NUL.
        cut = [v.split('\x00', 1)[0] if isinstance(v, str) else v for v in strings]
        return cut[0] if isinstance(value, str) else cut
    return None


def _silent_reason(name, value, stored):
    if isinstance(value, list) and any(isinstance(v, list) for v in value):
        return (f'{name}: {value!r} is a nested list, which ROS 2 would silently flatten; '
                f'write one flat list: {name}: {_show(stored)}')
    return (f"{name}={value!r}: control characters ('\\x00') are not allowed (ROS 2 would "
            f'store {stored!r})')


def _names_node(node, node_fqn):
    """Whether a ``-p`` rule's node part is empty, ``/**`` or this node's full name."""
    # (Other patterns are not followed: their rules are left to the node's own checks.)
    return node in ('', '/**') or '/' + node.lstrip('/') == node_fqn


def scan_arguments(args, node_fqn, handed, names=None, specs=SPECS):
    """
    Find start-up values the node would not use as they were written.

    ``handed`` maps parameter names to the values rclpy handed the node from
    the params files and ``-p`` rules of ``args`` (plain Python values: lists
    for arrays, None for an untyped ``[]``). Return one line per problem,
    naming where the value comes from:

    * a value of ``names`` (default: those of ``specs``) that rcl flattened
      (a nested list) or cut short (a NUL) into exactly the value handed,
      in whichever section or rule rcl took it from;
    * the last ``-p`` rule for each of ``names`` that names no node, every
      node (``/**``) or this node, checked as the node checks its own values;
      and one whose type differs from the value handed: rcl kept another
      value of the same name and dropped it.
    """
    names = set(specs if names is None else names)
    reasons, last = [], {}
    for where, node, name, value in _entries(args):
        if name not in names:
            continue
        stored = _as_rcl_stores(value)
        if stored is not None:
            if name in handed and stored == handed[name]:
                reasons.append(f'{where}: {_silent_reason(name, value, stored)}')
        elif where.startswith('-p ') and _names_node(node, node_fqn):
            last[name] = (where, value)
    for name, (where, value) in last.items():
        reason = check_initial(name, value, specs)[1] if name in specs else ''
        given, wanted = _type_name(value), _type_name(handed.get(name))
        if not reason and given and wanted and given != wanted:
            # No upstream issue found; observed with Jazzy rcl 9.2.8: of two values of
            # different types for one name, one is kept by its type, not by their order.
            reason = (f'{name}: ROS 2 kept the value {_show(handed[name])} ({wanted}) that a '
                      f'params file or another rule gives it, and dropped this one '
                      f'({given}); give them one type')
        if reason:
            reasons.append(f'{where}: {reason}')
    return reasons


def _mixed_reason(name, items, written):
    if all(_is_number(v) for v in items):
        return (f'{name}: {items!r} mixes integers and decimals, which ROS 2 refuses in a '
                f'list; write every number with a decimal point: {written}{_show(items)}')
    return f'{name}: {items!r} mixes value types, which ROS 2 refuses in a list'


def refused_arguments(args):
    """
    Return what in the params files and ``-p`` rules of ``args`` rcl refuses, one line each.

    Found by reading them, not rcl's message: a list that mixes value types,
    a rule without ``:=``, a file that is not YAML.
    """
    found = []
    for kind, text in ros_arguments(args):
        if kind == 'file':
            try:
                values = list(_file_values(text))
            except yaml.YAMLError as error:
                found.append(f'--params-file {text}: malformed YAML: '
                             f'{" ".join(str(error).split())}')
                continue
            except (OSError, UnicodeDecodeError):
                continue
            entries = [(f'--params-file {text} ({key})', name, value, f'{name}: ')
                       for key, name, value in values]
        elif ':=' not in text:
            found.append(f'-p {text}: not a parameter rule; write -p name:=value, '
                         f'e.g. -p duration:=2.0')
            continue
        else:
            rule = _rule(text)
            entries = [] if rule is None else [
                (f'-p {text}', rule[1], rule[2], f'-p {text.partition(":=")[0]}:=')]
        for where, name, value, written in entries:
            # Upstream ros2/rcl#463 (YAML parser: support mixed types): such a list is refused.
            if isinstance(value, list) and len({_type_name(v) for v in value}) > 1:
                found.append(f'{where}: {_mixed_reason(name, value, written)}')
    return found


def explain_startup_error(error, args=()):
    """
    Return one line for an exception from ``rclpy.init`` or ``Node()`` at start-up.

    rcl's own message on one line, without the source locations rcutils
    appends (``, at FILE:LINE``), then what ``refused_arguments`` finds in
    the command line ``args``: the parameter and the fix.
    """
    if type(error).__name__ == 'UnknownROSArgsError':
        return (f'unknown ROS argument(s) {error}; after --ros-args use -p name:=value, '
                f'--params-file FILE, -r from:=to, --log-level LEVEL')
    text = re.sub(r',? at \S+:\d+(?=,|$)', '', ' '.join(str(error).split()))
    return '; '.join([text or type(error).__name__, *refused_arguments(args)])
