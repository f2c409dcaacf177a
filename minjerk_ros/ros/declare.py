"""
Parameter declaration from a table of ``params.Spec``: one mechanism for every node.

The planner and the stream node declare from ``params.SPECS``, the admittance
simulator from its own table: a descriptor per spec (its description, unit
and range), the values checked by ``params.check_initial`` and stored with
the spec's canonical type.
"""

from minjerk_ros.motion import params
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.parameter import Parameter

ARRAY_TYPES = (
    Parameter.Type.BYTE_ARRAY, Parameter.Type.BOOL_ARRAY, Parameter.Type.INTEGER_ARRAY,
    Parameter.Type.DOUBLE_ARRAY, Parameter.Type.STRING_ARRAY)
CANONICAL_TYPE = {
    'point': Parameter.Type.DOUBLE_ARRAY,
    'optional_point': Parameter.Type.DOUBLE_ARRAY,
    'points': Parameter.Type.DOUBLE_ARRAY,
    'times': Parameter.Type.DOUBLE_ARRAY,
    'number': Parameter.Type.DOUBLE,
    'duration': Parameter.Type.DOUBLE,
    'integer': Parameter.Type.INTEGER,
    'bool': Parameter.Type.BOOL,
    'frame': Parameter.Type.STRING,
    'priority': Parameter.Type.INTEGER,
    'cpus': Parameter.Type.INTEGER_ARRAY,
    'choice': Parameter.Type.STRING,
    'node_name': Parameter.Type.STRING,
}


def descriptor(name, spec, read_only=None):
    """Return the ParameterDescriptor of a spec (``read_only`` overrides the spec's)."""
    descriptor = ParameterDescriptor(
        name=name,
        description=spec.description + (f' Unit: {spec.unit}.' if spec.unit else ''),
        read_only=spec.read_only if read_only is None else read_only,
        # Types are checked by the node itself, so that a refusal always names the
        # parameter, integers are accepted for doubles and [] for empty arrays.
        dynamic_typing=True)
    if spec.kind in ('integer', 'priority'):
        low, high = spec.limits
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
    elif spec.kind == 'choice':
        descriptor.additional_constraints = f'one of {", ".join(spec.limits)}'
    elif spec.limits is not None:
        low, high = spec.limits
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    return descriptor


def canonical(parameter, specs=params.SPECS):
    """Convert ints to doubles and any empty array to its array type, for ``specs``' names."""
    spec = specs.get(parameter.name)
    if spec is None:
        return parameter
    wanted = CANONICAL_TYPE[spec.kind]
    if wanted == Parameter.Type.DOUBLE_ARRAY and (
            parameter.type_ == Parameter.Type.INTEGER_ARRAY or
            (parameter.type_ in ARRAY_TYPES and len(parameter.value) == 0)):
        return Parameter(parameter.name, wanted, [float(v) for v in parameter.value])
    if wanted == Parameter.Type.INTEGER_ARRAY and (
            parameter.type_ in ARRAY_TYPES and len(parameter.value) == 0):
        return Parameter(parameter.name, wanted, [])
    if wanted == Parameter.Type.DOUBLE and parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, wanted, float(parameter.value))
    return parameter


def declare_parameters(node, names, check=None, specs=params.SPECS):
    """
    Declare ``names`` of ``specs`` on ``node``; return their checked values.

    Each is declared writable, checked (``params.check_initial``: ValueError
    with the reason), stored with its canonical type (``-p rate_hz:=100`` is
    stored as 100.0), then made read-only where its spec says so; set
    requests are converted to the canonical types from then on (``canonical``).
    ``check()``, if given, runs between the declarations and the checks.
    """
    values = {}
    for name in names:
        spec = specs[name]
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        node.declare_parameter(name, default, descriptor(name, spec, read_only=False))
    if check is not None:
        check()
    for name in names:
        value, reason = params.check_initial(name, node.get_parameter(name).value, specs)
        if reason:
            raise ValueError(reason)
        values[name] = value
    node.set_parameters([
        Parameter(name, CANONICAL_TYPE[specs[name].kind],
                  list(values[name]) if isinstance(values[name], tuple) else values[name])
        for name in names])
    for name in names:
        if specs[name].read_only:
            node.set_descriptor(name, descriptor(name, specs[name]))
    return values
