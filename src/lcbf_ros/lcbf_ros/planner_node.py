"""planner: A* over map/obstacles from odom to goal_pose, publishing the nominal every command_period
(cmd/nominal, or cmd_vel_nominal for a velocity model: lcbf_ros.commands) and the route on planner/path.
The nominal is `nominal`: path_following (default) or the paper's bang_bang (lcbf_core.planner).

It replans when the robot leaves the route, makes no progress along it for stall_time, or the map
changes.  A route found only below plan_clearance is reported (WARN, with the clearance used); no
route at any clearance, or "stuck" after max_stalls replans, is an ERROR on /diagnostics and the
nominal is then the hover input (the LQR hold where it is, when stuck).  replan_distance,
goal_tolerance, approach_radius, carrot_level and the stall parameters apply live.  Without a goal
it holds the current position with an LQR law (Q = I, R = I).
"""
import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from lcbf_core.factory import make_planner, model_from, walled
from lcbf_core.moving import joined

from . import commands, diagnostics
from .conversions import (
    from_enu,
    odom_to_state,
    receive_map,
    route_to_path,
    subscribe_bodies,
    subscribe_moving,
    yaw_of,
)
from .node_params import declare
from .qos import GOAL, LATCHED, NEWEST
from .spin import spin_node

LIVE = ('replan_distance', 'goal_tolerance', 'approach_radius', 'carrot_level', 'stall_time', 'stall_distance',
        'max_stalls')


class PlannerNode(Node):
    def __init__(self, **node_options):
        super().__init__('planner', **node_options)
        self.params = declare(self, 'planner', self.apply_parameter)
        self.model = model_from(self.params)
        self.k = self.model.k
        self.planner = None
        self.world = None
        self.goal = None
        self.x = None
        self.x_stamp = None
        self.yaw = 0.0
        self.cmd_pub = commands.CommandPublisher(self, self.model, 'nominal', self.params['enable_stamped_cmd_vel'])
        self.path_pub = self.create_publisher(Path, 'planner/path', LATCHED)
        self.diag = diagnostics.Reporter(self)
        self.throttle = diagnostics.Throttle(self)
        self.create_subscription(MarkerArray, 'map/obstacles', self.on_map, LATCHED, raw=True)
        subscribe_moving(self, self.k, self.throttle)
        subscribe_bodies(self, self.k, self.params, self.throttle)
        self.create_subscription(Odometry, 'odom', self.on_odom, NEWEST)
        self.create_subscription(PoseStamped, 'goal_pose', self.on_goal, GOAL)
        self.create_timer(self.params['command_period'], self.on_timer)

    def on_map(self, msg):
        receive_map(self.throttle, self.k, msg, self.use_map)

    def use_map(self, world):
        world = walled(world, self.params)
        if self.planner is None:
            self.planner = make_planner({'planner': self.params}, world)
        else:
            self.planner.set_world(world)
        self.world = world
        problem = self.goal_problem(self.goal) if self.goal is not None else None
        if problem:
            self.get_logger().error(f'goal {self.goal.tolist()} dropped with the new map: {problem}')
            self.goal = None
        if self.goal is not None:
            self.planner.set_goal(self.goal)

    def apply_parameter(self, name, value):
        if self.planner is not None and name in LIVE:
            setattr(self.planner, name, value)

    def on_odom(self, msg):
        if self.planner is not None:
            self.x, self.x_stamp = odom_to_state(self.model, msg), msg.header.stamp
            if self.model.velocity_commands:      # only a Twist in base_link needs it
                self.yaw = yaw_of(msg)

    def goal_problem(self, goal):
        """Why `goal` cannot be flown to, or None."""
        if not np.all(np.isfinite(goal)):
            return 'not finite'
        if self.world is None:
            return None
        lo, hi = self.world.bounds
        if np.any(goal < lo) or np.any(goal > hi):
            return f'outside the map bounds {lo.tolist()} .. {hi.tolist()}'
        if len(self.world) and self.world.distance(goal[None])[0] <= self.params['robot_radius']:
            return 'inside an obstacle (inflated by the robot radius)'
        return None

    def on_goal(self, msg):
        p = msg.pose.position
        goal = from_enu(self.k, [p.x, p.y, p.z])[0]
        problem = self.goal_problem(goal)
        if msg.header.frame_id not in ('', 'map'):
            problem = f"in frame {msg.header.frame_id!r}, not 'map'"
        if problem:
            kept = 'none' if self.goal is None else self.goal.tolist()
            return self.throttle.warning(f'goal {goal.tolist()} refused: {problem}; keeping goal {kept}')
        if self.planner is None:
            self.get_logger().warning('goal received before the map; keeping it for later')
        elif self.goal is not None and np.linalg.norm(goal - self.goal) <= 1e-3 and not self.planner.stuck:
            return      # the goal it has, sent again (a UI at 10 Hz): no new search, the progress monitor kept
        self.goal = goal
        if self.planner is not None:
            self.planner.set_goal(self.goal)
        self.get_logger().info(f'goal {np.round(self.goal, 3).tolist()}')

    def on_timer(self):
        if self.planner is None:
            return self.diag.report(diagnostics.WARN, 'no map yet')
        if self.x is None or not np.all(np.isfinite(self.x)):
            return self.diag.report(diagnostics.WARN, 'no valid state yet')
        now = self.get_clock().now().nanoseconds * 1e-9
        self.planner.set_moving(joined(self.moving, self.bodies.cubes(now, self.get_namespace(), planner=True)))
        cmd = self.planner.command(self.x, now)
        self.cmd_pub.publish(cmd.u, self.x_stamp, self.yaw)
        if cmd.replanned and self.planner.route is not None:
            self.path_pub.publish(route_to_path(self.planner.model.k, self.planner.route_points,
                                                self.get_clock().now().to_msg()))
        clearance = self.planner.clearance_used
        if cmd.status == 'no_route':
            self.diag.report(diagnostics.ERROR, f"no route to the goal at any clearance from "
                             f"{self.params['plan_clearance']} m down to 0 m: hover")
        elif cmd.status == 'stuck':
            retry = self.params['stuck_retry']
            self.diag.report(diagnostics.ERROR, f"stuck: no progress along the route after "
                             f"{self.params['max_stalls']} replans: holding position"
                             + (f", a fresh try {retry} s after" if retry else ' until a new goal'))
        elif clearance is not None and clearance < self.params['plan_clearance']:
            self.diag.report(diagnostics.WARN, f"{cmd.status}; route at clearance {clearance} m (none at "
                             f"plan_clearance {self.params['plan_clearance']} m)")
        else:
            self.diag.report(diagnostics.OK, cmd.status)


def main(args=None):
    return spin_node(PlannerNode, args)
