"""The Tello room's floor, ceiling and walls over DDS: map_server, sim_plant (30 ms of state delay) and the
safety_filter of tello_hw.yaml as installed nodes; a probe sends full stick at the ceiling, a wall and the
floor in turn on cmd/nominal.  The robot stops short of each face by its radius, and sim_plant, which counts
the faces as obstacles (bounds_are_walls), reports no collision."""
import time

import numpy as np
import rclpy
import yaml
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Bool

from lcbf_ros.qos import LATCHED, STREAM

ROOT = __import__('pathlib').Path(__file__).resolve().parents[1]
NODES = (('lcbf_ros', 'map_server'), ('lcbf_ros', 'sim_plant'), ('lcbf_ros', 'safety_filter'))
# (face, stick command, seconds): the start (0.5, 0.5, 1.0) has a free column above it and the x = 0 wall
# 0.5 m behind it
PHASES = (('ceiling', (0.0, 0.0, 1.0), 9.0), ('wall x = 0', (-1.0, 0.0, 0.0), 4.0),
          ('floor', (0.0, 0.0, -1.0), 10.0))
RADIUS = 0.2


def test_full_stick_at_the_faces_of_the_tello_room_stops_short(launch, domain_id, tmp_path):
    config = yaml.safe_load((ROOT / 'config' / 'tello_hw.yaml').read_text())
    config['/**/map_server']['ros__parameters']['map_file'] = str(ROOT / 'config' / 'maps' / 'tello_room.yaml')
    config['/**/sim_plant']['ros__parameters']['delay'] = 0.03
    path = tmp_path / 'tello.yaml'
    path.write_text(yaml.safe_dump(config))
    procs = launch(path, nodes=NODES)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = rclpy.create_node('walls_probe', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        positions, collided = [], []
        node.create_subscription(Odometry, '/odom', lambda m: positions.append(
            [m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]), STREAM)
        node.create_subscription(Bool, '/sim/collision', lambda m: collided.append(m.data), LATCHED)
        nominal = node.create_publisher(Vector3Stamped, '/cmd/nominal', STREAM)
        deadline = time.monotonic() + 60.0
        while not positions and time.monotonic() < deadline:       # the nodes are up
            executor.spin_once(timeout_sec=0.05)
        assert positions, 'no odom from sim_plant'
        time.sleep(2.0)                                             # the filter has its map
        reached = {}
        for face, stick, seconds in PHASES:
            positions.clear()
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                msg = Vector3Stamped()
                msg.header.stamp = node.get_clock().now().to_msg()
                msg.vector.x, msg.vector.y, msg.vector.z = stick
                nominal.publish(msg)
                executor.spin_once(timeout_sec=0.02)
            p = np.array(positions)
            to_faces = np.concatenate([p, 4.0 - p], axis=1)          # the room is [0, 4]^3
            reached[face] = (float(to_faces.min()), p[-1].round(3).tolist())
        print(f'closest to any face in each phase (m), last position: {reached}')
        assert not any(collided)
        assert all(closest > RADIUS for closest, _ in reached.values()), reached
        assert reached['ceiling'][1][2] > 3.4 and reached['floor'][1][2] < 0.6      # it did go at them
        assert reached['wall x = 0'][1][0] < 0.35
        assert all(p.poll() is None for p in procs.values())
    finally:
        rclpy.try_shutdown(context=ctx)
