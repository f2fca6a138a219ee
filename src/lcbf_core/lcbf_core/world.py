"""Axis-aligned cube obstacles with a uniform-grid spatial index, and the YAML map format."""
import functools
import itertools

import numpy as np
from scipy.spatial import cKDTree


def cube_gaps(delta, half):
    """Per-axis gap from a point to an axis-aligned cube, max(|delta| - half, 0) (broadcasting): delta is
    centre - point (..., k), half the half-edge.  Its norm is the Euclidean distance (0 inside)."""
    return np.maximum(np.abs(delta) - half, 0.0)


class CubeWorld:
    """N cubes in k = 2 or 3 dimensions: centres (N, k) and edge lengths (N,), in metres.  walls: the
    bounds are obstacles too (the floor, the ceiling, the room's walls), for D(q) and collisions.

    A uniform grid over the cubes makes `query_box` cost depend on the number of
    cubes near the box, not on N: every (cell, cube) pair, sorted by cell, is
    built with numpy (100 000 cubes in milliseconds) and searched by bisection.
    """

    def __init__(self, centers, sizes, bounds=None, frame_id='map', cell_size=None, walls=False):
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
        if walls and self.bounds is None:
            raise ValueError('walls need bounds')
        self.walls = bool(walls)
        self.moving = None          # a map file's cubes with a velocity (maps.parse_map), apart from these
        self.cell_size = float(cell_size) if cell_size else max(2.0 * sizes.max(initial=0.0), 1.0)
        half = sizes[:, None] / 2
        lo = np.floor((centers - half) / self.cell_size).astype(np.int64)
        spans = np.floor((centers + half) / self.cell_size).astype(np.int64) - lo + 1
        cells, owners = [np.zeros((0, self.k), np.int64)], [np.zeros(0, np.int64)]
        for offset in itertools.product(*(range(int(m)) for m in spans.max(axis=0, initial=1))):
            inside = np.all(np.array(offset) < spans, axis=1)
            cells.append(lo[inside] + offset)
            owners.append(np.nonzero(inside)[0])
        cells, owners = np.concatenate(cells), np.concatenate(owners)
        self._cell_lo = cells.min(axis=0) if len(cells) else np.zeros(self.k, np.int64)
        self._cell_dims = (cells.max(axis=0) - self._cell_lo + 1) if len(cells) else np.ones(self.k, np.int64)
        keys = np.ravel_multi_index((cells - self._cell_lo).T, self._cell_dims) if len(cells) else owners
        order = np.argsort(keys, kind='stable')
        self._keys, self._owners = keys[order], owners[order]

    def __len__(self):
        return len(self.sizes)

    @functools.cached_property
    def centre_tree(self):
        """A k-d tree of the centres (None without cubes), built on first use: D(q) asks it which cubes
        lie within a radius of each point, where a box query over a batch of points returns every cube
        near any of them (hundreds in a voxel map)."""
        return cKDTree(self.centers) if len(self.sizes) else None

    def with_walls(self, walls=True):
        """This world with its bounds as walls (or not); the same cubes and index."""
        if walls == self.walls:
            return self
        if walls and self.bounds is None:
            raise ValueError('walls need bounds')
        out = object.__new__(CubeWorld)
        out.__dict__.update(self.__dict__)
        out.walls = bool(walls)
        return out

    def wall_distance(self, points):
        """Distance (P,) from each point (P, k) to the nearest face of the bounds (negative outside)."""
        points = np.atleast_2d(np.asarray(points, float))
        lo, hi = self.bounds
        return np.minimum(points - lo, hi - points).min(axis=1)

    def keys(self, start=0, stop=None):
        """Hashable identity of each cube (centre and size) of start:stop, for diffing two maps."""
        rows = np.column_stack([self.centers[start:stop], self.sizes[start:stop]])
        return list(map(tuple, np.round(rows, 9).tolist()))

    def query_box(self, lo, hi, margin=0.0) -> np.ndarray:
        """Indices of the cubes that intersect the box [lo - margin, hi + margin] (k,)."""
        lo = np.asarray(lo, float) - margin
        hi = np.asarray(hi, float) + margin
        c_lo = np.floor(lo / self.cell_size).astype(int)
        c_hi = np.floor(hi / self.cell_size).astype(int)
        c_lo = np.maximum(c_lo, self._cell_lo)
        c_hi = np.minimum(c_hi, self._cell_lo + self._cell_dims - 1)
        if np.any(c_hi < c_lo):
            return np.zeros(0, dtype=int)
        n_cells = int(np.prod(c_hi - c_lo + 1))
        if n_cells >= len(self.sizes):
            candidates = np.arange(len(self.sizes))
        else:
            grid = np.meshgrid(*(np.arange(a, b + 1) for a, b in zip(c_lo, c_hi)), indexing='ij')
            keys = np.ravel_multi_index([g.ravel() - o for g, o in zip(grid, self._cell_lo)], self._cell_dims)
            starts = np.searchsorted(self._keys, keys, 'left')
            stops = np.searchsorted(self._keys, keys, 'right')
            if not np.any(stops > starts):
                return np.zeros(0, dtype=int)
            candidates = np.unique(np.concatenate([self._owners[a:b] for a, b in zip(starts, stops) if b > a]))
        half = self.sizes[candidates, None] / 2
        c = self.centers[candidates]
        hit = np.all((c - half <= hi) & (c + half >= lo), axis=1)
        return candidates[hit]

    def distance(self, points, max_range=None) -> np.ndarray:
        """Euclidean distance (P,) from each point (P, k) to the nearest cube, or face of the bounds when
        they are walls (0 inside a cube, negative outside walls).

        With max_range, only the cubes within max_range of the points' bounding box are examined (one
        query of the spatial index: meant for points close together, as one tick's path) and farther
        answers are capped at max_range.
        """
        points = np.atleast_2d(np.asarray(points, float))
        if max_range is None:
            d = self._distance_to(points, np.arange(len(self.sizes)))
        else:
            near = self.query_box(points.min(axis=0), points.max(axis=0), max_range)
            d = np.minimum(max_range, self._distance_to(points, near))
        return np.minimum(d, self.wall_distance(points)) if self.walls else d

    def _distance_to(self, points, idx):
        if len(idx) == 0:
            return np.full(len(points), np.inf)
        gap = cube_gaps(points[:, None, :] - self.centers[idx][None], self.sizes[idx][None, :, None] / 2)
        return np.linalg.norm(gap, axis=2).min(axis=1)

    def nearest_points(self, p, radius):
        """(indices (J,), nearest points (J, k), distances (J,)) of the cubes within `radius` of point p (k,)."""
        idx = self.query_box(p, p, radius)
        c, half = self.centers[idx], self.sizes[idx, None] / 2
        nearest = np.clip(p, c - half, c + half)
        dist = np.linalg.norm(p - nearest, axis=1)
        keep = dist <= radius
        return idx[keep], nearest[keep], dist[keep]
