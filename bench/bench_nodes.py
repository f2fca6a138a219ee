"""Benchmark of the node suite over DDS (make bench): latency, timer jitter, CPU.

The four installed executables fly config/uav3d_sim.yaml toward its goal as separate processes,
beside bench/relay_node.py, the cheapest possible /odom -> stamped-command node with the filter's
entities (the baseline in the same run).  A probe measures, for 20 s:
  - /odom -> /cmd/safe latency: the time the probe's middleware took the command in (rmw's received_timestamp,
    not the probe's callback, which serves the filter's and the relay's commands one after the other) minus
    the stamp of the state the command came from;
  - the safety_filter timer's period jitter (p99 of |interval - 10 ms| over its last 1000 ticks, from
    its /diagnostics; only reports whose 10 s window lies wholly after the warm-up count), with
    safety_filter and map_server alone (no odom: the timer sends every command; in the suite every odom
    restarts it, so it does not tick);
  - the CPU of safety_filter and of the relay, from /proc/<pid>/stat, in % of one core;
  - the interval between /cmd/safe receipts at the probe (p50, p99, max; the relay's beside it);
  - at the end, the time from SIGINT to the exit of the last of the four nodes.
The suite runs --runs times in a row (default 5); in every run the latency p50 and p99 and the filter's CPU
must be within 1.3x the relay's (bench/relay_node.py: the same subscriptions and publications, the same
messages out, its command read by as many readers).  The filter, sim_plant and the relay run alike at SCHED_FIFO
--realtime (default 10) under chrt, where the host allows it (else at normal priority, said so); the rest at
normal priority.
Targets: latency p99 <= 5 ms, jitter p99 <= 1 ms on the idle machine, safety_filter CPU <= 30%, exits
within 0.5 s.
"""
import argparse
import os
import subprocess
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from visualization_msgs.msg import MarkerArray

from lcbf_ros.processes import SUITE, sourced_environment, start_nodes, stop_nodes
from lcbf_ros.qos import BODIES, STREAM

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOMAIN = 91
WINDOW = 20.0
JITTER_WINDOW = 10.0     # s: the node's 1000-tick window at 100 Hz
# --realtime runs these and the relay at one SCHED_FIFO priority, as a real-time deployment runs a safety filter
# and its odometry (docs/nodes.md): on a busy host a long callback is preempted more than a short one.
REALTIME_NODES = ('safety_filter', 'sim_plant')
REALTIME = 10


def cpu_seconds(pid):
    with open(f'/proc/{pid}/stat') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Probe:
    def __init__(self):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN)
        self.node = rclpy.create_node('bench_probe', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.lat = {'/cmd/safe': [], '/bench/relay': []}
        self.received = {topic: [] for topic in self.lat}             # receipt times (s), for the intervals
        self.jitter = []
        self.callback_clock = 0                                       # latencies not from received_timestamp
        for topic in self.lat:
            self.node.create_subscription(Vector3Stamped, topic, self.on_cmd(topic), STREAM)
        # /cmd/safe has two readers, sim_plant and this probe; a write costs per reader, so the relay's has two.
        self.node.create_subscription(Vector3Stamped, '/bench/relay', lambda msg: None, STREAM)
        # The filter's body on /swarm/bodies has two readers, the filter and the relay; the relay's, one: this probe.
        self.node.create_subscription(MarkerArray, '/bench/relay_bodies', lambda msg: None, BODIES)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, 50)
        self.goal = self.node.create_publisher(PoseStamped, '/goal_pose', STREAM)

    def on_cmd(self, topic):
        def cb(msg, info):
            # When the middleware took the sample in, not when this probe's executor got round to it: the two
            # commands come in together and one would wait for the other's callback.
            now = info.get('received_timestamp')
            if not now:                      # an rmw that does not give it: the callback's clock, counted
                now = self.node.get_clock().now().nanoseconds
                self.callback_clock += 1
            self.lat[topic].append((now - (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)) * 1e-6)
            self.received[topic].append(now * 1e-9)
        return cb

    def on_diag(self, msg):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name == 'safety_filter' and 'timer_jitter_p99_ms' in values:
                self.jitter.append((time.monotonic(), float(values['timer_jitter_p99_ms'])))

    def spin(self, seconds, goal=None):
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            if goal is not None:
                self.goal.publish(goal)
            self.executor.spin_once(timeout_sec=0.02)

    def clear(self):
        for v in (*self.lat.values(), *self.received.values()):
            v.clear()
        self.jitter.clear()
        self.callback_clock = 0
        self.cleared_at = time.monotonic()

    def jitter_after_warmup(self):
        """The node's rolling p99 jitter, from the reports whose window started after clear()."""
        return [v for t, v in self.jitter if t - self.cleared_at >= JITTER_WINDOW + 0.5]

    def close(self):
        rclpy.try_shutdown(context=self.ctx)


def realtime_prefix(priority):
    """['chrt', '-f', priority] when this host runs a process at that SCHED_FIFO priority (CAP_SYS_NICE or an
    rtprio limit), else [] (and says so); [] for priority 0."""
    if priority <= 0:
        return []
    prefix = ['chrt', '-f', str(priority)]
    try:
        allowed = subprocess.run([*prefix, 'true'], capture_output=True).returncode == 0
    except FileNotFoundError:
        allowed = False
    if not allowed:
        print(f'SCHED_FIFO {priority} refused here (chrt missing, or no CAP_SYS_NICE or rtprio limit): '
              'every node at normal priority')
    return prefix if allowed else []


def start(nodes, config, logs, env, realtime):
    """start_nodes, those of REALTIME_NODES under the command prefix `realtime` (chrt)."""
    return {**start_nodes([node for node in nodes if node[1] not in REALTIME_NODES], config, logs, env),
            **start_nodes([node for node in nodes if node[1] in REALTIME_NODES], config, logs, env, prefix=realtime)}


def suite_run(config, logs, env, goal, realtime=()):
    """The four nodes and the relay for WINDOW s after a warm-up: the figures of one run.  realtime: the command
    prefix (chrt) that REALTIME_NODES and the relay run under."""
    procs = start(SUITE, config, logs, env, realtime)
    procs['relay'] = subprocess.Popen([*realtime, sys.executable, os.path.join(ROOT, 'bench', 'relay_node.py')],
                                      env=env, start_new_session=True)
    probe = Probe()
    try:
        probe.spin(5.0, goal)               # warm-up: map, first route, caches
        probe.clear()
        cpu0 = {name: cpu_seconds(procs[name].pid) for name in ('safety_filter', 'relay')}
        t1 = time.monotonic()
        probe.spin(WINDOW)
        elapsed = time.monotonic() - t1
        cpu = {name: 100 * (cpu_seconds(procs[name].pid) - c) / elapsed for name, c in cpu0.items()}
        lat, callback_clock = probe.lat, probe.callback_clock
        gaps = {topic: np.diff(t) * 1e3 for topic, t in probe.received.items()}
    finally:
        probe.close()
        stop_nodes({'relay': procs.pop('relay')})
        signalled = time.monotonic()
        codes = stop_nodes(procs)       # SIGINT to all four, then waits for each: the slowest's exit
        exit_s = time.monotonic() - signalled
    f, r = np.array(lat['/cmd/safe']), np.array(lat['/bench/relay'])
    g, gr = gaps['/cmd/safe'], gaps['/bench/relay']
    return {'p50': np.percentile(f, 50), 'p99': np.percentile(f, 99), 'r50': np.percentile(r, 50),
            'r99': np.percentile(r, 99), 'cpu': cpu['safety_filter'], 'cpu_relay': cpu['relay'],
            'rate': len(f) / elapsed, 'elapsed': elapsed, 'gaps': g, 'gaps_relay': gr,
            'gap_max': g.max(), 'exit_s': exit_s, 'codes': codes, 'callback_clock': callback_clock}


def print_table(run, idle_jitter):
    g, gr = run['gaps'], run['gaps_relay']
    print(f'node suite over DDS, {run["elapsed"]:.0f} s window, /cmd/safe at {run["rate"]:.1f} Hz')
    print('| measure                                  |    p50 |    p99 | baseline p50 | baseline p99 | p50 ratio |')
    print('|------------------------------------------|--------|--------|--------------|--------------|-----------|')
    print(f'| /odom -> /cmd/safe latency (ms)          | {run["p50"]:6.2f} | {run["p99"]:6.2f} | '
          f'{run["r50"]:12.2f} | {run["r99"]:12.2f} | {run["p50"] / run["r50"]:9.2f} |')
    print(f'| /cmd/safe interval at the probe (ms)     | {np.percentile(g, 50):6.2f} | {np.percentile(g, 99):6.2f} | '
          f'{np.percentile(gr, 50):12.2f} | {np.percentile(gr, 99):12.2f} | '
          f'{np.percentile(g, 50) / np.percentile(gr, 50):9.2f} |')
    print(f'| timer jitter, filter alone (ms)          |      - | {np.median(idle_jitter):6.3f} | '
          f'{"-":>12} | {"-":>12} | {"-":>9} |')
    print(f'| CPU, % of one core (filter vs relay)     | {run["cpu"]:6.1f} |      - | '
          f'{run["cpu_relay"]:12.1f} | {"-":>12} | {run["cpu"] / max(run["cpu_relay"], 0.1):9.2f} |')
    print('(baseline: bench/relay_node.py, the cheapest node with the filter\'s streams, in the same run; '
          'jitter: the median of the node\'s rolling p99)')
    print(f'largest /cmd/safe interval: {g.max():.1f} ms (the relay\'s: {gr.max():.1f} ms)')
    print(f'SIGINT to the exit of the last of the four nodes: {run["exit_s"]:.2f} s, exit codes {run["codes"]}')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5, help='suite runs in a row (the ratio targets hold in each)')
    parser.add_argument('--realtime', type=int, default=REALTIME, metavar='PRIORITY',
                        help=f'SCHED_FIFO priority of safety_filter, sim_plant and the relay alike (chrt; default '
                             f'{REALTIME}); 0: normal priority')
    args = parser.parse_args()
    realtime = realtime_prefix(args.realtime)
    env = dict(sourced_environment(os.path.join(ROOT, 'install')), ROS_DOMAIN_ID=str(DOMAIN))
    logs = os.path.join(ROOT, 'out', 'bench_nodes')
    os.makedirs(logs, exist_ok=True)
    config = os.path.join(ROOT, 'config', 'uav3d_sim.yaml')
    goal = PoseStamped()
    goal.header.frame_id = 'map'
    goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = 27.0, 27.0, 27.0

    # Idle machine: the filter and the map alone (no state: it sends hover every tick).
    procs = start([('lcbf_ros', 'map_server'), ('lcbf_ros', 'safety_filter')], config, logs, env, realtime)
    probe = Probe()
    try:
        probe.spin(4.0)
        probe.clear()
        probe.spin(JITTER_WINDOW + 6.0)
        idle_jitter = probe.jitter_after_warmup()
    finally:
        probe.close()
        stop_nodes(procs)

    runs = [suite_run(config, logs, env, goal, realtime) for _ in range(args.runs)]
    print(f"scheduling: safety_filter, sim_plant and the relay {' '.join(realtime) or 'at normal priority'}, "
          "the other nodes and the probe at normal priority")
    for i, run in enumerate(runs):
        print(f"run {i + 1}: latency p50 {run['p50']:.2f} / p99 {run['p99']:.2f} ms, relay {run['r50']:.2f} / "
              f"{run['r99']:.2f} ms ({run['p50'] / run['r50']:.2f}x / {run['p99'] / run['r99']:.2f}x); CPU "
              f"{run['cpu']:.1f}% against {run['cpu_relay']:.1f}% ({run['cpu'] / max(run['cpu_relay'], 0.1):.2f}x); "
              f"/cmd/safe {run['rate']:.1f} Hz, largest interval {run['gap_max']:.1f} ms")
        if run['callback_clock']:
            print(f"  {run['callback_clock']} latencies from the probe's callback clock: the rmw gave no reception "
                  "time (they include the probe's own wait)")
    last = runs[-1]
    print_table(last, idle_jitter)
    checks = [(f'latency p99 <= 5 ms (got {last["p99"]:.2f})', last['p99'] <= 5.0),
              (f'timer jitter p99 <= 1 ms, filter alone (got {np.median(idle_jitter):.3f})',
               np.median(idle_jitter) <= 1.0),
              (f'safety_filter CPU <= 30% (got {last["cpu"]:.1f}%)', last['cpu'] <= 30.0),
              (f'/cmd/safe at 100 +/- 5 Hz (got {last["rate"]:.1f})', 95 <= last['rate'] <= 105),
              # The idle machine's bounds of make test's rate tests (which hold a loaded machine's, issue 26).
              (f'/cmd/safe interval p99 <= 20 ms in every run (got '
               f'{max(np.percentile(run["gaps"], 99) for run in runs):.1f})',
               all(np.percentile(run['gaps'], 99) <= 20.0 for run in runs)),
              (f'every node exits 0 within 0.5 s of SIGINT (got {last["exit_s"]:.2f} s)',
               last['exit_s'] <= 0.5 and set(last['codes'].values()) == {0})]
    for i, run in enumerate(runs):
        fair = run['p50'] <= 1.3 * run['r50'] and run['p99'] <= 1.3 * run['r99']
        checks += [(f'run {i + 1}: latency p50 and p99 <= 1.3x the relay\'s (got {run["p50"] / run["r50"]:.2f}x, '
                    f'{run["p99"] / run["r99"]:.2f}x)', fair),
                   (f'run {i + 1}: CPU <= 1.3x the relay with the same streams (got '
                    f'{run["cpu"] / max(run["cpu_relay"], 0.1):.2f}x)', run['cpu'] <= 1.3 * run['cpu_relay'])]
    for text, ok in checks:
        print(f'{"PASS" if ok else "FAIL"}  {text}')
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == '__main__':
    sys.exit(main())
