"""ROS parameter descriptors built from ``wethair_ros.parameters.Param`` (one place)."""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


def descriptor(param):
    """A ``ParameterDescriptor`` with description, range, choices and read-only flag."""
    d = ParameterDescriptor(description=param.description, read_only=param.read_only)
    if param.unit:
        d.description += f' [{param.unit}]'
    if isinstance(param.default, float):
        # Dynamic typing lets '-p rate_hz:=50' (an integer) through; our own check converts it
        # and refuses any other type with a message that names the parameter.
        d.dynamic_typing = True
        if param.range is not None:
            lo, hi = param.range
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi))]
    elif isinstance(param.default, int) and not isinstance(param.default, bool):
        d.dynamic_typing = True
        if param.range is not None:
            lo, hi = param.range
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    else:
        d.dynamic_typing = True     # strings and booleans: our check names a wrong type
    if param.choices:
        d.additional_constraints = 'one of: ' + ', '.join(param.choices)
    return d
