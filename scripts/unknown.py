"""make unknown: flying into the unknown.  The 3D demo map (uav3d_unknown.yaml: a lidar on the robot) and
the planar map (planar_sim.yaml: a planar scanner), 10 seeds each; each seed draws a start and a goal (as
make navigation does) and flies them twice in lcbf-sim, once with the map known and once known only
through the simulated sensor (--unknown).  Writes docs/results/unknown.md and .json; exits 1 unless the
unknown flights have 0 collisions, >= 90% reach the goal and a median time to goal <= 1.5x the known
flights' (same seeds).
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
CONFIGS = ('uav3d_unknown.yaml', 'planar_sim.yaml')


def one_run(job):
    config_name, seed, unknown = job
    config = load_config(os.path.join(ROOT, 'config', config_name))
    world = truth_from(config)
    start, goal = start_and_goal(config, world, seed)
    _, result = simulate(config, world, start, goal, seed, unknown=unknown)
    return config_name, seed, unknown, result.summary()


def main():
    args = campaign_arguments(__doc__)
    seeds = 10 if args.seeds == 20 else args.seeds            # --seeds' shared default is 20: here 10
    jobs = [(c, s, u) for c in CONFIGS for s in range(seeds) for u in (False, True)]
    results = fly_all(one_run, jobs, args.jobs, lambda r: f"{r[0]} seed {r[1]} {'unknown' if r[2] else 'known'}: "
                      f"goal={r[3]['reached_goal']} collided={r[3]['collided']} time={r[3]['time_to_goal_s']} "
                      f"h_true_min={r[3]['h_true_min']}")
    rows, ok = [], True
    for config_name in CONFIGS:
        for unknown in (False, True):
            runs = [r[3] for r in results if r[0] == config_name and r[2] == unknown]
            times = [s['time_to_goal_s'] for s in runs if s['reached_goal']]
            rows.append({'config': config_name, 'map': 'unknown' if unknown else 'known', 'runs': len(runs),
                         'reached': sum(s['reached_goal'] for s in runs),
                         'collisions': sum(s['collided'] for s in runs),
                         'min_clearance_m': min(s['min_clearance_m'] for s in runs),
                         'h_true_min': min(s['h_true_min'] for s in runs if s['h_true_min'] is not None),
                         'time_to_goal_s_median': float(np.median(times)) if times else None,
                         'filter_step_ms_p99': max(s['filter_step_ms']['p99'] for s in runs)})
        known, unknown = rows[-2], rows[-1]
        ratio = (unknown['time_to_goal_s_median'] or np.inf) / (known['time_to_goal_s_median'] or np.nan)
        unknown['time_ratio'] = ratio
        ok &= unknown['collisions'] == 0 and unknown['reached'] >= 0.9 * unknown['runs'] and ratio <= 1.5
    lines = [f'Produced by `make unknown` ({seeds} seeds per row; the same starts and goals known and unknown).', '',
             '| config | map | runs | reached | collisions | min clearance (m) | h_true_min | median time to goal (s) '
             '| unknown / known time | filter step p99, worst run (ms) |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        t = '-' if r['time_to_goal_s_median'] is None else f"{r['time_to_goal_s_median']:.1f}"
        ratio = f"{r['time_ratio']:.2f}" if 'time_ratio' in r else ''
        lines.append(f"| {r['config']} | {r['map']} | {r['runs']} | {r['reached']} | {r['collisions']} | "
                     f"{r['min_clearance_m']:.3f} | {r['h_true_min']:.3f} | {t} | {ratio} | "
                     f"{r['filter_step_ms_p99']:.2f} |")
    text = '\n'.join(lines) + '\n'
    write_table(args.out, 'unknown', text,
                {'rows': rows, 'runs': [dict(r[3], config=r[0], unknown=r[2]) for r in results]})
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
