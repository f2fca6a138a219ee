"""The installed executables (make build) as separate processes over DDS."""
import os
import signal
import subprocess
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from lcbf_core import models
from lcbf_ros.commands import input_to_msg
from lcbf_ros.conversions import state_to_odom
from lcbf_ros.demo import node_environment, start_nodes, stop_nodes
from lcbf_ros.qos import LATCHED, STREAM
from lcbf_ros.safety_filter_node import STATE_FIELDS, STATUS_CODES

INSTALL = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'install')
pytestmark = pytest.mark.skipif(not os.path.exists(os.path.join(INSTALL, 'lcbf_ros')),
                                reason='run `make build` first (make test does)')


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
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def suite(small_config, domain_id, tmp_path):
    procs = start_nodes(INSTALL, str(small_config), domain_id, str(tmp_path))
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


def test_cmd_safe_rate_and_fallback_when_the_plant_dies(suite):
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
    assert 95 <= rate <= 105

    procs['sim_plant'].send_signal(signal.SIGKILL)
    killed = time.monotonic()
    assert probe.spin_until(lambda: any(t > killed and s == STATUS_CODES['stale_state'] for t, s in states), 2)
    fallback = min(t for t, s in states if t > killed and s == STATUS_CODES['stale_state'])
    print(f'fallback {1e3 * (fallback - killed):.0f} ms after the plant was killed')
    assert fallback - killed <= 0.100
    assert probe.spin_until(lambda: any(t > killed and n == 'safety_filter' and lvl == DiagnosticStatus.ERROR
                                        for t, n, lvl, _ in diags), 1.0)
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
    ('planner', ['-p', 'grid_cell:=0.0'], 'grid_cell'),
    ('map_server', ['-p', 'map_file:=/no/such/map.yaml'], '/no/such/map.yaml'),
    ('sim_plant', ['-p', 'start:=[1.0]'], 'start'),
])
def test_invalid_parameters_and_maps_refuse_to_start(node, args, message, domain_id):
    exe = os.path.join(INSTALL, 'lcbf_ros', 'lib', 'lcbf_ros', node)
    result = subprocess.run([exe, '--ros-args', *args], env=node_environment(INSTALL, domain_id),
                            capture_output=True, text=True, timeout=30)
    assert result.returncode != 0
    assert message in result.stderr + result.stdout


def test_nan_gives_invalid_input_and_the_node_keeps_running(small_config, domain_id, tmp_path):
    # a generous state_timeout: this test is about NaN, not about the probe's own publishing jitter
    procs = start_nodes(INSTALL, str(small_config), domain_id, str(tmp_path), nodes=('map_server', 'safety_filter'),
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


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signals_end_every_node_cleanly(small_config, domain_id, tmp_path, sig):
    procs = start_nodes(INSTALL, str(small_config), domain_id, str(tmp_path))
    probe = Probe(domain_id)
    try:
        probe.wait_for_nodes(procs)     # a signal during the imports would meet Python's default handler
        time.sleep(1.0)
        for p in procs.values():
            assert p.poll() is None
            os.killpg(p.pid, sig)
        for name, p in procs.items():
            assert p.wait(10) == 0, f'{name} exited with {p.returncode}'
    finally:
        probe.close()
        stop_nodes(procs)               # nothing left running, whatever happened above


def test_reveal_mode_publishes_cubes_as_the_robot_sees_them(small_config, domain_id, tmp_path):
    procs = start_nodes(INSTALL, str(small_config), domain_id, str(tmp_path), nodes=('map_server',),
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


def test_sim_plant_reset_service(small_config, domain_id, tmp_path):
    from std_srvs.srv import Trigger
    procs = start_nodes(INSTALL, str(small_config), domain_id, str(tmp_path), nodes=('sim_plant',))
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
