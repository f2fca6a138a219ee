"""The main loop every node shares: start, spin until SIGINT or SIGTERM, shut down cleanly."""
import signal
import sys
import threading

import rclpy
import rclpy.executors
from rclpy.exceptions import ParameterException
from rclpy.signals import SignalHandlerOptions

from lcbf_core.maps import MapError
from lcbf_core.params import ConfigError


def _stop_on_signals():
    """SIGINT and SIGTERM set the returned event; a second one acts as if we had no handler.

    rclpy's own handlers are not used: its helper thread triggers the executors' guard conditions
    while the main thread may be destroying them, and a node was seen (rarely, on a loaded machine)
    to hang for good in rclpy.shutdown() after SIGINT, deaf to further signals.  A Python handler
    only runs between bytecodes of the main thread, so it cannot race with rclpy at all.
    """
    stop = threading.Event()

    def handler(signum, frame):
        stop.set()
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop


def spin_node(make_node, args=None, executor=None):
    """Initialise, build the node, spin until SIGINT or SIGTERM (exit 0); then the node's
    on_shutdown(), if it has one.  executor: a factory (default: single-threaded).

    A node given an invalid parameter or map refuses to start: the message names it, exit 1.
    """
    stop = _stop_on_signals()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    spinner = executor() if executor else rclpy.executors.SingleThreadedExecutor()
    try:
        try:
            node = make_node()
        except (ConfigError, MapError, ValueError, ParameterException) as e:
            print(f'[ERROR] refusing to start: {e}', file=sys.stderr, flush=True)
            return 1
        spinner.add_node(node)
        while not stop.is_set():
            # A bounded wait: the signal handler runs, and the flag is read, ten times a second.
            spinner.spin_once(timeout_sec=0.1)
    finally:
        if node is not None:
            if hasattr(node, 'on_shutdown'):
                node.on_shutdown()
            node.destroy_node()
        spinner.shutdown()
        rclpy.try_shutdown()
    return 0
