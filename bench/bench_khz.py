"""Benchmark: the filter at 1 kHz, in the core (issue: every step inside its period).

lcbf-sim's demo flight (config/uav3d_sim.yaml, its start and goal, seed 0) twice: at the shipped
switch_period of 10 ms and at 1 ms (the planner's command_period with it).  Per run: the filter step's
p50 / p99 / max (state to command: lcbf-sim, as safety_filter, searches for the next switch once the
command is out), the p99 / max of the period's whole work (the step and that search), and the hold's dip,
how far the active CBF's h falls at the true state while an input is held (h at the step minus the least
h_true over its period).  The dip is first order in the period, so it should be 10x smaller at 1 ms; the
step must stay well inside the 1 ms period, its work inside it.  Each flight's step_budget is the shipped
one's share of its period (3 ms of 10 ms; 0.3 ms at 1 kHz).
"""
import os
import sys
import time

import numpy as np

from lcbf_core import cli
from lcbf_core.factory import truth_from
from lcbf_core.params import load_config

CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config', 'uav3d_sim.yaml')
PERIODS = (0.01, 0.001)


def fly(period):
    config = load_config(CONFIG)
    # The shipped step_budget's share of its period (3 ms of 10): at 1 kHz 0.3 ms, so a slab of new D(q) points
    # spreads over the next steps instead of one step taking a few periods.
    f = config['safety_filter']
    f['step_budget'] *= period / f['switch_period']
    f['switch_period'] = config['planner']['command_period'] = period
    start, goal = (np.array(v, float) for v in (config['sim_plant']['start'], config['lcbf_sim']['goal']))
    _, result = cli.simulate(config, truth_from(config), start, goal, 0)
    return result


def main():
    if hasattr(os, 'sched_setaffinity'):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    print('| switch period | steps | reached | collided | step p50 (ms) | p99 | max | work p99 (ms) | max | dip max | '
          'dip p99 | h_true_min |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|')
    runs = {}
    for period in PERIODS:
        t0 = time.perf_counter()
        r = runs[period] = fly(period)
        dips = r.h - r.h_true
        s = r.summary()
        print(f"| {period * 1e3:g} ms | {s['steps']} | {s['reached_goal']} | {s['collided']} | "
              f"{np.percentile(r.step_ms, 50):.3f} | {np.percentile(r.step_ms, 99):.3f} | {r.step_ms.max():.3f} | "
              f"{np.percentile(r.work_ms, 99):.3f} | {r.work_ms.max():.3f} | "
              f"{np.nanmax(dips):.5f} | {np.nanpercentile(dips, 99):.5f} | {s['h_true_min']} |"
              f"  ({time.perf_counter() - t0:.0f} s)")
    slow, fast = (runs[p] for p in PERIODS)
    ratio = np.nanmax(slow.h - slow.h_true) / np.nanmax(fast.h - fast.h_true)
    p99, work = np.percentile(fast.step_ms, 99), np.percentile(fast.work_ms, 99)
    checks = [
        ('1 kHz: both flights reach the goal with no collision and h_true_min >= 0',
         all(r.reached_goal and not r.collided and np.nanmin(r.h_true) >= 0 for r in runs.values())),
        (f'1 kHz: the hold dip 10x smaller than at 10 ms (got {ratio:.2f}x)', ratio >= 10.0),
        (f'1 kHz: step p99 <= 0.5 ms (got {p99:.3f} ms)', p99 <= 0.5),
        (f'1 kHz: the step and the search after it p99 <= 1 ms, the period (got {work:.3f} ms)', work <= 1.0),
    ]
    for text, ok in checks:
        print(f'{"PASS" if ok else "FAIL"}  {text}')
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == '__main__':
    sys.exit(main())
