"""Where the moving cubes go while the robot could be there, and a way out of it (docs/moving.md)."""
import math

import numpy as np

from .route import segment_free


def arrival(distance, pace, horizon, stay=False):
    """(earliest, latest) times (s) a robot is at points `distance` m away, for pace = (slow, fast, lag): it flies
    between slow and fast m/s once it is going, and takes up to lag s to get going (to turn, to speed up); the
    latest cut at `horizon` (stay: it stays there once it gets there, so the horizon)."""
    distance = np.asarray(distance, float)
    slow, fast, lag = pace
    latest = np.full(distance.shape, float(horizon)) if stay else np.minimum(distance / slow + lag, horizon)
    return distance / fast, latest


def swept_cells(grid, moving, position, pace, duration, inflation, stay=False):
    """Mask (grid.shape) of the cells whose centres a moving cube, grown by `inflation`, sweeps while a robot
    at `position` could be there (arrival; moving.MovingCubes.swept), within `duration` s; tested over each
    cube's bounding box of its sweep only."""
    mask = np.zeros(grid.shape, bool)
    for i in range(len(moving)):
        c, v, r = moving.centers[i], moving.velocities[i], moving.sizes[i] / 2 + inflation
        lo = np.minimum(c, c + v * duration) - r
        hi = np.maximum(c, c + v * duration) + r
        lo = np.maximum(np.ceil((lo - grid.origin) / grid.cell - 0.5), 0).astype(int)
        hi = np.minimum(np.floor((hi - grid.origin) / grid.cell - 0.5), np.array(grid.shape) - 1).astype(int)
        if np.any(hi < lo):
            continue
        index = tuple(slice(a, b + 1) for a, b in zip(lo, hi))
        centres = grid.origin + (np.indices(tuple(hi - lo + 1)).reshape(len(lo), -1).T + lo + 0.5) * grid.cell
        window = arrival(np.linalg.norm(centres - position, axis=1), pace, duration, stay)
        hit = moving.subset([i]).swept(centres, *window, inflation)
        mask[index] |= hit.reshape(tuple(hi - lo + 1))
    return mask


def flight_clear(moving, a, b, pace, horizon, radius):
    """Whether a robot flying straight from a to b (m) at pace (arrival; once going: no lag, which the sweeps of
    where it goes have) meets no moving cube grown by `radius` on the way (sampled every 10 cm)."""
    length = float(np.linalg.norm(b - a))
    d = np.linspace(0.0, length, max(2, int(math.ceil(length / 0.1)) + 1))
    points = a + d[:, None] * ((b - a) / length if length > 0 else 0.0)
    return not moving.swept(points, *arrival(d, (pace[0], pace[1], 0.0), horizon), radius).any()


def way_out(grid, static, moving, position, near, pace, horizon, radius, reach):
    """The free cell of `grid` (the sweeps blocked) nearest `near` and within `reach` m of it that a straight
    flight from `position` reaches with no static cube in the way (on `static`, the grid without the sweeps;
    leaving) and no moving cube met (flight_clear); None if none.  Nearest alone could lie across the cube,
    behind it (its sweep ends there), and the way there through it."""
    lo, hi = grid.cell_of(near - reach), grid.cell_of(near + reach)
    cells = np.indices(tuple(np.array(hi) - lo + 1)).reshape(len(lo), -1).T + lo
    centres = grid.origin + (cells + 0.5) * grid.cell
    distance = np.linalg.norm(centres - near, axis=1)
    keep = (distance <= reach) & ~grid.blocked[tuple(cells.T)]
    for i in np.flatnonzero(keep)[np.argsort(distance[keep], kind='stable')]:
        if segment_free(static, position, centres[i], leaving=True) and \
                flight_clear(moving, position, centres[i], pace, horizon, radius):
            return tuple(int(v) for v in cells[i])
    return None
