"""D(q) = min(b, min_obs m(q_obs - q)) - eps, eq. (11), cached per lattice point; with the bounds as
walls (CubeWorld.walls) their margin (margin.wall_margin) enters the min too.

D depends on the map only, so it is computed once per lattice point, lazily,
and kept in chunks of CHUNK^k points keyed by chunk index.  Only cubes whose
inflated box is within `reach` of q can give m < b, and the world's spatial
index finds those, so the cost per point does not grow with the map.  A map
change clears only the points within reach of the changed cubes.
"""
import itertools
from collections import OrderedDict

import numpy as np

from .margin import BoxMargin, wall_margin
from .world import cube_gaps

CHUNK = 16
# A map change of more cubes than this clears the whole cache instead of cube by cube: the points
# near the robot are recomputed at the next step (milliseconds), where clearing 100 000 cubes one
# by one took seconds.
CLEAR_ALL_ABOVE = 256


class DCache:
    """D(q) on the lattice q = index * dq for one world, margin matrix M (k, k), b, eps, robot radius."""

    def __init__(self, world, M, b, eps, dq, robot_radius, max_chunks=4096):
        self.world = world
        self.M = M
        self.margin = BoxMargin(M)
        self.b, self.eps, self.dq, self.robot_radius = float(b), float(eps), float(dq), float(robot_radius)
        self.k = M.shape[0]
        # m(dq) >= 0.5 lambda_min(M) |gap|^2, so cubes farther than reach have m >= b.
        self.reach = float(np.sqrt(2.0 * self.b / np.linalg.eigvalsh(M)[0]))
        self.max_chunks = max_chunks
        self._chunks = OrderedDict()
        self.points_computed = 0

    def compute(self, q):
        """D (K,) at lattice positions q (K, k) from the world, uncached: eq. (11)."""
        D = np.full(len(q), self.b)
        near = self.world.query_box(q.min(axis=0), q.max(axis=0), margin=self.robot_radius + self.reach)
        if len(near):
            centers, half = self.world.centers[near], self.world.sizes[near] / 2 + self.robot_radius
            delta = centers[None, :, :] - q[:, None, :]                        # (K, J, k)
            gap = cube_gaps(delta, half[None, :, None])
            close = np.einsum('kjd,kjd->kj', gap, gap) <= self.reach ** 2     # others give m >= b
            rows, cols = np.nonzero(close)
            if len(rows):
                m = self.margin(delta[rows, cols], half[cols])
                np.minimum.at(D, rows, m)
        if self.world.walls:
            D = np.minimum(D, wall_margin(q, *self.world.bounds, self.M, self.robot_radius))
        self.points_computed += len(q)
        return np.minimum(D, self.b) - self.eps

    def _pieces(self, lo, hi):
        """(chunk key, slice in chunk, slice in box) for the chunks covering lattice box lo..hi."""
        lo, hi = [int(v) for v in lo], [int(v) for v in hi]
        axes = []
        for a, b in zip(lo, hi):
            axis = []
            for c in range(a // CHUNK, b // CHUNK + 1):
                start, stop = max(a, c * CHUNK), min(b + 1, (c + 1) * CHUNK)
                axis.append((c, slice(start - c * CHUNK, stop - c * CHUNK), slice(start - a, stop - a)))
            axes.append(axis)
        for combo in itertools.product(*axes):
            yield tuple(p[0] for p in combo), tuple(p[1] for p in combo), tuple(p[2] for p in combo)

    def _chunk(self, key):
        chunk = self._chunks.get(key)
        if chunk is None:
            chunk = self._chunks[key] = np.full((CHUNK,) * self.k, np.nan)
            if len(self._chunks) > self.max_chunks:
                self._chunks.popitem(last=False)
        else:
            self._chunks.move_to_end(key)
        return chunk

    def lookup(self, lo, hi):
        """D on the lattice box lo..hi (inclusive), computing the points not cached yet."""
        pieces = list(self._pieces(lo, hi))
        if len(pieces) == 1:
            key, in_chunk, _ = pieces[0]
            D = self._chunk(key)[in_chunk].copy()
        else:
            D = np.empty(tuple(hi - lo + 1))
            for key, in_chunk, in_box in pieces:
                D[in_box] = self._chunk(key)[in_chunk]
        missing = np.isnan(D)
        if missing.any():
            idx = np.argwhere(missing)
            D[missing] = self.compute((idx + lo) * self.dq)
            for key, in_chunk, in_box in pieces:
                self._chunk(key)[in_chunk] = D[in_box]
        return D

    def at(self, index):
        """D at one lattice index (k,)."""
        index = [int(i) for i in index]
        chunk = self._chunk(tuple(i // CHUNK for i in index))
        local = tuple(i % CHUNK for i in index)
        if np.isnan(chunk[local]):
            chunk[local] = self.compute(np.array([index], float) * self.dq)[0]
        return float(chunk[local])

    def invalidate(self, centers, sizes):
        """Forget D near cubes (centers (N, k), sizes (N,)) that were added or removed."""
        for c, s in zip(np.atleast_2d(centers), np.atleast_1d(sizes)):
            extent = s / 2 + self.robot_radius + self.reach
            lo = np.floor((c - extent) / self.dq).astype(int)
            hi = np.ceil((c + extent) / self.dq).astype(int)
            for key, in_chunk, _ in self._pieces(lo, hi):
                if key in self._chunks:
                    self._chunks[key][in_chunk] = np.nan

    def set_world(self, world, changed=None):
        """Switch to `world`, invalidating only around the cubes that differ; returns how many differ.

        changed: changed_cubes(self.world, world), when it was worked out elsewhere (off the control path)."""
        changed = changed_cubes(self.world, world) if changed is None else changed
        walls_moved = (self.world.walls or world.walls) and (self.world.walls != world.walls or any(
            not np.array_equal(a, b) for a, b in zip(self.world.bounds, world.bounds)))
        self.world = world
        if len(changed) > CLEAR_ALL_ABOVE or walls_moved:
            self._chunks.clear()
        elif changed:
            arr = np.array(changed)
            self.invalidate(arr[:, :self.k], arr[:, self.k])
        return len(changed)


def changed_cubes(old, new, piece=None, pause=None):
    """The cubes (centre..., size) in one of the worlds `old`, `new` and not the other.

    piece, pause: build the sets `piece` cubes at a time and call pause() in between, so that a worker
    thread diffing 100 000 cubes lets the control loop have the interpreter (a set built in one call
    holds it for tens of milliseconds)."""
    sets = []
    for world in (old, new):
        keys, step = set(), piece or max(len(world), 1)
        for start in range(0, len(world), step):
            keys.update(world.keys(start, start + step))
            if pause is not None:
                pause()
        sets.append(keys)
    return list(sets[0] ^ sets[1])
