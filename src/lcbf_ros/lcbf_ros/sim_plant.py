"""sim_plant: the simulated robot. Integrates the full nonlinear model with RK4 at integration_step
(1 ms), holding the last /cmd/safe (hover before the first), publishes /odom at odom_rate and
/sim/collision (latched) against the cubes of /map/obstacles inflated by the robot radius.
~/reset (std_srvs/Trigger) puts it back at the start."""
import collections
import time

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from lcbf_core.factory import model_from
from lcbf_core.sim import rk4_step

from .conversions import markers_to_world, msg_to_input, state_to_odom
from .node_params import declare, spin_node
from .qos import LATCHED, STREAM


class SimPlant(Node):
    def __init__(self, **node_options):
        super().__init__('sim_plant', **node_options)
        self.params = declare(self, 'sim_plant')
        self.model = model_from(self.params)
        if len(self.params['start']) != self.model.k:
            raise ValueError(f"sim_plant: start needs {self.model.k} coordinates for {self.model.name}")
        self.rng = np.random.default_rng(0)
        self.world = None
        self.odom_pub = self.create_publisher(Odometry, '/odom', STREAM)
        self.collision_pub = self.create_publisher(Bool, '/sim/collision', LATCHED)
        self.create_subscription(Vector3Stamped, '/cmd/safe', self.on_command, STREAM)
        self.create_subscription(MarkerArray, '/map/obstacles', self.on_map, LATCHED)
        self.create_service(Trigger, '~/reset', self.on_reset)
        self.reset()
        self.create_timer(1.0 / self.params['odom_rate'], self.tick)

    def reset(self):
        self.x = self.model.equilibrium(np.array(self.params['start']))
        self.u = self.model.u_eq.copy()
        self.collided = False
        self.last_tick = time.monotonic()
        self.history = collections.deque()         # (time, state) for the delay
        self.collision_pub.publish(Bool(data=False))

    def on_reset(self, request, response):
        self.reset()
        response.success, response.message = True, f"reset to {self.params['start']}"
        return response

    def on_command(self, msg):
        u = msg_to_input(self.model, msg)
        if np.all(np.isfinite(u)):
            self.u = np.clip(u, self.model.u_min, self.model.u_max)
        else:
            self.get_logger().warning('non-finite command ignored; holding the last one', throttle_duration_sec=1.0)

    def on_map(self, msg):
        self.world = markers_to_world(self.model.k, msg)

    def tick(self):
        now = time.monotonic()
        dt = self.params['integration_step']
        steps = int(round((now - self.last_tick) / dt))
        if steps * dt > 0.05:
            # Far behind the wall clock (an overloaded machine): let simulated time slow down rather
            # than jump, so the controller never sees a state it could not have reacted to.
            self.get_logger().warning(f'{1e3 * steps * dt:.0f} ms behind real time; slowing down',
                                      throttle_duration_sec=5.0)
            steps = int(round(0.05 / dt))
            self.last_tick = now - steps * dt
        self.last_tick += steps * dt
        pos = list(self.model.position_index)
        for _ in range(steps):
            self.x = rk4_step(self.model, self.x, self.u, dt)
            if self.world is not None and not self.collided:
                gap = self.world.distance(self.x[pos], max_range=1.0 + self.params['robot_radius'])[0]
                if gap <= self.params['robot_radius']:
                    self.collided = True
                    self.collision_pub.publish(Bool(data=True))
                    self.get_logger().error(f'collision at {np.round(self.x[pos], 3).tolist()}')
        self.history.append((now, self.x.copy()))
        while len(self.history) > 1 and self.history[1][0] <= now - self.params['delay']:
            self.history.popleft()
        seen_at, seen = self.history[0]
        if self.params['noise'] > 0:
            seen = seen + self.rng.normal(size=self.model.n) * self.params['noise']
        stamp = self.get_clock().now() - Duration(nanoseconds=int((now - seen_at) * 1e9))
        self.odom_pub.publish(state_to_odom(self.model, seen, stamp.to_msg()))


def main(args=None):
    return spin_node(SimPlant, args)
