"""The installed executables (make build) as separate processes over DDS, started as a user would:
the environment of `source install/setup.bash`, a working directory outside the workspace."""
import collections
import glob
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry, Path
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from visualization_msgs.msg import MarkerArray

from lcbf_core import models
from lcbf_core.maps import load_map
from lcbf_core.params import load_config
from lcbf_ros.commands import input_to_msg
from lcbf_ros.conversions import state_to_odom
from lcbf_ros.diagnostics import kind_of
from lcbf_ros.processes import (
    SUITE,
    executable,
    left_behind,
    share_directory,
    shm_files,
    sourced_environment,
    stop_nodes,
)
from lcbf_ros.qos import LATCHED, STREAM
from lcbf_ros.safety_filter_node import STATE_FIELDS, STATUS_CODES

# cmd/safe's rate (Hz): a sanity bound for a loaded machine (make test with two CPU hogs: 82 Hz seen; a slow hour
# of this host, 54 Hz); the idle machine's 95-105 Hz and p99 interval <= 20 ms are make bench's (bench_nodes.py).
LOADED_RATE = (40.0, 105.0)


class Probe:
    """A node on a private context of its own domain, spun by hand."""

    def __init__(self, domain_id):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node('probe', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def spin_until(self, condition, timeout):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            self.executor.spin_once(timeout_sec=0.01)
            if condition():
                return True
        return False

    def wait_for_nodes(self, names, timeout=30.0):
        """Until every node named is on the graph: its process is past start-up (imports, rclpy.init),
        which a loaded machine can stretch to seconds."""
        assert self.spin_until(lambda: set(names) <= set(self.node.get_node_names()), timeout), \
            f'not up after {timeout} s: {set(names) - set(self.node.get_node_names())}'

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()        # the context's DDS participant, and its /dev/shm files, go with it
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def suite(small_config, domain_id, launch):
    procs = launch(small_config)
    probe = Probe(domain_id)
    probe.wait_for_nodes(procs)
    yield procs, probe
    probe.close()
    codes = stop_nodes(procs)
    assert all(code == 0 for name, code in codes.items() if name in procs), codes


def cubes_in(map_msg):
    return sum(len(m.points) for m in map_msg.markers if m.ns == 'obstacles')


def status_of(msg):
    return int(dict(zip(STATE_FIELDS, msg.position))['status_code'])


@pytest.mark.timing
def test_cmd_safe_rate_and_fallback_when_the_plant_dies(suite, tmp_path):
    procs, probe = suite
    stamps, states, diags = [], [], []
    probe.node.create_subscription(Vector3Stamped, '/cmd/safe', lambda m: stamps.append(time.monotonic()), STREAM)
    probe.node.create_subscription(JointState, '/safety_filter/state',
                                   lambda m: states.append((time.monotonic(), status_of(m))), STREAM)
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.append(
        (time.monotonic(), m.status[0].name, m.status[0].level, m.status[0].message)), 10)
    assert probe.spin_until(lambda: states and states[-1][1] == STATUS_CODES['ok'], 20), 'filter never ran'
    stamps.clear()
    probe.spin_until(lambda: False, 5.0)
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    print(f'/cmd/safe at {rate:.1f} Hz over {len(stamps)} messages')
    assert LOADED_RATE[0] <= rate <= LOADED_RATE[1]

    procs['sim_plant'].send_signal(signal.SIGKILL)
    killed = time.monotonic()
    assert probe.spin_until(lambda: any(t > killed and s == STATUS_CODES['stale_state'] for t, s in states), 2)
    fallback = min(t for t, s in states if t > killed and s == STATUS_CODES['stale_state'])
    print(f'fallback {1e3 * (fallback - killed):.0f} ms after the plant was killed')
    assert fallback - killed <= 0.200              # 0.1 s on an idle machine (docs/reliability.md)
    assert probe.spin_until(lambda: any(t > killed and n == 'safety_filter' and lvl == DiagnosticStatus.ERROR
                                        for t, n, lvl, _ in diags), 1.0)
    # With no state the timer alone keeps the rate (it used to fall to exactly 50 Hz), and the log
    # says it once instead of with every command.
    stamps.clear()
    probe.spin_until(lambda: False, 3.0)
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    stale_lines = (tmp_path / 'safety_filter.log').read_text().count('state older than')
    print(f'without state: /cmd/safe at {rate:.1f} Hz, {stale_lines} stale-state log lines')
    assert LOADED_RATE[0] <= rate <= LOADED_RATE[1] and stale_lines <= 2
    procs['sim_plant'].wait()
    del procs['sim_plant']          # killed on purpose: its exit code is not a clean one


def test_late_subscriber_still_gets_the_map(suite):
    procs, probe = suite
    probe.spin_until(lambda: False, 3.0)
    maps = []
    probe.node.create_subscription(MarkerArray, '/map/obstacles', maps.append, LATCHED)
    assert probe.spin_until(lambda: maps, 5.0)
    assert cubes_in(maps[0]) == 4


@pytest.mark.parametrize('node, args, message', [
    ('safety_filter', ['-p', 'b:=-1.0'], 'b'),
    ('safety_filter', ['-p', 'qp_solver:=osqp'], 'qp_solver'),
    # the defaults: uav10, Table I's b 1.5, Q = R = I, refuted by eq. (9)'s certificate, uncertified_b refuse
    ('safety_filter', [], 'b = 1.5 is refuted by its certificate'),
    ('planner', ['-p', 'grid_cell:=0.0'], 'grid_cell'),
    ('map_server', ['-p', 'map_file:=/no/such/map.yaml'], '/no/such/map.yaml'),
    ('sim_plant', ['-p', 'start:=[1.0]'], 'start'),
])
def test_invalid_parameters_and_maps_refuse_to_start(node, args, message, node_env, tmp_path):
    result = subprocess.run([executable('lcbf_ros', node, node_env), '--ros-args', *args], env=node_env,
                            cwd=tmp_path, capture_output=True, text=True, timeout=30)
    assert result.returncode != 0
    assert message in result.stderr + result.stdout


def test_nan_gives_invalid_input_and_the_node_keeps_running(small_config, domain_id, launch):
    # a generous state_timeout: this test is about NaN, not about the probe's own publishing jitter
    procs = launch(small_config, nodes=[('lcbf_ros', 'map_server'), ('lcbf_ros', 'safety_filter')],
                   extra_args={'safety_filter': ['-p', 'state_timeout:=0.5', '-p', 'nominal_timeout:=0.5']})
    probe = Probe(domain_id)
    try:
        probe.wait_for_nodes(procs)
        model = models.get('uav10')
        states = []
        probe.node.create_subscription(JointState, '/safety_filter/state', lambda m: states.append(status_of(m)),
                                       STREAM)
        odom_pub = probe.node.create_publisher(Odometry, '/odom', STREAM)
        nominal_pub = probe.node.create_publisher(Vector3Stamped, '/cmd/nominal', STREAM)
        x = model.equilibrium([1.5, 1.5, 1.5])

        def feed(state, nominal, seconds, until=lambda: False):
            t0 = time.monotonic()
            while time.monotonic() - t0 < seconds and not until():
                stamp = probe.node.get_clock().now().to_msg()
                odom_pub.publish(state_to_odom(model, state, stamp))
                nominal_pub.publish(input_to_msg(nominal, stamp))
                probe.spin_until(lambda: False, 0.01)

        feed(x, model.u_eq, 20.0, until=lambda: states and states[-1] == STATUS_CODES['ok'])
        assert states and states[-1] == STATUS_CODES['ok']
        bad = x.copy()
        bad[1] = np.nan
        states.clear()
        feed(bad, model.u_eq, 1.0)
        assert STATUS_CODES['invalid_input'] in states
        states.clear()
        feed(x, np.array([np.nan, 0.0, 10.0]), 1.0)
        assert STATUS_CODES['invalid_input'] in states
        states.clear()
        feed(x, model.u_eq, 1.0)
        assert states[-1] == STATUS_CODES['ok']
        assert all(p.poll() is None for p in procs.values())
    finally:
        probe.close()
        codes = stop_nodes(procs)
    assert all(code == 0 for code in codes.values()), codes


@pytest.mark.timing
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signals_end_every_node_cleanly(small_config, domain_id, launch, sig):
    """Every node exits 0 within 2 s of the signal (a loaded machine's bound; bench/bench_nodes.py measures
    it idle) and leaves nothing in /dev/shm that was not there before."""
    before = shm_files()
    procs = launch(small_config)
    probe = Probe(domain_id)
    try:
        probe.wait_for_nodes(procs)     # a signal during the imports would meet Python's default handler
        time.sleep(1.0)
    finally:
        probe.close()
    try:
        for p in procs.values():
            assert p.poll() is None
        signalled = time.monotonic()
        for p in procs.values():
            os.killpg(p.pid, sig)
        exits = {}
        for name, p in procs.items():
            assert p.wait(10) == 0, f'{name} exited with {p.returncode}'
            exits[name] = time.monotonic() - signalled
        print(f'exits after {signal.Signals(sig).name}: {({n: round(t, 2) for n, t in exits.items()})} s')
        assert max(exits.values()) <= 2.0, exits
    finally:
        stop_nodes(procs)               # nothing left running, whatever happened above
    assert left_behind(before) == []


def test_reveal_mode_publishes_cubes_as_the_robot_sees_them(small_config, domain_id, launch):
    procs = launch(small_config, nodes=[('lcbf_ros', 'map_server')],
                   extra_args={'map_server': ['-p', 'reveal_radius:=2.0', '-p', 'publish_period:=0.1']})
    probe = Probe(domain_id)
    try:
        model = models.get('uav10')
        maps = []
        probe.node.create_subscription(MarkerArray, '/map/obstacles', maps.append, LATCHED)
        odom = probe.node.create_publisher(Odometry, '/odom', STREAM)

        def at(p, seconds):
            t0 = time.monotonic()
            while time.monotonic() - t0 < seconds:
                odom.publish(state_to_odom(model, model.equilibrium(p), probe.node.get_clock().now().to_msg()))
                probe.spin_until(lambda: False, 0.02)

        probe.wait_for_nodes(procs)
        assert probe.spin_until(lambda: maps, 10.0)
        at([1.0, 1.0, 1.0], 1.5)
        assert cubes_in(maps[-1]) == 0            # nothing within 2 m yet
        at([5.0, 5.0, 2.5], 1.5)
        assert cubes_in(maps[-1]) == 2            # (5, 5, 5) and (3, 7, 4) are 1.5 m away
        late = []
        probe.node.create_subscription(MarkerArray, '/map/obstacles', late.append, LATCHED)
        assert probe.spin_until(lambda: late, 3.0)
        assert cubes_in(late[-1]) == 2
    finally:
        probe.close()
        stop_nodes(procs)


def test_sim_plant_reset_service(small_config, domain_id, launch):
    from std_srvs.srv import Trigger
    procs = launch(small_config, nodes=[('lcbf_ros', 'sim_plant')])
    probe = Probe(domain_id)
    try:
        model = models.get('uav10')
        odom = []
        probe.node.create_subscription(Odometry, '/odom', odom.append, STREAM)
        cmd = probe.node.create_publisher(Vector3Stamped, '/cmd/safe', STREAM)
        probe.wait_for_nodes(procs)
        assert probe.spin_until(lambda: odom, 10.0)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:
            cmd.publish(input_to_msg([np.deg2rad(10), 0.0, model.u_eq[2]], probe.node.get_clock().now().to_msg()))
            probe.spin_until(lambda: False, 0.02)
        assert odom and odom[-1].pose.pose.position.x > 1.6
        client = probe.node.create_client(Trigger, '/sim_plant/reset')
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(Trigger.Request())
        assert probe.spin_until(future.done, 5.0) and future.result().success
        n = len(odom)
        assert probe.spin_until(lambda: len(odom) > n + 2, 2.0)
        assert abs(odom[-1].pose.pose.position.x - 1.5) < 0.05
    finally:
        probe.close()
        stop_nodes(procs)


# --- installed use: share/ configs, namespaces, cmd_vel, sim time, live parameters ---------------

def test_every_node_starts_from_the_installed_share_config(launch, node_env, domain_id):
    """`ros2 run lcbf_ros <node> --ros-args --params-file $(ros2 pkg prefix --share lcbf_ros)/config/...`
    from a directory outside the workspace: the installed map (its relative path resolved against the
    installed file) reaches the filter, which commands at its rate."""
    config = os.path.join(share_directory('lcbf_ros', node_env), 'config', 'uav3d_sim.yaml')
    procs = launch(config)
    probe = Probe(domain_id)
    try:
        probe.wait_for_nodes(procs)
        maps, states = [], []
        probe.node.create_subscription(MarkerArray, '/map/obstacles', maps.append, LATCHED)
        probe.node.create_subscription(JointState, '/safety_filter/state', lambda m: states.append(status_of(m)),
                                       STREAM)
        assert probe.spin_until(lambda: maps and STATUS_CODES['ok'] in states, 30.0), (len(maps), states[-5:])
        assert cubes_in(maps[0]) == len(load_map(os.path.join(os.path.dirname(config), 'maps',
                                                              'uav3d_cluttered_a.yaml')))
        assert all(p.poll() is None for p in procs.values())
    finally:
        probe.close()


def test_demo_runs_from_any_directory_with_no_arguments(node_env, tmp_path):
    """`ros2 run lcbf_ros demo`: the installed default config, outputs under the current directory
    (cut short here: the whole flight is `make demo`)."""
    result = subprocess.run([executable('lcbf_ros', 'demo', node_env), '--timeout', '12'], env=node_env,
                            cwd=tmp_path, capture_output=True, text=True, timeout=120)
    summary = json.loads((tmp_path / 'out' / 'demo' / 'summary.json').read_text())
    assert summary['steps'] > 300 and not summary['collided'], result.stderr
    assert summary['node_exit_codes'] == {'map_server': 0, 'sim_plant': 0, 'safety_filter': 0, 'planner': 0}
    assert summary['recorded_messages']['/map/obstacles'] == 1
    assert 'h_true_min' not in summary and summary['left_map'] is False   # measured, or left out: no constants


def test_merge_install_installs_the_configs_too(tmp_path):
    root = pathlib.Path(__file__).resolve().parents[3]
    result = subprocess.run([os.path.join(sys.prefix, 'bin', 'colcon'), 'build', '--merge-install',
                             '--base-paths', str(root / 'src'), '--build-base', str(tmp_path / 'build'),
                             '--install-base', str(tmp_path / 'install')], cwd=tmp_path, capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    env = sourced_environment(tmp_path / 'install')
    share = share_directory('lcbf_ros', env)
    assert share.startswith(str(tmp_path / 'install'))
    for name in ('uav3d_sim.yaml', 'planar_sim.yaml', 'tello_hw.yaml', 'velocity_sim.yaml'):
        load_config(os.path.join(share, 'config', name))        # parses, and its map file exists
    for package, name in SUITE + (('lcbf_ros', 'demo'), ('lcbf_tello', 'tello_bridge'), ('lcbf_tello', 'demo')):
        assert os.access(executable(package, name, env), os.X_OK)


@pytest.mark.timing
def test_two_suites_in_their_own_namespaces_share_one_graph(small_config, launch, domain_id, tmp_path):
    """Two suites on one graph, each flying to its goal from its own corner of the room: each robot closes 2 m on
    its goal while its cmd/safe keeps at least 20 Hz, a sanity bound: eight nodes and the probe are more than two
    cores carry at 100 Hz (38-49 Hz here on 2026-12-21 with and without the body streams, 61 Hz in a CI run, 26 Hz
    on a slow host; one suite's 95-105 Hz is asserted by test_cmd_safe_rate_and_fallback_when_the_plant_dies and
    measured by make bench), and each filter's body is on /swarm/bodies
    (the robots see each other: docs/swarm.md).  The shipped file's sections are keyed /**/<node>: a bare key
    reaches the root namespace only, and the nodes would fly their defaults (the filter refuses those)."""
    from geometry_msgs.msg import PoseStamped
    # The planners at 20 Hz (as a velocity source would run) leave the filters their rate: at 100 Hz they
    # starved both filters to 92 Hz here.
    slower_planner = {'planner': ['-p', 'command_period:=0.05'], 'safety_filter': ['-p', 'nominal_timeout:=0.2']}
    procs = {}
    starts = {'uav1': [1.5, 1.5, 1.5], 'uav2': [8.5, 1.5, 1.5]}
    goals = {'uav1': np.array([8.5, 8.5, 8.5]), 'uav2': np.array([1.5, 8.5, 8.5])}
    for ns in ('uav1', 'uav2'):
        extra = dict(slower_planner, sim_plant=['-p', f"start:=[{','.join(map(str, starts[ns]))}]"])
        suite_procs = launch(small_config, ros_args=['-r', f'__ns:=/{ns}'], extra_args=extra, log_dir=tmp_path / ns)
        procs.update({f'/{ns}/{name}': p for name, p in suite_procs.items()})
    probe = Probe(domain_id)
    try:
        messages = {}
        for ns, goal_at in goals.items():
            messages[ns] = PoseStamped()
            messages[ns].header.frame_id = 'map'
            messages[ns].pose.position.x, messages[ns].pose.position.y, messages[ns].pose.position.z = map(float,
                                                                                                           goal_at)
        stamps, to_goal, goal_pubs = {}, {}, {}
        for ns in ('uav1', 'uav2'):
            stamps[ns], to_goal[ns] = [], []
            probe.node.create_subscription(Vector3Stamped, f'/{ns}/cmd/safe',
                                           lambda m, ns=ns: stamps[ns].append(time.monotonic()), STREAM)
            probe.node.create_subscription(Odometry, f'/{ns}/odom', lambda m, ns=ns: to_goal[ns].append(
                np.linalg.norm([m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] - goals[ns])),
                STREAM)
            goal_pubs[ns] = probe.node.create_publisher(PoseStamped, f'/{ns}/goal_pose', STREAM)
        assert probe.spin_until(lambda: all(len(s) > 50 and to_goal[ns] for ns, s in stamps.items()), 40.0), \
            {ns: (len(s), len(to_goal[ns])) for ns, s in stamps.items()}
        for s in stamps.values():
            s.clear()
        start = {ns: d[-1] for ns, d in to_goal.items()}
        t0 = time.monotonic()
        while time.monotonic() - t0 < 6.0:
            for ns, pub in goal_pubs.items():
                pub.publish(messages[ns])       # as RViz users do; the first may go before the planner hears
            probe.spin_until(lambda: False, 0.5)
        rates = {ns: (len(s) - 1) / (s[-1] - s[0]) for ns, s in stamps.items()}
        closed = {ns: start[ns] - d[-1] for ns, d in to_goal.items()}
        print(f'two suites: cmd/safe at {({ns: round(r, 1) for ns, r in rates.items()})} Hz; closed on the goal '
              f'by {({ns: round(float(c), 2) for ns, c in closed.items()})} m in 6 s')
        topics = {name for name, _ in probe.node.get_topic_names_and_types()}
        assert '/cmd/safe' not in topics and '/odom' not in topics        # everything moved
        assert {'/uav1/odom', '/uav2/odom', '/uav1/map/obstacles', '/diagnostics', '/swarm/bodies'} <= topics
        assert all(c >= 2.0 for c in closed.values()), closed
        assert all(20 <= r <= 105 for r in rates.values()), rates
        assert all(p.poll() is None for p in procs.values())
    finally:
        probe.close()


VELOCITY_NODES = [('lcbf_ros', 'map_server'), ('lcbf_ros', 'sim_plant'), ('lcbf_ros', 'safety_filter')]


def test_cmd_vel_at_a_wall_stops_short_and_free_space_passes_on_sim_time(node_env, launch, domain_id):
    """velocity_sim.yaml behind cmd_vel, with sim_plant as the clock at twice real time: a 20 Hz
    TwistStamped at 1.5 m/s straight at the wall ends with the robot stopped short of it; a command in
    base_link along free space comes through within 5%."""
    config = os.path.join(share_directory('lcbf_ros', node_env), 'config', 'velocity_sim.yaml')
    sim_time = ['-p', 'use_sim_time:=true']
    procs = launch(config, VELOCITY_NODES, extra_args={
        'sim_plant': ['-p', 'publish_clock:=true', '-p', 'real_time_factor:=2.0'],
        'safety_filter': sim_time, 'map_server': sim_time})
    probe = Probe(domain_id)
    try:
        probe.wait_for_nodes(procs)
        odom, safe, states, collided = [], [], [], []
        probe.node.create_subscription(Odometry, '/odom', odom.append, STREAM)
        probe.node.create_subscription(TwistStamped, '/cmd_vel', safe.append, STREAM)
        probe.node.create_subscription(JointState, '/safety_filter/state', states.append, STREAM)
        probe.node.create_subscription(Bool, '/sim/collision', lambda m: collided.append(m.data), LATCHED)
        nominal = probe.node.create_publisher(TwistStamped, '/cmd_vel_nominal', STREAM)

        def command(vx, frame, seconds):
            msg = TwistStamped()
            msg.header.frame_id, msg.twist.linear.x = frame, vx
            t0 = time.monotonic()
            while time.monotonic() - t0 < seconds:
                nominal.publish(msg)
                probe.spin_until(lambda: False, 0.05)          # 20 Hz

        assert probe.spin_until(lambda: states and status_of(states[-1]) == STATUS_CODES['ok'], 30.0)
        command(1.5, 'map', 5.0)                                # 10 s simulated: 15 m of travel asked for
        world = load_map(os.path.join(os.path.dirname(config), 'maps', 'velocity_walls.yaml'))
        p = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in odom])
        clearance = world.distance(p) - 0.2
        speed = abs(odom[-1].twist.twist.linear.x)
        print(f'cmd_vel at the wall: stopped at x = {p[-1, 0]:.3f} m, speed {speed:.3f} m/s, '
              f'min clearance {clearance.min():.3f} m')
        assert not any(collided) and clearance.min() > 0
        assert p[-1, 0] > 7.0 and speed < 0.1                  # it went, and it stopped short
        assert max(m.header.stamp.sec for m in states) < 1000   # the filter's clock is the simulated one

        command(-1.0, 'base_link', 2.0)                         # back, away from the wall
        recent = [m.twist.linear.x for m in safe[-10:]]
        print(f'free space: cmd_vel {np.round(recent, 3).tolist()} for -1.0 m/s')
        assert all(abs(v + 1.0) <= 0.05 for v in recent)
        assert safe[-1].header.frame_id == 'base_link'
    finally:
        probe.close()


def test_parameters_are_applied_live_or_refused_with_a_reason(small_config, launch, domain_id):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    procs = launch(small_config, [('lcbf_ros', 'safety_filter'), ('lcbf_ros', 'sim_plant')])
    probe = Probe(domain_id)
    try:
        probe.wait_for_nodes(procs)
        setter = probe.node.create_client(SetParameters, '/safety_filter/set_parameters')
        getter = probe.node.create_client(GetParameters, '/safety_filter/get_parameters')
        assert setter.wait_for_service(timeout_sec=10.0) and getter.wait_for_service(timeout_sec=10.0)

        def call(client, request):
            future = client.call_async(request)
            assert probe.spin_until(future.done, 10.0)
            return future.result()

        def set_double(name, value):
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
            return call(setter, SetParameters.Request(parameters=[Parameter(name=name, value=value)])).results[0]

        ok, out_of_range, read_only = set_double('gamma', 2.5), set_double('gamma', -1.0), set_double('b', 3.0)
        print(f'ros2 param set: {ok.reason!r} / {out_of_range.reason!r} / {read_only.reason!r}')
        assert ok.successful
        assert not out_of_range.successful and 'gamma' in out_of_range.reason
        assert not read_only.successful and 'read-only' in read_only.reason
        value = call(getter, GetParameters.Request(names=['gamma', 'b'])).values
        assert [value[0].double_value, value[1].double_value] == [2.5, 1.5]
        # what only the node can check: a 3D plant refuses a 2D start (its ~/reset would fail on it)
        plant = probe.node.create_client(SetParameters, '/sim_plant/set_parameters')
        assert plant.wait_for_service(timeout_sec=10.0)
        start = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0, 2.0])
        wrong = call(plant, SetParameters.Request(parameters=[Parameter(name='start', value=start)])).results[0]
        assert not wrong.successful and 'start needs 3 coordinates' in wrong.reason
        assert all(p.poll() is None for p in procs.values())
    finally:
        probe.close()


def test_bad_maps_and_goals_are_refused_and_the_last_good_ones_kept(suite, tmp_path):
    """Malformed map messages (negative and NaN sizes, NaN points, another frame, bounds no grid can hold)
    and goals (NaN, outside the bounds, inside a cube): each node refuses them with a reason, at most once a
    second, keeps its last good map, and the filter keeps commanding, finite, at its rate."""
    from geometry_msgs.msg import PoseStamped
    from visualization_msgs.msg import Marker
    procs, probe = suite
    states, commands = [], []
    probe.node.create_subscription(JointState, '/safety_filter/state', lambda m: states.append(status_of(m)), STREAM)
    probe.node.create_subscription(Vector3Stamped, '/cmd/safe', lambda m: commands.append(
        (time.monotonic(), [m.vector.x, m.vector.y, m.vector.z])), STREAM)
    assert probe.spin_until(lambda: states and states[-1] == STATUS_CODES['ok'], 20), 'filter never ran'
    map_pub = probe.node.create_publisher(MarkerArray, '/map/obstacles', LATCHED)
    goal_pub = probe.node.create_publisher(PoseStamped, '/goal_pose', STREAM)

    def cubes(size, point, frame='map', bounds_scale=10.0):
        m = Marker(ns='obstacles', id=0, type=Marker.CUBE_LIST)
        m.header.frame_id = frame
        m.scale.x = m.scale.y = m.scale.z = size
        m.points = [Point(x=point[0], y=point[1], z=point[2])]
        b = Marker(ns='bounds', id=0, type=Marker.CUBE)
        b.header.frame_id = frame
        b.pose.position.x = b.pose.position.y = b.pose.position.z = bounds_scale / 2
        b.scale.x = b.scale.y = b.scale.z = bounds_scale
        other = Marker(ns='obstacles', id=1, type=Marker.SPHERE)      # another type: ignored, not refused
        return MarkerArray(markers=[m, b, other])

    def goal(x, y, z):
        msg = PoseStamped()
        msg.header.frame_id = 'map'
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
        return msg

    t0 = time.monotonic()
    for _ in range(3):                                  # each kind several times: logged at most once a second
        for bad in (cubes(-2.0, (5, 5, 5)), cubes(float('nan'), (5, 5, 5)), cubes(2.0, (float('nan'), 5, 5)),
                    cubes(2.0, (5, 5, 5), frame='odom'), cubes(2.0, (5, 5, 5), bounds_scale=1e7)):
            map_pub.publish(bad)
            probe.spin_until(lambda: False, 0.1)
        for bad in (goal(float('nan'), 1.0, 1.0), goal(50.0, 5.0, 5.0), goal(5.0, 5.0, 5.0)):
            goal_pub.publish(bad)
            probe.spin_until(lambda: False, 0.1)
    elapsed = time.monotonic() - t0
    probe.spin_until(lambda: False, 1.0)
    assert all(p.poll() is None for p in procs.values()), {n: p.poll() for n, p in procs.items()}
    recent = [u for t, u in commands if t >= t0]
    rate = len(recent) / (time.monotonic() - t0)
    assert np.all(np.isfinite(recent)) and LOADED_RATE[0] <= rate <= LOADED_RATE[1], rate
    assert states[-1] == STATUS_CODES['ok'] and STATUS_CODES['no_map'] not in states[-100:]
    logs = {name: (tmp_path / f'{name}.log').read_text() for name in ('planner', 'safety_filter', 'sim_plant')}
    for name, text in logs.items():
        kinds = collections.Counter(kind_of(line.split(']: ', 1)[1]) for line in text.splitlines() if 'refused' in line)
        print(f'{name}: refusals logged in {elapsed:.1f} s: {dict(kinds)}')
        assert kinds and max(kinds.values()) <= int(elapsed) + 1, (name, kinds)      # each kind once a second
    for reason in ('not finite', 'outside the map bounds', 'inside an obstacle'):
        assert reason in logs['planner'], reason
    # the planner still takes a good goal, on the map it kept
    paths = []
    probe.node.create_subscription(Path, '/planner/path', paths.append, LATCHED)
    assert probe.spin_until(lambda: goal_pub.publish(goal(8.5, 8.5, 8.5)) or paths, 10.0)


def test_nodes_killed_mid_flight_are_survived_and_restarted_ones_taken_up(small_config, launch, domain_id,
                                                                         tmp_path):
    """SIGKILL in closed loop: the planner (the filter filters hover and says so; a restarted planner flies
    on once it has the goal again, as the demo re-sends it), the map server (the filter keeps its latched
    map; a restarted server's map is taken up), the filter (sim_plant stops obeying its last command after
    cmd_timeout and hovers; a restarted filter takes over).  The flight still ends at the goal, unhurt."""
    from geometry_msgs.msg import PoseStamped
    procs = launch(small_config)
    probe = Probe(domain_id)
    try:
        probe.wait_for_nodes(procs)
        odom, states, diags, paths, collided = [], [], [], [], []
        probe.node.create_subscription(Odometry, '/odom', odom.append, STREAM)
        probe.node.create_subscription(JointState, '/safety_filter/state',
                                       lambda m: states.append((time.monotonic(), status_of(m))), STREAM)
        probe.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.append(
            (time.monotonic(), m.status[0].name, m.status[0].message)), 10)
        probe.node.create_subscription(Path, '/planner/path', lambda m: paths.append(time.monotonic()), LATCHED)
        probe.node.create_subscription(Bool, '/sim/collision', lambda m: collided.append(m.data), LATCHED)
        goal_pub = probe.node.create_publisher(PoseStamped, '/goal_pose', STREAM)
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        goal.pose.position.x = goal.pose.position.y = goal.pose.position.z = 8.5

        def send_goal_until_routed(since, timeout=20.0):
            return probe.spin_until(lambda: goal_pub.publish(goal) or any(t > since for t in paths), timeout)

        def kill(name):
            procs[name].send_signal(signal.SIGKILL)
            procs[name].wait()
            return time.monotonic()

        def restart(name):
            procs.update(launch(small_config, [('lcbf_ros', name)], log_dir=tmp_path / f'restarted_{name}'))
            probe.wait_for_nodes([name])
            return time.monotonic()

        def position():
            p = odom[-1].pose.pose.position
            return np.array([p.x, p.y, p.z])

        assert send_goal_until_routed(0.0)
        probe.spin_until(lambda: False, 3.0)

        killed = kill('planner')
        assert probe.spin_until(lambda: any(t > killed + 0.05 and n == 'safety_filter' and 'nominal stale' in msg
                                            for t, n, msg in diags), 2.0)
        before = position()
        assert send_goal_until_routed(restart('planner'))
        probe.spin_until(lambda: False, 3.0)
        assert np.linalg.norm(position() - before) > 0.3           # flying on

        killed = kill('map_server')
        probe.spin_until(lambda: False, 2.0)
        # Whatever the flight's status (ok, hold_limited, ...: a loaded machine sees more), never no_map.
        assert not any(s == STATUS_CODES['no_map'] for t, s in states if t > killed), \
            'the filter lost its map with the map server'
        restart('map_server')
        filter_log = tmp_path / 'safety_filter.log'
        assert probe.spin_until(lambda: 'map updated online' in filter_log.read_text(), 10.0)

        killed = kill('safety_filter')
        plant_log = tmp_path / 'sim_plant.log'
        assert probe.spin_until(lambda: 'no command for over cmd_timeout' in plant_log.read_text(), 2.0)
        restarted = restart('safety_filter')
        assert probe.spin_until(lambda: any(t > restarted and s == STATUS_CODES['ok'] for t, s in states), 20.0)

        goal_at = np.array([8.5, 8.5, 8.5])
        reached = probe.spin_until(lambda: np.linalg.norm(position() - goal_at) <= 0.5, 90.0)
        print(f'after three kills: reached the goal {reached}, collided {any(collided)}')
        assert reached and not any(collided)
        assert all(procs[name].poll() is None for name in ('planner', 'map_server', 'safety_filter', 'sim_plant'))
    finally:
        probe.close()


def test_killed_nodes_leave_no_shared_memory_behind(small_config, launch):
    """A node killed with SIGKILL cannot remove its Fast DDS segments from /dev/shm (about 250 piled up
    from killed runs); stop_nodes removes those whose owner is gone: no file that was not there before the
    nodes started remains."""
    before = shm_files()
    procs = launch(small_config, [('lcbf_ros', 'map_server'), ('lcbf_ros', 'safety_filter')])
    deadline = time.monotonic() + 20
    # Until a segment of theirs is there: another process's does not count (a loaded machine starts them late).
    while time.monotonic() < deadline and not {os.path.basename(f) for f in glob.glob('/dev/shm/fastrtps_*_el')} \
            - before:
        time.sleep(0.2)
    time.sleep(2.0)
    for p in procs.values():
        p.kill()
        p.wait()
    assert left_behind(before), 'the killed nodes left nothing: the check would see nothing'
    codes = stop_nodes(procs)
    assert set(codes.values()) == {-signal.SIGKILL}
    assert left_behind(before) == []


BIG_MAP_PUBLISHER = """
import sys, time
import numpy as np, rclpy
from builtin_interfaces.msg import Time
from visualization_msgs.msg import MarkerArray
from lcbf_core import CubeWorld
from lcbf_ros.conversions import world_to_markers
from lcbf_ros.qos import LATCHED
rclpy.init(domain_id=int(sys.argv[1]))
node = rclpy.create_node('big_map')
rng = np.random.default_rng(0)
big = CubeWorld(rng.uniform(20, 300, (100000, 3)), np.full(100000, 2.0), bounds=(np.zeros(3), np.full(3, 300.0)))
message = world_to_markers(big, Time())
publisher = node.create_publisher(MarkerArray, '/map/obstacles', LATCHED)
time.sleep(1.0)
publisher.publish(message)
print('published', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
    node.destroy_node()
    rclpy.try_shutdown()
"""


@pytest.mark.timing
def test_a_100000_cube_map_does_not_hold_up_the_commands(small_config, launch, domain_id, tmp_path):
    """The map is read and diffed on the filter's map worker: while a 100 000-cube map arrives and is
    applied, no cmd/safe reaches a subscriber more than 500 ms after the one before (a loaded machine's
    bound: 116 and 264 ms seen beside two busy loops on two cores, 35-44 ms idle; it took 10 s in the callback
    before)."""
    procs = launch(small_config, [('lcbf_ros', 'map_server'), ('lcbf_ros', 'safety_filter'), ('lcbf_ros', 'sim_plant')])
    probe = Probe(domain_id)
    publisher = None
    try:
        probe.wait_for_nodes(procs)
        received, states = [], []
        probe.node.create_subscription(JointState, '/safety_filter/state', lambda m: states.append(status_of(m)),
                                       STREAM)
        probe.node.create_subscription(Vector3Stamped, '/cmd/safe', lambda m: received.append(time.monotonic()),
                                       STREAM)
        assert probe.spin_until(lambda: states and states[-1] == STATUS_CODES['ok'], 20)
        # Another process sends the map: serialising 2.4 MB would stall the probe, which times the commands.
        publisher = subprocess.Popen([sys.executable, '-c', BIG_MAP_PUBLISHER, str(domain_id)],
                                     env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)),
                                     stdout=subprocess.PIPE, text=True)
        assert publisher.stdout.readline().strip() == 'published'
        received.clear()
        sent = time.monotonic()
        filter_log = tmp_path / 'safety_filter.log'
        assert probe.spin_until(lambda: '100000 in all' in filter_log.read_text(), 30.0), 'the big map never applied'
        applied = time.monotonic()
        probe.spin_until(lambda: False, 1.0)
        gaps = np.diff(received) * 1e3
        print(f'100 000 cubes applied {applied - sent:.2f} s after sending; largest cmd/safe gap {gaps.max():.0f} ms '
              f'over {len(received)} commands')
        assert gaps.max() <= 500.0
        # ok again within a second: a stale_state at the last message (the plant's odom late by 50 ms, the
        # state_timeout, while it too parses the map) was seen in a fresh clone.
        assert probe.spin_until(lambda: states[-1] == STATUS_CODES['ok'], 1.0), states[-20:]
        assert all(p.poll() is None for p in procs.values())
    finally:
        if publisher is not None:
            publisher.send_signal(signal.SIGINT)
            try:
                publisher.wait(10)
            except subprocess.TimeoutExpired:     # rclpy.spin deaf to SIGINT in C (a fresh clone's run): not a node
                publisher.kill()
                publisher.wait()
        probe.close()


def test_a_walled_in_goal_is_an_error_on_diagnostics_and_the_nominal_hovers(small_config, launch, domain_id,
                                                                           tmp_path):
    """A goal inside a closed shell of cubes: the planner finds no route at any clearance, says so as an
    ERROR on /diagnostics and sends the hover input as the nominal; the suite keeps running."""
    import itertools

    from geometry_msgs.msg import PoseStamped
    shell = [list(c) for c in itertools.product((6.5, 7.5, 8.5, 9.5), repeat=3)
             if not all(v in (7.5, 8.5) for v in c)]
    (tmp_path / 'map.yaml').write_text(yaml.safe_dump({'bounds': {'min': [0, 0, 0], 'max': [10, 10, 10]},
                                                       'obstacles': [{'center': c, 'size': 1.0} for c in shell]}))
    procs = launch(small_config)
    probe = Probe(domain_id)
    try:
        probe.wait_for_nodes(procs)
        errors, nominals = [], []
        probe.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: errors.extend(
            s.message for s in m.status if s.name == 'planner' and s.level == DiagnosticStatus.ERROR), 50)
        probe.node.create_subscription(Vector3Stamped, '/cmd/nominal', lambda m: nominals.append(
            [m.vector.x, m.vector.y, m.vector.z]), STREAM)
        goal_pub = probe.node.create_publisher(PoseStamped, '/goal_pose', STREAM)
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        goal.pose.position.x = goal.pose.position.y = goal.pose.position.z = 8.0
        assert probe.spin_until(lambda: goal_pub.publish(goal) or errors, 20.0), 'no ERROR from the planner'
        assert 'no route to the goal at any clearance' in errors[0], errors
        nominals.clear()
        probe.spin_until(lambda: False, 1.0)
        assert len(nominals) >= 20      # the planner keeps sending while it finds no route
        np.testing.assert_allclose(nominals, [models.get('uav10').u_eq] * len(nominals))
        assert all(p.poll() is None for p in procs.values())
    finally:
        probe.close()
        stop_nodes(procs)
