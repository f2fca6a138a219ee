"""make swarm: several robots in one airspace, the swap (docs/swarm.md).  N = 2, 4, 8 robots on a circle fly to the
point opposite at once (lcbf-sim --swarm): planar in an empty arena, 3D in an empty arena (the circle at two
heights) and 3D through the shipped cluttered map (uav3d_sim.yaml's own).  Each seed turns the circle; each robot
also flies its start and goal alone, for the time against flying alone.  Writes docs/results/swarm.md and .json;
exits 1 unless every row has 0 robot-robot and 0 cube collisions, >= 95% of the robots arrive and the median
time to goal is at most 1.5x the robot's alone.
"""
import os
import sys

import numpy as np

from lcbf_core.factory import truth_from
from lcbf_core.maps import load_map
from lcbf_core.params import load_config
from lcbf_core.sim import CLEARANCE_RANGE
from lcbf_core.swarm import fly_swarm, swap_points

from reproduce import campaign_arguments, fly_all, write_table  # scripts/, beside this file

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = (('planar swap', 'planar_sim.yaml', 'maps/arena_2d.yaml'),
             ('3D swap', 'uav3d_sim.yaml', 'maps/arena_3d.yaml'),
             ('3D swap through the map', 'uav3d_sim.yaml', None))
SIZES = (2, 4, 8)
DURATION = 90.0          # s: alone, the arena's robots arrive in 12-20 s, the map's in 20-30 s


def one_run(job):
    scenario, n, seed = job
    _, config_name, map_name = next(s for s in SCENARIOS if s[0] == scenario)
    config = load_config(os.path.join(ROOT, 'config', config_name))
    world = load_map(os.path.join(ROOT, 'config', map_name)) if map_name else truth_from(config)
    starts, goals = swap_points(world, n, config['sim_plant']['robot_radius'], seed=seed)
    summary = fly_swarm(config, world, starts, goals, seed, DURATION)[1].summary()
    alone = [fly_swarm(config, world, starts[i:i + 1], goals[i:i + 1], seed + i, DURATION)[1].summary()
             for i in range(n)]
    for robot, single in zip(summary['robots'], alone):
        t, t_alone = robot['time_to_goal_s'], single['robots'][0]['time_to_goal_s']
        robot['time_alone_s'] = t_alone
        robot['time_ratio'] = None if t is None or t_alone is None else round(t / t_alone, 3)
    return scenario, n, seed, summary


def rows_of(results):
    rows = []
    for scenario, _, _ in SCENARIOS:
        for n in SIZES:
            runs = [r[3] for r in results if r[:2] == (scenario, n)]
            if not runs:
                continue
            robots = [robot for s in runs for robot in s['robots']]
            ratios = [robot['time_ratio'] for robot in robots if robot['time_ratio'] is not None]
            rows.append({'scenario': scenario, 'robots': n, 'runs': len(runs), 'robot_flights': len(robots),
                         'arrived': sum(robot['reached_goal'] for robot in robots),
                         'robot_collisions': sum(s['robot_collisions'] for s in runs),
                         'cube_collisions': sum(robot['hit'] == 'cube' for robot in robots),
                         'min_separation_m': min(s['min_separation_m'] for s in runs),
                         'min_clearance_m': min(s['min_clearance_m'] for s in runs),
                         'time_ratio_median': float(np.median(ratios)) if ratios else None,
                         'time_ratio_max': max(ratios) if ratios else None,
                         'filter_step_ms_p99': max(s['filter_step_ms']['p99'] for s in runs)})
    return rows


def markdown(rows, seeds):
    lines = [f'Produced by `make swarm` ({seeds} seeds per row, each a turn of the circle; no noise, no delay). '
             'Time ratio: each robot\'s time to goal in the swap over its time flying the same start and goal '
             'alone. Min clearance: to the cubes (-: none came within 2 m, as in the empty arenas).', '',
             '| scenario | robots | runs | arrived | robot-robot collisions | cube collisions | min separation (m) '
             '| min clearance (m) | time ratio, median | time ratio, max | filter step p99, worst run (ms) |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        median = '-' if r['time_ratio_median'] is None else f"{r['time_ratio_median']:.2f}"
        worst = '-' if r['time_ratio_max'] is None else f"{r['time_ratio_max']:.2f}"
        clearance = '-' if r['min_clearance_m'] >= CLEARANCE_RANGE else f"{r['min_clearance_m']:.3f}"
        lines.append(f"| {r['scenario']} | {r['robots']} | {r['runs']} | {r['arrived']}/{r['robot_flights']} | "
                     f"{r['robot_collisions']} | {r['cube_collisions']} | {r['min_separation_m']:.3f} | "
                     f"{clearance} | {median} | {worst} | {r['filter_step_ms_p99']:.2f} |")
    return '\n'.join(lines) + '\n'


def passed(row):
    return (row['robot_collisions'] == 0 and row['cube_collisions'] == 0
            and row['arrived'] >= 0.95 * row['robot_flights']
            and row['time_ratio_median'] is not None and row['time_ratio_median'] <= 1.5)


def main():
    args = campaign_arguments(__doc__)
    jobs = [(scenario, n, seed) for seed in range(args.seeds) for scenario, _, _ in SCENARIOS for n in SIZES]
    results = fly_all(one_run, jobs, args.jobs, lambda r: f"{r[0]}, {r[1]} robots, seed {r[2]}: "
                      f"arrived {sum(x['reached_goal'] for x in r[3]['robots'])}/{r[1]}, robot collisions "
                      f"{r[3]['robot_collisions']}, separation {r[3]['min_separation_m']} m, ratios "
                      f"{[x['time_ratio'] for x in r[3]['robots']]}")
    rows = rows_of(results)
    text = markdown(rows, args.seeds)
    write_table(args.out, 'swarm', text,
                {'rows': rows, 'runs': [dict(r[3], scenario=r[0], robots_n=r[1]) for r in results]})
    return 0 if all(passed(r) for r in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
