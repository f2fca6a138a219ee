"""spin_node, the main loop of every node, against real signals in a subprocess."""
import contextlib
import os
import queue
import signal
import subprocess
import sys
import threading
import time

import pytest

from lcbf_ros.processes import remove_stale_shared_memory

NODE = '''
import sys, time
import rclpy.node
from lcbf_ros.spin import spin_node

build_s, shutdown_s, callback_s, teardown_s, c_callback_s = map(float, sys.argv[1:6])


def stuck_in_c():
    """Blocked in C with the signals masked, as a call into rclpy or DDS that never returns: no Python handler
    can run in this thread meanwhile."""
    import ctypes, signal
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    print('stuck in C', flush=True)
    ctypes.CDLL(None).sleep(int(c_callback_s))

class Node(rclpy.node.Node):
    def __init__(self):
        print('building', flush=True)
        time.sleep(build_s)
        super().__init__('spin_node_probe')
        if callback_s:
            self.create_timer(0.2, lambda: time.sleep(callback_s))
        if c_callback_s:
            self.create_timer(0.2, stuck_in_c)
        print('spinning', flush=True)

    def on_shutdown(self):
        print('on_shutdown', flush=True)
        time.sleep(shutdown_s)

    def destroy_node(self):
        time.sleep(teardown_s)
        super().destroy_node()

sys.exit(spin_node(Node))
'''


@contextlib.contextmanager
def node_process(domain_id, build_s, shutdown_s, callback_s=0.0, teardown_s=0.0, c_callback_s=0.0):
    """The probe node in a subprocess (stdout and stderr as lines): it sleeps build_s in its constructor,
    shutdown_s in on_shutdown, callback_s in a 5 Hz timer's callback, teardown_s in destroy_node, c_callback_s
    in C with the signals masked in a 5 Hz timer's callback."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), ROS_DOMAIN_ID=str(domain_id))
    times = (build_s, shutdown_s, callback_s, teardown_s, c_callback_s)
    proc = subprocess.Popen([sys.executable, '-c', NODE, *map(str, times)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    proc.lines = queue.Queue()       # read on a thread, so that waiting for a line can time out

    def read():
        for line in proc.stdout:
            proc.lines.put(line.strip())
    threading.Thread(target=read, daemon=True).start()
    try:
        yield proc
    finally:
        proc.kill()
        proc.wait()
        remove_stale_shared_memory()      # a forced exit (os._exit) leaves the probe's Fast DDS files


def wait_for_line(proc, line, timeout=20.0):
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        try:
            if proc.lines.get(timeout=left) == line:
                return
        except queue.Empty:
            break
    raise AssertionError(f'{line!r} not printed within {timeout} s')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_the_loop_and_runs_on_shutdown(domain_id, sig):
    with node_process(domain_id, 0.0, 0.0) as proc:
        wait_for_line(proc, 'spinning')
        time.sleep(0.5)
        proc.send_signal(sig)
        wait_for_line(proc, 'on_shutdown', timeout=2.0)
        assert proc.wait(5) == 0


def test_a_signal_while_the_node_is_built_is_not_lost(domain_id):
    with node_process(domain_id, 1.0, 0.0) as proc:
        wait_for_line(proc, 'building')
        proc.send_signal(signal.SIGTERM)
        wait_for_line(proc, 'spinning')
        wait_for_line(proc, 'on_shutdown', timeout=2.0)
        assert proc.wait(5) == 0


def test_a_second_signal_forces_the_exit_of_a_stuck_shutdown(domain_id):
    with node_process(domain_id, 0.0, 60.0) as proc:
        wait_for_line(proc, 'spinning')
        proc.send_signal(signal.SIGINT)
        wait_for_line(proc, 'on_shutdown', timeout=2.0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(5) != 0


def wait_for_prefix(proc, prefix, timeout):
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        try:
            if (line := proc.lines.get(timeout=left)).startswith(prefix):
                return line
        except queue.Empty:
            break
    raise AssertionError(f'no line starting {prefix!r} within {timeout} s')


def test_a_hung_teardown_ends_the_process_after_its_deadline(domain_id):
    """As DDS once hung a sim_plant after SIGTERM: the node stopped, its teardown never returned."""
    with node_process(domain_id, 0.0, 0.0, teardown_s=60.0) as proc:
        wait_for_line(proc, 'spinning')
        proc.send_signal(signal.SIGTERM)
        wait_for_line(proc, 'on_shutdown', timeout=2.0)
        t0 = time.monotonic()
        assert 'the ROS teardown did not finish' in wait_for_prefix(proc, '[ERROR]', timeout=6.0)
        assert proc.wait(5) == 0            # on_shutdown ran: the node itself stopped cleanly
        assert 2.5 <= time.monotonic() - t0 <= 6.0


def test_a_callback_stuck_past_the_signal_ends_the_process_with_an_error(domain_id):
    with node_process(domain_id, 0.0, 0.0, callback_s=60.0) as proc:
        wait_for_line(proc, 'spinning')
        time.sleep(0.5)                     # inside the stuck callback
        proc.send_signal(signal.SIGTERM)
        assert 'the spin loop did not end' in wait_for_prefix(proc, '[ERROR]', timeout=6.0)
        assert proc.wait(5) == 1


def test_a_main_thread_stuck_in_c_still_ends_the_process_after_the_deadline(domain_id):
    """The Python handler never runs while the main thread is in C; the deadline is armed from the signal's
    wakeup fd by a thread of spin_node's own."""
    with node_process(domain_id, 0.0, 0.0, c_callback_s=60.0) as proc:
        wait_for_line(proc, 'stuck in C')
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        assert 'the spin loop did not end' in wait_for_prefix(proc, '[ERROR]', timeout=6.0)
        assert proc.wait(5) == 1
        assert 2.5 <= time.monotonic() - t0 <= 6.0
