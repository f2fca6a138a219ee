"""Soak: the node suite over DDS flies back and forth between two goals for LCBF_SOAK_SECONDS (30 s in
`make test`, 30 minutes in `make soak`): memory of every node grows by <= 20 MB, cmd/safe keeps its
rate (40-105 Hz, p99 interval <= 80 ms: sanity bounds for a loaded machine, where a slow hour of this host
gave 73 Hz and 45 ms; the idle machine's 95-105 Hz and 20 ms are `make bench`'s, bench/bench_nodes.py), no
collision, and no file that was not in /dev/shm before the run is left there after the nodes stop."""
import os
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Bool

from lcbf_ros.processes import left_behind, shm_files, stop_nodes
from lcbf_ros.qos import LATCHED, STREAM

SECONDS = float(os.environ.get('LCBF_SOAK_SECONDS', '30'))
GOALS = (np.array([8.5, 8.5, 8.5]), np.array([1.5, 1.5, 1.5]))
WARM_UP = 10.0          # s: imports, the map, the first routes and caches, before memory is read


def rss_mb(pid):
    with open(f'/proc/{pid}/status') as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith('VmRSS')) / 1024


@pytest.mark.timing
def test_soak(small_config, launch, domain_id):
    before = shm_files()
    procs = launch(small_config)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node('soak_probe', context=ctx)
    try:
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        stamps, positions, collided = [], [], []
        node.create_subscription(Vector3Stamped, '/cmd/safe', lambda m: stamps.append(time.monotonic()), STREAM)
        node.create_subscription(Odometry, '/odom', lambda m: positions.append(
            [m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]), STREAM)
        node.create_subscription(Bool, '/sim/collision', lambda m: collided.append(m.data), LATCHED)
        goal_pub = node.create_publisher(PoseStamped, '/goal_pose', STREAM)
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        target, legs, memory = 0, 0, None
        t0 = last_goal = time.monotonic()
        while time.monotonic() - t0 < WARM_UP + SECONDS:
            executor.spin_once(timeout_sec=0.01)
            now = time.monotonic()
            if memory is None and now - t0 >= WARM_UP:
                memory = {name: rss_mb(p.pid) for name, p in procs.items()}
                stamps.clear()
            if positions and np.linalg.norm(np.array(positions[-1]) - GOALS[target]) <= 0.5:
                target, legs = 1 - target, legs + 1
            if now - last_goal >= 1.0:                       # as RViz would: now and then, the current goal
                goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = map(float, GOALS[target])
                goal_pub.publish(goal)
                last_goal = now
            del positions[:-1]
        growth = {name: rss_mb(p.pid) - memory[name] for name, p in procs.items()}
        intervals = np.diff(stamps) * 1e3
        print(f'soak {SECONDS:.0f} s: {legs} legs flown, memory growth (MB) '
              f'{ {n: round(g, 1) for n, g in growth.items()} }, cmd/safe interval p50 '
              f'{np.percentile(intervals, 50):.1f} ms p99 {np.percentile(intervals, 99):.1f} ms '
              f'max {intervals.max():.1f} ms, {len(stamps) / SECONDS:.1f} Hz')
        assert legs >= 1 and not any(collided)
        assert max(growth.values()) <= 20.0, growth
        assert np.percentile(intervals, 99) <= 80.0 and 40 <= len(stamps) / SECONDS <= 105
        assert all(p.poll() is None for p in procs.values())
    finally:
        node.destroy_node()             # the probe's DDS participant and its /dev/shm files go with it
        rclpy.try_shutdown(context=ctx)
    codes = stop_nodes(procs)
    assert all(code == 0 for code in codes.values()), codes
    assert left_behind(before) == []
