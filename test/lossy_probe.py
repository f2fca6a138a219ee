"""The probe of test_lossy_link.py, run on one of the hosts.  On the vehicle (GX GY GZ given): sends the goal
(once a second, across the link to the planner) and records, until the goal or the timeout, every /cmd/safe
receipt, the positions on /odom, /sim/collision and the filter's "nominal stale" diagnostics.  On both: what
arrives of /odom and /cmd/nominal, with our nodes' best-effort reader (qos.NEWEST) and with a reliable one
(qos.STREAM) side by side: receipt time and the age of the stamp.  Prints one JSON line.

python lossy_probe.py TIMEOUT_S [GX GY GZ]
"""
import json
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Bool

from lcbf_ros.qos import LATCHED, NEWEST, STREAM

STREAMS = (('/odom', Odometry), ('/cmd/nominal', Vector3Stamped))


def main():
    timeout, goal = float(sys.argv[1]), np.array(sys.argv[2:5], float) if len(sys.argv) > 2 else None
    rclpy.init()
    node = rclpy.create_node('lossy_probe')
    arrivals = {}                           # '<topic> <qos>': [(receipt, stamp age)]
    for topic, kind in STREAMS:
        for name, qos in (('best_effort', NEWEST), ('reliable', STREAM)):
            got = arrivals[f'{topic} {name}'] = []
            node.create_subscription(kind, topic, lambda m, got=got: got.append((time.monotonic(), (
                node.get_clock().now().nanoseconds - m.header.stamp.sec * 10**9 - m.header.stamp.nanosec) * 1e-9)),
                qos)
    cmds, positions, collided, stale = [], [], [], []
    node.create_subscription(Vector3Stamped, '/cmd/safe', lambda m: cmds.append(time.monotonic()), STREAM)
    node.create_subscription(Odometry, '/odom', lambda m: positions.append(
        (time.monotonic(), m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z)), STREAM)
    node.create_subscription(Bool, '/sim/collision', lambda m: collided.append(m.data), LATCHED)
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: stale.extend(
        time.monotonic() for s in m.status if s.name == 'safety_filter' and 'nominal stale' in s.message), 50)
    goal_pub = node.create_publisher(PoseStamped, '/goal_pose', STREAM)
    msg = PoseStamped()
    msg.header.frame_id = 'map'
    if goal is not None:
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, goal)
    t0, sent, reached_at = time.monotonic(), -1.0, None
    while time.monotonic() - t0 < timeout and reached_at is None:
        if goal is not None and time.monotonic() - sent >= 1.0:
            goal_pub.publish(msg)
            sent = time.monotonic()
        rclpy.spin_once(node, timeout_sec=0.01)
        if goal is not None and positions and np.linalg.norm(np.array(positions[-1][1:]) - goal) <= 0.5:
            reached_at = time.monotonic()
    # The goal's first send starts the clock: the flight's time does not count discovery.
    first_move = None if not positions else next(
        (t for t, *p in positions if np.linalg.norm(np.array(p) - positions[0][1:]) > 0.05), None)
    print(json.dumps({'reached': reached_at is not None, 'collided': any(collided),
                      'time_s': None if reached_at is None or first_move is None else reached_at - first_move,
                      'cmd_times': cmds, 'odom_times': [t for t, *_ in positions], 'stale_reports': stale,
                      't0': t0, 'arrivals': arrivals}))
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
