"""Baseline for bench_nodes: the cheapest node with safety_filter's streams, turning /odom into a stamped command.

It reads /odom and /cmd/nominal as safety_filter does (best effort, depth 1), ticks a timer at 100 Hz, and
for each /odom publishes a Vector3Stamped with the same stamp on /bench/relay and a JointState of as many
fields as safety_filter/state on /bench/relay_state: so the latency and CPU it costs are rclpy and DDS
alone for the same messages, measured in the same run as the filter (and spun by the same loop as every
node of the suite).
"""
import sys

import rclpy
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from lcbf_ros.qos import NEWEST, STREAM
from lcbf_ros.safety_filter_node import STATE_FIELDS
from lcbf_ros.spin import spin_node


def relay_node():
    node = rclpy.create_node('bench_relay')
    pub = node.create_publisher(Vector3Stamped, '/bench/relay', STREAM)
    state_pub = node.create_publisher(JointState, '/bench/relay_state', STREAM)
    latest = {}

    def relay(msg):
        out = Vector3Stamped()
        out.header.stamp = msg.header.stamp
        pub.publish(out)
        state = JointState()
        state.header.stamp = msg.header.stamp
        state.name = STATE_FIELDS
        state.position = [0.0] * len(STATE_FIELDS)
        state_pub.publish(state)

    node.create_subscription(Odometry, '/odom', relay, NEWEST)
    node.create_subscription(Vector3Stamped, '/cmd/nominal', lambda m: latest.update(nominal=m), NEWEST)
    node.create_timer(0.01, lambda: None)
    return node


if __name__ == '__main__':
    sys.exit(spin_node(relay_node))
