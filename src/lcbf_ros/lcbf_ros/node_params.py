"""Declare a node's parameters from lcbf_core.params (one declaration for nodes and lcbf-sim),
and the main loop every node shares."""
import os
import sys

import rclpy
import rclpy.executors
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException

from lcbf_core.maps import MapError
from lcbf_core.params import SECTIONS, ConfigError, check_value


def _descriptor(p):
    descriptor = ParameterDescriptor(description=p.description, read_only=p.read_only)
    if p.low is not None and isinstance(p.default, float):
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(p.low), to_value=float(p.high))]
    elif p.low is not None and isinstance(p.default, int):
        descriptor.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high))]
    if p.choices:
        descriptor.additional_constraints = f'one of {list(p.choices)}'
    return descriptor


def declare(node, section):
    """Declare every parameter of `section` with its description and range; returns the checked values.

    Raises ConfigError naming the node and the parameter when a value is out of range or of the wrong type.
    """
    values = {}
    for p in SECTIONS[section]:
        # An empty list default has no ROS type of its own: declare it as a double array, unset.
        default = rclpy.Parameter.Type.DOUBLE_ARRAY if p.default == [] else p.default
        node.declare_parameter(p.name, default, _descriptor(p))
        try:
            value = node.get_parameter(p.name).value
        except ParameterUninitializedException:
            value = None
        if isinstance(p.default, list):
            value = [] if value is None else list(value)
        values[p.name] = check_value(p, value, node.get_name())
    return values


def params_file_dir():
    """Directory of the --params-file given on the command line (relative map paths resolve there)."""
    argv = sys.argv
    for i, arg in enumerate(argv[:-1]):
        if arg == '--params-file':
            return os.path.dirname(os.path.abspath(argv[i + 1]))
    return os.getcwd()


def spin_node(make_node, args=None, executor=None):
    """Initialise, build the node, spin until SIGINT or SIGTERM (exit 0); then the node's
    on_shutdown(), if it has one.  executor: a factory (default: single-threaded).

    A node given an invalid parameter or map refuses to start: the message names it, exit 1.
    """
    rclpy.init(args=args)
    node = None
    # The executor first: rclpy turns SIGINT/SIGTERM into a wake-up of the executors that exist, so
    # one that arrives while the node is being built would otherwise be lost.
    spinner = executor() if executor else rclpy.executors.SingleThreadedExecutor()
    try:
        try:
            node = make_node()
        except (ConfigError, MapError, ValueError, ParameterException) as e:
            print(f'[ERROR] refusing to start: {e}', file=sys.stderr, flush=True)
            return 1
        spinner.add_node(node)
        while rclpy.ok():
            # A bounded wait: the main thread comes back to Python ten times a second, so a
            # SIGINT/SIGTERM whose wake-up rclpy lost (seen, rarely) still ends the loop.
            spinner.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM shut the context down under a running callback (a publish on the dead
        # context, a destroyed handle): that is the clean stop it looks unlike
    finally:
        if node is not None:
            if hasattr(node, 'on_shutdown'):
                node.on_shutdown()
            node.destroy_node()
        spinner.shutdown()
        rclpy.try_shutdown()
    return 0
