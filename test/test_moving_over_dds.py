"""A moving cube over DDS, with the installed suite: the small map's flight with a cube from the map file that
crosses the route.  map_server publishes it on map/moving (CUBE + ARROW markers), sim_plant counts it for
collisions, the filter and the planner take its velocity.  The robot reaches the goal, sim_plant reports no
collision, and the probe, which moves the cube on from each message as sim_plant does, measures the gap."""
import time

import numpy as np
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Bool
from visualization_msgs.msg import MarkerArray

from lcbf_ros.conversions import markers_to_moving
from lcbf_ros.qos import GOAL, LATCHED, STREAM

ROOT = __import__('pathlib').Path(__file__).resolve().parents[1]
RADIUS = 0.2
START, GOAL_AT = [1.5, 1.5, 1.5], [8.5, 8.5, 8.5]
# A 1 m cube that crosses the start-goal diagonal below the static cube at (5, 5, 5), as the robot passes.
MOVING = {'center': [8.0, 1.5, 2.5], 'size': 1.0, 'velocity': [-0.5, 0.5, 0.15]}


def test_a_cube_crossing_the_route_is_avoided(launch, domain_id, tmp_path):
    map_data = {'bounds': {'min': [0, 0, 0], 'max': [10, 10, 10]},
                'obstacles': [{'center': [5, 5, 5], 'size': 2.0}, {'center': [3, 7, 4], 'size': 2.0},
                              {'center': [7, 3, 6], 'size': 2.0}, {'center': [5, 5, 8.5], 'size': 2.0}, MOVING]}
    (tmp_path / 'map.yaml').write_text(yaml.safe_dump(map_data))
    config = yaml.safe_load((ROOT / 'config' / 'uav3d_moving.yaml').read_text())
    config['map_server']['ros__parameters'].update(map_file=str(tmp_path / 'map.yaml'), moving_count=0)
    config['sim_plant']['ros__parameters']['start'] = START
    path = tmp_path / 'config.yaml'
    path.write_text(yaml.safe_dump(config))
    procs = launch(path)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = rclpy.create_node('moving_probe', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        odom, cubes, collided = [], [], []
        node.create_subscription(Odometry, '/odom', lambda m: odom.append((
            m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
            [m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z])), STREAM)
        node.create_subscription(MarkerArray, '/map/moving', lambda m: cubes.append(markers_to_moving(3, m)), STREAM)
        node.create_subscription(Bool, '/sim/collision', lambda m: collided.append(m.data), LATCHED)
        goal_pub = node.create_publisher(PoseStamped, '/goal_pose', GOAL)
        deadline = time.monotonic() + 60.0
        while not (odom and cubes) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert odom and cubes, f'odom: {len(odom)}, map/moving: {len(cubes)} messages'
        time.sleep(2.0)                                 # the filter and the planner have their maps
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = GOAL_AT
        goal.pose.orientation.w = 1.0
        goal_pub.publish(goal)
        end = time.monotonic() + 60.0
        while time.monotonic() < end and np.linalg.norm(np.array(odom[-1][1]) - GOAL_AT) > 0.5:
            executor.spin_once(timeout_sec=0.05)
        bounds = (np.zeros(3), np.full(3, 10.0))
        gaps = []
        for t, p in odom[::5]:
            last = [c for c in cubes if c.stamp <= t]
            if last:
                gaps.append(last[-1].advanced(t - last[-1].stamp, bounds).distance(np.array([p]))[0])
        print(f'moving cube: closest {min(gaps):.3f} m from the robot centre; {len(cubes)} map/moving messages')
        assert np.linalg.norm(np.array(odom[-1][1]) - GOAL_AT) <= 0.5, f'stopped at {odom[-1][1]}'
        assert not any(collided)
        assert min(gaps) > RADIUS
        # How near it comes depends on the start-up timing (0.9-1.8 m seen): this checks the plumbing and
        # that nothing hits, not a close dodge (test_moving.py does that in lcbf-sim).
        assert min(gaps) < 2.5, 'the cube never came near: the test flew past it'
        assert all(p.poll() is None for p in procs.values())
    finally:
        rclpy.try_shutdown(context=ctx)
