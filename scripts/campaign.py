"""make campaign: is the robot safe beyond the paper's assumptions?  Seeded closed-loop lcbf-sim runs on
random maps of three densities in 2D and 3D, random start and goal joined by a route, both nominals,
in bands of measurement noise and delay, and of model error (the plant's constants off the filter's by up
to 10% or 20%, or gusts: lcbf-sim's --mismatch and --gust).

A band is (noise, delay, estimator): the estimator 'off' flies the measured state as it comes;
'predict' predicts it over the delay (compensate_delay); 'observer' also blends it with the model's
prediction (measurement_weight 0.3) and enforces the condition with a noise margin of 3 std. devs.
(noise_margin 3); 'learn' predicts with the unmodelled acceleration learnt from the measurements
(disturbance_observer 0.3 s).  The 30 ms / 0.02 band flies the first three on the same seeds, each
model-error band 'predict' and 'learn'.  Writes docs/results/campaign.md, .json and campaign.png; exits 1
unless there are 0 collisions in every band of noise and delay (the estimator off included) and in every
mismatch band flown with 'learn', h_true_min >= 0 in every noise-free run, and the 30 ms / 0.02 band's
worst h_true_min is 5x closer to zero with the observer than off.  The gusts, and the model-error bands
flown with 'predict' (the filter that believes its model), are measured, not gated.

--estimators E [E ...] flies only the bands of those estimators and keeps every other run of the
campaign.json already in --out (the runs are seeded: a band flown again flies the same flights).
"""
import json
import os
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lcbf_core.cli import simulate  # noqa: E402
from lcbf_core.maps import random_cubes  # noqa: E402
from lcbf_core.params import load_config  # noqa: E402
from lcbf_core.world import CubeWorld  # noqa: E402

from navigation import start_and_goal  # noqa: E402  (scripts/, beside this file)
from reproduce import campaign_arguments, fly_all, write_table  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# (config, map edge (m), cube counts: sparse, medium, dense); 2 m cubes as in Table I
WORLDS = [('planar_sim.yaml', 25.0, (20, 40, 60)), ('uav3d_sim.yaml', 30.0, (100, 200, 300))]
ESTIMATORS = {'off': dict(compensate_delay=False),
              'predict': dict(compensate_delay=True),
              'observer': dict(compensate_delay=True, measurement_weight=0.3, noise_margin=3.0),
              'learn': dict(compensate_delay=True, disturbance_observer=0.3)}
# (noise, delay (s), estimators, runs per estimator, mismatch, gust (m/s^2))
BANDS = [(0.0, 0.0, ('predict',), 80, 0.0, 0.0), (0.005, 0.01, ('observer',), 40, 0.0, 0.0),
         (0.02, 0.03, ('off', 'predict', 'observer'), 40, 0.0, 0.0), (0.05, 0.05, ('observer',), 60, 0.0, 0.0),
         (0.0, 0.0, ('predict', 'learn'), 40, 0.1, 0.0), (0.0, 0.0, ('predict', 'learn'), 40, 0.2, 0.0),
         (0.0, 0.0, ('predict', 'learn'), 40, 0.0, 0.5)]
DURATION = 90.0        # (s) longest flight
COMPARED = (0.02, 0.03)


def jobs(scale, only=None):
    """One job per (band, estimator, seed): the seed picks the world, density, nominal, map and route (only: these
    estimators' bands alone)."""
    out = []
    for noise, delay, estimators, runs, mismatch, gust in BANDS:
        for seed in range(max(2, int(round(runs * scale)))):
            for estimator in estimators:
                if only is None or estimator in only:
                    out.append((noise, delay, estimator, mismatch, gust, seed))
    return out


def band_of(run):
    """A run's band as its row names it: noise, delay (ms), estimator, mismatch, gust."""
    return run['noise'], round(run['delay'] * 1e3), run['estimator'], run['mismatch'], run['gust']


def one_run(job):
    noise, delay, estimator, mismatch, gust, seed = job
    config_name, edge, counts = WORLDS[seed % 2]
    count = counts[(seed // 2) % 3]
    nominal = ('path_following', 'bang_bang')[(seed // 6) % 2]
    config = load_config(os.path.join(ROOT, 'config', config_name))
    config['planner']['nominal'] = nominal
    config['safety_filter'].update(ESTIMATORS[estimator])
    k = 2 if edge == 25.0 else 3
    bounds = (np.zeros(k), np.full(k, edge))
    centers, sizes = random_cubes(count, 2.0, bounds, seed=1000 + seed)
    world = CubeWorld(centers, sizes, bounds=bounds)
    start, goal = start_and_goal(config, world, seed)
    _, result = simulate(config, world, start, goal, seed, noise=noise, delay=delay, duration=DURATION,
                         mismatch=mismatch, gust=gust)
    return dict(result.summary(), noise=noise, delay=delay, estimator=estimator, mismatch=mismatch, gust=gust,
                dims=k, cubes=count, nominal=nominal)


def band_rows(runs):
    rows = []
    for noise, delay, estimators, _, mismatch, gust in BANDS:
        for estimator in estimators:
            band = [r for r in runs if band_of(r) == (noise, round(delay * 1e3), estimator, mismatch, gust)]
            if not band:
                continue
            clearance = np.array([r['min_clearance_m'] for r in band])
            h_true = [r['h_true_min'] for r in band if r['h_true_min'] is not None]
            rows.append({'noise': noise, 'delay_ms': round(delay * 1e3), 'estimator': estimator, 'mismatch': mismatch,
                         'gust': gust, 'runs': len(band),
                         'collisions': sum(r['collided'] for r in band),
                         'reached': sum(r['reached_goal'] for r in band),
                         'h_true_min': min(h_true), 'h_true_negative_runs': sum(h < 0 for h in h_true),
                         'h_min': min(r['h_min'] for r in band if r['h_min'] is not None),
                         'clearance_p0': float(clearance.min()), 'clearance_p5': float(np.percentile(clearance, 5)),
                         'clearance_p50': float(np.median(clearance)),
                         'left_map': sum(r['left_map'] for r in band),
                         'fallback_steps': sum(r['fallback_steps'] for r in band),
                         'hold_limited_steps': sum(r['hold_limited_steps'] for r in band),
                         'steps': sum(r['steps'] for r in band)})
    return rows


def markdown(rows):
    lines = ['| noise | delay (ms) | estimator | mismatch | gust (m/s^2) | runs | collisions | reached | left map | '
             'worst h_true_min | runs with h_true < 0 | worst h_min (measured) | min clearance p0 / p5 / p50 (m) | '
             'hold_limited / fallback / all steps |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f"| {r['noise']} | {r['delay_ms']} | {r['estimator']} | {r['mismatch']:.0%} | {r['gust']} | "
                     f"{r['runs']} | {r['collisions']} | "
                     f"{r['reached']} | {r['left_map']} | {r['h_true_min']:.5f} | {r['h_true_negative_runs']} | "
                     f"{r['h_min']:.3f} | {r['clearance_p0']:.3f} / {r['clearance_p5']:.3f} / "
                     f"{r['clearance_p50']:.3f} | {r['hold_limited_steps']} / {r['fallback_steps']} / {r['steps']} |")
    return '\n'.join(lines) + '\n'


def figure(runs, rows, path):
    fig, ax = plt.subplots(figsize=(13, 5))
    labels = []
    for i, row in enumerate(rows):
        band = [r['h_true_min'] for r in runs if band_of(r) == (row['noise'], row['delay_ms'], row['estimator'],
                                                               row['mismatch'], row['gust'])
                and r['h_true_min'] is not None]
        jitter = np.random.default_rng(i).uniform(-0.15, 0.15, len(band))
        ax.plot(i + jitter, band, '.', alpha=0.6)
        error = f"\n{row['mismatch']:.0%} / {row['gust']}" if row['mismatch'] or row['gust'] else ''
        labels.append(f"{row['noise']} / {row['delay_ms']} ms\n{row['estimator']}{error}")
    ax.axhline(0.0, color='k', lw=0.8)
    ax.set_yscale('symlog', linthresh=1e-3)
    ax.set_xticks(range(len(rows)), labels, fontsize=7)
    ax.set_ylabel('h_true_min of a run (symlog)')
    ax.set_title('Least h of the active CBF at the true state, per run')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def verdict(rows, runs):
    """(ok, lines): the issue's acceptance figures."""
    gated = [r for r in rows if not (r['mismatch'] or r['gust'])]
    learnt = [r for r in rows if r['mismatch'] and r['estimator'] == 'learn']
    compared = {r['estimator']: r['h_true_min'] for r in gated if (r['noise'], r['delay_ms']) ==
                (COMPARED[0], round(COMPARED[1] * 1e3))}
    ratio = compared['off'] / compared['observer'] if compared['observer'] < 0 else float('inf')
    closer = f'{ratio:.1f}x closer to zero' if compared['observer'] < 0 else 'the observer stays at or above zero'
    noise_free = [r for r in runs if r['noise'] == 0 and r['delay'] == 0 and not (r['mismatch'] or r['gust'])]
    collisions = sum(r['collisions'] for r in gated)
    negative = sum(r['h_true_min'] is None or r['h_true_min'] < 0 for r in noise_free)
    model_error = {estimator: '; '.join(f"{r['mismatch']:.0%} mismatch, {r['gust']} m/s^2 gusts: {r['collisions']} "
                                        f"collisions in {r['runs']}, worst h_true_min {r['h_true_min']:.4f}"
                                        for r in rows if (r['mismatch'] or r['gust']) and r['estimator'] == estimator)
                   for estimator in ('predict', 'learn')}
    lines = [f'Collisions, every band of noise and delay (the estimator off included): {collisions}.',
             f'Noise-free, delay-free runs with h_true_min < 0: {negative} of {len(noise_free)}.',
             f"{COMPARED[0]} / {round(COMPARED[1] * 1e3)} ms band, worst h_true_min: off {compared['off']:.4f}, "
             f"predict {compared['predict']:.4f}, observer {compared['observer']:.4f}: {closer}.",
             f"Model error, the unmodelled acceleration learnt (disturbance_observer 0.3 s; the mismatches gated, the "
             f"gusts measured): {model_error['learn']}.",
             f"Model error, the filter that believes its model (measured, not gated): {model_error['predict']}."]
    learnt_collisions = sum(r['collisions'] for r in learnt)
    return collisions == 0 and learnt_collisions == 0 and bool(learnt) and negative == 0 and ratio >= 5.0, lines


def main():
    args = campaign_arguments(__doc__, lambda parser: parser.add_argument(
        '--estimators', nargs='+', choices=sorted(ESTIMATORS), help="fly only these estimators' bands"))
    todo = jobs(args.seeds / 20.0, args.estimators)
    runs = fly_all(one_run, todo, args.jobs, lambda r: f"noise {r['noise']} delay {r['delay']} {r['estimator']} "
                   f"mismatch {r['mismatch']} gust {r['gust']} seed {r['seed']} {r['dims']}D {r['nominal']}: "
                   f"goal={r['reached_goal']} collided={r['collided']} h_true_min={r['h_true_min']}")
    if args.estimators:
        path = os.path.join(args.out, 'campaign.json')
        if not os.path.exists(path):
            sys.exit(f'--estimators keeps the other runs of {path}, which is missing: run the whole campaign once')
        with open(path) as fh:
            runs += [r for r in json.load(fh)['runs'] if r['estimator'] not in args.estimators]
    return 0 if report(runs, args.out) else 1


def report(runs, out):
    """campaign.md, .json and .png of the runs in `out`; whether the verdict's gates hold."""
    rows = band_rows(runs)
    ok, lines = verdict(rows, runs)
    text = '\n'.join([f'Produced by `make campaign` ({len(runs)} runs, longest flight {DURATION:.0f} s; random maps '
                      f'of {WORLDS[0][2]} cubes in 2D and {WORLDS[1][2]} in 3D, 2 m cubes; both nominals).', '',
                      markdown(rows), *lines, '', '![h_true_min per run](campaign.png)']) + '\n'
    write_table(out, 'campaign', text, {'rows': rows, 'runs': sorted(runs, key=lambda r: (*band_of(r), r['seed']))})
    figure(runs, rows, os.path.join(out, 'campaign.png'))
    return ok


if __name__ == '__main__':
    sys.exit(main())
