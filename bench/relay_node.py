"""Baseline for bench_nodes: the cheapest node with safety_filter's subscriptions and publications, turning /odom
into a stamped command.

It subscribes to what safety_filter does (/odom and /cmd/nominal best effort, depth 1; map/obstacles latched;
map/moving; /swarm/bodies, where it hears the filter's body), ticks a timer at 100 Hz, sends a body (a cube and
an arrow, on /bench/relay_bodies) from a timer at body_period's 20 Hz as the filter does, and for each /odom
(at most one per half period, as the filter's on_odom: a burst of odoms after a stall sends one) publishes a
Vector3Stamped with the same stamp on /bench/relay and a JointState of as many fields as safety_filter/state on
/bench/relay_state; every 10th a one-marker MarkerArray (safety_filter/level_set's rate) and every 100th a
DiagnosticArray (/diagnostics', 1 Hz).  So the latency and CPU it costs are rclpy and DDS alone for the same
entities and the same messages, measured in the same run as the filter (and spun by the same loop as every node
of the suite): an executor's wait costs in proportion to the entities it waits on.
"""
import sys

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from lcbf_ros.conversions import body_to_markers
from lcbf_ros.qos import BODIES, LATCHED, NEWEST, STREAM
from lcbf_ros.safety_filter_node import STATE_FIELDS
from lcbf_ros.spin import spin_node

PERIOD = 0.01        # s: the filter's


def relay_node():
    node = rclpy.create_node('bench_relay')
    pub = node.create_publisher(Vector3Stamped, '/bench/relay', STREAM)
    state_pub = node.create_publisher(JointState, '/bench/relay_state', STREAM)
    marker_pub = node.create_publisher(MarkerArray, '/bench/relay_level_set', STREAM)
    diag_pub = node.create_publisher(DiagnosticArray, '/bench/relay_diagnostics', 10)
    latest, count, last = {}, [0], [-1.0]

    def relay(msg):
        now = node.get_clock().now().nanoseconds * 1e-9
        if now - last[0] < 0.5 * PERIOD:
            return
        last[0] = now
        out = Vector3Stamped()
        out.header.stamp = msg.header.stamp
        pub.publish(out)
        state = JointState()
        state.header.stamp = msg.header.stamp
        state.name = STATE_FIELDS
        state.position = [0.0] * len(STATE_FIELDS)
        state_pub.publish(state)
        count[0] += 1
        if count[0] % 10 == 0:
            marker_pub.publish(MarkerArray(markers=[Marker()]))
        if count[0] % 100 == 0:
            diag_pub.publish(DiagnosticArray(status=[DiagnosticStatus(name='bench_relay')]))

    node.create_subscription(Odometry, '/odom', relay, NEWEST)
    node.create_subscription(Vector3Stamped, '/cmd/nominal', lambda m: latest.update(nominal=m), NEWEST)
    node.create_subscription(MarkerArray, '/map/obstacles', lambda m: latest.update(map=m), LATCHED, raw=True)
    node.create_subscription(MarkerArray, '/map/moving', lambda m: latest.update(moving=m), STREAM)
    node.create_subscription(MarkerArray, '/swarm/bodies', lambda m: latest.update(bodies=m), BODIES)
    body_pub = node.create_publisher(MarkerArray, '/bench/relay_bodies', STREAM)
    body = body_to_markers(3, '/bench_relay', [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.4, Time())
    node.create_timer(PERIOD, lambda: None)
    node.create_timer(0.05, lambda: body_pub.publish(body))
    return node


if __name__ == '__main__':
    sys.exit(spin_node(relay_node))
