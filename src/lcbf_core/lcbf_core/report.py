"""The files a run leaves: summary.json, trajectory.csv, trajectory.png, h.png."""
import csv
import json
import os

import numpy as np

from .plots import plot_h, plot_trajectories


def write_run(out_dir, model, world, result, start, goal, title=''):
    """Write the four outputs of a ScenarioResult into out_dir; returns the summary dict."""
    return _write(out_dir, model, world, result.summary(), [result], [start], [goal], title, result.moving)


def write_swarm(out_dir, model, world, result, starts, goals, title=''):
    """The same four of a swarm.SwarmResult: trajectory.csv gains a first column `robot` and holds every robot's
    rows, the plot every robot's track (one colour each) and h.png every robot's h."""
    return _write(out_dir, model, world, result.summary(), result.robots, starts, goals, title, robots=True)


def _write(out_dir, model, world, summary, results, starts, goals, title, moving=None, robots=False):
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, 'summary.json'), 'w') as fh:
        json.dump(summary, fh, indent=2)
    with open(os.path.join(out_dir, 'trajectory.csv'), 'w', newline='') as fh:
        writer = csv.writer(fh)
        q_names = [f'q_{c}' for c in 'xyz'[:model.k]]
        writer.writerow(['robot'] * robots + ['t', *model.state_names, *model.input_names,
                                              *[f'{n}_nom' for n in model.input_names], 'h', 'status', *q_names])
        for robot, result in enumerate(results):
            for i in range(len(result.t)):
                writer.writerow([robot] * robots + [
                    f'{result.t[i]:.3f}', *np.round(result.x[i], 6), *np.round(result.u[i], 6),
                    *np.round(result.u_nom[i], 6), f'{result.h[i]:.6f}', result.status[i], *np.round(result.q[i], 3)])
    tracks = []
    for result, start, goal in zip(results, starts, goals):
        pos = result.x[:, list(model.position_index)] if len(result.t) else np.zeros((0, model.k))
        vel = result.x[:, [i + 1 for i in model.position_index]] if len(result.t) else np.zeros((0, model.k))
        tracks.append((pos, np.linalg.norm(vel, axis=1), start, goal))
    labels = [f'robot {i}' for i in range(len(results))] if robots else None
    plot_trajectories(os.path.join(out_dir, 'trajectory.png'), world, tracks, title, labels=labels, moving=moving)
    if robots:
        plot_h(os.path.join(out_dir, 'h.png'), [r.t for r in results], [r.h for r in results], labels=labels)
    else:
        plot_h(os.path.join(out_dir, 'h.png'), results[0].t, results[0].h)
    return summary
