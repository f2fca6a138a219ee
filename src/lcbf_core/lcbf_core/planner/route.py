"""Routes as polylines: line of sight over the grid, the shortcut of a cell route, and arc length along it."""
import math

import numpy as np


def segment_free(grid, a, b, leaving=False):
    """True when every point of the segment a-b (m), sampled at a quarter cell, lies in a free cell.

    leaving: the blocked cells at a's end do not count (a robot already there, within the clearance of a
    cube a sensor has just shown, moves out along the segment); once a free cell is reached, it must stay free."""
    steps = max(1, int(math.ceil(4 * np.linalg.norm(b - a) / grid.cell)))
    points = a + np.linspace(0.0, 1.0, steps + 1)[:, None] * (b - a)
    cells = np.clip(np.floor((points - grid.origin) / grid.cell).astype(int), 0, np.array(grid.shape) - 1)
    blocked = grid.blocked[tuple(cells.T)]
    if leaving:
        blocked = blocked[np.argmin(blocked):] if not blocked.all() else blocked[:0]
    return not blocked.any()


def segment_clear(world, a, b, radius, step=0.05):
    """True when every point of the segment a-b (m) keeps `radius` from the cubes of `world`, exactly (not cell by
    cell): sampled at `step` with step / 2 more (no point between two samples is nearer than that), the samples
    at a's end within it not counted while each is farther than the one before (a robot already there moves
    out along the segment, not past the cube)."""
    steps = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
    points = a + np.linspace(0.0, 1.0, steps + 1)[:, None] * (b - a)
    d = world.distance(points, max_range=radius + step)
    near = d <= radius + step / 2
    leaving = near & np.r_[True, np.diff(d) > 0]
    return not near[np.argmin(leaving) if not leaving.all() else len(d):].any()


def segments_free(grid, a, ends):
    """segment_free(grid, a, b, leaving=True) for each b of ends (E, k), at once: the same samples (np.linspace's
    own arithmetic, i * (1 / steps) and the end exactly), so the same cells."""
    steps = np.maximum(1, np.ceil(4 * np.linalg.norm(ends - a, axis=1) / grid.cell).astype(int))
    counts = steps + 1
    first = np.cumsum(counts) - counts                                    # each segment's first sample
    segment = np.repeat(np.arange(len(ends)), counts)
    i = np.arange(counts.sum()) - first[segment]
    t = i * (1.0 / steps)[segment]
    t[first + steps] = 1.0
    points = a + t[:, None] * (ends[segment] - a)
    cells = np.clip(np.floor((points - grid.origin) / grid.cell).astype(int), 0, np.array(grid.shape) - 1)
    blocked = grid.blocked[tuple(cells.T)]
    # leaving: a blocked sample counts once a free one came before it in its segment (none free: all pass)
    free_so_far = np.cumsum(~blocked)
    before = free_so_far[first] - (~blocked[first])                     # free samples before each segment
    seen_free = free_so_far - before[segment] > 0
    return np.add.reduceat(blocked & seen_free, first) == 0


def shortcut(grid, points):
    """The route through `points` (M, k) with every corner dropped that a free straight line can skip
    (greedy line of sight from each kept point): close to the shortest free polyline."""
    kept, i = [0], 0
    while i < len(points) - 1:
        j = i + 1
        while j + 1 < len(points) and segment_free(grid, points[i], points[j + 1]):
            j += 1
        kept.append(j)
        i = j
    return points[kept]


class Route:
    """A polyline (M, k) with arc length: the nearest point's arc length and the point at an arc length."""

    def __init__(self, points):
        self.points = np.asarray(points, float)
        self.seg = np.diff(self.points, axis=0)
        self.seg_len = np.linalg.norm(self.seg, axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length = float(self.s[-1])

    def project(self, p):
        """(arc length of the point of the route nearest p, its distance from p)."""
        if len(self.seg) == 0:
            return 0.0, float(np.linalg.norm(p - self.points[0]))
        w = np.clip(np.einsum('ij,ij->i', p - self.points[:-1], self.seg) / np.maximum(self.seg_len ** 2, 1e-12),
                    0.0, 1.0)
        d = np.linalg.norm(self.points[:-1] + w[:, None] * self.seg - p, axis=1)
        i = int(np.argmin(d))
        return float(self.s[i] + w[i] * self.seg_len[i]), float(d[i])

    def at(self, s):
        """The point at arc length s (clipped to the route)."""
        s = min(max(s, 0.0), self.length)
        i = min(int(np.searchsorted(self.s, s, 'right')) - 1, len(self.seg) - 1)
        if i < 0:
            return self.points[0].copy()
        return self.points[i] + (s - self.s[i]) / max(self.seg_len[i], 1e-12) * self.seg[i]

    def at_each(self, s):
        """at() for each arc length of s (E,), at once: (E, k)."""
        s = np.minimum(np.maximum(s, 0.0), self.length)
        if len(self.seg) == 0:
            return np.repeat(self.points[:1], len(s), axis=0)
        i = np.minimum(np.searchsorted(self.s, s, 'right') - 1, len(self.seg) - 1)
        return self.points[i] + ((s - self.s[i]) / np.maximum(self.seg_len[i], 1e-12))[:, None] * self.seg[i]
