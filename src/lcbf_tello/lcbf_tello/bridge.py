"""tello_bridge: safe commands to Tello rc sticks at a steady rate, Tello state to odom, with watchdogs.

- rc a b c d every 1/rc_rate while flying, from the newest command: cmd/safe (tello_translational
  stick fractions, ENU) or cmd_vel (geometry_msgs/TwistStamped or Twist, m/s in map or base_link,
  turned into sticks by the model's gains; angular.z is ignored: the bridge never commands yaw);
  none fresher than cmd_timeout: rc 0 0 0 0 (the Tello's hover) and WARN.
- odom from pose_source, stamped with the telemetry's estimated age (half the commands' median round
  trip, plus half the poll period: the filter's delay compensation predicts over it); tello/battery
  (sensor_msgs/BatteryState); link, telemetry age, height, time of flight and temperature on /diagnostics.
- no state packet for link_timeout: link lost, ERROR, `command` resent every second.
- battery below battery_land_threshold while flying: land.  keepalive every keepalive_period.
- ~/takeoff, ~/land, ~/emergency (std_srvs/Trigger) wait on the link's worker thread, not the
  executor's; every command is retried command_retries times with command_timeout each, then reported.
- SIGINT or SIGTERM: land if flying, close the sockets, exit 0.
- drones (several from one process, station mode): one node per drone, named tello_bridge in the drone's
  namespace, each with its own link, watchdogs, timeouts and services, sharing djitellopy's sockets; a
  fleet lands together on shutdown (docs/swarm.md).
Its watchdogs run on the wall clock, whatever use_sim_time says: the drone lives in real time.
"""
import ipaddress
import math
import sys
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import BatteryState
from std_srvs.srv import Trigger

from lcbf_core import models
from lcbf_core.factory import model_from
from lcbf_ros import commands, diagnostics
from lcbf_ros.conversions import state_to_odom
from lcbf_ros.executors import QueuedTaskSafeExecutor
from lcbf_ros.node_params import declare
from lcbf_ros.qos import NEWEST, STREAM
from lcbf_ros.spin import spin_node

from .dead_reckoning import DeadReckoning
from .link import TelloLink
from .sticks import command_from_rc, rc_from_command

POLL_PERIOD = 0.02          # s: how often the bridge looks for a new state packet
AGE_LOGGED_CHANGE = 0.02    # s: the telemetry age is logged again when its estimate moves by more


class TelloBridge(Node):
    def __init__(self, host=None, namespace=None, origin=None, **node_options):
        """host, namespace, origin: one drone of a fleet (`drones`), in place of tello_host, the node's namespace
        and origin."""
        overrides = [Parameter(name, value=value) for name, value in (('tello_host', host), ('origin', origin))
                     if value is not None]
        super().__init__('tello_bridge', namespace=namespace, parameter_overrides=overrides, **node_options)
        self.params = declare(self, 'tello_bridge')
        p = self.params
        self.model = model_from({'model': 'tello_translational', 'model_constants': p['model_constants']})
        gains = self.model.params
        self.stick_gains = np.array([gains['gain_xy'], gains['gain_xy'], gains['gain_z']])      # m/s at full stick
        self.link = TelloLink(p['tello_host'], p['command_timeout'], p['command_retries'])
        self.command_wait = (p['command_retries'] + 1) * p['command_timeout'] + 1.0
        self.flying = False
        self.takeoff_time = -np.inf
        self.ground_packets = 0          # consecutive state packets at height 0 while "flying"
        self.landing = False
        self.u = None
        self.u_time = -np.inf
        self.hovering = False
        self.last_state_time = None
        self.started = time.monotonic()
        self.reckoning = DeadReckoning(p['origin'][:2], gains['gain_xy'], gains['tau_xy'])
        self.sticks = np.zeros(2)        # the ENU stick fractions east and north flown (a landed Tello flies none)
        self.external = None
        self.telemetry = None
        self.pending_connect = None
        self.last_connect_try = -np.inf
        self.age_logged = None
        self.odom_pub = self.create_publisher(Odometry, 'odom', STREAM)
        self.battery_pub = self.create_publisher(BatteryState, 'tello/battery', 10)
        self.diag = diagnostics.Reporter(self)
        commands.subscribe(self, self.model, 'safe', self.on_command)
        commands.subscribe(self, models.get('velocity_setpoint'), 'safe', self.on_cmd_vel,
                           p['enable_stamped_cmd_vel'], self.yaw_enu)
        if p['pose_source'] == 'external':
            self.create_subscription(PoseStamped, p['pose_topic'], self.on_external_pose, NEWEST)
        timers = MutuallyExclusiveCallbackGroup()
        self.create_timer(1.0 / p['rc_rate'], self.on_rc_timer, callback_group=timers)
        self.create_timer(POLL_PERIOD, self.on_poll, callback_group=timers)
        self.create_timer(p['keepalive_period'], self.on_keepalive, callback_group=timers)
        services = ReentrantCallbackGroup()
        for name in ('takeoff', 'land', 'emergency'):
            self.create_service(Trigger, f'~/{name}', self.service(name), callback_group=services)
        self.connect()

    # --- link ---------------------------------------------------------------------------
    def connect(self):
        self.last_connect_try = time.monotonic()
        self.pending_connect = self.link.command('command')

    def run(self, text):
        """(ok, response) of a command, waited for here (a service thread), bounded."""
        try:
            return self.link.command(text).result(timeout=self.command_wait)
        except Exception as e:           # a timeout or a socket error: report, never hang
            return False, f'{type(e).__name__}: {e}'

    def service(self, name):
        def handle(request, response):
            if name == 'takeoff' and self.flying:
                response.success, response.message = True, 'already flying'
                return response
            ok, reply = self.run(name)
            if ok:
                self.flying = name == 'takeoff'
                self.takeoff_time = time.monotonic()
            response.success = ok
            response.message = f'{name}: {reply}' if ok else f'{name} failed after ' \
                f'{self.params["command_retries"] + 1} tries: {reply}'
            if ok:                        # one call site per severity: rclpy's logger requires it
                self.get_logger().info(response.message)
            else:
                self.get_logger().error(response.message)
            return response
        return handle

    # --- callbacks ----------------------------------------------------------------------
    def yaw_enu(self):
        """The drone's yaw (rad, ENU: counter-clockwise from map +x); the Tello reports it clockwise."""
        return -math.radians(self.telemetry.yaw_deg) if self.telemetry is not None else 0.0

    def on_command(self, command):
        self.u, self.u_time = command.u, time.monotonic()

    def on_cmd_vel(self, command):
        """A velocity set-point (m/s, ENU) as stick fractions: the model's v' = (gain u - v) / tau settles
        at v = gain u."""
        self.u, self.u_time = command.u / self.stick_gains, time.monotonic()

    def on_external_pose(self, msg):
        p = msg.pose.position
        self.external = np.array([p.x, p.y, p.z])

    def on_rc_timer(self):
        if not self.flying or self.landing:
            self.sticks = np.zeros(2)
            return
        fresh = self.u is not None and time.monotonic() - self.u_time <= self.params['cmd_timeout']
        yaw = self.telemetry.yaw_deg if self.telemetry is not None else 0.0
        rc = rc_from_command(self.u, yaw) if fresh else (0, 0, 0, 0)
        self.link.rc(*rc)
        self.sticks = command_from_rc(*rc[:3], yaw)[:2]
        if not fresh and not self.hovering:
            self.get_logger().warning('no fresh /cmd/safe: rc 0 0 0 0 (hover)')
        self.hovering = not fresh

    def on_keepalive(self):
        if self.flying and not self.landing:
            self.link.command('keepalive')

    def on_poll(self):
        now = time.monotonic()
        telemetry = self.link.new_state()
        if telemetry is not None:
            dt = 0.0 if self.last_state_time is None else now - self.last_state_time
            self.last_state_time = now
            self.telemetry = telemetry
            self.publish_state(telemetry, dt)
            self.notice_landing(telemetry)
            if self.flying and not self.landing and telemetry.battery_pct < self.params['battery_land_threshold']:
                self.get_logger().error(f'battery {telemetry.battery_pct}%: landing')
                self.land_async()
        since = now - (self.last_state_time if self.last_state_time is not None else self.started)
        if since > self.params['link_timeout']:
            # How long goes in the values: a message that changed with it was logged at 10 Hz.
            self.diag.report(diagnostics.ERROR, f"link lost: no state packet for over {self.params['link_timeout']} s",
                             {'link': 'lost', 'host': self.params['tello_host'], 'since_s': round(since, 1)})
            if now - self.last_connect_try > 1.0 and (self.pending_connect is None or self.pending_connect.done()):
                self.connect()
        elif self.telemetry is not None:
            t = self.telemetry
            self.diag.report(diagnostics.OK, 'flying' if self.flying else 'connected', lambda: {
                'link': 'ok', 'telemetry_age_ms': round(1e3 * self.telemetry_age()), 'height_m': t.height_m,
                'tof_m': t.tof_m, 'temperature_c': t.temperature_c, 'battery_pct': t.battery_pct,
                'pose_source': self.params['pose_source']})

    def notice_landing(self, t):
        """A Tello lands by itself (its 15 s timeout, low battery, the user): after a second of h = 0
        well past take-off, stop streaming rc and say so."""
        on_ground = self.flying and time.monotonic() - self.takeoff_time > 5.0 and t.height_m <= 0.05
        self.ground_packets = self.ground_packets + 1 if on_ground else 0
        if self.ground_packets >= 10:
            self.flying, self.ground_packets = False, 0
            self.get_logger().warning('the drone is on the ground: it landed by itself')

    def land_async(self):
        self.landing = True
        future = self.link.command('land')

        def done(f):
            ok = f.result()[0] if not f.exception() else False
            self.flying = self.flying and not ok
            self.landing = False
        future.add_done_callback(done)

    # --- state --------------------------------------------------------------------------
    def telemetry_age(self):
        """How old a state packet is when the bridge publishes it (s): the link's one-way delay, half the
        median command round trip (0 before the first), and on average half a poll period."""
        round_trip = self.link.round_trip()
        age = 0.5 * POLL_PERIOD + (0.0 if round_trip is None else 0.5 * round_trip)
        if round_trip is not None and (self.age_logged is None or abs(age - self.age_logged) > AGE_LOGGED_CHANGE):
            self.age_logged = age
            self.get_logger().info(f'telemetry age {1e3 * age:.0f} ms (command round trip {1e3 * round_trip:.0f} '
                                   f'ms): odom is stamped that much before it is published')
        return age

    def publish_state(self, t, dt):
        origin = np.array(self.params['origin'], float)
        source = self.params['pose_source']
        velocity = t.velocity_enu.copy()
        if source == 'external' and self.external is not None:
            position, var_xy, var_z = self.external.copy(), 1e-4, 1e-4
        elif source == 'mission_pad' and t.pad_position_m is not None:
            position, var_xy, var_z = origin + t.pad_position_m, 1e-3, 1e-3
        else:                # integrate the velocity (its error grows), height from the Tello's own h
            xy, velocity[:2] = self.reckoning.update(t.velocity_enu, t.yaw_deg, self.sticks, dt)
            position, var_xy, var_z = np.array([xy[0], xy[1], origin[2] + t.height_m]), self.reckoning.variance, 1e-4
        self.reckoning.position = position[:2].copy()       # a pose source that drops out: integrated from here
        x = np.array([position[0], velocity[0], position[1], velocity[1], position[2], velocity[2]])
        msg = state_to_odom(self.model, x, (self.get_clock().now() - Duration(seconds=self.telemetry_age())).to_msg())
        cov = np.zeros(36)
        cov[0] = cov[7] = var_xy
        cov[14] = var_z
        cov[21] = cov[28] = cov[35] = 1e6        # attitude is not estimated
        msg.pose.covariance = cov.tolist()
        twist_cov = np.zeros(36)
        twist_cov[0] = twist_cov[7] = twist_cov[14] = 0.01
        msg.twist.covariance = twist_cov.tolist()
        self.odom_pub.publish(msg)
        battery = BatteryState()
        battery.header.stamp = msg.header.stamp
        battery.percentage = t.battery_pct / 100.0
        battery.temperature = t.temperature_c
        battery.present = True
        battery.voltage = battery.current = battery.charge = battery.capacity = battery.design_capacity = float('nan')
        self.battery_pub.publish(battery)

    def on_shutdown(self):
        """Land if flying (bounded), then close the link."""
        if self.flying:
            print('[tello_bridge] shutting down while flying: landing', file=sys.stderr, flush=True)
            self.link.rc(0, 0, 0, 0)
            ok, reply = self.run('land')
            print(f'[tello_bridge] land: {"ok" if ok else "FAILED: " + reply}', file=sys.stderr, flush=True)
        self.link.close()


def fleet(entries, origin):
    """[(address, namespace, origin (3,))] of the `drones` entries 'ADDRESS NAMESPACE [X Y Z]'; ValueError naming
    an entry that is not one, or an address or namespace given twice."""
    drones = []
    for entry in entries:
        words = entry.split()
        if len(words) not in (2, 5) or not words[1].startswith('/'):
            raise ValueError(f"tello_bridge: drones entry {entry!r} is not 'ADDRESS /NAMESPACE [X Y Z]'")
        try:
            at = [float(v) for v in words[2:]] or list(origin)
            ipaddress.ip_address(words[0])
        except ValueError as e:
            raise ValueError(f'tello_bridge: drones entry {entry!r}: {e}') from None
        drones.append((words[0], words[1], at))
    for column, what in ((0, 'address'), (1, 'namespace')):
        names = [d[column] for d in drones]
        if len(set(names)) != len(names):
            raise ValueError(f'tello_bridge: drones gives an {what} twice: {names}')
    return drones


def make_bridges():
    """The bridge of tello_host, or one per entry of `drones` (read on a node of its own, then destroyed)."""
    reader = Node('tello_bridge')
    try:
        params = declare(reader, 'tello_bridge')
    finally:
        reader.destroy_node()
    entries = [e for e in params['drones'] if e.strip()]
    if not entries:
        return TelloBridge()
    return [TelloBridge(host, namespace, origin) for host, namespace, origin in fleet(entries, params['origin'])]


def main(args=None):
    # Three threads a drone (a service waiting on the link, the timers, the subscriptions) would do; eight serve a
    # fleet of any size, whose services are called one at a time.
    return spin_node(make_bridges, args, executor=lambda: QueuedTaskSafeExecutor(num_threads=8))


if __name__ == '__main__':
    sys.exit(main())
