"""map_server: publishes the map's cubes on map/obstacles (MarkerArray, latched).

source file or random: the map file's cubes (or seeded random ones).  reveal_radius > 0: a partially
known map; only the cubes that have come within reveal_radius of the robot (from odom) are published,
and the map is republished whenever that set grows.
source pointcloud or occupancy_grid: cubes from a sensor's points or a grid (sensor_maps), republished
every publish_period when they changed.
Moving cubes (file and random sources): the map file's cubes with a velocity, and moving_count random ones
(placed at the first odom, none within 2 m of the robot), bounce off the bounds and go out on map/moving
every moving_period with their velocities (conversions.moving_to_markers).
"""
import os

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from lcbf_core import CubeWorld
from lcbf_core.factory import MOVING_CLEAR, world_from
from lcbf_core.maps import random_moving
from lcbf_core.moving import joined

from . import diagnostics
from .conversions import from_enu, moving_to_markers, world_to_markers
from .node_params import declare, params_file_dir
from .qos import LATCHED, NEWEST, STREAM
from .sensor_maps import CloudMapper, GridMapper
from .spin import spin_node

SENSED = {'pointcloud': CloudMapper, 'occupancy_grid': GridMapper}


class MapServer(Node):
    def __init__(self, **node_options):
        super().__init__('map_server', **node_options)
        self.params = declare(self, 'map_server')
        self.pub = self.create_publisher(MarkerArray, 'map/obstacles', LATCHED)
        if self.params['source'] in SENSED:
            self.mapper = SENSED[self.params['source']](self, self.params, diagnostics.Throttle(self))
            self.create_timer(self.params['publish_period'], self.publish_sensed)
            self.get_logger().info(f"building the map from {self.params['source']}")
            return
        cfg = dict(self.params)
        if cfg['map_file'] and not os.path.isabs(cfg['map_file']):
            cfg['map_file'] = os.path.join(params_file_dir(), cfg['map_file'])
        self.world = world_from(cfg)
        self.revealed = np.zeros(len(self.world), bool)
        self.position = None
        self.moving, self.moving_time, self.spawned = self.world.moving, None, False
        if self.params['reveal_radius'] > 0 or self.params['moving_count']:
            self.create_subscription(Odometry, 'odom', self.on_odom, NEWEST)
        if self.moving is not None or self.params['moving_count']:
            self.moving_pub = self.create_publisher(MarkerArray, 'map/moving', STREAM)
            self.create_timer(self.params['moving_period'], self.publish_moving)
        if self.params['reveal_radius'] > 0:
            self.create_timer(self.params['publish_period'], self.reveal)
            self.publish(self.revealed)
        else:
            self.publish(np.ones(len(self.world), bool))
        self.get_logger().info(f'serving {len(self.world)} cubes'
                               + (f", revealed within {self.params['reveal_radius']} m" if
                                  self.params['reveal_radius'] > 0 else ''))

    def publish(self, mask):
        w = self.world
        shown = CubeWorld(w.centers[mask], w.sizes[mask], bounds=w.bounds, frame_id=w.frame_id)
        self.pub.publish(world_to_markers(shown, self.get_clock().now().to_msg()))

    def publish_sensed(self):
        if self.mapper.take_change():
            world = self.mapper.world()
            self.pub.publish(world_to_markers(world, self.get_clock().now().to_msg()))
            self.get_logger().info(f'map from {self.params["source"]}: {len(world)} cubes',
                                   throttle_duration_sec=5.0)

    def on_odom(self, msg):
        p = msg.pose.pose.position
        self.position = from_enu(self.world.k, [p.x, p.y, p.z])[0]
        if self.params['moving_count'] and not self.spawned and np.all(np.isfinite(self.position)):
            self.spawned = True
            self.moving = joined(self.moving, random_moving(
                self.params['moving_count'], self.params['moving_speed'], self.params['moving_size'],
                self.world.bounds, self.params['random_seed'], [self.position], MOVING_CLEAR))
            self.get_logger().info(f'{len(self.moving)} moving cubes')

    def publish_moving(self):
        """The moving cubes where they are now, bouncing off the bounds, with their velocities."""
        if self.moving is None:
            return
        clock = self.get_clock().now()
        now = clock.nanoseconds * 1e-9
        if self.moving_time is not None:
            self.moving = self.moving.advanced(max(0.0, now - self.moving_time), self.world.bounds)
        self.moving_time = now
        self.moving_pub.publish(moving_to_markers(self.world.k, self.moving, clock.to_msg(), self.world.frame_id))

    def reveal(self):
        if self.position is None or not np.all(np.isfinite(self.position)):
            return
        near, _, _ = self.world.nearest_points(self.position, self.params['reveal_radius'])
        if not np.all(self.revealed[near]):
            self.revealed[near] = True
            self.publish(self.revealed)
            self.get_logger().info(f'revealed {int(self.revealed.sum())} of {len(self.world)} cubes')


def main(args=None):
    return spin_node(MapServer, args)
