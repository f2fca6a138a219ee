"""The main loop every node shares: start, spin until SIGINT or SIGTERM, shut down cleanly."""
import faulthandler
import os
import signal
import sys
import threading

import rclpy
import rclpy.executors
from rclpy.exceptions import ParameterException
from rclpy.signals import SignalHandlerOptions

from lcbf_core.maps import MapError
from lcbf_core.params import ConfigError

STOP_DEADLINE = 3.0        # s from the signal to the end of the loop (a callback is stuck past it)
TEARDOWN_DEADLINE = 3.0    # s for destroying the node and the context once on_shutdown is done


def _stop_on_signals():
    """SIGINT and SIGTERM set the returned event; a second one acts as if we had no handler.

    rclpy's own handlers are not used: its helper thread triggers the executors' guard conditions
    while the main thread may be destroying them, and a node was seen (rarely, on a loaded machine)
    to hang for good in rclpy.shutdown() after SIGINT, deaf to further signals.  A Python handler
    only runs between bytecodes of the main thread, so it cannot race with rclpy at all.
    """
    stop = threading.Event()
    stop.deadline = None        # the STOP_DEADLINE timer, from the first signal on
    stop.ended = False          # the loop has ended (_disarm): no deadline from then on
    stop.lock = threading.Lock()

    def arm():
        with stop.lock:
            if stop.deadline is None and not stop.ended:
                stop.deadline = _exit_unless_done(STOP_DEADLINE, 'the spin loop did not end', 1)

    def handler(signum, frame):
        # The defaults first: a second signal must not run this again while arm() holds the lock.
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        arm()
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    # The handler waits for the main thread, which may be stuck in C (rclpy, DDS): a node was seen deaf to
    # SIGINT for 8 s, its deadline never set.  The signal's C handler writes its number to this pipe from any
    # thread, and a thread of our own arms the deadline from it.
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)

    def watch():
        while os.read(read_end, 1)[0] not in (signal.SIGINT, signal.SIGTERM):
            pass
        arm()
    threading.Thread(target=watch, name='signal_deadline', daemon=True).start()
    return stop


def _disarm(stop):
    """The loop has ended: its deadline is cancelled, and none is armed from now on."""
    with stop.lock:
        stop.ended = True
        if stop.deadline is not None:
            stop.deadline.cancel()


def _exit_unless_done(seconds, what, code):
    """A timer that, unless cancelled within `seconds`, prints every thread's stack and ends the process
    with `code`: a node must end on a signal even when rclpy or the DDS below it hangs (a sim_plant was
    once seen stuck for over 10 s after SIGTERM on a loaded CI machine)."""
    def expire():
        print(f'[ERROR] {what} in {seconds:.0f} s; exiting without it. Stacks:',
              file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        os._exit(code)
    timer = threading.Timer(seconds, expire)
    timer.daemon = True
    timer.start()
    return timer


def spin_node(make_node, args=None, executor=None):
    """Initialise, build the node (or the list of nodes make_node returns: several in one process), spin until
    SIGINT or SIGTERM (exit 0); then each node's on_shutdown(), if it has one, all at once (the Tello bridges of
    a fleet land together).  executor: a factory (default: single-threaded).

    A node given an invalid parameter or map refuses to start: the message names it, exit 1.
    The loop must end within STOP_DEADLINE of the signal (else exit 1), and once on_shutdown is done, the
    ROS teardown within TEARDOWN_DEADLINE (else exit 0: the node itself stopped cleanly); either overrun
    prints the stacks.  on_shutdown itself is not bounded (the Tello bridge lands); a second signal is.
    """
    stop = _stop_on_signals()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    spinner = executor() if executor else rclpy.executors.SingleThreadedExecutor()
    try:
        try:
            made = make_node()
        except (ConfigError, MapError, ValueError, ParameterException) as e:
            print(f'[ERROR] refusing to start: {e}', file=sys.stderr, flush=True)
            return 1
        nodes = made if isinstance(made, list) else [made]
        for node in nodes:
            spinner.add_node(node)
        while not stop.is_set():
            # A bounded wait: the signal handler runs, and the flag is read, ten times a second.
            spinner.spin_once(timeout_sec=0.1)
    finally:
        _disarm(stop)
        # Daemons: after a second signal (KeyboardInterrupt here) the process must not wait for a stuck one.
        shutdowns = [threading.Thread(target=node.on_shutdown, daemon=True) for node in nodes
                     if hasattr(node, 'on_shutdown')]
        for thread in shutdowns:
            thread.start()
        for thread in shutdowns:
            thread.join()
        teardown = _exit_unless_done(TEARDOWN_DEADLINE, 'the ROS teardown did not finish', 0)
        for node in nodes:
            node.destroy_node()
        spinner.shutdown()
        rclpy.try_shutdown()
        teardown.cancel()
    return 0
