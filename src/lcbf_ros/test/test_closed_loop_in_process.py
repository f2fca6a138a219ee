"""The four nodes in one process on a private context with a MultiThreadedExecutor (lcbf_ros.executors:
rclpy 7.1's own starves callbacks), flying the small 3D map to the goal."""
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from std_msgs.msg import Bool

from lcbf_core.maps import load_map
from lcbf_ros.executors import QueuedTaskSafeExecutor
from lcbf_ros.map_server import MapServer
from lcbf_ros.planner_node import PlannerNode
from lcbf_ros.qos import LATCHED, STREAM
from lcbf_ros.safety_filter_node import SafetyFilterNode
from lcbf_ros.sim_plant import SimPlant


def test_four_nodes_fly_to_the_goal_without_collision(small_config, domain_id):
    import yaml
    cfg = yaml.safe_load(small_config.read_text())
    world = load_map(cfg['/**/map_server']['ros__parameters']['map_file'])
    goal = np.array(cfg['/**/lcbf_sim']['ros__parameters']['goal'])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, args=['--ros-args', '--params-file', str(small_config)])
    executor = QueuedTaskSafeExecutor(num_threads=4, context=ctx)
    nodes = []
    try:
        nodes = [cls(context=ctx) for cls in (MapServer, SimPlant, SafetyFilterNode, PlannerNode)]
        probe = rclpy.create_node('probe', context=ctx)
        positions, collided = [], []
        probe.create_subscription(Odometry, '/odom', lambda m: positions.append(
            [m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]), STREAM)
        probe.create_subscription(Bool, '/sim/collision', lambda m: collided.append(m.data), LATCHED)
        goal_pub = probe.create_publisher(PoseStamped, '/goal_pose', STREAM)
        for node in nodes + [probe]:
            executor.add_node(node)
        t0 = time.monotonic()
        reached = False
        while time.monotonic() - t0 < 90 and not reached:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - t0 < 3.0:          # until the planner surely has it
                msg = PoseStamped()
                msg.header.frame_id = 'map'
                msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, goal)
                goal_pub.publish(msg)
            reached = bool(positions) and np.linalg.norm(np.array(positions[-1]) - goal) <= 0.5
        executor.shutdown()
        p = np.array(positions)
        clearance = world.distance(p) - 0.2
        print(f'in-process flight: {time.monotonic() - t0:.1f} s, {len(p) / (time.monotonic() - t0):.0f} Hz odom, '
              f'min clearance {clearance.min():.3f} m')
        assert reached
        assert not any(collided)
        assert clearance.min() > 0
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)
