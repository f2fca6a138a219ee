"""The planner's occupancy grid: cells over the world bounds, blocked inside the inflated cubes."""
import numpy as np


class OccupancyGrid:
    """Cells of edge `cell` over the world bounds; a cell is blocked when its centre lies in a cube
    inflated by `inflation` (the robot radius) on every side, or within `inflation` of a face of the
    bounds when they are walls."""

    MAX_CELLS = 1e8          # 100 MB of cells: beyond this, bounds are refused rather than allocated

    def __init__(self, world, cell, inflation):
        if world.bounds is None:
            raise ValueError('the planner needs a world with bounds')
        self.origin, top = world.bounds
        self.cell = float(cell)
        self.shape = tuple(int(n) for n in np.maximum(np.floor((top - self.origin) / self.cell), 1))
        if np.prod(self.shape, dtype=float) > self.MAX_CELLS:
            raise ValueError(f'the bounds {self.origin.tolist()} .. {top.tolist()} need {self.shape} cells of '
                             f'{self.cell} m, more than {self.MAX_CELLS:.0e}')
        self.blocked = np.zeros(self.shape, bool)
        for c, s in zip(world.centers, world.sizes):
            half = s / 2 + inflation
            lo = np.maximum(np.ceil((c - half - self.origin) / self.cell - 0.5), 0).astype(int)
            hi = np.minimum(np.floor((c + half - self.origin) / self.cell - 0.5), np.array(self.shape) - 1)
            if np.all(hi >= lo):
                self.blocked[tuple(slice(a, b + 1) for a, b in zip(lo, hi.astype(int)))] = True
        if world.walls:                   # the faces of the bounds, inflated alike
            for axis, n in enumerate(self.shape):
                centres = self.origin[axis] + (np.arange(n) + 0.5) * self.cell
                near = (centres < self.origin[axis] + inflation) | (centres > top[axis] - inflation)
                index = [slice(None)] * len(self.shape)
                index[axis] = near
                self.blocked[tuple(index)] = True

    def cell_of(self, p):
        idx = np.floor((np.asarray(p, float) - self.origin) / self.cell).astype(int)
        return tuple(int(v) for v in np.clip(idx, 0, np.array(self.shape) - 1))

    def centre(self, cell):
        return self.origin + (np.asarray(cell, float) + 0.5) * self.cell

    def nearest_free(self, cell, passable=None):
        """The free cell nearest `cell` by breadth-first search, or None if all are blocked.
        passable (shape): the search goes only through these cells (default all)."""
        if not self.blocked[cell]:
            return cell
        seen, frontier = {cell}, [cell]
        while frontier:
            nxt = []
            for c in frontier:
                for n in self.neighbours(c):
                    if n not in seen and (passable is None or passable[n]):
                        if not self.blocked[n]:
                            return n
                        seen.add(n)
                        nxt.append(n)
            frontier = nxt
        return None

    def neighbours(self, cell):
        """4-connected in 2D, 6-connected in 3D (the paper's six directions)."""
        for axis in range(len(cell)):
            for step in (-1, 1):
                v = cell[axis] + step
                if 0 <= v < self.shape[axis]:
                    yield cell[:axis] + (v,) + cell[axis + 1:]


def with_blocked(grid, blocked):
    """A copy of `grid` with the cells of the mask `blocked` (grid.shape) blocked as well."""
    out = OccupancyGrid.__new__(OccupancyGrid)
    out.__dict__.update(grid.__dict__)
    out.blocked = grid.blocked | blocked
    return out
