"""safety_filter: the Lyapunov-CBF QP between the nominal and the safe command.

Commands are the model's inputs on cmd/nominal -> cmd/safe (Vector3Stamped), or for a velocity model
velocity set-points on cmd_vel_nominal -> cmd_vel (TwistStamped or Twist; lcbf_ros.commands).
A command goes out as soon as a fresh odom arrives (odom sends at most one per half
switch period; one just after a timer fill sends its own too), so the state-to-command latency is one
filter step; a timer,
restarted by every odom to tick FILL_AFTER periods after it and then every
switch_period, sends one only in the gaps, so the command keeps its rate when odom slows or
stops, and never comes from an older state than the newest received.  Every command carries the stamp of
the state it was computed from.  Ages are measured on the node's clock (use_sim_time works).

- no map yet: hover (the equilibrium input), diagnostic WARN;
- no state, or state older than state_timeout (by arrival time): hover, ERROR;
- nominal older than nominal_timeout (0: the interface's default): the hover nominal is filtered, WARN;
- NaN/Inf anywhere: the filter's invalid_input fallback, ERROR; the node keeps running;
- the state is predicted from its odom stamp to now with the commands sent (compensate_delay); a stamp
  more than 0.5 s old or in the future is on another clock: the state is used as it is, WARN;
- a new map is read and diffed on a thread of its own (map_worker) and applied online through the
  core's cache invalidation, so a big map never holds up the commands;
- other robots (docs/swarm.md): every body_period the robot's body goes out on bodies_topic (none while its
  state is missing or stale: the others then keep it where last seen, growing), and the others' bodies there
  are moving cubes to the filter; one older than body_stale: WARN.
"""
import collections
import math
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from lcbf_core.certificates import check_at_start
from lcbf_core.factory import make_filter, model_and_clf, walled
from lcbf_core.moving import joined
from lcbf_core.params import check_hold
from lcbf_core.swarm import body_size

from . import commands, diagnostics
from .conversions import (
    body_signed_off,
    body_to_markers,
    odom_to_state,
    position_sigma,
    subscribe_bodies,
    subscribe_moving,
    to_enu,
    yaw_of,
)
from .map_worker import MapWorker
from .node_params import declare
from .qos import LATCHED, NEWEST, STREAM
from .spin import spin_node

MAX_PREDICTION = 0.5      # (s) the oldest odom stamp the delay compensation predicts from
FILL_AFTER = 1.5          # (periods) without odom before the timer sends from the last state
MOVING_STALE = 1.0        # (s) moving cubes older than this are flown on with a warning (map/moving is at 10 Hz)
STATE_FIELDS = ['h', 'q_x', 'q_y', 'q_z', 'status_code', 'solve_time_ms', 'du_norm', 'n_candidates', 'deferred']
STATUS_CODES = {'ok': 0, 'fallback_infeasible': 1, 'fallback_outside': 2, 'invalid_input': 3,
                'stale_state': 4, 'no_map': 5, 'hold_limited': 6, 'moving_infeasible': 7}
LEVELS = {'ok': diagnostics.OK, 'hold_limited': diagnostics.OK, 'moving_infeasible': diagnostics.WARN,
          'fallback_infeasible': diagnostics.WARN,
          'fallback_outside': diagnostics.WARN, 'invalid_input': diagnostics.ERROR}


class SafetyFilterNode(Node):
    def __init__(self, **node_options):
        super().__init__('safety_filter', **node_options)
        self.params = declare(self, 'safety_filter', self.apply_parameter, self.validate_parameter)
        check_hold(self.params, self.get_name())
        self.clf = model_and_clf(self.params)       # checks the model and the CLF weights now, not at the map
        self.model = self.clf[0]
        level, message = check_at_start(self.params, self.get_name())      # ConfigError: b refuted, not flown
        getattr(self.get_logger(), level)(message)
        self.filter = None
        self.x = self.x_time = self.x_stamp = None
        self.uncertainty = 0.0          # m: body_sigmas std. devs. of the odom's position
        self.yaw = 0.0
        self.nominal = self.u_nom_time = None
        self.last_odom_publish = -np.inf        # when an odom last sent a command (the timer's fills aside)
        self.published = 0
        self.last_tick = None
        self.tick_intervals = collections.deque(maxlen=1000)     # for the timer's period jitter
        stamped = self.params['enable_stamped_cmd_vel']
        self.cmd_pub = commands.CommandPublisher(self, self.model, 'safe', stamped)
        self.state_pub = self.create_publisher(JointState, 'safety_filter/state', STREAM)
        self.marker_pub = self.create_publisher(MarkerArray, 'safety_filter/level_set', STREAM)
        self.diag = diagnostics.Reporter(self)
        self.throttle = diagnostics.Throttle(self)
        self.create_subscription(Odometry, 'odom', self.on_odom, NEWEST)
        commands.subscribe(self, self.model, 'nominal', self.on_nominal, stamped, lambda: self.yaw)
        self.maps = MapWorker(self.model.k, self.throttle, self.prepare_map)
        self.create_subscription(MarkerArray, 'map/obstacles', self.maps.submit, LATCHED, raw=True)
        subscribe_moving(self, self.model.k, self.throttle)
        subscribe_bodies(self, self.model.k, self.params, self.throttle)
        self.body_name = self.get_namespace()     # the robot's name among the bodies
        self.body_pub = None
        if self.params['bodies_topic']:
            self.body_pub = self.create_publisher(MarkerArray, self.params['bodies_topic'], STREAM)
            self.create_timer(self.params['body_period'], self.publish_body)
        self.period = self.params['switch_period']
        self.timer = self.create_timer(self.period, self.on_timer)
        self.period_ns, self.fill_after_ns = int(self.period * 1e9), int(FILL_AFTER * self.period * 1e9)

    def prepare_map(self, world, changed, pause):
        """On the map worker's thread: D(q) of the new map near its changes and around the robot."""
        filt = self.filter
        if filt is None:
            return None
        return filt.prepare_world(walled(world, self.params), changed, pause, x=self.x)

    def use_map(self, world, changed=None, prepared=None):
        """Swap in a world the map worker read (changed: its diff against the world in use, if known;
        prepared: the filter's update for it, if the worker made one)."""
        world = walled(world, self.params)
        if self.filter is None:
            self.filter = make_filter({'safety_filter': self.params}, world, self.clf)
            self.level_set_axes = np.diag(np.linalg.inv(self.filter.M))      # for the level-set marker
            self.get_logger().info(f'map received: {len(world)} cubes')
            return
        if prepared is not None:
            changed = self.filter.adopt_world(prepared)
        else:
            changed = self.filter.set_world(world, changed)
        self.get_logger().info(f'map updated online: {changed} cubes changed, {len(world)} in all')

    def validate_parameter(self, name, value):
        if name == 'gamma':
            check_hold(self.params, self.get_name(), gamma=value)

    def apply_parameter(self, name, value):
        if name == 'gamma' and self.filter is not None:
            self.filter.gamma = value

    def now(self):
        """The node's clock in seconds (ROS time under use_sim_time)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def on_odom(self, msg):
        self.x = odom_to_state(self.model, msg)
        if self.model.velocity_commands:          # only a Twist in base_link needs it
            self.yaw = yaw_of(msg)
        self.x_time, self.x_stamp = self.now(), msg.header.stamp
        # How far the robot may be from its odom, up to the next centimetre (the others' cubes are rebuilt when it
        # changes, not at every odom).
        self.uncertainty = math.ceil(100 * self.params['body_sigmas'] * position_sigma(msg)) / 100
        # While odom flows the timer does not wake the node (a tick costs ~0.2 ms): it ticks FILL_AFTER periods
        # after the last odom, then every period (on_timer).
        self.timer.timer_period_ns = self.fill_after_ns
        self.timer.reset()
        self.last_tick = None
        # At most one command per half period from odom (a burst of odoms sends one), but always one for an odom
        # after a fill: the timer's command came from the state before it.
        if self.x_time - self.last_odom_publish >= 0.5 * self.period:
            self.last_odom_publish = self.x_time
            self.publish()

    def on_nominal(self, command):
        self.nominal, self.u_nom_time = command, self.now()

    def on_timer(self):
        """A command for every period in which no odom came: the rate holds when odom stops.  It waits on odom's
        arrival, not on the last command: one that sent whenever no command had gone out since its last tick
        could tick just before each odom, send from the state of the period before and leave the fresh one under
        the half-period limit, locked in phase with odom.  Nor does it fill for an odom a little late (sim_plant's
        timer, the DDS below it): that odom would find the timer's command from the state before just sent, and
        wait for the next tick; so the timer sends once FILL_AFTER periods passed without odom.  Every odom
        restarts it to tick FILL_AFTER periods later; from that tick on it ticks every period."""
        tick = time.monotonic()
        if self.last_tick is not None:
            self.tick_intervals.append(tick - self.last_tick)
        self.last_tick = tick
        if self.timer.timer_period_ns != self.period_ns:
            self.timer.timer_period_ns = self.period_ns
            self.timer.reset()
        if self.x_time is None or self.now() - self.x_time >= FILL_AFTER * self.period:
            self.publish()

    def publish(self):
        ready = self.maps.take()
        if ready is not None:
            self.use_map(*ready)
        self.clock_now = clock = self.get_clock().now()
        now, self.now_stamp = clock.nanoseconds * 1e-9, clock.to_msg()
        stamp = self.now_stamp
        if self.filter is None:
            return self.send(self.model.u_eq, stamp, 'no_map', diagnostics.WARN, 'no map yet: hover')
        if self.x is None or now - self.x_time > self.params['state_timeout']:
            # The age goes in the values, not the message: the log says it once, not at 100 Hz.
            message = 'no state: hover' if self.x is None else \
                f"state older than state_timeout ({self.params['state_timeout']} s): hover"
            age = float('nan') if self.x is None else now - self.x_time
            self.filter.estimator.record(now, self.model.u_eq)        # what the delay prediction must assume
            return self.send(self.model.u_eq, stamp, 'stale_state', diagnostics.ERROR, message, state_age_s=age)
        timeout = commands.nominal_timeout(self.model, self.params['nominal_timeout'])
        nominal_fresh = self.nominal is not None and now - self.u_nom_time <= timeout
        u_nom = self.nominal.u if nominal_fresh else self.model.u_eq
        if self.moving is not None and now - self.moving.stamp > MOVING_STALE:
            self.throttle.warning(f'moving cubes {now - self.moving.stamp:.1f} s old: flying on their last velocities')
        stale = self.bodies.stale(now, self.body_name)
        if stale:
            self.throttle.warning(f"robots {', '.join(stale)} not heard from for over body_stale "
                                  f"({self.params['body_stale']} s): kept where last seen, growing by their last speed")
        self.filter.set_moving(joined(self.moving, self.bodies.cubes(now, self.body_name, grow=self.uncertainty)))
        t0 = time.perf_counter()
        out = self.filter.step(now, self.x, u_nom, stamp=self.measured_at(now))
        solve_ms = 1e3 * (time.perf_counter() - t0)
        message = out.status if nominal_fresh else f'{out.status}; nominal stale: filtering hover'
        level = LEVELS[out.status] if nominal_fresh else max(LEVELS[out.status], diagnostics.WARN)
        self.send(out.u, self.x_stamp, out.status, level, message, out, u_nom, solve_ms,
                  self.nominal if nominal_fresh else None)
        # The next switch's lattice search, now that the command is out: off the odom -> command path.
        self.filter.search_ahead()
        self.published += 1
        if self.published % 10 == 0:
            self.publish_level_set(out)

    def measured_at(self, now):
        """The odom's stamp in seconds for the delay compensation, or None (no prediction) if it is more
        than MAX_PREDICTION old or in the future: then it is on another clock than this node's."""
        stamp = self.x_stamp.sec + 1e-9 * self.x_stamp.nanosec
        if 0.0 <= now - stamp <= MAX_PREDICTION:
            return stamp
        if self.params['compensate_delay'] or self.params['disturbance_observer']:
            self.throttle.warning(f'odom stamp {now - stamp:.3f} s before this node\'s clock: not on the same clock? '
                                  'state used without delay compensation, and the disturbance observer learns nothing')
        return None

    def send(self, u, stamp, status, level, message, out=None, u_nom=None, solve_ms=0.0, nominal=None,
             state_age_s=None):
        """nominal: the fresh nominal Command, whose frame and yaw rate the command keeps."""
        self.cmd_pub.publish(u, stamp, self.yaw, nominal is not None and nominal.body_frame,
                             0.0 if nominal is None else nominal.yaw_rate)
        q = [math.nan] * 3 if out is None else [*map(float, out.q), *[0.0] * (3 - len(out.q))]
        du = math.sqrt(float((u - u_nom) @ (u - u_nom))) if u_nom is not None else math.nan
        state = JointState()
        state.header.stamp = self.now_stamp
        state.name = STATE_FIELDS
        state.position = [math.nan if out is None else out.h, *q, float(STATUS_CODES[status]),
                          solve_ms, du, float(0 if out is None else out.n_candidates),
                          float(0 if out is None else out.deferred)]
        self.state_pub.publish(state)
        h = state.position[0]
        self.diag.report(level, message, lambda: {'status': status, 'h': h, 'state_age_s': state_age_s,
                                                  'timer_jitter_p99_ms': self.timer_jitter_p99_ms(),
                                                  **self.learnt_disturbance()},
                         now=self.clock_now)

    def learnt_disturbance(self):
        """{'disturbance_mps2': the acceleration the disturbance observer learnt, ENU [x, y, z]}, or {} when off."""
        d = None if self.filter is None else self.filter.estimator.disturbance
        if d is None:
            return {}
        return {'disturbance_mps2': [round(float(a), 4) for a in to_enu(self.model.k, d[self.filter.velocity_rows])[0]]}

    def publish_body(self):
        """This robot's body on bodies_topic, from the newest state while it is fresh."""
        if self.x is None or self.now() - self.x_time > self.params['state_timeout'] or not np.all(np.isfinite(self.x)):
            return
        pos = list(self.model.position_index)
        self.body_pub.publish(body_to_markers(self.model.k, self.body_name, self.x[pos], self.model.f(self.x)[pos],
                                              body_size(self.params) + 2 * self.uncertainty, self.x_stamp))

    def on_shutdown(self):
        self.maps.stop()
        if self.body_pub is not None:
            self.body_pub.publish(body_signed_off(self.body_name))      # the others forget it, not grow it

    def timer_jitter_p99_ms(self):
        """p99 of |timer interval - switch_period| over the last 1000 intervals between ticks with no odom
        between them (ms): the timer's own jitter, measured while it is what sends."""
        if len(self.tick_intervals) < 2:
            return float('nan')
        return float(np.percentile(np.abs(np.array(self.tick_intervals) - self.period), 99) * 1e3)

    def publish_level_set(self, out):
        """The active CBF's safe set in position space, 0.5 (p - q)'M(p - q) <= D(q), drawn as the
        axis-aligned ellipsoid with its extents sqrt(2 D (M^-1)_ii) (exact for a diagonal M)."""
        D = self.filter.cache.at(self.filter.active) if self.filter.active is not None else 0.0
        if not D > 0:
            return
        radii = np.sqrt(2 * D * self.level_set_axes)
        m = Marker()
        m.header.stamp, m.header.frame_id = self.now_stamp, self.filter.world.frame_id
        m.ns, m.id, m.type, m.action = 'active_cbf', 0, Marker.SPHERE, Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, to_enu(self.model.k, out.q)[0])
        m.pose.orientation.w = 1.0
        scale = to_enu(self.model.k, 2 * radii)[0]
        m.scale.x, m.scale.y, m.scale.z = (float(s) if s > 0 else 0.01 for s in scale)
        m.color.g, m.color.a = 0.8, 0.25
        self.marker_pub.publish(MarkerArray(markers=[m]))


def main(args=None):
    return spin_node(SafetyFilterNode, args)


if __name__ == '__main__':
    main()
