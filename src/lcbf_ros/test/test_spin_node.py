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

NODE = '''
import sys, time
import rclpy.node
from lcbf_ros.spin import spin_node

build_s, shutdown_s = float(sys.argv[1]), float(sys.argv[2])

class Node(rclpy.node.Node):
    def __init__(self):
        print('building', flush=True)
        time.sleep(build_s)
        super().__init__('spin_node_probe')
        print('spinning', flush=True)

    def on_shutdown(self):
        print('on_shutdown', flush=True)
        time.sleep(shutdown_s)

sys.exit(spin_node(Node))
'''


@contextlib.contextmanager
def node_process(domain_id, build_s, shutdown_s):
    """The probe node in a subprocess: it sleeps build_s in its constructor, shutdown_s in on_shutdown."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), ROS_DOMAIN_ID=str(domain_id))
    proc = subprocess.Popen([sys.executable, '-c', NODE, str(build_s), str(shutdown_s)], env=env,
                            stdout=subprocess.PIPE, text=True)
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
