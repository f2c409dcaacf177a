"""
Parameters of the minjerk node: specifications and pure validators.

No ROS imports: every function here takes plain Python values and is tested
without a node. Validators return ``(value, '')`` with the value converted to
its canonical Python type, or ``(None, reason)`` where the reason names the
parameter, the value and the rule it breaks (as in
generate_parameter_library).
"""

from collections import namedtuple
import math

MAX_DIM = 3

# kind: how the value is checked; unit: for descriptions; limits: inclusive
# (low, high) for numbers, None otherwise.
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
        'seconds', 1.0, False, 's', (0.01, 3600.0),
        'Movement time t_f in seconds.'),
    'start': Spec(
        'optional_point', (), False, 'm', None,
        'Start position in metres; empty = continue from the current reference position. '
        'Used when ~/start is called at rest (a running movement is always re-planned '
        'from its current state).'),
    'initial_position': Spec(
        'point', (0.0, 0.0), True, 'm', None,
        'Where the reference rests at startup, 1 to 3 coordinates in metres.'),
    'rate_hz': Spec(
        'seconds', 100.0, True, 'Hz', (1.0, 2000.0),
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
        'seconds', 0.2, False, 's', (0.0, 10.0),
        'Length in seconds of the minimum-jerk stop that ~/stop performs; '
        '0 = set the velocity to zero at once.'),
}

# Parameters whose change needs a new plan.
MOVEMENT = ('goal', 'via_points', 'duration', 'start')


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _show(value):
    if isinstance(value, (str, bool)) or value is None:
        return repr(value)
    try:
        return repr([float(v) if _is_number(v) else v for v in value])
    except TypeError:
        return repr(value)


def _numbers(name, value):
    """Return ``(tuple_of_floats, '')`` or ``(None, reason)`` for an array value."""
    if isinstance(value, (str, bytes, bool)) or _is_number(value) or value is None:
        return None, (f'{name}: expected a list of numbers (double[]), got {value!r}; '
                      f'write every number with a decimal point, e.g. [0.3, 0.0]')
    try:
        items = list(value)
    except TypeError:
        return None, f'{name}: expected a list of numbers (double[]), got {value!r}'
    if not all(_is_number(v) for v in items):
        return None, f'{name}: expected a list of numbers (double[]), got {_show(items)}'
    floats = tuple(float(v) for v in items)
    for i, v in enumerate(floats):
        if not math.isfinite(v):
            return None, f'{name}[{i}] is {v}; every coordinate must be finite'
    return floats, ''


def check_value(name, value):
    """Validate one parameter on its own; return ``(canonical_value, reason)``."""
    spec = SPECS[name]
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
    if spec.kind == 'seconds':
        if not _is_number(value):
            return None, f'{name}: expected a number ({spec.unit}), got {value!r}'
        number = float(value)
        low, high = spec.limits
        if not (math.isfinite(number) and low <= number <= high):
            return None, (f'{name}={number!r} {spec.unit}: must be a finite number '
                          f'from {low} to {high}')
        return number, ''
    if spec.kind == 'bool':
        if not isinstance(value, bool):
            return None, f'{name}: expected true or false, got {value!r}'
        return value, ''
    if spec.kind == 'frame':
        if not isinstance(value, str) or not value or any(c.isspace() for c in value):
            return None, f'{name}={value!r}: must be a non-empty string without spaces'
        return value, ''
    raise AssertionError(f'unknown kind {spec.kind!r}')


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
    return ''


def via_point_list(values):
    """Return the flat via_points of a snapshot as a list of points."""
    dim = len(values['goal'])
    via = values['via_points']
    return [via[i:i + dim] for i in range(0, len(via), dim)]


def defaults():
    """Return the default snapshot (the chapter's first curved example)."""
    return {name: spec.default for name, spec in SPECS.items()}
