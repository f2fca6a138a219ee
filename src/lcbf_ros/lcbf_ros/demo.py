"""demo: fly the node suite over DDS and write what lcbf-sim writes, plus an MCAP recording.

Starts map_server, planner, safety_filter and sim_plant as separate processes (the installed
executables) with one parameter file, sends the goal on /goal_pose, records every topic to
recording.mcap, stops at the goal, a collision or the timeout, and writes summary.json,
trajectory.csv, trajectory.png and h.png (time_to_goal_s counts from the goal being sent).  Every
process it started is ended before it returns.

--tello: tello_bridge and the Tello emulator (on a test host of its own, lcbf_tello.testhost)
replace sim_plant; the demo takes off through ~/takeoff before it sends the goal, and judges
clearance on the emulator's true position.
"""
import argparse
import glob
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

NODES = ('map_server', 'sim_plant', 'safety_filter', 'planner')
TELLO_NODES = ('map_server', 'tello_bridge', 'safety_filter', 'planner')
PACKAGE_OF = {'tello_bridge': 'lcbf_tello'}          # the others are lcbf_ros's


def ros_prefixes():
    """AMENT_PREFIX_PATH with this interpreter's prefix, where pip puts the ROS wheels' share files."""
    parts = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return os.pathsep.join(parts if sys.prefix in parts else parts + [sys.prefix])


def node_environment(install, domain_id):
    """The environment `source install/setup.bash` would give, for the installed executables."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1', AMENT_PREFIX_PATH=ros_prefixes())
    prefixes = sorted(glob.glob(os.path.join(install, '*', '')))
    sites = [p for prefix in prefixes for p in glob.glob(os.path.join(prefix, 'lib', 'python*', 'site-packages'))]
    env['PYTHONPATH'] = os.pathsep.join(sites + [env.get('PYTHONPATH', '')]).strip(os.pathsep)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([p.rstrip('/') for p in prefixes]
                                               + [env.get('AMENT_PREFIX_PATH', '')]).strip(os.pathsep)
    return env


def start_nodes(install, config, domain_id, log_dir, nodes=NODES, extra_args=None):
    """Popen of each node's executable, in its own process group, logging to log_dir/<node>.log.

    extra_args: {node: [more --ros-args]}."""
    env = node_environment(install, domain_id)
    procs = {}
    for name in nodes:
        package = PACKAGE_OF.get(name, 'lcbf_ros')
        exe = os.path.join(install, package, 'lib', package, name)
        if not os.path.exists(exe):
            raise FileNotFoundError(f'{exe} not found: run `make build` first')
        log = open(os.path.join(log_dir, f'{name}.log'), 'w')
        args = [exe, '--ros-args', '--params-file', config, *(extra_args or {}).get(name, [])]
        procs[name] = subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    return procs


def stop_nodes(procs, timeout=5.0):
    """SIGINT each process group, then SIGKILL what is left; returns the exit codes."""
    for p in procs.values():
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    deadline = time.monotonic() + timeout
    for p in procs.values():
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return {name: p.returncode for name, p in procs.items()}


class Flight:
    """What the demo listens to while recording: state, commands, filter state, collisions."""

    def __init__(self, model):
        from .conversions import msg_to_input, odom_to_state
        from .safety_filter_node import STATE_FIELDS, STATUS_CODES
        self.model, self._odom, self._input = model, odom_to_state, msg_to_input
        self.fields = STATE_FIELDS
        self.status_names = {code: name for name, code in STATUS_CODES.items()}
        self.x = None
        self.u = model.u_eq.copy()
        self.u_nom = model.u_eq.copy()
        self.rows = []            # one per /safety_filter/state: (t, x, u, u_nom, h, status, q, ms)
        self.collided = False
        self.routed = False

    def on_odom(self, msg):
        self.x = self._odom(self.model, msg)

    def on_safe(self, msg):
        self.u = self._input(self.model, msg)

    def on_nominal(self, msg):
        self.u_nom = self._input(self.model, msg)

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


def fly(config_path, out_dir, install, timeout, domain_id, tello=False):
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.context import Context
    from std_srvs.srv import Trigger
    from rclpy.executors import SingleThreadedExecutor

    from lcbf_core.factory import model_from, world_from
    from lcbf_core.params import load_config
    from lcbf_core.report import write_run
    from lcbf_core.sim import ScenarioResult

    from .conversions import to_enu
    from .qos import STREAM
    from .recorder import McapRecorder

    config = load_config(config_path)
    model = model_from(config['safety_filter'])
    world = world_from(config['map_server'])
    start = np.array(config['sim_plant']['start'], float)
    goal = np.array(config['lcbf_sim']['goal'], float)
    radius, tolerance = config['sim_plant']['robot_radius'], config['planner']['goal_tolerance']
    os.makedirs(out_dir, exist_ok=True)
    emulator, extra, nodes = None, {}, NODES
    if tello:
        from lcbf_tello.testhost import EmulatedTello
        ground = [float(start[0]), float(start[1]), 0.0]
        track = os.path.join(out_dir, 'emulator_track.txt')
        if os.path.exists(track):
            os.remove(track)
        emulator = EmulatedTello(domain_id, os.path.join(out_dir, 'emulator.log'), '--start', *map(str, ground),
                                 '--track', track, '--constants',
                                 *map(str, config['sim_plant']['model_constants']), install=install).start()
        extra = {'tello_bridge': ['-p', f'tello_host:={emulator.address}', '-p', f'origin:={ground}']}
        nodes = TELLO_NODES
    procs = start_nodes(install, os.path.abspath(config_path), domain_id, out_dir, nodes, extra)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    recorder = None
    try:
        node = rclpy.create_node('demo_recorder', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        flight = Flight(model)
        recorder = McapRecorder(node, os.path.join(out_dir, 'recording.mcap'))
        for topic, callback in (('/odom', flight.on_odom), ('/cmd/safe', flight.on_safe),
                                ('/cmd/nominal', flight.on_nominal), ('/safety_filter/state', flight.on_state),
                                ('/sim/collision', flight.on_collision), ('/planner/path', flight.on_path)):
            recorder.listen(topic, callback)
        goal_pub = node.create_publisher(PoseStamped, '/goal_pose', STREAM)
        goal_msg = PoseStamped()
        goal_msg.header.frame_id = world.frame_id
        goal_msg.pose.position.x, goal_msg.pose.position.y, goal_msg.pose.position.z = map(float, to_enu(model.k, goal)[0])
        goal_msg.pose.orientation.w = 1.0
        takeoff_client = node.create_client(Trigger, '/tello_bridge/takeoff') if tello else None
        takeoff = None                    # the takeoff call's Future
        airborne = not tello
        t0 = time.monotonic()
        first_goal, last_goal, t_goal, reached = None, -1.0, None, False
        while time.monotonic() - t0 < timeout:
            executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            if not airborne:              # the Tello: take off once its state is flowing
                if takeoff is None and flight.x is not None and takeoff_client.service_is_ready():
                    takeoff = takeoff_client.call_async(Trigger.Request())
                if takeoff is not None and takeoff.done():
                    if not takeoff.result().success:
                        raise RuntimeError(f'takeoff failed: {takeoff.result().message}')
                    airborne = True
                continue
            if not flight.routed and now - last_goal > 0.5:       # until the planner has a route
                goal_msg.header.stamp = node.get_clock().now().to_msg()
                goal_pub.publish(goal_msg)
                last_goal = now
                first_goal = first_goal or now
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                raise RuntimeError(f'{dead[0]} exited with code {procs[dead[0]].returncode}; '
                                   f'see {os.path.join(out_dir, dead[0] + ".log")}')
            if flight.x is not None and np.linalg.norm(flight.x[list(model.position_index)] - goal) <= tolerance:
                reached, t_goal = True, now - first_goal
                break
            if flight.collided:
                break
    finally:
        if recorder is not None:
            recorder.close()
        rclpy.try_shutdown(context=ctx)
        codes = stop_nodes(procs)
        if emulator is not None:
            emulator.remove()
    rows = flight.rows
    if not rows:
        raise RuntimeError('no /safety_filter/state received: the nodes never ran')
    t = np.array([r[0] for r in rows]) - rows[0][0]
    x = np.array([r[1] for r in rows])
    if tello:          # judge on the emulator's true track, not on the bridge's estimate
        truth = np.loadtxt(os.path.join(out_dir, 'emulator_track.txt'), ndmin=2)
        airborne_track = truth[truth[:, 3] > 0.05, 1:]
        clearance = world.distance(airborne_track) - radius if len(airborne_track) else np.array([np.inf])
        flight.collided = flight.collided or bool(clearance.min() <= 0)
    else:
        clearance = world.distance(x[:, list(model.position_index)]) - radius
    result = ScenarioResult(
        t=t, x=x, u=np.array([r[2] for r in rows]), u_nom=np.array([r[3] for r in rows]),
        h=np.array([r[4] for r in rows], float), status=[r[5] for r in rows], q=np.array([r[6] for r in rows]),
        step_ms=np.array([r[7] for r in rows]), reached_goal=reached, collided=flight.collided,
        min_clearance_m=float(clearance.min()), time_to_goal_s=t_goal if reached else np.nan,
        left_map=False, method='lcbf', seed=config['planner']['seed'])
    summary = write_run(out_dir, model, world, result, start, goal,
                        title='tello_bridge and the emulator' if tello else 'node suite over DDS')
    summary['clearance_from'] = 'emulator true position' if tello else '/odom'
    summary['recorded_messages'] = dict(sorted(recorder.counts.items()))
    summary['node_exit_codes'] = codes
    with open(os.path.join(out_dir, 'summary.json'), 'w') as fh:
        json.dump(summary, fh, indent=2)
    return summary


def main(argv=None):
    parser = argparse.ArgumentParser(prog='demo', description=__doc__.splitlines()[0])
    parser.add_argument('--config', default='config/uav3d_sim.yaml')
    parser.add_argument('--out', default='out/demo')
    parser.add_argument('--install', default='install', help='colcon install directory')
    parser.add_argument('--timeout', type=float, default=180.0, help='longest flight (s)')
    parser.add_argument('--domain-id', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '17')))
    parser.add_argument('--tello', action='store_true', help='tello_bridge and the emulator instead of sim_plant')
    args = parser.parse_args(argv)
    os.environ['AMENT_PREFIX_PATH'] = ros_prefixes()      # the recorder reads message definitions there
    try:
        s = fly(args.config, args.out, args.install, args.timeout, args.domain_id, args.tello)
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
