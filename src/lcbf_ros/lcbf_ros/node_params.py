"""Declare a node's parameters from lcbf_core.params (one declaration for nodes and lcbf-sim)."""
import os
import sys

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterUninitializedException

from lcbf_core.params import SECTIONS, check_value


def _descriptor(p):
    descriptor = ParameterDescriptor(description=p.description, read_only=p.read_only)
    if p.low is not None and isinstance(p.default, float):
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(p.low), to_value=float(p.high))]
    elif p.low is not None and isinstance(p.default, int):
        descriptor.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high))]
    if p.choices:
        descriptor.additional_constraints = f'one of {list(p.choices)}'
    return descriptor


def _checked(p, value, where):
    if isinstance(p.default, list):
        value = [] if value is None else list(value)
    return check_value(p, value, where)


def declare(node, section, apply=None, validate=None):
    """Declare every parameter of `section` with its description and range; returns the checked values.

    Raises ConfigError naming the node and the parameter when a value is out of range or of the wrong type.
    A parameter that is not read-only is applied live: `ros2 param set` is checked as the file is (a bad
    value is refused with the reason, which `ros2 param set` prints), then written into the returned dict,
    which the node reads where it uses the value, and passed to apply(name, value) if given.
    validate(name, value), if given, checks what only the node knows and raises ValueError to refuse.
    """
    values = {}
    params = {p.name: p for p in SECTIONS[section]}
    for p in params.values():
        # An empty list default has no ROS type of its own: declare it as a double array, unset.
        default = rclpy.Parameter.Type.DOUBLE_ARRAY if p.default == [] else p.default
        node.declare_parameter(p.name, default, _descriptor(p))
        try:
            value = node.get_parameter(p.name).value
        except ParameterUninitializedException:
            value = None
        values[p.name] = _checked(p, value, node.get_name())

    def check(changes):
        for change in changes:
            if change.name in params:
                try:
                    value = _checked(params[change.name], change.value, node.get_name())
                    if validate is not None:
                        validate(change.name, value)
                except ValueError as e:          # ConfigError is one
                    return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def store(changes):
        for change in changes:
            if change.name in params:
                values[change.name] = _checked(params[change.name], change.value, node.get_name())
                node.get_logger().info(f'{change.name} set to {values[change.name]!r}')
                if apply is not None:
                    apply(change.name, values[change.name])

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(store)
    return values


def params_file_dir():
    """Directory of the --params-file given on the command line (relative map paths resolve there)."""
    argv = sys.argv
    for i, arg in enumerate(argv[:-1]):
        if arg == '--params-file':
            return os.path.dirname(os.path.abspath(argv[i + 1]))
    return os.getcwd()
