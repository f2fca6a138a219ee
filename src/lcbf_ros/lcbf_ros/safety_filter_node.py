"""safety_filter: the Lyapunov-CBF QP between /cmd/nominal and /cmd/safe.

A command goes out as soon as a fresh /odom arrives (at most one per half
switch period), so the state-to-command latency is one filter step; a timer
at switch_period sends one whenever a period passes without, so /cmd/safe
keeps its rate when /odom slows or stops.  Every command carries the stamp of
the state it was computed from.

- no map yet: hover (the equilibrium input), diagnostic WARN;
- no state, or state older than state_timeout (by arrival time): hover, ERROR;
- nominal older than nominal_timeout: the hover nominal is filtered, WARN;
- NaN/Inf anywhere: the filter's invalid_input fallback, ERROR; the node keeps running;
- a new map is applied online through the core's cache invalidation.
"""
import collections
import time

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from lcbf_core.factory import make_filter, model_and_clf

from . import diagnostics
from .conversions import input_to_msg, markers_to_world, msg_to_input, odom_to_state, to_enu
from .node_params import declare, spin_node
from .qos import LATCHED, STREAM

STATE_FIELDS = ['h', 'q_x', 'q_y', 'q_z', 'status_code', 'solve_time_ms', 'du_norm', 'n_candidates']
STATUS_CODES = {'ok': 0, 'fallback_infeasible': 1, 'fallback_outside': 2, 'invalid_input': 3,
                'stale_state': 4, 'no_map': 5}
LEVELS = {'ok': diagnostics.OK, 'fallback_infeasible': diagnostics.WARN, 'fallback_outside': diagnostics.WARN,
          'invalid_input': diagnostics.ERROR}


class SafetyFilterNode(Node):
    def __init__(self, **node_options):
        super().__init__('safety_filter', **node_options)
        self.params = declare(self, 'safety_filter')
        self.model, _, _ = model_and_clf(self.params)       # checks the model and the CLF weights now
        self.filter = None
        self.x = self.x_time = self.x_stamp = None
        self.u_nom = self.u_nom_time = None
        self.last_publish = -np.inf
        self.ticks = 0
        self.tick_times = collections.deque(maxlen=1001)     # for the timer's period jitter
        self.cmd_pub = self.create_publisher(Vector3Stamped, '/cmd/safe', STREAM)
        self.state_pub = self.create_publisher(JointState, '/safety_filter/state', STREAM)
        self.marker_pub = self.create_publisher(MarkerArray, '/safety_filter/level_set', STREAM)
        self.diag = diagnostics.Reporter(self)
        self.create_subscription(Odometry, '/odom', self.on_odom, STREAM)
        self.create_subscription(Vector3Stamped, '/cmd/nominal', self.on_nominal, STREAM)
        self.create_subscription(MarkerArray, '/map/obstacles', self.on_map, LATCHED)
        self.period = self.params['switch_period']
        self.create_timer(self.period, self.on_timer)

    def on_map(self, msg):
        world = markers_to_world(self.model.k, msg)
        if self.filter is None:
            self.filter = make_filter({'safety_filter': self.params}, world)
            self.level_set_axes = np.diag(np.linalg.inv(self.filter.M))      # for the level-set marker
            self.get_logger().info(f'map received: {len(world)} cubes')
        else:
            changed = self.filter.set_world(world)
            self.get_logger().info(f'map updated online: {changed} cubes changed, {len(world)} in all')

    def on_odom(self, msg):
        self.x = odom_to_state(self.model, msg)
        self.x_time, self.x_stamp = time.monotonic(), msg.header.stamp
        if time.monotonic() - self.last_publish >= 0.5 * self.period:
            self.publish()

    def on_nominal(self, msg):
        self.u_nom, self.u_nom_time = msg_to_input(self.model, msg), time.monotonic()

    def on_timer(self):
        self.ticks += 1
        self.tick_times.append(time.monotonic())
        if time.monotonic() - self.last_publish >= 1.2 * self.period:
            self.publish()

    def publish(self):
        now = time.monotonic()
        self.last_publish = now
        stamp = self.get_clock().now().to_msg()
        if self.filter is None:
            return self.send(self.model.u_eq, stamp, 'no_map', diagnostics.WARN, 'no map yet: hover')
        if self.x is None or now - self.x_time > self.params['state_timeout']:
            age = 'no state' if self.x is None else f'state {1e3 * (now - self.x_time):.0f} ms old'
            return self.send(self.model.u_eq, stamp, 'stale_state', diagnostics.ERROR, f'{age}: hover')
        nominal_fresh = self.u_nom is not None and now - self.u_nom_time <= self.params['nominal_timeout']
        u_nom = self.u_nom if nominal_fresh else self.model.u_eq
        t0 = time.perf_counter()
        out = self.filter.step(now, self.x, u_nom)
        solve_ms = 1e3 * (time.perf_counter() - t0)
        message = out.status if nominal_fresh else f'{out.status}; nominal stale: filtering hover'
        level = LEVELS[out.status] if nominal_fresh else max(LEVELS[out.status], diagnostics.WARN)
        self.send(out.u, self.x_stamp, out.status, level, message, out, u_nom, solve_ms)
        if self.ticks % 10 == 0:
            self.publish_level_set(out)

    def send(self, u, stamp, status, level, message, out=None, u_nom=None, solve_ms=0.0):
        self.cmd_pub.publish(input_to_msg(u, stamp))
        q = np.full(3, np.nan) if out is None else np.r_[out.q, np.full(3 - len(out.q), 0.0)]
        du = float(np.linalg.norm(u - u_nom)) if u_nom is not None else float('nan')
        state = JointState()
        state.header.stamp = self.get_clock().now().to_msg()
        state.name = STATE_FIELDS
        state.position = [float('nan') if out is None else out.h, *map(float, q), float(STATUS_CODES[status]),
                          solve_ms, du, float(0 if out is None else out.n_candidates)]
        self.state_pub.publish(state)
        h = state.position[0]
        self.diag.report(level, message, lambda: {'status': status, 'h': h,
                                                  'timer_jitter_p99_ms': self.timer_jitter_p99_ms()})

    def timer_jitter_p99_ms(self):
        """p99 of |timer interval - switch_period| over the last 1000 ticks (ms)."""
        if len(self.tick_times) < 3:
            return float('nan')
        return float(np.percentile(np.abs(np.diff(self.tick_times) - self.period), 99) * 1e3)

    def publish_level_set(self, out):
        """The active CBF's safe set in position space, 0.5 (p - q)'M(p - q) <= D(q), drawn as the
        axis-aligned ellipsoid with its extents sqrt(2 D (M^-1)_ii) (exact for a diagonal M)."""
        D = self.filter.cache.at(self.filter.active) if self.filter.active is not None else 0.0
        if not D > 0:
            return
        radii = np.sqrt(2 * D * self.level_set_axes)
        m = Marker()
        m.header.stamp, m.header.frame_id = self.get_clock().now().to_msg(), self.filter.world.frame_id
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
