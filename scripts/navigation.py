"""make navigation: does the robot get where it was sent?  Every map the project ships, 20 seeds each,
with the default path-following nominal; and the 3D demo flight with both nominals, for the time ratio.

Each seed draws a start and a goal in free space (1 m from every cube, 0.4 of the map's diagonal apart
or more) and measurement noise of 0.005 (m, m/s, rad); lcbf-sim flies it.  Writes
docs/results/navigation.md and .json; exits 1 unless there are 0 collisions, >= 98% of the runs reach
the goal and the demo flight's median time to goal is <= 0.6 x that of the bang-bang nominal.
"""
import os
import sys

import numpy as np

from lcbf_core.cli import simulate
from lcbf_core.factory import make_planner, world_from
from lcbf_core.maps import load_map
from lcbf_core.params import load_config

from reproduce import campaign_arguments, fly_all, write_table  # scripts/, beside this file

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOISE = 0.005
# (map, its config)
MAPS = [('planar_cluttered.yaml', 'planar_sim.yaml'), ('uav3d_cluttered_a.yaml', 'uav3d_sim.yaml'),
        ('uav3d_cluttered_b.yaml', 'uav3d_sim.yaml'), ('velocity_walls.yaml', 'velocity_sim.yaml'),
        ('tello_room.yaml', 'tello_hw.yaml')]
DEMO = 'uav3d_sim.yaml'          # the demo flight: this config's own map, start and goal


def start_and_goal(config, world, seed):
    """A start and a goal 0.4 of the map's diagonal apart or more, 1 m (in a small room a tenth of the
    diagonal) from every cube and joined by a route."""
    rng = np.random.default_rng(seed)
    lo, hi = world.bounds
    diagonal = np.linalg.norm(hi - lo)
    planner = make_planner(config, world)
    for _ in range(1000):
        a, b = rng.uniform(lo + 0.5, hi - 0.5, (2, world.k))
        if np.linalg.norm(a - b) < 0.4 * diagonal or world.distance([a, b]).min() < min(1.0, 0.1 * diagonal):
            continue
        planner.set_goal(b)
        if planner.plan(a):
            return a, b
    raise RuntimeError(f'no start and goal found for seed {seed}')


def one_run(job):
    map_name, config_name, nominal, seed = job
    config = load_config(os.path.join(ROOT, 'config', config_name))
    config['planner']['nominal'] = nominal
    if map_name is None:
        world = world_from(config['map_server'])
        start, goal = np.array(config['sim_plant']['start'], float), np.array(config['lcbf_sim']['goal'], float)
    else:
        world = load_map(os.path.join(ROOT, 'config', 'maps', map_name))
        start, goal = start_and_goal(config, world, seed)
    _, result = simulate(config, world, start, goal, seed, noise=NOISE)
    return map_name or 'demo flight (uav3d_sim.yaml)', nominal, seed, result.summary()


def rows_of(results):
    rows = []
    for name, nominal in sorted({(r[0], r[1]) for r in results}):
        runs = [r[3] for r in results if r[0] == name and r[1] == nominal]
        times = [s['time_to_goal_s'] for s in runs if s['reached_goal']]
        rows.append({'map': name, 'nominal': nominal, 'runs': len(runs),
                     'reached': int(sum(s['reached_goal'] for s in runs)),
                     'collisions': int(sum(s['collided'] for s in runs)),
                     'min_clearance_m': float(min(s['min_clearance_m'] for s in runs)),
                     'time_to_goal_s_median': float(np.median(times)) if times else None})
    return rows


def main():
    args = campaign_arguments(__doc__)
    jobs = [(m, c, 'path_following', seed) for m, c in MAPS for seed in range(args.seeds)]
    jobs += [(None, DEMO, nominal, seed) for nominal in ('path_following', 'bang_bang') for seed in range(args.seeds)]
    results = fly_all(one_run, jobs, args.jobs, lambda r: f'{r[0]} {r[1]} seed {r[2]}: goal={r[3]["reached_goal"]} '
                      f'collided={r[3]["collided"]} time={r[3]["time_to_goal_s"]}')
    rows = rows_of(results)
    own = [r for r in results if r[1] == 'path_following' and not r[0].startswith('demo')]
    reached = np.mean([r[3]['reached_goal'] for r in own])
    collisions = sum(r[3]['collided'] for r in results)
    demo = {row['nominal']: row['time_to_goal_s_median'] for row in rows if row['map'].startswith('demo')}
    ratio = demo['path_following'] / demo['bang_bang'] if None not in demo.values() else float('nan')
    lines = [f'Produced by `make navigation` ({args.seeds} seeds per row, measurement noise {NOISE}).', '',
             '| map | nominal | runs | reached | collisions | min clearance (m) | median time to goal (s) |',
             '|---|---|---|---|---|---|---|']
    for r in rows:
        t = '-' if r['time_to_goal_s_median'] is None else f"{r['time_to_goal_s_median']:.1f}"
        lines.append(f"| {r['map']} | {r['nominal']} | {r['runs']} | {r['reached']} | {r['collisions']} | "
                     f"{r['min_clearance_m']:.3f} | {t} |")
    lines += ['', f'Own maps, path_following: {reached * 100:.1f}% reached, {collisions} collisions in all runs; '
              f'demo flight median time to goal, path_following / bang_bang: {ratio:.2f}.']
    text = '\n'.join(lines) + '\n'
    write_table(args.out, 'navigation', text,
                {'rows': rows, 'reached_fraction': reached, 'collisions': collisions, 'time_ratio': ratio}, indent=2)
    return 0 if collisions == 0 and reached >= 0.98 and ratio <= 0.6 else 1


if __name__ == '__main__':
    sys.exit(main())
