"""map_server: publishes the map's cubes on map/obstacles (MarkerArray, latched).

source file or random: the map file's cubes (or seeded random ones).  reveal_radius > 0: a partially
known map; only the cubes that have come within reveal_radius of the robot (from odom) are published,
and the map is republished whenever that set grows.
source pointcloud or occupancy_grid: cubes from a sensor's points or a grid (sensor_maps), republished
every publish_period when they changed.
"""
import os

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from lcbf_core import CubeWorld
from lcbf_core.factory import world_from

from . import diagnostics
from .conversions import from_enu, world_to_markers
from .node_params import declare, params_file_dir
from .qos import LATCHED, NEWEST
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
        if self.params['reveal_radius'] > 0:
            self.position = None
            self.create_subscription(Odometry, 'odom', self.on_odom, NEWEST)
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
