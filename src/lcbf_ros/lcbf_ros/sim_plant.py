"""sim_plant: the simulated robot. Integrates the full nonlinear model with RK4 at integration_step
(1 ms), holding the last safe command (cmd/safe, or cmd_vel for a velocity model; hover before the
first, and once it is older than cmd_timeout, as an autopilot's own command timeout), publishes odom
at odom_rate and sim/collision (latched) against the cubes of map/obstacles inflated by the robot
radius (or against map_file, the truth, when set), and against the moving cubes of map/moving, moved on
from their stamp with their velocities (bouncing off the bounds).  ~/reset (std_srvs/Trigger) puts it back at
the start.
With a sensor, it publishes what a range sensor on the robot sees of the truth on points
(PointCloud2 in base_link) at sensor_rate.
With mismatch or gust it flies a plant that is not the filter's model (lcbf_core.model_error): its
constants scaled by seeded factors, and an unmodelled acceleration (the draw is logged at start-up).

With publish_clock it is the graph's clock: simulated time starts at 0, runs real_time_factor times
as fast as the wall clock and goes out on /clock, so the other nodes run with use_sim_time."""
import collections
import os
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from lcbf_core.factory import model_from, walled
from lcbf_core.maps import load_map
from lcbf_core.model_error import disturbance, plant_with_error
from lcbf_core.sensing import make_sensor
from lcbf_core.sim import rk4_step

from . import commands, diagnostics
from .conversions import receive_map, rotation, state_to_odom, subscribe_moving, to_enu
from .node_params import declare, params_file_dir
from .pointcloud import points_to_cloud
from .qos import CLOCK, LATCHED, STREAM
from .spin import spin_node

MAX_CATCH_UP = 0.05      # simulated seconds integrated at most per tick


class SimPlant(Node):
    def __init__(self, **node_options):
        super().__init__('sim_plant', **node_options)
        self.params = declare(self, 'sim_plant', validate=self.check_parameter)
        self.model = model_from(self.params)
        self.plant, self.gust, model_error = plant_with_error(self.model, self.params['mismatch'], self.params['gust'],
                                                              self.params['model_error_seed'])
        if model_error is not None:
            self.get_logger().info(f'model error: {model_error}')
        self.check_parameter('start', self.params['start'])
        self.rate = self.params['real_time_factor']
        if self.rate != 1.0 and not self.params['publish_clock']:
            raise ValueError('sim_plant: real_time_factor needs publish_clock: true (the other nodes must '
                             'run on the simulated clock)')
        self.rng = np.random.default_rng(0)
        self.throttle = diagnostics.Throttle(self)
        self.world = None
        self.sim_time = 0.0
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', CLOCK) if self.params['publish_clock'] else None
        self.odom_pub = self.create_publisher(Odometry, 'odom', STREAM)
        self.collision_pub = self.create_publisher(Bool, 'sim/collision', LATCHED)
        commands.subscribe(self, self.model, 'safe', self.on_command, self.params['enable_stamped_cmd_vel'])
        if self.params['map_file']:
            path = self.params['map_file']
            path = path if os.path.isabs(path) else os.path.join(params_file_dir(), path)
            self.world = walled(load_map(path, self.model.k), self.params)
        else:
            self.create_subscription(MarkerArray, 'map/obstacles', self.on_map, LATCHED, raw=True)
        subscribe_moving(self, self.model.k, self.throttle)
        self.sensor = None if self.params['sensor'] == 'none' else make_sensor(
            self.model.k, self.params['sensor'], self.params['sensor_range'], self.params['sensor_noise'],
            self.params['sensor_fov'])
        self.points_pub = self.create_publisher(PointCloud2, 'points', STREAM) if self.sensor else None
        self.next_scan = 0.0
        self.create_service(Trigger, '~/reset', self.on_reset)
        self.reset()
        # As the clock's source it ticks on the wall clock, whatever use_sim_time says.
        wall = Clock(clock_type=ClockType.STEADY_TIME) if self.clock_pub is not None else None
        self.create_timer(1.0 / (self.params['odom_rate'] * self.rate), self.tick, clock=wall)

    def check_parameter(self, name, value):
        if name == 'start' and len(value) != self.model.k:
            raise ValueError(f'sim_plant: start needs {self.model.k} coordinates for {self.model.name}')

    def reset(self):
        self.x = self.model.equilibrium(np.array(self.params['start']))
        self.u = self.model.u_eq.copy()
        self.u_time = -np.inf
        self.collided = False
        self.last_wall = time.monotonic()
        self.history = collections.deque()         # (simulated time, state) for the delay
        self.collision_pub.publish(Bool(data=False))

    def on_reset(self, request, response):
        self.reset()
        response.success, response.message = True, f"reset to {self.params['start']}"
        return response

    def on_command(self, command):
        if np.all(np.isfinite(command.u)):
            self.u = np.clip(command.u, self.plant.u_min, self.plant.u_max)
            self.u_time = self.now().nanoseconds * 1e-9
        else:
            self.get_logger().warning('non-finite command ignored; holding the last one', throttle_duration_sec=1.0)

    def on_map(self, msg):
        receive_map(self.throttle, self.model.k, msg, lambda world: setattr(self, 'world', walled(world, self.params)))

    def now(self):
        """The stamp for what is published now: simulated time with publish_clock, else the node's clock."""
        if self.clock_pub is None:
            return self.get_clock().now()
        return Time(nanoseconds=int(round(self.sim_time * 1e9)), clock_type=ClockType.ROS_TIME)

    def tick(self):
        wall = time.monotonic()
        dt = self.params['integration_step']
        steps = int(round(self.rate * (wall - self.last_wall) / dt))
        if steps * dt > MAX_CATCH_UP:
            # Far behind the wall clock (an overloaded machine): let simulated time slow down rather
            # than jump, so the controller never sees a state it could not have reacted to.
            self.get_logger().warning(f'{1e3 * steps * dt:.0f} ms behind real time; slowing down',
                                      throttle_duration_sec=5.0)
            steps = int(round(MAX_CATCH_UP / dt))
            self.last_wall = wall - steps * dt / self.rate
        self.last_wall += steps * dt / self.rate
        pos = list(self.model.position_index)
        u = self.u
        if self.now().nanoseconds * 1e-9 - self.u_time > self.params['cmd_timeout']:
            u = self.model.u_eq
            if np.isfinite(self.u_time):
                self.get_logger().warning(f"no command for over cmd_timeout ({self.params['cmd_timeout']} s): "
                                          'hover', throttle_duration_sec=1.0)
        moving = self.moving
        if moving is not None and self.world is not None and self.world.bounds is not None:
            moving = moving.advanced(self.now().nanoseconds * 1e-9 - moving.stamp, self.world.bounds)
        positions = []
        d = None if self.gust is None else disturbance(self.plant, self.gust.at(self.sim_time))
        for _ in range(steps):
            self.x = rk4_step(self.plant, self.x, u, dt, d)
            positions.append(self.x[pos])
        if self.world is not None and not self.collided and positions:
            self.check_collision(np.array(positions), moving, dt)
        self.sim_time += steps * dt
        if self.clock_pub is not None:
            self.clock_pub.publish(ClockMsg(clock=self.now().to_msg()))
        self.history.append((self.sim_time, self.x.copy()))
        while len(self.history) > 1 and self.history[1][0] <= self.sim_time - self.params['delay']:
            self.history.popleft()
        seen_at, seen = self.history[0]
        if self.params['noise'] > 0:
            seen = seen + self.rng.normal(size=self.model.n) * self.params['noise']
        stamp = self.now() - Duration(nanoseconds=int((self.sim_time - seen_at) * 1e9))
        self.odom_pub.publish(state_to_odom(self.model, seen, stamp.to_msg()))
        if self.sensor is not None and self.world is not None and self.sim_time >= self.next_scan:
            self.next_scan = self.sim_time + 1.0 / self.params['sensor_rate']
            self.publish_scan()

    def check_collision(self, positions, moving, dt):
        """Flag a collision if the robot touched a cube at any of `positions` (one per integration step): the static
        cubes in one query (the tick's cost on a loaded machine), the moving ones step by step."""
        gaps = self.world.distance(positions, max_range=1.0 + self.params['robot_radius'])
        if moving is not None:
            for i, point in enumerate(positions):
                moving = moving.advanced(dt, self.world.bounds)
                gaps[i] = min(gaps[i], moving.distance(point)[0])
        hits = np.flatnonzero(gaps <= self.params['robot_radius'])
        if hits.size:
            self.collided = True
            self.collision_pub.publish(Bool(data=True))
            self.get_logger().error(f'collision at {np.round(positions[hits[0]], 3).tolist()}')

    def publish_scan(self):
        """What the sensor sees from the true state now, in base_link: the true pose's frame."""
        points = self.sensor.scan(self.world, self.x[list(self.model.position_index)], self.rng)
        body = self.model.body(self.x)
        in_body = to_enu(self.model.k, points) @ rotation(body.roll, body.pitch)      # R' p, row-wise
        self.points_pub.publish(points_to_cloud(in_body, self.now().to_msg(), 'base_link'))


def main(args=None):
    return spin_node(SimPlant, args)
