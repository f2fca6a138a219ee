"""make moving: moving obstacles.  The 3D demo map (uav3d_moving.yaml) and the planar map (planar_moving.yaml),
50 seeds each, 5 moving cubes of 1 m at 0.5 m/s and at 1.0 m/s among the static ones; each seed draws a start
and a goal (as make navigation does) and the cubes (none within 2 m of the start), and flies it twice in
lcbf-sim: with the moving-aware filter (velocities, dD/dt) and with the static filter (the cubes frozen where
they are at each 0.1 s update, --frozen).  Writes docs/results/moving.md and .json; exits 1 unless the
moving-aware runs have 0 collisions not proven unavoidable and >= 90% reach the goal in every row.

Proven unavoidable (lcbf_core/reach.py): from the true state at the first update after the last bounce of a
cube near the collision, the box of every position reachable with inputs in the box lies inside the obstacles
at some time.  Every other collision counts against the filter; the static filter's are shown as they are.
"""
import os
import sys

import numpy as np

from lcbf_core.cli import simulate
from lcbf_core.factory import truth_from
from lcbf_core.params import load_config

from navigation import start_and_goal  # scripts/, beside this file
from reproduce import campaign_arguments, fly_all, write_table

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIGS = ('uav3d_moving.yaml', 'planar_moving.yaml')
SPEEDS = (0.5, 1.0)
FILTERS = ('moving-aware', 'static (frozen)')
DURATION = 90.0          # s: the known-map flights take 25-45 s


def one_run(job):
    config_name, speed, filter_name, seed = job
    config = load_config(os.path.join(ROOT, 'config', config_name))
    config['map_server']['moving_speed'] = speed
    world = truth_from(config)
    start, goal = start_and_goal(config, world, seed)
    _, result = simulate(config, world, start, goal, seed, duration=DURATION, frozen=filter_name != FILTERS[0])
    return config_name, speed, filter_name, seed, result.summary()


def rows_of(results):
    rows = []
    for config_name in CONFIGS:
        for speed in SPEEDS:
            for filter_name in FILTERS:
                runs = [r[4] for r in results if r[:3] == (config_name, speed, filter_name)]
                times = [s['time_to_goal_s'] for s in runs if s['reached_goal']]
                rows.append({'config': config_name, 'speed_m_s': speed, 'filter': filter_name, 'runs': len(runs),
                             'reached': sum(s['reached_goal'] for s in runs),
                             'collisions': sum(s['collided'] for s in runs),
                             'proven_unavoidable': sum(s['unavoidable'] is not None for s in runs),
                             'min_clearance_m': min(s['min_clearance_m'] for s in runs),
                             'time_to_goal_s_median': float(np.median(times)) if times else None,
                             'filter_step_ms_p99': max(s['filter_step_ms']['p99'] for s in runs)})
    return rows


def markdown(rows, seeds):
    lines = [f'Produced by `make moving` ({seeds} seeds per row; 5 moving cubes of 1 m; the same starts, goals and '
             'cubes for both filters). Every collision is counted; a moving-aware one is excused only when proven '
             'unavoidable (lcbf_core/reach.py), and the static filter\'s are shown as they are.', '',
             '| config | speed (m/s) | filter | runs | reached | collisions | of them proven unavoidable '
             '| min clearance (m) '
             '| median time to goal (s) | filter step p99, worst run (ms) |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        t = '-' if r['time_to_goal_s_median'] is None else f"{r['time_to_goal_s_median']:.1f}"
        proven = r['proven_unavoidable'] if r['filter'] == FILTERS[0] else '-'
        lines.append(f"| {r['config']} | {r['speed_m_s']} | {r['filter']} | {r['runs']} | {r['reached']} | "
                     f"{r['collisions']} | {proven} | {r['min_clearance_m']:.3f} | {t} | "
                     f"{r['filter_step_ms_p99']:.2f} |")
    return '\n'.join(lines) + '\n'


def main():
    args = campaign_arguments(__doc__)
    seeds = 50 if args.seeds == 20 else args.seeds            # --seeds' shared default is 20: here 50
    jobs = [(c, v, f, s) for c in CONFIGS for v in SPEEDS for s in range(seeds) for f in FILTERS]
    results = fly_all(one_run, jobs, args.jobs, lambda r: f"{r[0]} {r[1]} m/s {r[2]} seed {r[3]}: "
                      f"goal={r[4]['reached_goal']} collided={r[4]['collided']} unavoidable={r[4]['unavoidable']} "
                      f"clearance={r[4]['min_clearance_m']}")
    rows = rows_of(results)
    text = markdown(rows, seeds)
    write_table(args.out, 'moving', text,
                {'rows': rows, 'runs': [dict(r[4], config=r[0], speed=r[1], filter=r[2]) for r in results]})
    aware = [r for r in rows if r['filter'] == FILTERS[0]]
    ok = all(r['collisions'] == r['proven_unavoidable'] and r['reached'] >= 0.9 * r['runs'] for r in aware)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
