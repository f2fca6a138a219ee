"""When safety_filter sends: its callbacks driven by a scripted clock, the publish recorded."""
import time

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.parameter import Parameter

from lcbf_ros.safety_filter_node import FILL_AFTER, SafetyFilterNode


@pytest.fixture
def node(domain_id):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    # The defaults' b (Table I's, Q = R = I) is refuted: flown here, as the uav3d configs do.
    node = SafetyFilterNode(context=ctx, parameter_overrides=[Parameter('uncertified_b', value='warn')])
    yield node
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def scripted(node):
    """The node on a clock of our own ([seconds]), its publish recording (time, the state's time) in a list
    with the node's bookkeeping but no filter step."""
    clock, sent = [0.0], []
    node.now = lambda: clock[0]

    def record():
        sent.append((clock[0], node.x_time))
    node.publish = record
    return clock, sent


def test_each_command_comes_from_the_newest_odom_and_the_timer_only_fills_a_silent_period(node):
    """Ticks 0.1 ms before each odom (the phase that locked the old timer onto the state of the period
    before): every odom gets its command, the first too (0.1 ms after the first tick's, which had no state),
    and the timer sends no other.  Then odom stops: the timer keeps 100 Hz."""
    clock, sent = scripted(node)
    for i in range(100):
        clock[0] = i * 0.01 - 1e-4
        node.on_timer()
        clock[0] = i * 0.01 + (3e-4 if i % 7 == 3 else 0.0)          # now and then a little late
        node.on_odom(Odometry())
    by_odom = [t for t, x_time in sent if x_time == t]
    assert len(by_odom) == 100 and len(sent) == 101, sent[:5]         # and the first tick's, with no state
    clock[0] = 1.0
    silent = []
    for i in range(1, 101):
        clock[0] = 0.99 + i * 0.01 - 1e-4
        before = len(sent)
        node.on_timer()
        silent.append(len(sent) - before)
    assert sum(silent) >= 99 and np.all(np.array([t for t, _ in sent[101:]]) > 0.99)


def test_odom_at_90_hz_gets_a_command_each_from_the_newest_state_and_no_bursts(node):
    """Odom every 11 ms, ticks every 10 ms: commands come at about odom's rate, each from the newest state then
    (a fill only after a whole period without odom), never two within a quarter period (the rate stays at or
    under 100 Hz, as the two-suite and lossy-link tests hold it)."""
    clock, sent = scripted(node)
    events = sorted([(i * 0.011, 'odom') for i in range(91)] + [(0.0005 + i * 0.01, 'tick') for i in range(100)])
    for t, what in events:
        clock[0] = t
        node.on_odom(Odometry()) if what == 'odom' else node.on_timer()
    times = np.array([t for t, _ in sent])
    odom = np.array([t for t, what in events if what == 'odom'])
    newest = [odom[odom <= t].max() for t in times]
    assert 88 <= len(sent) <= 101 and np.diff(times).min() >= 0.0025
    assert all(x_time == n for (_, x_time), n in zip(sent, newest))


def test_an_odom_a_little_late_gets_its_command_and_the_timer_sends_none_from_the_state_before(node):
    """Odom every 10 ms, every 5th 4 ms late, ticks 1 ms after each odom's time: the tick in a late odom's gap
    sends nothing (a command from the state before, which the fresh odom would find just sent and wait behind),
    so every command is an odom's own, one per odom."""
    clock, sent = scripted(node)
    events = sorted([(i * 0.01 + (0.004 if i % 5 == 2 else 0.0), 'odom') for i in range(100)] +
                    [(0.001 + i * 0.01, 'tick') for i in range(100)])
    for t, what in events:
        clock[0] = t
        node.on_odom(Odometry()) if what == 'odom' else node.on_timer()
    assert len(sent) == 100 and all(t == x_time for t, x_time in sent), [s for s in sent if s[0] != s[1]][:3]


def test_each_odom_restarts_the_timer_to_tick_in_its_gap_then_every_period(node):
    """While odom flows the timer does not tick (a no-op tick costs the node ~0.2 ms, ~2% of a core at
    100 Hz): an odom 8 ms into a 10 ms period puts the next tick FILL_AFTER periods after it; that tick
    fills, and puts the next one a period after itself."""
    clock, sent = scripted(node)
    time.sleep(0.8 * node.period)
    node.on_odom(Odometry())
    assert node.timer.time_until_next_call() * 1e-9 > (FILL_AFTER - 0.1) * node.period
    clock[0] += FILL_AFTER * node.period
    node.on_timer()
    assert len(sent) == 2 and sent[1][0] == clock[0]
    assert 0.9 * node.period < node.timer.time_until_next_call() * 1e-9 <= node.period


def test_an_odom_just_after_a_fill_gets_its_own_command(node):
    """Odom 16 ms after the last (a lost one): the timer fills at 15 ms from the old state, and the odom 1 ms
    later still gets a command from its own, fresh state (the half-period limit counts odom's commands only)."""
    clock, sent = scripted(node)
    node.on_odom(Odometry())
    clock[0] = FILL_AFTER * node.period
    node.on_timer()
    clock[0] = 0.016
    node.on_odom(Odometry())
    assert [x_time for _, x_time in sent] == [0.0, 0.0, 0.016]
