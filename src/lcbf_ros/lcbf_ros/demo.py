"""demo: fly the node suite over DDS and write what lcbf-sim writes, plus an MCAP recording.

Starts map_server, planner, safety_filter and sim_plant as separate processes (the installed
executables, found through the ament index as `ros2 run` finds them) with one parameter file
(default: the installed share/lcbf_ros/config/uav3d_sim.yaml), sends the goal on goal_pose, records
every topic to recording.mcap, stops at the goal, a collision or the timeout, and writes
summary.json, trajectory.csv, trajectory.png and h.png under --out (default out/demo in the current
directory; time_to_goal_s counts from the goal being sent).  Every process it started is ended
before it returns.  lcbf_tello's demo flies the same way with tello_bridge and its emulator.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

from . import commands
from .processes import SUITE, share_directory, start_nodes, stop_nodes


class Flight:
    """What the demo listens to while recording: state, commands, filter state, collisions."""

    def __init__(self, model):
        from .conversions import odom_to_state
        from .safety_filter_node import STATE_FIELDS, STATUS_CODES
        self.model, self._odom = model, odom_to_state
        self.fields = STATE_FIELDS
        self.status_names = {code: name for name, code in STATUS_CODES.items()}
        self.x = None
        self.u = model.u_eq.copy()
        self.u_nom = model.u_eq.copy()
        self.rows = []            # one per safety_filter/state: (t, x, u, u_nom, h, status, q, ms)
        self.collided = False
        self.routed = False

    def topics(self):
        """{topic: callback} of what it listens to."""
        return {'/odom': self.on_odom, '/' + commands.topic(self.model, 'safe'): self.on_safe,
                '/' + commands.topic(self.model, 'nominal'): self.on_nominal,
                '/safety_filter/state': self.on_state, '/sim/collision': self.on_collision,
                '/planner/path': self.on_path}

    def on_odom(self, msg):
        self.x = self._odom(self.model, msg)

    def _input(self, msg):
        command = commands.to_command(self.model, msg)
        return self.u if command is None else command.u

    def on_safe(self, msg):
        self.u = self._input(msg)

    def on_nominal(self, msg):
        self.u_nom = self._input(msg)

    def on_state(self, msg):
        if self.x is None:
            return
        v = dict(zip(self.fields, msg.position))
        q = np.array([v['q_x'], v['q_y'], v['q_z']])[:self.model.k]
        self.rows.append((time.monotonic(), self.x.copy(), self.u.copy(), self.u_nom.copy(), v['h'],
                          self.status_names[int(v['status_code'])], q, v['solve_time_ms']))

    def on_collision(self, msg):
        self.collided = self.collided or msg.data

    def on_path(self, msg):
        self.routed = True


class SimRig:
    """What is particular to the robot the demo flies: here sim_plant; lcbf_tello.demo has the Tello's."""

    nodes = SUITE
    title = 'node suite over DDS'
    clearance_from = 'odom'

    def start(self, config, out_dir, domain_id):
        """Start what the nodes need; returns {node: [more --ros-args]}."""
        return {}

    def airborne(self, node, flight):
        """Called while waiting to send the goal; True once the robot can fly it."""
        return True

    def during(self, t):
        """Called at every spin once the goal is sent, t s after it (faults a rig injects mid-flight)."""

    def clearance(self, world, model, x, radius, out_dir):
        """(clearance (N,) of the flight, collided) from the recorded states x (N, n)."""
        return world.distance(x[:, list(model.position_index)]) - radius, False

    def stop(self):
        pass


def _goal_message(world, model, goal):
    from geometry_msgs.msg import PoseStamped

    from .conversions import to_enu
    msg = PoseStamped()
    msg.header.frame_id = world.frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, to_enu(model.k, goal)[0])
    msg.pose.orientation.w = 1.0
    return msg


def _watch(rig, procs, model, world, goal, tolerance, out_dir, timeout, domain_id):
    """Record and watch the flight until the goal, a collision or the timeout: (flight, reached, time to goal,
    recorded message counts)."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from .qos import GOAL
    from .recorder import McapRecorder

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    recorder = None
    try:
        node = rclpy.create_node('demo_recorder', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        flight = Flight(model)
        recorder = McapRecorder(node, os.path.join(out_dir, 'recording.mcap'))
        for topic, callback in flight.topics().items():
            recorder.listen(topic, callback)
        goal_pub = node.create_publisher(PoseStamped, 'goal_pose', GOAL)
        goal_msg = _goal_message(world, model, goal)
        t0 = time.monotonic()
        first_goal, last_goal, airborne = None, -1.0, False
        while time.monotonic() - t0 < timeout:
            executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            airborne = airborne or rig.airborne(node, flight)
            if not airborne:
                continue
            if not flight.routed and now - last_goal > 0.5:       # until the planner has a route
                goal_msg.header.stamp = node.get_clock().now().to_msg()
                goal_pub.publish(goal_msg)
                last_goal = now
                first_goal = first_goal or now
            if first_goal is not None:
                rig.during(now - first_goal)
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                raise RuntimeError(f'{dead[0]} exited with code {procs[dead[0]].returncode}; '
                                   f'see {os.path.join(out_dir, dead[0] + ".log")}')
            if flight.x is not None and np.linalg.norm(flight.x[list(model.position_index)] - goal) <= tolerance:
                return flight, True, now - first_goal, recorder.counts
            if flight.collided:
                break
        return flight, False, np.nan, recorder.counts
    finally:
        if recorder is not None:
            recorder.close()
        rclpy.try_shutdown(context=ctx)


def _summarise(rig, flight, reached, t_goal, model, world, start, goal, radius, seed, out_dir):
    from lcbf_core.report import write_run
    from lcbf_core.sim import ScenarioResult, outside_map

    rows = flight.rows
    if not rows:
        raise RuntimeError('no safety_filter/state received: the nodes never ran')
    t = np.array([r[0] for r in rows]) - rows[0][0]
    x = np.array([r[1] for r in rows])
    clearance, collided = rig.clearance(world, model, x, radius, out_dir)
    result = ScenarioResult(
        t=t, x=x, u=np.array([r[2] for r in rows]), u_nom=np.array([r[3] for r in rows]),
        h=np.array([r[4] for r in rows], float), h_true=None, status=[r[5] for r in rows],
        q=np.array([r[6] for r in rows]),
        step_ms=np.array([r[7] for r in rows]), reached_goal=reached, collided=flight.collided or collided,
        min_clearance_m=float(clearance.min()), time_to_goal_s=t_goal,
        left_map=outside_map(world, x[:, list(model.position_index)]), method='lcbf', seed=seed)
    return write_run(out_dir, model, world, result, start, goal, title=rig.title)


def fly(rig, config_path, out_dir, timeout, domain_id):
    from lcbf_core.factory import model_from, truth_from
    from lcbf_core.params import load_config

    config = load_config(config_path)
    model = model_from(config['safety_filter'])
    world = truth_from(config)
    start = np.array(config['sim_plant']['start'], float)
    goal = np.array(config['lcbf_sim']['goal'], float)
    radius, tolerance = config['sim_plant']['robot_radius'], config['planner']['goal_tolerance']
    os.makedirs(out_dir, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1')
    procs = {}
    try:
        extra = rig.start(config, out_dir, domain_id)
        procs = start_nodes(rig.nodes, os.path.abspath(config_path), out_dir, env, extra_args=extra)
        flight, reached, t_goal, counts = _watch(rig, procs, model, world, goal, tolerance, out_dir, timeout,
                                                 domain_id)
    finally:
        codes = stop_nodes(procs)
        rig.stop()
    summary = _summarise(rig, flight, reached, t_goal, model, world, start, goal, radius,
                         config['planner']['seed'], out_dir)
    summary['clearance_from'] = rig.clearance_from
    summary['recorded_messages'] = dict(sorted(counts.items()))
    summary['node_exit_codes'] = codes
    with open(os.path.join(out_dir, 'summary.json'), 'w') as fh:
        json.dump(summary, fh, indent=2)
    return summary


def main(argv=None, rig=None, config='uav3d_sim.yaml', out='out/demo', timeout=180.0):
    """The demo's command line; lcbf_tello.demo calls it with its own rig and defaults."""
    rig = rig or SimRig()
    parser = argparse.ArgumentParser(prog='demo', description=__doc__.splitlines()[0])
    parser.add_argument('--config', help=f'parameter file (default: the installed {config})')
    parser.add_argument('--out', default=out, help='output directory')
    parser.add_argument('--timeout', type=float, default=timeout, help='longest flight (s)')
    parser.add_argument('--domain-id', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '17')))
    args = parser.parse_args(argv)
    try:
        config_path = args.config or os.path.join(share_directory('lcbf_ros'), 'config', config)
        s = fly(rig, config_path, args.out, args.timeout, args.domain_id)
    except (RuntimeError, FileNotFoundError, ValueError) as e:
        print(f'demo: error: {e}', file=sys.stderr)
        return 1
    print(f"demo: reached_goal={s['reached_goal']} collided={s['collided']} "
          f"min_clearance={s['min_clearance_m']} m time_to_goal={s['time_to_goal_s']} s h_min={s['h_min']} "
          f"filter step p50/p99={s['filter_step_ms']['p50']}/{s['filter_step_ms']['p99']} ms "
          f"fallback_steps={s['fallback_steps']}/{s['steps']}")
    print(f'demo: wrote {args.out}/summary.json, trajectory.csv, trajectory.png, h.png, recording.mcap')
    return 0 if s['reached_goal'] and not s['collided'] else 1


if __name__ == '__main__':
    sys.exit(main())
