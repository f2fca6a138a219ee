"""demo-swarm: several robots over DDS swap places at once (docs/swarm.md).

One map server, and per robot a suite in a namespace of its own (/uav1, /uav2, ...: sim_plant, safety_filter,
planner, the installed executables, their map/obstacles remapped to the one /map/obstacles), each robot on the
swap circle of the map (lcbf_core.swarm.swap_points) with the goal opposite; every filter publishes its body on
/swarm/bodies and takes the others'.  Records every topic to recording.mcap, stops once every robot has arrived,
at a collision or at the timeout, and writes summary.json (robots, robot_collisions, min_separation_m, as
lcbf-sim --swarm) and trajectory.png (every track) under --out (default out/demo-swarm).  lcbf_tello's
demo-tello-swarm flies the same with one tello_bridge for every drone and an emulator per drone.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

from .processes import SUITE, share_directory, start_nodes, stop_nodes

# The planners at 20 Hz (as a velocity source would run) leave the filters their rate with several suites on two
# cores (test_processes' two suites: at 100 Hz they starved both filters to 92 Hz).
SLOWER_PLANNER = {'planner': ['-p', 'command_period:=0.05'], 'safety_filter': ['-p', 'nominal_timeout:=0.2']}


class SimSwarm:
    """What is particular to the robots: here a sim_plant each; lcbf_tello.swarm_demo has the Tellos'."""

    shared = SUITE[:1]                                       # map_server
    per_robot = SUITE[1:]                                    # sim_plant, safety_filter, planner
    title = 'swap over DDS'
    clearance_from = 'odom'
    track_gap = 0.05                                         # s: odom at 100 Hz, a message lost (swarm.separation)

    def start(self, config, out_dir, domain_id, names, starts):
        """Start what the nodes need; returns ({shared node: [more --ros-args]}, {name: {node: [...]}})."""
        return {}, {name: {'sim_plant': ['-p', f"start:=[{','.join(map(str, map(float, start)))}]"]}
                    for name, start in zip(names, starts)}

    def airborne(self, node, name, flying):
        """Called while waiting to send robot `name` its goal (flying: it has odom); True once it can fly it."""
        return flying

    def tracks(self, odom, out_dir):
        """{name: (t (T,), positions (T, k))} the clearances and separations are judged on."""
        return odom

    def stop(self):
        pass


def _watch(rig, procs, model, names, goals, tolerance, out_dir, timeout, domain_id):
    """Record and watch until every robot arrived, a collision or the timeout: ({name: (t, positions)} from odom,
    {name: time to goal or None}, {name: collided}, recorded message counts)."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Bool

    from .conversions import odom_to_state, to_enu
    from .qos import GOAL, LATCHED, STREAM
    from .recorder import McapRecorder

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    recorder, pos = None, list(model.position_index)
    odom = {name: [] for name in names}
    routed, collided, arrived, sent = set(), {name: False for name in names}, {}, {}
    try:
        node = rclpy.create_node('swarm_demo', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        recorder = McapRecorder(node, os.path.join(out_dir, 'recording.mcap'))
        goal_pubs, goal_msgs = {}, {}
        for name, goal in zip(names, goals):
            # At its stamp (the nodes' clock: Unix time, the emulators' tracks' too), not on arrival: this process
            # may fall behind on a loaded machine.
            node.create_subscription(Odometry, f'{name}/odom', lambda m, name=name: odom[name].append((
                m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, odom_to_state(model, m)[pos])), STREAM)
            node.create_subscription(Bool, f'{name}/sim/collision', lambda m, name=name: collided.__setitem__(
                name, collided[name] or m.data), LATCHED)
            node.create_subscription(Path, f'{name}/planner/path', lambda m, name=name: routed.add(name), LATCHED)
            goal_pubs[name] = node.create_publisher(PoseStamped, f'{name}/goal_pose', GOAL)
            msg = goal_msgs[name] = PoseStamped()
            msg.header.frame_id = 'map'
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, to_enu(model.k, goal)[0])
            msg.pose.orientation.w = 1.0
        t0, last_sent = time.monotonic(), {}
        while time.monotonic() - t0 < timeout and len(arrived) < len(names) and not any(collided.values()):
            executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            for name, goal in zip(names, goals):
                if name in routed or now - last_sent.get(name, -1.0) <= 0.5 or \
                        not rig.airborne(node, name, bool(odom[name])):
                    continue
                goal_pubs[name].publish(goal_msgs[name])         # until its planner has a route
                last_sent[name] = now
                sent.setdefault(name, now)
            for name, goal in zip(names, goals):
                if name in sent and name not in arrived and odom[name] and \
                        np.linalg.norm(odom[name][-1][1] - goal) <= tolerance:
                    arrived[name] = now - sent[name]
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                raise RuntimeError(f'{dead[0]} exited with code {procs[dead[0]].returncode}; see its log in {out_dir}')
        tracks = {name: (np.array([t for t, _ in o]), np.array([p for _, p in o]).reshape(-1, model.k))
                  for name, o in odom.items()}
        return tracks, {name: arrived.get(name) for name in names}, collided, recorder.counts
    finally:
        if recorder is not None:
            recorder.close()
        rclpy.try_shutdown(context=ctx)


def odom_error(odom, truth):
    """The largest horizontal distance (m) between the odom track and the true one (each (t, positions)), odom
    interpolated at the true track's times within its own span; None if they do not overlap.  Horizontal: a
    Tello's height is measured, its east and north reckoned (and its take-off is a jump the 10 Hz odom lags)."""
    (t_odom, p_odom), (t, p) = odom, truth
    within = (t >= t_odom[0]) & (t <= t_odom[-1]) if len(t_odom) else np.zeros(len(t), bool)
    if not within.any():
        return None
    believed = np.column_stack([np.interp(t[within], t_odom, p_odom[:, d]) for d in range(2)])
    return round(float(np.linalg.norm(believed - p[within, :2], axis=1).max()), 4)


def _summary(rig, names, tracks, arrived, collided, world, radius, starts, goals, model, out_dir):
    from lcbf_core.plots import plot_trajectories
    from lcbf_core.swarm import separation

    truth = rig.tracks(tracks, out_dir)
    robots, hits = [], 0
    for i, name in enumerate(names):
        t, p = truth[name]
        clearance = float((world.distance(p) - radius).min()) if len(p) else float('inf')
        robots.append({'robot': i, 'name': name, 'reached_goal': arrived[name] is not None,
                       'collided': bool(collided[name] or clearance <= 0),
                       'time_to_goal_s': None if arrived[name] is None else round(arrived[name], 3),
                       'min_clearance_m': round(clearance, 4) if np.isfinite(clearance) else None})
        if truth is not tracks:                 # what the robot believed against where it was
            robots[-1]['odom_error_xy_m'] = odom_error(tracks[name], (t, p))
    for a in names:
        for b in names:
            if a < b and separation({a: truth[a], b: truth[b]}, radius, rig.track_gap) <= 0:
                hits += 1
    plot_trajectories(os.path.join(out_dir, 'trajectory.png'), world,
                      [(truth[n][1], np.zeros(len(truth[n][1])), s, g) for n, s, g in zip(names, starts, goals)],
                      f'{rig.title}: {len(names)} robots', labels=list(names))
    return {'reached_goal': all(r['reached_goal'] for r in robots), 'collided': any(r['collided'] for r in robots),
            'robot_collisions': hits, 'min_separation_m': round(separation(truth, radius, rig.track_gap), 4),
            'min_clearance_m': min((r['min_clearance_m'] for r in robots if r['min_clearance_m'] is not None),
                                   default=None), 'robots': robots,
            'clearance_from': rig.clearance_from}


def fly(rig, config_path, map_path, n, radius, out_dir, timeout, domain_id):
    from lcbf_core.factory import model_from, truth_from, walled
    from lcbf_core.maps import load_map
    from lcbf_core.params import load_config
    from lcbf_core.swarm import swap_points

    config = load_config(config_path)
    model = model_from(config['safety_filter'])
    # The clearances count the walls as the filters do (a room's bounds_are_walls).
    world = walled(load_map(map_path, model.k) if map_path else truth_from(config), config['safety_filter'])
    robot_radius = config['sim_plant']['robot_radius']
    starts, goals = swap_points(world, n, robot_radius, radius, config['lcbf_sim']['seed'])
    names = [f'/uav{i + 1}' for i in range(n)]
    os.makedirs(out_dir, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1')
    config_path = os.path.abspath(config_path)
    procs = {}
    try:
        shared, per_robot = rig.start(config, out_dir, domain_id, names, starts)
        if map_path:
            shared.setdefault('map_server', []).extend(['-p', f'map_file:={os.path.abspath(map_path)}'])
        procs.update(start_nodes(rig.shared, config_path, out_dir, env, extra_args=shared))
        for name in names:
            extra = {node: SLOWER_PLANNER.get(node, []) + per_robot[name].get(node, []) for _, node in rig.per_robot}
            log_dir = os.path.join(out_dir, name.strip('/'))
            os.makedirs(log_dir, exist_ok=True)
            ros_args = ['-r', f'__ns:={name}', '-r', 'map/obstacles:=/map/obstacles']
            suite = start_nodes(rig.per_robot, config_path, log_dir, env, ros_args=ros_args, extra_args=extra)
            procs.update({f'{name}/{node}': p for node, p in suite.items()})
        tracks, arrived, collided, counts = _watch(rig, procs, model, names, goals,
                                                   config['planner']['goal_tolerance'], out_dir, timeout, domain_id)
    finally:
        codes = stop_nodes(procs)
        rig.stop()
    summary = _summary(rig, names, tracks, arrived, collided, world, robot_radius, starts, goals, model, out_dir)
    summary['recorded_messages'] = dict(sorted(counts.items()))
    summary['node_exit_codes'] = codes
    with open(os.path.join(out_dir, 'summary.json'), 'w') as fh:
        json.dump(summary, fh, indent=2)
    return summary


def main(argv=None, rig=None, config='uav3d_sim.yaml', map_name='arena_3d.yaml', robots=4, out='out/demo-swarm',
         timeout=120.0):
    """The demo's command line; lcbf_tello.swarm_demo calls it with its own rig and defaults."""
    rig = rig or SimSwarm()
    parser = argparse.ArgumentParser(prog='demo-swarm', description=__doc__.splitlines()[0])
    parser.add_argument('--config', help=f'parameter file (default: the installed {config})')
    parser.add_argument('--map', help=f'map file (default: the installed maps/{map_name})')
    parser.add_argument('--robots', type=int, default=robots, help='how many robots swap places')
    parser.add_argument('--radius', type=float, help='the swap circle (m; default 40%% of the smaller extent)')
    parser.add_argument('--out', default=out, help='output directory')
    parser.add_argument('--timeout', type=float, default=timeout, help='longest flight (s)')
    parser.add_argument('--domain-id', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '17')))
    args = parser.parse_args(argv)
    share = os.path.join(share_directory('lcbf_ros'), 'config')
    try:
        s = fly(rig, args.config or os.path.join(share, config), args.map or os.path.join(share, 'maps', map_name),
                args.robots, args.radius, args.out, args.timeout, args.domain_id)
    except (RuntimeError, FileNotFoundError, ValueError) as e:
        print(f'demo-swarm: error: {e}', file=sys.stderr)
        return 1
    print(f"demo-swarm: {sum(r['reached_goal'] for r in s['robots'])}/{len(s['robots'])} arrived, "
          f"times {[r['time_to_goal_s'] for r in s['robots']]} s, robot collisions {s['robot_collisions']}, "
          f"min separation {s['min_separation_m']} m, min clearance {s['min_clearance_m']} m")
    print(f'demo-swarm: wrote {args.out}/summary.json, trajectory.png, recording.mcap')
    return 0 if s['reached_goal'] and not s['collided'] and s['robot_collisions'] == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
