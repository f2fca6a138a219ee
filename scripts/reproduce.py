"""make reproduce: the paper's experiments (Fig. 2, 3, 4) over many seeds, into docs/results/.

Fig. 2: the planar two-rotor between several start and goal pairs (lcbf).
Fig. 3: lcbf against the baseline CBF-QP and the APF-CBF-QP, same starts, goals and seeds.
Fig. 4: the 10-state quadrotor in two cluttered 30 m maps.
Each row of the table aggregates every seed of one experiment.  The planar nominal (21) has no
random term, so there the seed draws measurement noise (PLANAR_NOISE, in m and m/s) instead;
the quadrotor's seed draws the delta of (25) and no noise is added.  Every run uses the paper's
bang-bang nominal (21), (25) without our progress monitor, and the paper's CBF condition (18) without
our condition over the hold: the default path-following nominal is measured by scripts/navigation.py,
the filter's additions by scripts/campaign.py.
"""
import argparse
import json
import os
import sys
from multiprocessing import Pool

import numpy as np

from lcbf_core.cli import simulate
from lcbf_core.maps import load_map
from lcbf_core.params import load_config
from lcbf_core.plots import plot_h, plot_trajectories

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLANAR, UAV = os.path.join(ROOT, 'config/planar_sim.yaml'), os.path.join(ROOT, 'config/uav3d_sim.yaml')
MAPS = os.path.join(ROOT, 'config/maps')
PLANAR_NOISE = 0.005

# (experiment, figure, config, map, method, start, goal)
EXPERIMENTS = [
    ('fig2_pair1', 'fig2', PLANAR, 'planar_cluttered.yaml', 'lcbf', (2, 2), (22, 22)),
    ('fig2_pair2', 'fig2', PLANAR, 'planar_cluttered.yaml', 'lcbf', (2, 22), (22, 2)),
    ('fig2_pair3', 'fig2', PLANAR, 'planar_cluttered.yaml', 'lcbf', (2, 12), (22, 12)),
    ('fig2_pair4', 'fig2', PLANAR, 'planar_cluttered.yaml', 'lcbf', (12, 2), (12, 22)),
    ('fig3_lcbf', 'fig3', PLANAR, 'planar_cluttered.yaml', 'lcbf', (2, 2), (22, 22)),
    ('fig3_cbf_qp', 'fig3', PLANAR, 'planar_cluttered.yaml', 'cbf_qp', (2, 2), (22, 22)),
    ('fig3_apf_cbf_qp', 'fig3', PLANAR, 'planar_cluttered.yaml', 'apf_cbf_qp', (2, 2), (22, 22)),
    ('fig4_map_a', 'fig4a', UAV, 'uav3d_cluttered_a.yaml', 'lcbf', (2, 2, 2), (27, 27, 27)),
    ('fig4_map_b', 'fig4b', UAV, 'uav3d_cluttered_b.yaml', 'lcbf', (2, 27, 2), (27, 2, 27)),
]


def one_run(job):
    name, _, config_path, map_name, method, start, goal, seed = job
    config = load_config(config_path)
    config['planner'].update(nominal='bang_bang', stall_time=0.0)      # the paper's nominal, as the paper flew it
    config['safety_filter']['enforce_over_hold'] = False                # and the paper's (18), at the instant only
    world = load_map(os.path.join(MAPS, map_name))
    noise = PLANAR_NOISE if world.k == 2 else 0.0
    # ahead=False: each switch searches in its own step, Algorithm 1's order, and its time is in the step's
    model, result = simulate(config, world, np.array(start, float), np.array(goal, float), seed, method,
                             noise=noise, ahead=False)
    pos = result.x[:, list(model.position_index)]
    vel = result.x[:, [i + 1 for i in model.position_index]]
    return name, seed, result.summary(), result.step_ms, (pos, np.linalg.norm(vel, axis=1)), (result.t, result.h)


def table_rows(results):
    rows = []
    for name, *_ in EXPERIMENTS:
        runs = [r for r in results if r[0] == name]
        if not runs:
            continue
        summaries = [r[2] for r in runs]
        ms = np.concatenate([r[3] for r in runs])
        times = [s['time_to_goal_s'] for s in summaries if s['reached_goal']]
        rows.append({
            'experiment': name, 'method': summaries[0]['method'], 'runs': len(runs),
            'success_rate': float(np.mean([s['reached_goal'] for s in summaries])),
            'collisions': int(sum(s['collided'] for s in summaries)),
            'left_map': int(sum(s['left_map'] for s in summaries)),
            'min_clearance_m': float(min(s['min_clearance_m'] for s in summaries)),
            'h_min': float(min(s['h_min'] for s in summaries if s['h_min'] is not None)),
            'time_to_goal_s_median': float(np.median(times)) if times else None,
            'step_ms_p50': float(np.percentile(ms, 50)), 'step_ms_p99': float(np.percentile(ms, 99)),
            'fallback_steps': int(sum(s['fallback_steps'] for s in summaries)),
            'steps': int(sum(s['steps'] for s in summaries)),
        })
    return rows


def markdown(rows):
    lines = ['| experiment | method | runs | success | collisions | left map | min clearance (m) | h_min | '
             'median time to goal (s) | step p50 (ms) | step p99 (ms) | fallback steps |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        t = '-' if r['time_to_goal_s_median'] is None else f"{r['time_to_goal_s_median']:.1f}"
        lines.append(f"| {r['experiment']} | {r['method']} | {r['runs']} | {r['success_rate'] * 100:.0f}% | "
                     f"{r['collisions']} | {r['left_map']} | {r['min_clearance_m']:.3f} | {r['h_min']:.3f} | {t} | "
                     f"{r['step_ms_p50']:.3f} | {r['step_ms_p99']:.3f} | {r['fallback_steps']} / {r['steps']} |")
    return '\n'.join(lines) + '\n'


def figures(results, out):
    for figure in sorted({e[1] for e in EXPERIMENTS}):
        exps = [e for e in EXPERIMENTS if e[1] == figure]
        world = load_map(os.path.join(MAPS, exps[0][3]))
        runs, labels = [], []
        for name, _, _, _, method, start, goal in exps:
            first = min((r for r in results if r[0] == name), key=lambda r: r[1], default=None)
            if first is not None:
                runs.append((*first[4], np.array(start), np.array(goal)))
                labels.append(method)
        plot_trajectories(os.path.join(out, f'{figure}.png'), world, runs, title=f'{figure} (seed 0 of each)',
                          labels=labels if figure == 'fig3' else None)
    h_run = min((r for r in results if r[0] == 'fig4_map_a'), key=lambda r: r[1], default=None)
    if h_run is not None:
        plot_h(os.path.join(out, 'fig5c_h.png'), *h_run[5], title='h of the active CBF, fig4_map_a seed 0')


def fly_all(function, jobs, processes, describe):
    """function over jobs on `processes` cores (this one and the other campaigns of scripts/), printing
    [i/n] describe(result) as each ends; returns the results, in the order they ended."""
    results = []
    with Pool(processes) as pool:
        for i, r in enumerate(pool.imap_unordered(function, jobs), 1):
            results.append(r)
            print(f'[{i}/{len(jobs)}] {describe(r)}', flush=True)
    return results


def write_table(out, name, text, data, indent=1):
    """<out>/<name>.md (the table's text, also printed) and <out>/<name>.json (data) of a long run."""
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, f'{name}.md'), 'w') as fh:
        fh.write(text)
    with open(os.path.join(out, f'{name}.json'), 'w') as fh:
        json.dump(data, fh, indent=indent)
    print(text)


def campaign_arguments(doc, more=None):
    """--seeds, --out and --jobs of a seeded campaign (this one and scripts/navigation.py); more(parser) adds a
    campaign's own."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--out', default=os.path.join(ROOT, 'docs/results'))
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    if more is not None:
        more(parser)
    return parser.parse_args()


def main():
    args = campaign_arguments(__doc__)
    os.makedirs(args.out, exist_ok=True)
    jobs = [(*e, seed) for e in EXPERIMENTS for seed in range(args.seeds)]
    results = fly_all(one_run, jobs, args.jobs, lambda r: f'{r[0]} seed {r[1]}: goal={r[2]["reached_goal"]} '
                      f'collided={r[2]["collided"]} clearance={r[2]["min_clearance_m"]:.3f}')
    rows = table_rows(results)
    with open(os.path.join(args.out, 'results.json'), 'w') as fh:
        json.dump(rows, fh, indent=2)
    with open(os.path.join(args.out, 'results.md'), 'w') as fh:
        fh.write(f'Produced by `make reproduce` ({args.seeds} seeds per experiment).\n\n' + markdown(rows))
    figures(results, args.out)
    print(markdown(rows))
    lcbf = [r for r in results if r[2]['method'] == 'lcbf']
    collisions = sum(r[2]['collided'] for r in lcbf)
    uav = [r for r in lcbf if r[0].startswith('fig4')]
    success_3d = np.mean([r[2]['reached_goal'] for r in uav]) if uav else 0.0
    print(f'lcbf collisions: {collisions}; 3D success rate: {success_3d * 100:.0f}%')
    return 0 if collisions == 0 and success_3d >= 0.95 else 1


if __name__ == '__main__':
    sys.exit(main())
