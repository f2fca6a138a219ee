"""The files a run leaves: summary.json, trajectory.csv, trajectory.png, h.png."""
import csv
import json
import os

import numpy as np

from .plots import plot_h, plot_trajectories


def write_run(out_dir, model, world, result, start, goal, title=''):
    """Write the four outputs of a ScenarioResult into out_dir; returns the summary dict."""
    os.makedirs(out_dir, exist_ok=True)
    summary = result.summary()
    with open(os.path.join(out_dir, 'summary.json'), 'w') as fh:
        json.dump(summary, fh, indent=2)
    with open(os.path.join(out_dir, 'trajectory.csv'), 'w', newline='') as fh:
        writer = csv.writer(fh)
        q_names = [f'q_{c}' for c in 'xyz'[:model.k]]
        writer.writerow(['t', *model.state_names, *model.input_names,
                         *[f'{n}_nom' for n in model.input_names], 'h', 'status', *q_names])
        for i in range(len(result.t)):
            writer.writerow([f'{result.t[i]:.3f}', *np.round(result.x[i], 6), *np.round(result.u[i], 6),
                             *np.round(result.u_nom[i], 6), f'{result.h[i]:.6f}', result.status[i],
                             *np.round(result.q[i], 3)])
    pos = result.x[:, list(model.position_index)] if len(result.t) else np.zeros((0, model.k))
    vel = result.x[:, [i + 1 for i in model.position_index]] if len(result.t) else np.zeros((0, model.k))
    plot_trajectories(os.path.join(out_dir, 'trajectory.png'), world,
                      [(pos, np.linalg.norm(vel, axis=1), start, goal)], title, moving=result.moving)
    plot_h(os.path.join(out_dir, 'h.png'), result.t, result.h)
    return summary
