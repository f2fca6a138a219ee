"""Several robots over DDS, with the installed suite (docs/swarm.md): three suites in /uav1, /uav2 and /uav3 under
one map server swap places across an empty 10 m room at once.  Each safety filter sends its robot's body on
/swarm/bodies and takes the others' as moving cubes; the planners yield by name.  The probe pairs the three odom
streams in time and measures the robots' separation (centre distance minus two radii)."""
import time

import numpy as np
import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from visualization_msgs.msg import MarkerArray

from lcbf_core.swarm import separation
from lcbf_ros.conversions import markers_to_bodies
from lcbf_ros.processes import SUITE
from lcbf_ros.qos import BODIES, GOAL, STREAM

ROOT = __import__('pathlib').Path(__file__).resolve().parents[1]
RADIUS = 0.2
NAMES = ('/uav1', '/uav2', '/uav3')
CENTRE = np.array([5.0, 5.0, 5.0])


def swap_points():
    """Three robots 120 degrees apart on a circle of 3 m, alternately 1 m above and below the centre, each
    flying to the point opposite (as lcbf_core.swarm.swap_points)."""
    angle = np.radians([0.0, 120.0, 240.0])
    offset = np.column_stack([3 * np.cos(angle), 3 * np.sin(angle), [1.0, -1.0, 1.0]])
    return CENTRE + offset, CENTRE - offset


@pytest.mark.timing
def test_three_robots_swap_places_without_touching(launch, domain_id, tmp_path):
    """Every robot arrives within 0.5 m of its goal in 60 s, the robots come within 1.5 m of each other (they met)
    and never touch, and every robot's body is on /swarm/bodies."""
    (tmp_path / 'room.yaml').write_text(yaml.safe_dump({'bounds': {'min': [0, 0, 0], 'max': [10, 10, 10]},
                                                        'obstacles': []}))
    config = yaml.safe_load((ROOT / 'config' / 'uav3d_sim.yaml').read_text())
    config['/**/map_server']['ros__parameters']['map_file'] = str(tmp_path / 'room.yaml')
    path = tmp_path / 'config.yaml'
    path.write_text(yaml.safe_dump(config))
    starts, goals = swap_points()
    shared_map = ['-r', 'map/obstacles:=/map/obstacles']
    launch(path, nodes=SUITE[:1], log_dir=tmp_path / 'map')
    procs = []
    for name, start in zip(NAMES, starts):
        # The planners at 20 Hz leave the three filters their rate on two cores (test_processes' two suites).
        extra = {'sim_plant': ['-p', f'start:=[{start[0]},{start[1]},{start[2]}]'],
                 'planner': ['-p', 'command_period:=0.05'], 'safety_filter': ['-p', 'nominal_timeout:=0.2']}
        procs.append(launch(path, nodes=SUITE[1:], ros_args=['-r', f'__ns:={name}', *shared_map], extra_args=extra,
                            log_dir=tmp_path / name.strip('/')))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = rclpy.create_node('swarm_probe', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        odom, heard = {name: [] for name in NAMES}, set()
        for name in NAMES:
            node.create_subscription(Odometry, f'{name}/odom', lambda m, name=name: odom[name].append((
                m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                [m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z])), STREAM)
        node.create_subscription(MarkerArray, '/swarm/bodies',
                                 lambda m: heard.update(body[0] for body in markers_to_bodies(3, m)[0]), BODIES)
        goal_pubs = {name: node.create_publisher(PoseStamped, f'{name}/goal_pose', GOAL) for name in NAMES}
        deadline = time.monotonic() + 60.0
        while not (all(odom.values()) and heard >= set(NAMES)) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert all(odom.values()) and heard >= set(NAMES), ({n: len(o) for n, o in odom.items()}, heard)
        time.sleep(2.0)                                 # the filters and the planners have their map

        def to_goal(name, goal):
            return np.linalg.norm(np.array(odom[name][-1][1]) - goal)
        messages = {}
        for name, goal in zip(NAMES, goals):
            messages[name] = PoseStamped()
            messages[name].header.frame_id = 'map'
            messages[name].pose.position.x, messages[name].pose.position.y, messages[name].pose.position.z = goal
            messages[name].pose.orientation.w = 1.0
        for samples in odom.values():
            samples.clear()
        end, sent, arrived = time.monotonic() + 60.0, 0.0, {}
        while time.monotonic() < end and len(arrived) < len(NAMES):
            if time.monotonic() > sent + 0.5:           # goal_pose may be lost: sent again until the robot is off
                for name, start in zip(NAMES, starts):
                    if odom[name] and np.linalg.norm(np.subtract(odom[name][-1][1], start)) < 0.3:
                        goal_pubs[name].publish(messages[name])
                sent = time.monotonic()
            executor.spin_once(timeout_sec=0.05)
            for name, goal in zip(NAMES, goals):
                if name not in arrived and odom[name] and to_goal(name, goal) <= 0.5:
                    arrived[name] = odom[name][-1][0] - odom[name][0][0]
        apart = separation({n: (np.array([t for t, _ in o]), np.array([p for _, p in o])) for n, o in odom.items()},
                           RADIUS)
        print(f'three robots over DDS: arrived after {({n: round(t, 1) for n, t in arrived.items()})} s; '
              f'least separation {apart:.3f} m')
        assert sorted(arrived) == sorted(NAMES), {n: round(float(to_goal(n, g)), 2) for n, g in zip(NAMES, goals)}
        assert 0.0 < apart <= 1.5, apart
        assert all(p.poll() is None for suite in procs for p in suite.values())
    finally:
        rclpy.try_shutdown(context=ctx)
