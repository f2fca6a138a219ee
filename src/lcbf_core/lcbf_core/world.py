"""Axis-aligned cube obstacles with a uniform-grid spatial index, and the YAML map format."""
import itertools
from collections import defaultdict

import numpy as np


class CubeWorld:
    """N cubes in k = 2 or 3 dimensions: centres (N, k) and edge lengths (N,), in metres.

    A uniform hash grid over the cubes makes `query_box` cost depend on the
    number of cubes near the box, not on N.
    """

    def __init__(self, centers, sizes, bounds=None, frame_id='map', cell_size=None):
        centers = np.asarray(centers, dtype=float)
        sizes = np.asarray(sizes, dtype=float).reshape(-1)
        if centers.size == 0:
            k = 3 if bounds is None else len(bounds[0])
            centers = centers.reshape(0, k)
        if centers.ndim != 2 or centers.shape[1] not in (2, 3):
            raise ValueError(f'centers must be (N, 2) or (N, 3), got shape {centers.shape}')
        if sizes.shape != (centers.shape[0],):
            raise ValueError(f'sizes must be ({centers.shape[0]},), got shape {sizes.shape}')
        if not (np.all(np.isfinite(centers)) and np.all(np.isfinite(sizes))):
            raise ValueError('centers and sizes must be finite')
        if np.any(sizes <= 0):
            raise ValueError(f'sizes must be positive, got {sizes[sizes <= 0][0]}')
        self.centers, self.sizes = centers, sizes
        self.k = centers.shape[1]
        self.frame_id = frame_id
        self.bounds = None if bounds is None else (np.asarray(bounds[0], float), np.asarray(bounds[1], float))
        self.cell_size = float(cell_size) if cell_size else max(2.0 * sizes.max(initial=0.0), 1.0)
        self._grid = defaultdict(list)
        half = sizes[:, None] / 2
        lo = np.floor((centers - half) / self.cell_size).astype(int)
        hi = np.floor((centers + half) / self.cell_size).astype(int)
        for i in range(len(sizes)):
            for cell in itertools.product(*(range(a, b + 1) for a, b in zip(lo[i], hi[i]))):
                self._grid[cell].append(i)

    def __len__(self):
        return len(self.sizes)

    @classmethod
    def from_yaml(cls, path):
        from .maps import load_map
        return load_map(path)

    def keys(self):
        """Hashable identity of each cube (centre and size), for diffing two maps."""
        return [tuple(np.round(c, 9)) + (round(float(s), 9),) for c, s in zip(self.centers, self.sizes)]

    def query_box(self, lo, hi, margin=0.0) -> np.ndarray:
        """Indices of the cubes that intersect the box [lo - margin, hi + margin] (k,)."""
        lo = np.asarray(lo, float) - margin
        hi = np.asarray(hi, float) + margin
        c_lo = np.floor(lo / self.cell_size).astype(int)
        c_hi = np.floor(hi / self.cell_size).astype(int)
        n_cells = int(np.prod(c_hi - c_lo + 1))
        if n_cells >= len(self.sizes):
            candidates = np.arange(len(self.sizes))
        else:
            found = [self._grid[c] for c in itertools.product(*(range(a, b + 1) for a, b in zip(c_lo, c_hi)))
                     if c in self._grid]
            if not found:
                return np.zeros(0, dtype=int)
            candidates = np.unique(np.concatenate(found)).astype(int)
        half = self.sizes[candidates, None] / 2
        c = self.centers[candidates]
        hit = np.all((c - half <= hi) & (c + half >= lo), axis=1)
        return candidates[hit]

    def distance(self, points, max_range=None) -> np.ndarray:
        """Euclidean distance (P,) from each point (P, k) to the nearest cube (0 inside).

        With max_range, only cubes within max_range of each point are examined
        (through the spatial index) and farther answers are capped at max_range.
        """
        points = np.atleast_2d(np.asarray(points, float))
        if max_range is None:
            return self._distance_to(points, np.arange(len(self.sizes)))
        return np.array([min(max_range, self._distance_to(p[None], self.query_box(p, p, max_range))[0])
                         for p in points])

    def _distance_to(self, points, idx):
        if len(idx) == 0:
            return np.full(len(points), np.inf)
        gap = np.abs(points[:, None, :] - self.centers[idx][None]) - self.sizes[idx][None, :, None] / 2
        return np.linalg.norm(np.maximum(gap, 0.0), axis=2).min(axis=1)
