"""
Parameter declaration from ``params.SPECS``, shared by the planner and the stream node.

One mechanism for every node of the package: a descriptor per spec (its
description, unit and range) and the canonical type a value is stored with.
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
    'seconds': Parameter.Type.DOUBLE,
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
    if spec.kind == 'priority':
        low, high = spec.limits
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
    elif spec.kind == 'choice':
        descriptor.additional_constraints = f'one of {", ".join(spec.limits)}'
    elif spec.limits is not None:
        low, high = spec.limits
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    return descriptor


def canonical(parameter):
    """Convert ints to doubles and any empty array to its array type, for our parameters."""
    spec = params.SPECS.get(parameter.name)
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


def declare_parameters(node, names, check=None):
    """
    Declare ``names`` of ``params.SPECS`` on ``node``; return their checked values.

    Each is declared writable, checked (``params.check_initial``: ValueError
    with the reason), stored with its canonical type (``-p rate_hz:=100`` is
    stored as 100.0), then made read-only where its spec says so; set
    requests are converted to the canonical types from then on.
    """
    values = {}
    for name in names:
        spec = params.SPECS[name]
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        node.declare_parameter(name, default, descriptor(name, spec, read_only=False))
    if check is not None:
        check()
    for name in names:
        value, reason = params.check_initial(name, node.get_parameter(name).value)
        if reason:
            raise ValueError(reason)
        values[name] = value
    node.set_parameters([
        Parameter(name, CANONICAL_TYPE[params.SPECS[name].kind],
                  list(values[name]) if isinstance(values[name], tuple) else values[name])
        for name in names])
    for name in names:
        if params.SPECS[name].read_only:
            node.set_descriptor(name, descriptor(name, params.SPECS[name]))
    return values
