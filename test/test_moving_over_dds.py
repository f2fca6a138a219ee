"""Moving cubes over DDS, with the installed suite: map_server publishes the map file's moving cubes on map/moving
(CUBE + ARROW markers), sim_plant counts them for collisions, the filter and the planner take their velocities.
The probe moves each cube on from its message as sim_plant does, and measures the gap to the robot.
- The small map's flight, with a cube that crosses the route: the robot reaches the goal, no collision.
- A robot waiting (no goal) in the path of a cube that flies straight at it: it steps aside, no collision."""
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
BOUNDS = (np.zeros(3), np.full(3, 10.0))


def fly(launch, domain_id, tmp_path, obstacles, start, goal, seconds):
    """Launch the suite on a 10 m map with `obstacles`, the robot at `start`; send `goal` (or none) 2 s after the
    first odom and map/moving; spin until it is within 0.5 m of the goal or `seconds` pass.  Returns (odom as
    (stamp, position), the first moving cube's centre and the gap to the nearest one along it (every 5th
    odom), collision flags)."""
    map_data = {'bounds': {'min': BOUNDS[0].tolist(), 'max': BOUNDS[1].tolist()}, 'obstacles': obstacles}
    (tmp_path / 'map.yaml').write_text(yaml.safe_dump(map_data))
    config = yaml.safe_load((ROOT / 'config' / 'uav3d_moving.yaml').read_text())
    config['/**/map_server']['ros__parameters'].update(map_file=str(tmp_path / 'map.yaml'), moving_count=0)
    config['/**/sim_plant']['ros__parameters']['start'] = start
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
        if goal is not None:
            message = PoseStamped()
            message.header.frame_id = 'map'
            message.pose.position.x, message.pose.position.y, message.pose.position.z = goal
            message.pose.orientation.w = 1.0
        end, sent = time.monotonic() + seconds, 0.0
        while time.monotonic() < end and (goal is None or np.linalg.norm(np.array(odom[-1][1]) - goal) > 0.5):
            # goal_pose is best effort: sent again every 0.5 s until the robot is on its way (CI lost one)
            if goal is not None and time.monotonic() > sent + 0.5 and np.linalg.norm(np.subtract(odom[-1][1],
                                                                                                start)) < 0.3:
                goal_pub.publish(message)
                sent = time.monotonic()
            executor.spin_once(timeout_sec=0.05)
        centres, gaps = [], []
        for t, p in odom[::5]:
            last = [c for c in cubes if c.stamp <= t]
            if last:
                now = last[-1].advanced(t - last[-1].stamp, BOUNDS)
                centres.append(now.centers[0])
                gaps.append(now.distance(np.array([p]))[0])
        assert all(p.poll() is None for p in procs.values())
        return odom, np.array(centres), np.array(gaps), collided
    finally:
        rclpy.try_shutdown(context=ctx)


def test_a_cube_crossing_the_route_is_avoided(launch, domain_id, tmp_path):
    start, goal = [1.5, 1.5, 1.5], [8.5, 8.5, 8.5]
    obstacles = [{'center': [5, 5, 5], 'size': 2.0}, {'center': [3, 7, 4], 'size': 2.0},
                 {'center': [7, 3, 6], 'size': 2.0}, {'center': [5, 5, 8.5], 'size': 2.0},
                 # a 1 m cube that goes to and fro along y across the route, where it leaves the start
                 {'center': [2.75, 6.0, 2.75], 'size': 1.0, 'velocity': [0.0, -0.5, 0.0]}]
    odom, _, gaps, collided = fly(launch, domain_id, tmp_path, obstacles, start, goal, 60.0)
    print(f'crossing cube: closest {gaps.min():.3f} m from the robot centre')
    assert np.linalg.norm(np.array(odom[-1][1]) - goal) <= 0.5, f'stopped at {odom[-1][1]}'
    assert not any(collided) and gaps.min() > RADIUS
    # The cube, 4.5 m from the start, crosses where the robot flies out: it passes within
    # 1.2 m (0.86 m seen; the route goes round the cells it will cover), or the test flew past it.
    assert gaps.min() <= 1.2, 'the cube never came near'


def test_a_robot_waiting_in_a_cubes_path_steps_aside(launch, domain_id, tmp_path):
    start = [5.0, 5.0, 5.0]
    cube = {'center': [8.5, 5.0, 5.0], 'size': 1.0, 'velocity': [-0.5, 0.0, 0.0]}    # at the robot's centre line
    odom, centres, gaps, collided = fly(launch, domain_id, tmp_path, [cube], start, None, 15.0)
    moved = max(np.linalg.norm(np.array(p)[1:] - start[1:]) for _, p in odom)
    print(f'waiting robot: closest {gaps.min():.3f} m from the cube, stepped {moved:.2f} m aside')
    assert not any(collided) and gaps.min() > RADIUS
    assert moved >= 0.7            # off the cube's line by its half edge and the robot radius at least
    assert centres[:, 0].min() < start[0] - 1.5     # the cube went through where the robot waited
