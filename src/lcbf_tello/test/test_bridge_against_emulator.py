"""tello_bridge (the installed executable, real djitellopy) against the Tello emulator on a test host
of its own (a network namespace; needs root and iproute2, as CI has)."""
import os
import shutil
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
from sensor_msgs.msg import BatteryState
from std_srvs.srv import Trigger

from lcbf_ros.commands import input_to_msg
from lcbf_ros.processes import executable, stop_nodes
from lcbf_ros.qos import STREAM
from lcbf_tello.testhost import EmulatedTello

STARTUP = 20.0          # s: the bridge up and connected (seconds on a loaded machine)
pytestmark = pytest.mark.skipif(os.geteuid() != 0 or shutil.which('ip') is None,
                                reason='the Tello test host needs root and iproute2')


class Rig:
    """Emulator in its namespace, the bridge process, and a probe node."""

    def __init__(self, tmp_path, index, env, emulator_args=(), bridge_args=()):
        self.tello = EmulatedTello(index, str(tmp_path / 'emulator.log'), *emulator_args, env=env).start()
        self.log_path = tmp_path / 'bridge.log'
        self.log = open(self.log_path, 'w')
        self.bridge = subprocess.Popen(
            [executable('lcbf_tello', 'tello_bridge', env), '--ros-args', '-p', f'tello_host:={self.tello.address}',
             '-p', 'command_timeout:=1', *bridge_args], env=env, cwd=tmp_path, stdout=self.log,
            stderr=subprocess.STDOUT, start_new_session=True)
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=int(env['ROS_DOMAIN_ID']))
        self.node = rclpy.create_node('probe', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.cmd_pub = self.node.create_publisher(Vector3Stamped, '/cmd/safe', STREAM)
        self.odom, self.battery, self.diags = [], [], []
        self.node.create_subscription(Odometry, '/odom', self.odom.append, STREAM)
        self.node.create_subscription(BatteryState, '/tello/battery', self.battery.append, 10)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: self.diags.append(
            (time.time(), m.status[0].level, m.status[0].message)), 10)

    def spin(self, seconds, until=lambda: False, command=None):
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds and not until():
            if command is not None:
                self.cmd_pub.publish(input_to_msg(command, self.node.get_clock().now().to_msg()))
            self.executor.spin_once(timeout_sec=0.01)
        return until()

    def wait_for_state(self):
        """True once the bridge is up, connected and has published a few /odom."""
        return self.spin(STARTUP, until=lambda: len(self.odom) > 5)

    def call(self, service, timeout=10.0):
        client = self.node.create_client(Trigger, f'/tello_bridge/{service}')
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        self.spin(timeout, until=future.done)
        assert future.done(), f'{service} did not answer within {timeout} s'
        return future.result()

    def log_text(self):
        self.log.flush()
        return (self.log_path).read_text()

    def rc_lines(self, since=0.0):
        return [(t, text) for t, text in self.tello.received() if text.startswith('rc ') and t >= since]

    def close(self):
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.ctx)
        stop_nodes({'tello_bridge': self.bridge})     # SIGINT, so no stale DDS shared memory is left
        self.tello.remove()
        self.log.close()


@pytest.fixture
def rig_factory(tmp_path, domain_id, node_env):
    rigs = []

    def make(*emulator_args, bridge_args=()):
        rig = Rig(tmp_path, domain_id, node_env, emulator_args, bridge_args)
        rigs.append(rig)
        return rig
    yield make
    for rig in rigs:
        rig.close()


@pytest.mark.timing
def test_connect_takeoff_rc_stream_and_hover_on_command_loss(rig_factory):
    rig = rig_factory(bridge_args=('-p', 'keepalive_period:=1.0'))
    assert rig.spin(STARTUP, until=lambda: len(rig.odom) > 5 and rig.battery), 'no /odom or battery from the bridge'
    assert rig.tello.received()[0][1] == 'command'
    assert rig.call('takeoff').success
    # 0.5 east (+x): at yaw 0 that is forward, rc b = 50
    t_start = time.time()
    rig.spin(3.0, command=np.array([0.5, 0.0, 0.0]))
    t_stop = time.time()
    lines = rig.rc_lines(t_start + 0.5)
    moving = [(t, text) for t, text in lines if t < t_stop]
    assert moving and all(text == 'rc 0 50 0 0' for _, text in moving), moving[:5]
    rate = (len(moving) - 1) / (moving[-1][0] - moving[0][0])
    print(f'rc stream at {rate:.1f} Hz')
    assert 14.0 <= rate <= 22.0                     # 20 Hz; a loaded machine's timer slips
    rig.spin(1.0)                                   # no more /cmd/safe
    after = [(t, text) for t, text in rig.rc_lines(t_stop)]
    first_hover = min(t for t, text in after if text == 'rc 0 0 0 0')
    print(f'hover {1e3 * (first_hover - t_stop):.0f} ms after the last /cmd/safe')
    assert first_hover - t_stop <= 0.150
    assert all(text == 'rc 0 0 0 0' for t, text in after if t > first_hover)
    # the emulator flew east under the rc stream, and /odom (integrated velocity) saw it
    x = [m.pose.pose.position.x for m in rig.odom]
    assert max(x) > 0.5
    assert sum(text == 'keepalive' for _, text in rig.tello.received()) >= 3     # ~4 s flown, every 1 s
    cov = np.array(rig.odom[-1].pose.covariance)
    assert cov[0] > np.array(rig.odom[5].pose.covariance)[0] > 0                   # integrated: it grows



def test_cmd_vel_in_metres_per_second_becomes_sticks(rig_factory):
    """cmd_vel (TwistStamped, m/s) beside cmd/safe: the model's gains turn it into sticks (gain_xy 0.8:
    0.4 m/s north is 0.5 of full stick north, rc a = -50); a frame it cannot place is refused."""
    from geometry_msgs.msg import TwistStamped
    rig = rig_factory(bridge_args=('-p', 'model_constants:=[0.8]'))
    pub = rig.node.create_publisher(TwistStamped, '/cmd_vel', STREAM)
    assert rig.wait_for_state() and rig.call('takeoff').success

    def send(frame, seconds):
        msg = TwistStamped()
        msg.header.frame_id, msg.twist.linear.y = frame, 0.4
        t0 = time.time()
        rig.spin(seconds, until=lambda: pub.publish(msg) and False)
        return [text for _, text in rig.rc_lines(t0 + 0.3)]
    north = send('map', 1.5)
    assert north and all(text == 'rc -50 0 0 0' for text in north), \
        (len(north), [(i, text) for i, text in enumerate(north) if text != 'rc -50 0 0 0'])
    assert all(text == 'rc 0 0 0 0' for text in send('odom', 1.5))

def test_external_pose_source(rig_factory):
    from geometry_msgs.msg import PoseStamped
    rig = rig_factory(bridge_args=('-p', 'pose_source:=external', '-p', 'pose_topic:=/mocap/tello'))
    pub = rig.node.create_publisher(PoseStamped, '/mocap/tello', STREAM)
    pose = PoseStamped()
    pose.header.frame_id = 'map'
    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = 1.25, 2.5, 0.75

    def fed():
        pub.publish(pose)
        return rig.odom and abs(rig.odom[-1].pose.pose.position.x - 1.25) < 1e-9
    assert rig.spin(STARTUP, until=fed)
    p = rig.odom[-1].pose.pose.position
    assert (p.x, p.y, p.z) == (1.25, 2.5, 0.75)


def test_a_creep_below_the_velocity_report_s_unit_is_in_odom(tmp_path, rig_factory):
    """pose_source velocity: 4% of stick east, 3% south for 6 s is 0.04 and 0.03 m/s, which the Tello reports as
    0 dm/s; the bridge reckons it from its sticks (dead_reckoning.py), and /odom moves with the emulator's truth
    (the report integrated stayed put: a drone holding its goal crept out of the room so)."""
    track = tmp_path / 'track.txt'
    rig = rig_factory('--start', '0.5', '0.5', '0.0', '--track', str(track),
                      bridge_args=('-p', 'origin:=[0.5, 0.5, 0.0]'))
    assert rig.wait_for_state() and rig.call('takeoff').success
    rig.spin(6.0, command=np.array([0.04, -0.03, 0.0]))
    rig.spin(1.0)                                             # hover: the last packets in
    truth = np.loadtxt(track, ndmin=2)[-1, 1:3]
    p = rig.odom[-1].pose.pose.position
    print(f'creep: truth moved {np.linalg.norm(truth - 0.5):.3f} m, odom off it by '
          f'{np.linalg.norm([p.x - truth[0], p.y - truth[1]]):.3f} m')
    assert np.linalg.norm(truth - 0.5) > 0.2
    assert np.linalg.norm([p.x - truth[0], p.y - truth[1]]) < 0.05


def test_mission_pad_pose_source(rig_factory):
    rig = rig_factory('--pad', '4', '--start', '1.0', '2.0', '0.0',
                      bridge_args=('-p', 'pose_source:=mission_pad', '-p', 'origin:=[1.0, 2.0, 0.0]'))
    assert rig.wait_for_state()
    assert rig.call('takeoff').success
    rig.spin(2.0, command=np.array([0.0, 0.5, 0.0]))           # north
    p = rig.odom[-1].pose.pose.position
    assert p.y > 2.3 and abs(p.x - 1.0) < 0.05 and abs(p.z - 0.8) < 0.05


def test_link_loss_is_reported(rig_factory):
    rig = rig_factory()
    assert rig.wait_for_state()
    rig.tello.kill_emulator()
    killed = time.time()
    assert rig.spin(3.0, until=lambda: any(t > killed and lvl == DiagnosticStatus.ERROR and 'link lost' in msg
                                           for t, lvl, msg in rig.diags))
    rig.spin(2.0)
    lost_lines = rig.log_text().count('link lost')
    print(f'"link lost" logged {lost_lines} times in over 2 s without the link')
    assert 1 <= lost_lines <= 2                    # once, and again at most on the 1 s diagnostic refresh
    rig.tello.run_emulator()                       # it comes back: the bridge reconnects
    assert rig.spin(6.0, until=lambda: any(t > killed + 0.5 and lvl == DiagnosticStatus.OK
                                           for t, lvl, msg in rig.diags))


def test_lands_on_low_battery(rig_factory):
    rig = rig_factory('--battery', '14')
    assert rig.wait_for_state()
    assert rig.call('takeoff').success
    assert rig.spin(4.0, until=lambda: any(text == 'land' for _, text in rig.tello.received()))


def test_lands_on_shutdown_and_exits_0(rig_factory):
    rig = rig_factory()
    assert rig.wait_for_state()
    assert rig.call('takeoff').success
    rig.spin(0.5, command=np.zeros(3))
    os.killpg(rig.bridge.pid, signal.SIGTERM)
    assert rig.bridge.wait(15) == 0
    assert any(text == 'land' for _, text in rig.tello.received())


def test_lost_replies_are_retried_a_bounded_number_of_times(rig_factory):
    rig = rig_factory('--drop-replies', 'takeoff', bridge_args=('-p', 'command_retries:=2'))
    assert rig.wait_for_state()
    t0 = time.monotonic()
    result = rig.call('takeoff', timeout=15.0)
    elapsed = time.monotonic() - t0
    assert not result.success and 'failed after 3 tries' in result.message
    assert sum(text == 'takeoff' for _, text in rig.tello.received()) == 3
    assert elapsed < 3 * 1 + 2.0                   # 3 tries of command_timeout = 1 s, no 7 s waits
    assert rig.bridge.poll() is None               # and the bridge is still up


def test_notices_a_landing_the_drone_made_itself(rig_factory):
    """The emulated Tello auto-lands below 10% battery; the bridge (told never to land on battery) stops rc."""
    rig = rig_factory('--battery', '11', '--drain', '30', bridge_args=('-p', 'battery_land_threshold:=0'))
    assert rig.wait_for_state()
    assert rig.call('takeoff').success
    rig.spin(8.0)
    t_end = time.time()
    assert rig.rc_lines(t_end - 8.0), 'the bridge never streamed rc'
    assert not rig.rc_lines(t_end - 1.0), 'rc still streaming to a drone on the ground'
