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
    before): every odom gets its command, and the timer sends none but the first, before any odom.  Then odom
    stops: the timer keeps 100 Hz."""
    clock, sent = [0.0], []
    node.now = lambda: clock[0]

    def record():                  # the node's bookkeeping, without a filter step
        sent.append((clock[0], node.x_time))
        node.last_publish, node.filled = clock[0], False
    node.publish = record
    for i in range(100):
        clock[0] = i * 0.01 - 1e-4
        node.on_timer()
        clock[0] = i * 0.01 + (3e-4 if i % 7 == 3 else 0.0)          # now and then a little late
        node.on_odom(Odometry())
    by_odom = [t for t, x_time in sent if x_time == t]
    assert len(by_odom) == 100 and len(sent) == 101, sent[:5]         # and the first tick's, before any odom
    clock[0] = 1.0
    silent = []
    for i in range(1, 101):
        clock[0] = 0.99 + i * 0.01 - 1e-4
        before = len(sent)
        node.on_timer()
        silent.append(len(sent) - before)
    assert sum(silent) >= 99 and np.all(np.array([t for t, _ in sent[101:]]) > 0.99)


def test_odom_at_90_hz_still_gets_100_commands_a_second_each_from_the_newest_state(node):
    """Odom every 11 ms, ticks every 10 ms: the timer fills the periods without odom, and the odom after a
    fill is sent at once (the fill came from the state before), so the rate holds and none lags behind."""
    clock, sent = [0.0], []
    node.now = lambda: clock[0]

    def record():
        sent.append(clock[0])
        node.last_publish, node.filled = clock[0], False
    node.publish = record
    events = sorted([(i * 0.011, 'odom') for i in range(91)] + [(0.0005 + i * 0.01, 'tick') for i in range(100)])
    for t, what in events:
        clock[0] = t
        node.on_odom(Odometry()) if what == 'odom' else node.on_timer()
    assert len(sent) >= 98 and np.diff(sent).max() <= 0.0115
    odom_times = np.array([t for t, what in events if what == 'odom'])
    assert all(t in sent for t in odom_times[1:])        # every odom got its command
