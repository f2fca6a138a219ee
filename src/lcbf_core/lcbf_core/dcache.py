"""D(q) = min(b, min_obs m(q_obs - q)) - eps, eq. (11), cached per lattice point; with the bounds as
walls (CubeWorld.walls) their margin (margin.BoxMargin.walls) enters the min too.

D depends on the map only, so it is computed once per lattice point, lazily,
and kept in chunks of CHUNK^k points keyed by chunk index.  Only cubes whose
inflated box is within `reach` of q can give m < b, and the world's spatial
index finds those, so the cost per point does not grow with the map.  A map
change touches only the points within reach of the changed cubes, in two halves: prepare() works out
the new D of the points already known there (off the control path, on a map worker), and adopt()
swaps those chunks in, which costs microseconds on the control path.
"""
import itertools
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .margin import BoxMargin

CHUNK = 16
# A map change of more cubes than this clears the whole cache instead of cube by cube: the points
# near the robot are recomputed at the next step (milliseconds), where preparing 100 000 cubes one
# by one took seconds.  A voxel map from a sensor changes hundreds at a time.
CLEAR_ALL_ABOVE = 4096
BATCH = 512             # points per compute() call in prepare(): (points x near cubes) arrays stay small
DENSE_PAIRS = 32768     # (point, cube) pairs under which every point takes every cube near its batch
NEAREST = 8             # else each point takes its NEAREST cubes, and its own ball only if one beyond can matter
MIN_BATCH = 16          # the least batch of a pruned lookup after the first
BUDGET_BATCH = 32       # the first batch of a pruned or deadline lookup: 0.05-0.6 ms (solid cubes to a dense voxel map)


@dataclass
class Update:
    """A map change worked out by DCache.prepare() for DCache.adopt(): the world, the one it replaces
    and, per chunk near a changed cube, (the new chunk, or None if there was none to prepare from;
    the points that changed, a boolean mask)."""
    world: object
    base: object
    changed: int
    clear_all: bool = False
    chunks: dict = field(default_factory=dict)


class DCache:
    """D(q) on the lattice q = index * dq for one world, margin matrix M (k, k), b, eps, robot radius."""

    def __init__(self, world, M, b, eps, dq, robot_radius, max_chunks=4096):
        self.world = world
        self.M = M
        self.margin = BoxMargin(M)
        self.b, self.eps, self.dq, self.robot_radius = float(b), float(eps), float(dq), float(robot_radius)
        self.k = M.shape[0]
        self.lam = self.margin.lam              # cubes farther than reach have m >= b
        self.reach = float(np.sqrt(2.0 * self.b / self.lam))
        self.lipschitz = float(np.sqrt(np.linalg.eigvalsh(M)[-1]))       # of sqrt(2 (D + eps)): bound()
        self.max_chunks = max_chunks
        self._chunks = OrderedDict()
        self._last = None             # ((lo, hi), D, no nan in D, bound(D) or None) of the last lookup: the box stays
                                      # for ~10 steps at 100 Hz, ~100 at 1 kHz
        self._at_last = None          # (index, chunk, place in it) of the last at()
        self._grown = None            # (world, its grown half-edges, their max): one attribute, one store
        self.points_computed = 0
        self.left = 0                 # needed points the last lookup's deadline left nan
        self._index(world)

    @staticmethod
    def _index(world):
        """Build the world's k-d tree of centres now, not in the first step that needs it (30 ms at 100 000 cubes)."""
        if len(world):
            world.centre_tree

    def compute(self, q, world=None):
        """D (K,) at lattice positions q (K, k) from the world (default: the one in use), uncached: eq. (11)."""
        world = self.world if world is None else world
        D = self._least_margin(q, world) if len(world) else np.full(len(q), self.b)
        if world.walls:
            D = np.minimum(D, self.margin.walls(q, *world.bounds, self.robot_radius))
        self.points_computed += len(q)
        return np.minimum(D, self.b) - self.eps

    def _grown_half(self, world):
        """The cubes' half-edges grown by the robot radius (N,), and their max, once per world.  prepare() runs
        on the map worker while the control loop looks up: the cache is one tuple, swapped in one store."""
        grown = self._grown
        if grown is None or grown[0] is not world:
            half = world.sizes / 2 + self.robot_radius
            grown = self._grown = world, half, float(half.max())
        return grown[1], grown[2]

    def _least_margin(self, q, world):
        """min(b, min over the cubes of m(c - q)) (K,) at the points q (K, k), through the k-d tree of centres.

        A cube with m < U has 0.5 lam |gap|^2 < U, so its centre is within sqrt(2 U / lam) + sqrt(k) half_max
        of q; with U = b, within that plus the batch's half-diagonal of the batch's centre: one ball query.  When
        those cubes make at most DENSE_PAIRS pairs with the points, every point takes them all.  Otherwise (a
        voxel map: hundreds of cubes near) each point takes its NEAREST centres (one query for the batch), which
        bound its U (_least_of); only a point whose NEAREST-th centre lies within the radius of that U takes a ball
        query of its own."""
        half, half_max = self._grown_half(world)
        tree, reach_of_cube = world.centre_tree, np.sqrt(self.k) * half_max + 1e-9
        lo, hi = q.min(axis=0), q.max(axis=0)
        near = np.asarray(tree.query_ball_point(0.5 * (lo + hi), self.reach + reach_of_cube
                                                + 0.5 * np.linalg.norm(hi - lo)), int)
        if len(near) * len(q) <= DENSE_PAIRS:
            return self._least_of(q, world.centers[near][None], half[near][None], None)[0]
        count = min(NEAREST, len(world))
        dist, cubes = tree.query(q, k=count, distance_upper_bound=self.reach + reach_of_cube)
        dist, cubes = dist.reshape(len(q), count), cubes.reshape(len(q), count)
        found = np.isfinite(dist)                  # the others are beyond reach: m >= b
        cubes = np.where(found, cubes, 0)
        D, U = self._least_of(q, world.centers[cubes], half[cubes], found)
        radius = np.sqrt(2.0 * U / self.lam) + reach_of_cube
        more = found[:, -1] & (dist[:, -1] < radius)
        if more.any():
            balls = tree.query_ball_point(q[more], radius[more])
            width = max(map(len, balls))
            cubes, found = np.zeros((len(balls), width), int), np.zeros((len(balls), width), bool)
            for i, ball in enumerate(balls):
                cubes[i, :len(ball)], found[i, :len(ball)] = ball, True
            D[more] = self._least_of(q[more], world.centers[cubes], half[cubes], found)[0]
        return D

    def _least_of(self, q, centers, half, found):
        """(min(b, least m over the cubes of each point) (K,), U (K,): an upper bound of it) for the points q
        (K, k) and their cubes' centres (K or 1, J, k) and grown half-edges (K or 1, J); found (K, J): which of
        them count (None: all).  For a diagonal M, m is the closed form (16), exact then: every pair takes it.
        Otherwise the point z of each grown cube nearest q bounds m: 0.5 lam |z|^2 <= m <= 0.5 z'Mz; U, the least
        upper bound (capped at b), rules out the pairs whose lower bound exceeds it, and the others take the
        exact m (BoxMargin)."""
        delta = centers - q[:, None]                                             # (K, J, k)
        if self.margin.is_diagonal:
            p = np.maximum(np.abs(delta) - half[..., None], 0.0)                  # eq. (13)
            m = 0.5 * (p * p) @ self.margin.scale
            if found is not None:
                m = np.where(found, m, np.inf)
            D = np.minimum(m.min(axis=1, initial=np.inf), self.b)
            return D, D
        half = np.broadcast_to(half, delta.shape[:2])
        found = np.ones(delta.shape[:2], bool) if found is None else found
        z = np.minimum(np.maximum(0.0, delta - half[..., None]), delta + half[..., None])
        upper = np.where(found, 0.5 * ((z @ self.M) * z).sum(axis=2), np.inf)
        U = np.minimum(upper.min(axis=1, initial=np.inf), self.b)
        need = found & (0.5 * self.lam * (z * z).sum(axis=2) <= U[:, None])
        m = np.full(need.shape, np.inf)
        m[need] = self.margin(np.broadcast_to(delta, need.shape + delta.shape[2:])[need], half[need])
        return np.minimum(m.min(axis=1, initial=np.inf), self.b), U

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

    def lookup(self, lo, hi, order=None, deadline=None, beat=None):
        """D on the lattice box lo..hi (inclusive), computing the points not cached yet.  Read-only: the same box
        asked again, with no map change between, gets the same array unless points are computed.

        order (an array of the box's shape): the points not cached are computed in increasing order.
        beat (a float, with order): only the points that may be the argmax of D - order over D > 0 and order < b,
        and beat both `beat` and the best D - order found so far, are needed (needed(), with D bounded from the
        computed points, bound()): that argmax is exact (the switch of the filter, with order = V).  The others
        stay nan.
        deadline (time.perf_counter() s): BUDGET_BATCH points first whatever the time, then batches sized to half
        what the time left holds at the last one's cost per point (at most twice the last), none begun after
        the deadline; those left are nan, for a later lookup.  Pruned, needed points go in batches of BUDGET_BATCH,
        then as many as twice the pruning's time holds (at least MIN_BATCH, at most twice the last), so that the
        best found prunes the rest.  When at most BATCH points are missing,
        all of them are needed.  self.left: how many needed points the deadline left."""
        box, self.left, bound = (tuple(lo), tuple(hi)), 0, None
        if self._last is not None and self._last[0] == box:
            D, whole, bound = self._last[1:]
            if whole:
                return D
        else:
            pieces = list(self._pieces(lo, hi))
            if len(pieces) == 1:
                key, in_chunk, _ = pieces[0]
                D = self._chunk(key)[in_chunk].copy()
            else:
                D = np.empty(tuple(hi - lo + 1))
                for key, in_chunk, in_box in pieces:
                    D[in_box] = self._chunk(key)[in_chunk]
            D.flags.writeable = False
            self._last = box, D, not np.isnan(D).any(), None
        todo = np.isnan(D)
        if beat is not None and np.count_nonzero(todo) > BATCH:
            # A cold box: the pruning pays.  A slab of new points as the box moves in flight goes in one call, as
            # each call costs more than its points, and leaves the box whole for the steps that follow.  The bound
            # of the same D is kept for the steps that ask for the same box again (a distance transform a step).
            if bound is None:
                bound = self.bound(D)
                self._last = self._last[:3] + (bound,)
            todo &= self.needed(D, order, beat, bound)
        else:
            beat = None
        if not todo.any():
            return D
        D, size, batched = D.copy(), BUDGET_BATCH, deadline is not None or beat is not None
        while todo.any():
            idx = np.argwhere(todo)
            if order is not None:
                idx = idx[np.argsort(order[todo], kind='stable')]
            part = idx[:size] if batched else idx
            began = time.perf_counter()
            D[tuple(part.T)] = self.compute((part + lo) * self.dq)
            now = time.perf_counter()
            todo = np.isnan(D) & self.needed(D, order, beat, bound)
            if beat is not None and todo.any():
                # Each bound holds, so their min does: the points needed only shrink, batch after batch.  Often the
                # best h found leaves none under the old bound, and the new one (a distance transform) is not needed.
                bound = np.minimum(bound, self.bound(D))
                todo &= self.needed(D, order, beat, bound)
            per_point = max(now - began, 1e-9) / len(part)
            # The next batch: at most twice this one (the cost per point grows with the batch: more cubes near a
            # larger box); when pruning, points for about twice the time the pruning took (a dense voxel map's
            # point costs ~20 us, a distance transform ~150: a batch beyond what the best found leaves is waste).
            size = 2 * len(part)
            if beat is not None:
                size = max(MIN_BATCH, min(size, int(2.0 * (time.perf_counter() - now) / per_point)))
            if deadline is not None:
                if now >= deadline:
                    break
                # and half what the time left holds at this batch's cost per point.
                size = max(1, min(size, int(0.5 * (deadline - now) / per_point)))
        self.left = int(np.count_nonzero(todo))
        for key, in_chunk, in_box in self._pieces(lo, hi):
            self._chunk(key)[in_chunk] = D[in_box]
        D.flags.writeable = False
        self._last = box, D, not np.isnan(D).any(), bound if beat is not None else None
        return D

    def upper(self, lo, hi):
        """An upper bound of D over the box lo..hi of the last lookup: D where computed, else the bound that lookup
        pruned with (b - eps without one)."""
        box, D, whole, bound = self._last
        assert box == (tuple(lo), tuple(hi)), 'upper() is of the last lookup\'s box'
        if whole:
            return D
        return np.where(np.isnan(D), self.b - self.eps if bound is None else bound, D)

    def needed(self, D, order, beat, bound=None):
        """The points of D (the box's, nan where not computed) that lookup(order=order, beat=beat) needs: order < b
        and bound - order (default self.bound(D)) at least beat and the best D - order over the computed points
        with D > 0 and order < b.  All of them when beat is None."""
        if beat is None:
            return np.ones(D.shape, bool)
        bound = self.bound(D) if bound is None else bound
        inside = order < self.b
        found = inside & (D > 0)                                         # nan > 0 is False
        if found.any():
            beat = max(beat, float((D - order)[found].max()))
        return inside & (bound - order >= beat)

    def bound(self, D):
        """An upper bound of D at every point of the box D (nan where not computed), from the computed ones.

        sqrt(2 m) is the M-distance from q to a grown cube (and for a wall |d| / sqrt((M^-1)_ii); for the closed
        form (16) |p|_S with S <= diag M), so sqrt(2 (D + eps)) = sqrt(2 min(b, least m)) is sqrt(lambda_max(M))-
        Lipschitz: D(q) <= 0.5 (sqrt(2 (D(q') + eps)) + L |q - q'|)^2 - eps, at q' the nearest computed point
        (an exact distance transform of the lattice); b - eps where none is computed."""
        known = ~np.isnan(D)
        if not known.any():
            return np.full(D.shape, self.b - self.eps)
        dist, nearest = ndimage.distance_transform_edt(~known, return_indices=True)
        G = np.sqrt(2.0 * np.maximum(D[tuple(nearest)] + self.eps, 0.0)) + self.lipschitz * self.dq * dist
        return np.minimum(0.5 * G * G * (1.0 + 1e-12) - self.eps, self.b - self.eps)

    def at(self, index):
        """D at one lattice index (k,).  The active q's, asked three times a step, is found once: the chunk
        array and place of the last index asked are kept until the map changes (an evicted chunk's values
        stay right for the same map)."""
        key = tuple(index)
        if self._at_last is not None and self._at_last[0] == key:
            chunk, local = self._at_last[1:]
        else:
            index = [int(i) for i in index]
            chunk = self._chunk(tuple(i // CHUNK for i in index))
            local = tuple(i % CHUNK for i in index)
            self._at_last = key, chunk, local
        if np.isnan(chunk[local]):
            chunk[local] = self.compute(np.array([index], float) * self.dq)[0]
        return float(chunk[local])

    def _affected(self, changed):
        """{chunk key: boolean mask of its points} within reach of the cubes (centre..., size) `changed`."""
        masks = {}
        for cube in changed:
            c, s = np.asarray(cube[:self.k], float), float(cube[self.k])
            extent = s / 2 + self.robot_radius + self.reach
            lo = np.floor((c - extent) / self.dq).astype(int)
            hi = np.ceil((c + extent) / self.dq).astype(int)
            for key, in_chunk, _ in self._pieces(lo, hi):
                mask = masks.get(key)
                if mask is None:
                    mask = masks[key] = np.zeros((CHUNK,) * self.k, bool)
                mask[in_chunk] = True
        return masks

    def prepare(self, world, changed=None, pause=None, around=None):
        """The Update to `world`: from `world`, the new D of every point known near a changed cube and of
        every point of the lattice box around = (lo, hi), if given (where the robot will look next).

        It reads the chunks but writes none, so it may run on a thread of its own while the control
        loop goes on with the world in use.  changed: changed_cubes(self.world, world), if known;
        pause(): called between chunks, to let the control loop have the interpreter."""
        base = self.world
        self._index(world)
        changed = changed_cubes(base, world) if changed is None else changed
        walls_moved = (base.walls or world.walls) and (base.walls != world.walls or any(
            not np.array_equal(a, b) for a, b in zip(base.bounds, world.bounds)))
        update = Update(world, base, len(changed))
        update.clear_all = len(changed) > CLEAR_ALL_ABOVE or walls_moved
        masks = {} if update.clear_all else self._affected(changed)
        ahead = {} if around is None else {key: in_chunk for key, in_chunk, _ in self._pieces(*around)}
        for key in masks.keys() | ahead.keys():
            source = None if update.clear_all else self._chunks.get(key)
            mask = masks.get(key)
            if source is None and key not in ahead:
                update.chunks[key] = (None, mask)
                continue
            fresh = np.full((CHUNK,) * self.k, np.nan) if source is None else source.copy()
            want = np.zeros(fresh.shape, bool)
            if mask is not None:
                want = mask & ~np.isnan(fresh)
                fresh[mask] = np.nan
            if key in ahead:
                want[ahead[key]] = True
            want &= np.isnan(fresh)
            todo, corner = np.argwhere(want), np.array(key) * CHUNK
            for start in range(0, len(todo), BATCH):
                idx = todo[start:start + BATCH]
                fresh[tuple(idx.T)] = self.compute((idx + corner) * self.dq, world)
            update.chunks[key] = (fresh, mask)
            if pause is not None:
                pause()
        return update

    def adopt(self, update):
        """Switch to update.world; returns how many cubes differ.  A prepared chunk replaces the one in
        use whole (outside the mask D does not depend on the change; what the control loop computed
        there since is only lost work); a chunk created since prepare() has the changed points
        forgotten.  An update prepared against another world than the one in use is prepared again."""
        if update.base is not self.world:
            update = self.prepare(update.world)
        self.world, self._last, self._at_last = update.world, None, None
        if update.clear_all:
            self._chunks.clear()
        for key, (fresh, mask) in update.chunks.items():
            if fresh is not None:
                self._chunks[key] = fresh
                self._chunks.move_to_end(key)
            elif key in self._chunks:
                self._chunks[key][mask] = np.nan
        while len(self._chunks) > self.max_chunks:
            self._chunks.popitem(last=False)
        return update.changed

    def set_world(self, world, changed=None):
        """Switch to `world` at once (prepare, then adopt); returns how many cubes differ.

        changed: changed_cubes(self.world, world), when it was worked out elsewhere (off the control path)."""
        return self.adopt(self.prepare(world, changed))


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
