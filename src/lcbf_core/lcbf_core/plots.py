"""Figures of a run: the path coloured by speed through the obstacles (Fig. 2, 4), and h over time (Fig. 5(c))."""
import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402


def _cube_faces(c, s):
    h = s / 2
    corners = np.array([[dx, dy, dz] for dx in (-h, h) for dy in (-h, h) for dz in (-h, h)]) + c
    idx = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [corners[list(f)] for f in idx]


def plot_trajectories(path, world, runs, title='', labels=None, moving=None):
    """runs: list of (positions (T, k), speeds (T,), start, goal). Saves a PNG at `path`.

    Paths are coloured by speed, or with labels (one per run) in one colour each with a legend.
    moving: the moving cubes' centres (T, N, k), drawn as orange tracks ending in a square.
    """
    k = world.k
    colours = plt.rcParams['axes.prop_cycle'].by_key()['color']
    fig = plt.figure(figsize=(7, 6))
    vmax = max([np.max(r[1]) for r in runs if len(r[1])] + [1e-6])
    if k == 2:
        ax = fig.add_subplot(111)
        for c, s in zip(world.centers, world.sizes):
            ax.add_patch(plt.Rectangle(c - s / 2, s, s, color='tab:blue', alpha=0.6))
        mappable = None
        for i, (pos, speed, start, goal) in enumerate(runs):
            if labels:
                ax.plot(pos[:, 0], pos[:, 1], color=colours[(i + 1) % len(colours)], lw=1.5, label=labels[i])
            else:
                seg = np.stack([pos[:-1], pos[1:]], axis=1)
                mappable = LineCollection(seg, cmap='viridis', norm=plt.Normalize(0, vmax))
                mappable.set_array(speed[:-1])
                ax.add_collection(mappable)
            ax.plot(*start, 'o', color='green')
            ax.plot(*goal, 's', color='red')
        ax.set_aspect('equal')
        ax.set_xlabel('x (m)')
        ax.set_ylabel('y (m)')
    else:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection
        ax = fig.add_subplot(111, projection='3d')
        faces = [f for c, s in zip(world.centers, world.sizes) for f in _cube_faces(c, s)]
        ax.add_collection3d(Poly3DCollection(faces, facecolor='tab:blue', alpha=0.12, edgecolor='none'))
        mappable = None
        for i, (pos, speed, start, goal) in enumerate(runs):
            if labels:
                ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=colours[(i + 1) % len(colours)], label=labels[i])
            else:
                mappable = ax.scatter(pos[::5, 0], pos[::5, 1], pos[::5, 2], c=speed[::5], cmap='viridis',
                                      s=2, vmin=0, vmax=vmax)
            ax.scatter(*start, color='green', s=30)
            ax.scatter(*goal, color='red', marker='s', s=30)
        ax.set_xlabel('x (m)')
        ax.set_ylabel('y (m)')
        ax.set_zlabel('z (m)')
    for track in ([] if moving is None or not len(moving) else np.swapaxes(moving, 0, 1)):
        ax.plot(*track.T, color='tab:orange', lw=1.0, alpha=0.8)
        ax.plot(*track[-1], 's', color='tab:orange', ms=5)
    if world.bounds is not None:
        lo, hi = world.bounds
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        if k == 3:
            ax.set_zlim(lo[2], hi[2])
    if mappable is not None:
        fig.colorbar(mappable, ax=ax, label='speed (m/s)', shrink=0.7)
    if labels:
        ax.legend(loc='upper left')
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_h(path, t, h, title='h of the active CBF', labels=None):
    """h over t; with labels, t and h are lists, one curve per label."""
    fig, ax = plt.subplots(figsize=(7, 3))
    for times, values, label in zip(*((t, h, labels) if labels else ([t], [h], [None]))):
        ax.plot(times, values, lw=1, label=label)
    if labels:
        ax.legend(loc='upper right', fontsize='small')
    ax.axhline(0.0, color='red', lw=0.8, ls='--')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('h_j(x)')
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
