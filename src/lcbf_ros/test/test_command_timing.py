"""When safety_filter sends: its callbacks driven by a scripted clock, the publish recorded."""
import numpy as np
import pytest
import rclpy
from nav_msgs.msg import Odometry
from rclpy.context import Context

from lcbf_ros.safety_filter_node import SafetyFilterNode


@pytest.fixture
def node(domain_id):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = SafetyFilterNode(context=ctx)
    yield node
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_each_command_comes_from_the_newest_odom_and_the_timer_only_fills_a_silent_period(node):
    """Ticks 0.1 ms before each odom (the phase that locked the old timer onto the state of the period
    before): every command is sent by odom, none by the timer.  Then odom stops: the timer keeps 100 Hz."""
    clock, sent = [0.0], []
    node.now = lambda: clock[0]
    node.publish = lambda: (sent.append((clock[0], node.x_time)), setattr(node, 'last_publish', clock[0]))
    for i in range(100):
        clock[0] = i * 0.01 - 1e-4
        node.on_timer()
        clock[0] = i * 0.01 + (3e-4 if i % 7 == 3 else 0.0)          # now and then a little late
        node.on_odom(Odometry())
    by_odom = [t for t, x_time in sent if x_time == t]
    assert len(sent) == 100 and len(by_odom) == 99, sent[:5]          # the first tick: no odom yet
    clock[0] = 1.0
    silent = []
    for i in range(1, 101):
        clock[0] = 0.99 + i * 0.01 - 1e-4
        before = len(sent)
        node.on_timer()
        silent.append(len(sent) - before)
    assert sum(silent) >= 99 and np.all(np.array([t for t, _ in sent[100:]]) > 0.99)
