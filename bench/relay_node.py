"""Baseline for bench_nodes: the cheapest node that turns /odom into a stamped command.

It republishes each /odom as a Vector3Stamped with the same stamp on /bench/relay, so the
latency and CPU it costs are rclpy and DDS alone, measured in the same run as the filter
(and spun by the same loop as every node of the suite).
"""
import sys

import rclpy
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry

from lcbf_ros.qos import STREAM
from lcbf_ros.spin import spin_node


def relay_node():
    node = rclpy.create_node('bench_relay')
    pub = node.create_publisher(Vector3Stamped, '/bench/relay', STREAM)

    def relay(msg):
        out = Vector3Stamped()
        out.header.stamp = msg.header.stamp
        pub.publish(out)

    node.create_subscription(Odometry, '/odom', relay, STREAM)
    return node


if __name__ == '__main__':
    sys.exit(spin_node(relay_node))
