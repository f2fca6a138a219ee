"""Maps from sensors over DDS, with installed nodes: map_server voxelising PointCloud2 from a probe that
plays the sensor (a moved obstacle leaves map/obstacles within 1 s; a malformed cloud is refused and the
last map stays), and the planar robot flying a Nav2 OccupancyGrid (PGM + YAML) through the whole suite."""
import time

import numpy as np
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Bool
from visualization_msgs.msg import MarkerArray

from lcbf_ros.conversions import markers_to_world
from lcbf_ros.pointcloud import points_to_cloud
from lcbf_ros.processes import SUITE
from lcbf_ros.qos import LATCHED, STREAM

ROOT = __import__('pathlib').Path(__file__).resolve().parents[1]


def wall_points(x, rows=15):
    """A wall facing the sensor at distance x (base_link at the origin), as a 20 x 20 degree patch of rays
    sees it: the same rays whatever the distance, as a sensor's."""
    half = np.tan(np.radians(10.0)) * x
    y, z = np.meshgrid(np.linspace(-half, half, rows), np.linspace(-half, half, rows))
    return np.column_stack([np.full(y.size, x), y.ravel(), z.ravel()])


class Probe:
    def __init__(self, domain_id):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node('sensor_probe', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def spin_for(self, seconds, every=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if every:
                every()
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        rclpy.try_shutdown(context=self.ctx)


def test_a_moved_obstacle_leaves_the_voxel_map_within_1_s(launch, domain_id, tmp_path):
    config = {'map_server': {'ros__parameters': {'source': 'pointcloud', 'bounds_min': [-10.0, -10.0, -10.0],
                                                 'bounds_max': [10.0, 10.0, 10.0], 'voxel_size': 0.25,
                                                 'publish_period': 0.2}}}
    path = tmp_path / 'cloud.yaml'
    path.write_text(yaml.safe_dump(config))
    procs = launch(path, nodes=(('lcbf_ros', 'map_server'),))
    probe = Probe(domain_id)
    try:
        maps = []
        probe.node.create_subscription(MarkerArray, '/map/obstacles',
                                       lambda m: maps.append((time.monotonic(), markers_to_world(3, m))), LATCHED)
        odom_pub = probe.node.create_publisher(Odometry, '/odom', STREAM)
        cloud_pub = probe.node.create_publisher(PointCloud2, '/points', STREAM)
        where = {'wall': 4.0, 'spoil': False}

        def sense():                         # the pose at every spin (~20 Hz), a scan of the wall at 10 Hz
            stamp = probe.node.get_clock().now().to_msg()
            odom = Odometry()
            odom.header.stamp, odom.header.frame_id, odom.child_frame_id = stamp, 'map', 'base_link'
            odom.pose.pose.orientation.w = 1.0
            odom_pub.publish(odom)
            if time.monotonic() - sense.last < 0.1:
                return
            sense.last = time.monotonic()
            cloud = points_to_cloud(wall_points(where['wall']), stamp, 'base_link')
            if where['spoil']:
                cloud.fields = cloud.fields[:2]          # no z: refused
            cloud_pub.publish(cloud)
        sense.last = 0.0
        deadline = time.monotonic() + 30
        while not (maps and len(maps[-1][1]) > 20) and time.monotonic() < deadline:
            probe.spin_for(0.1, sense)
        assert maps and len(maps[-1][1]) > 20, 'the wall never appeared on map/obstacles'
        assert np.all(np.abs(maps[-1][1].centers[:, 0] - 4.0) <= 0.25)
        where['spoil'] = True                              # malformed clouds: the map stays
        probe.spin_for(1.0, sense)
        assert np.all(np.abs(maps[-1][1].centers[:, 0] - 4.0) <= 0.25) and len(maps[-1][1]) > 20
        where.update(wall=7.0, spoil=False)                # the wall moved back: rays pass where it was
        moved = time.monotonic()
        gone = None
        while time.monotonic() - moved < 5.0 and gone is None:
            probe.spin_for(0.05, sense)
            if maps and not np.any(np.abs(maps[-1][1].centers[:, 0] - 4.0) <= 0.25):
                gone = maps[-1][0] - moved
        print(f'moved wall: the old voxels left map/obstacles {gone} s after the first scan without them')
        assert gone is not None and gone <= 1.0
        probe.spin_for(1.0, sense)
        assert np.any(np.abs(maps[-1][1].centers[:, 0] - 7.0) <= 0.25)
        assert 'point cloud refused' in (tmp_path / 'map_server.log').read_text()
        assert procs['map_server'].poll() is None
    finally:
        probe.close()


def test_the_planar_robot_flies_a_nav2_occupancy_grid_over_dds(launch, domain_id, tmp_path):
    """A Nav2 map file (PGM + YAML) published as Nav2's map_server does (OccupancyGrid on /map, transient
    local); map_server (source occupancy_grid) turns it into squares for the planner and the filter;
    sim_plant checks collisions against the same file."""
    import sys
    sys.path.insert(0, str(ROOT / 'src' / 'lcbf_core' / 'test'))
    from test_sensing import write_nav2_map

    from lcbf_core.maps import read_pgm
    nav2 = write_nav2_map(tmp_path)
    config = yaml.safe_load((ROOT / 'config' / 'planar_sim.yaml').read_text())
    config['/**/map_server']['ros__parameters'] = {'source': 'occupancy_grid', 'bounds_min': [-1.0, -1.0],
                                                   'bounds_max': [11.0, 11.0]}
    config['/**/sim_plant']['ros__parameters'].update(map_file=str(nav2), start=[2.0, 3.0])
    path = tmp_path / 'planar_nav2.yaml'
    path.write_text(yaml.safe_dump(config))
    procs = launch(path, nodes=SUITE)
    probe = Probe(domain_id)
    try:
        grid = OccupancyGrid()
        pixels = read_pgm(tmp_path / 'room.pgm')[::-1]
        grid.header.frame_id = 'map'
        grid.info.resolution, grid.info.width, grid.info.height = 0.1, pixels.shape[1], pixels.shape[0]
        grid.info.origin.position.x = grid.info.origin.position.y = -1.0
        grid.info.origin.orientation.w = 1.0
        grid.data = np.where((255 - pixels) / 255 > 0.65, 100, 0).astype(np.int8).ravel().tolist()
        probe.node.create_publisher(OccupancyGrid, '/map', LATCHED).publish(grid)
        positions, collided = [], []
        probe.node.create_subscription(Odometry, '/odom', lambda m: positions.append(
            [m.pose.pose.position.x, m.pose.pose.position.z]), STREAM)           # the planar map is ENU x-z
        probe.node.create_subscription(Bool, '/sim/collision', lambda m: collided.append(m.data), LATCHED)
        goal_pub = probe.node.create_publisher(PoseStamped, '/goal_pose', STREAM)
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        goal.pose.position.x, goal.pose.position.z = 8.0, 3.0
        t0 = time.monotonic()
        reached = False
        while time.monotonic() - t0 < 90 and not reached:
            probe.spin_for(0.5, lambda: goal_pub.publish(goal) if time.monotonic() - t0 < 10 else None)
            reached = bool(positions) and np.hypot(positions[-1][0] - 8.0, positions[-1][1] - 3.0) <= 0.5
        print(f'nav2 grid over DDS: reached={reached} after {time.monotonic() - t0:.1f} s')
        assert reached and not any(collided)
        assert all(p.poll() is None for p in procs.values())
    finally:
        probe.close()
