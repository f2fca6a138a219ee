"""map_server's maps from sensors (source pointcloud, occupancy_grid): cubes out, the same map/obstacles.

The map's dimension k is that of bounds_min (2 for a planar robot, whose map is the ENU x-z plane).

- pointcloud: sensor_msgs/PointCloud2 on `points`, in `map` (used as is) or in `base_link` (placed with
  the odometry pose nearest its stamp, within POSE_MATCH; a full tf2 setup would do this for any frame),
  voxelised into voxel_size cubes over bounds_min .. bounds_max (lcbf_core.sensing.VoxelMap); the
  robot's position at the stamp is where the rays start, for clearing.
- occupancy_grid: nav_msgs/OccupancyGrid on `map` (transient local, as Nav2's map_server publishes it);
  cells at or above occupied_threshold become squares (k = 2: the grid's x, y are the map's two
  coordinates) or columns of cubes grid_height tall (k = 3).

A cloud or grid that cannot be used gets a throttled warning; the last good map stays.
"""
import bisect
import collections

import numpy as np
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import PointCloud2

from lcbf_core import CubeWorld
from lcbf_core.maps import grid_to_cubes
from lcbf_core.sensing import VoxelMap

from .conversions import from_enu, rotation, rpy_from_quaternion
from .pointcloud import CloudError, cloud_to_points
from .qos import LATCHED, NEWEST, SENSOR

POSE_MATCH = 0.1          # (s) a base_link cloud needs an odometry pose this close to its stamp
POSES_KEPT = 200          # 2 s of 100 Hz odometry


def seconds(stamp):
    return stamp.sec + 1e-9 * stamp.nanosec


class Mapper:
    """What map_server asks of a source: world(), and take_change(): whether it changed since last asked."""

    changed = False

    def take_change(self):
        changed, self.changed = self.changed, False
        return changed


class CloudMapper(Mapper):
    """source pointcloud: world() is the voxel map."""

    def __init__(self, node, params, throttle):
        self.node, self.throttle = node, throttle
        lo, hi = np.array(params['bounds_min'], float), np.array(params['bounds_max'], float)
        self.k = len(lo)
        self.voxels = VoxelMap((lo, hi), params['voxel_size'], params['hit_threshold'], params['clear_by_rays'])
        self.stamps, self.poses = collections.deque(maxlen=POSES_KEPT), collections.deque(maxlen=POSES_KEPT)
        node.create_subscription(Odometry, 'odom', self.on_odom, NEWEST)
        node.create_subscription(PointCloud2, 'points', self.on_cloud, SENSOR)

    def on_odom(self, msg):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        stamp = seconds(msg.header.stamp)
        if self.stamps and stamp < self.stamps[-1]:
            self.stamps.clear()
            self.poses.clear()                     # time went back (a restarted clock)
        self.stamps.append(stamp)
        self.poses.append((np.array([p.x, p.y, p.z]), rotation(*rpy_from_quaternion(q))))

    def pose_at(self, stamp):
        """(position, R) of the odometry nearest `stamp`, or None if none is within POSE_MATCH."""
        i = bisect.bisect_left(self.stamps, stamp)
        best = min((j for j in (i - 1, i) if 0 <= j < len(self.stamps)), key=lambda j: abs(self.stamps[j] - stamp),
                   default=None)
        if best is None or abs(self.stamps[best] - stamp) > POSE_MATCH:
            return None
        return self.poses[best]

    def on_cloud(self, msg):
        try:
            points = cloud_to_points(msg)
        except CloudError as e:
            return self.throttle.warning(f'point cloud refused: {e}; the last good map stays')
        frame = msg.header.frame_id
        pose = self.pose_at(seconds(msg.header.stamp))
        if frame == 'base_link':
            if pose is None:
                return self.throttle.warning('point cloud in base_link with no odometry within '
                                             f'{POSE_MATCH} s of its stamp: skipped')
            points = points @ pose[1].T + pose[0]
        elif frame != 'map':
            return self.throttle.warning(f"point cloud in frame {frame!r} refused: map or base_link expected")
        origin = None if pose is None else from_enu(self.k, pose[0])[0]      # None: hits only, nothing cleared
        self.changed |= self.voxels.integrate(origin, from_enu(self.k, points))

    def world(self):
        return self.voxels.world()


class GridMapper(Mapper):
    """source occupancy_grid: world() is the latest grid's cubes (None until one came)."""

    def __init__(self, node, params, throttle):
        self.throttle = throttle
        self.k = len(params['bounds_min'])
        self.threshold, self.height = params['occupied_threshold'], params['grid_height']
        self._world = None
        node.create_subscription(OccupancyGrid, 'map', self.on_grid, LATCHED)

    def on_grid(self, msg):
        info = msg.info
        data = np.asarray(msg.data, np.int16)
        if info.width == 0 or info.height == 0 or len(data) != info.width * info.height or not info.resolution > 0:
            return self.throttle.warning(f'occupancy grid refused: {info.width} x {info.height} cells of '
                                         f'{info.resolution} m with {len(data)} values; the last good map stays')
        q = info.origin.orientation
        if abs(rpy_from_quaternion(q)[2]) > 1e-6:
            return self.throttle.warning('occupancy grid with a rotated origin refused: only yaw 0 is supported')
        origin = np.array([info.origin.position.x, info.origin.position.y])
        centers, sizes = grid_to_cubes(data.reshape(info.height, info.width) >= self.threshold, info.resolution,
                                       origin, self.k, self.height)
        top = origin + info.resolution * np.array([info.width, info.height])
        lo, hi = (origin, top) if self.k == 2 else (np.append(origin, 0.0), np.append(top, self.height))
        self._world = CubeWorld(centers, sizes, bounds=(lo, hi), frame_id=msg.header.frame_id or 'map')
        self.changed = True

    def world(self):
        return self._world
