"""A* over the occupancy grid: 4/6-connected (the paper's bang-bang routes) and 8/26-connected, no corner cut."""
import heapq
import itertools
import math

import numpy as np


def walk_back(parent, cell):
    """The path from the search's start to `cell`, following the parent links back."""
    path = []
    while cell is not None:
        path.append(cell)
        cell = parent[cell]
    return path[::-1]


def astar(grid, start, goal):
    """Shortest 4/6-connected path of free cells from start to goal (lists of cell tuples), or None.

    Manhattan distance is the exact heuristic for unit moves; ties go to the
    deeper node, which keeps expansions along the route in open space.
    """
    if grid.blocked[start] or grid.blocked[goal]:
        return None
    g = {start: 0}
    parent = {start: None}
    heap = [(sum(abs(a - b) for a, b in zip(start, goal)), 0, start)]
    closed = set()
    blocked = grid.blocked
    while heap:
        _, neg_g, cell = heapq.heappop(heap)
        if cell in closed:
            continue
        if cell == goal:
            return walk_back(parent, cell)
        closed.add(cell)
        g_next = -neg_g + 1
        for n in grid.neighbours(cell):
            if blocked[n] or n in closed or g.get(n, math.inf) <= g_next:
                continue
            g[n] = g_next
            parent[n] = cell
            h = sum(abs(a - b) for a, b in zip(n, goal))
            heapq.heappush(heap, (g_next + h, -g_next, n))
    return None


def diagonal_moves(k):
    """[(offset, length, cells the move sweeps)] of the 8 (2D) or 26 (3D) moves.  A move is allowed only
    when every cell it sweeps is free (its axis-aligned sub-moves too): no corner is cut."""
    moves = []
    for offset in itertools.product((-1, 0, 1), repeat=k):
        if any(offset):
            axes = [i for i, v in enumerate(offset) if v]
            swept = [tuple(offset[i] if i in sub else 0 for i in range(k))
                     for n in range(1, len(axes) + 1) for sub in itertools.combinations(axes, n)]
            moves.append((offset, math.sqrt(len(axes)), swept))
    return moves


def astar_diagonal(grid, start, goal, weight=1.0):
    """Shortest 8/26-connected path of free cells (moves of length 1, sqrt 2, sqrt 3 cells, no corner
    cut), as a list of cell tuples, or None.  The octile distance is the exact free-space heuristic;
    weighted by `weight` > 1 the search expands far fewer cells for a path at most `weight` times the
    shortest (weighted A*).

    Cells are flat indices into the grid padded with one blocked layer, so the moves a cell allows and
    their heuristics are one numpy operation per expansion."""
    k = len(start)
    padded = np.pad(grid.blocked, 1, constant_values=True)
    blocked = padded.ravel()
    strides = np.array([int(np.prod(padded.shape[i + 1:])) for i in range(k)])
    moves = diagonal_moves(k)
    vectors = np.array([offset for offset, _, _ in moves])
    offsets = vectors @ strides
    lengths = np.array([length for _, length, _ in moves])
    width = max(len(swept) for _, _, swept in moves)
    swept = np.array([[int(np.dot(sub, strides)) for sub in sw] + [int(np.dot(sw[0], strides))] * (width - len(sw))
                      for _, _, sw in moves])
    weights = weight * np.array([1.0, math.sqrt(2) - 1, math.sqrt(3) - math.sqrt(2)])[:k]
    goal_xy = np.array(goal) + 1

    def heuristic(coords):                          # octile distance to the goal, rows of coords
        d = -np.sort(-np.abs(coords - goal_xy), axis=1)
        return d @ weights

    s, t = int(np.dot(np.array(start) + 1, strides)), int(np.dot(goal_xy, strides))
    if blocked[s] or blocked[t]:
        return None
    coords = {s: np.array(start) + 1}
    g, parent, closed = {s: 0.0}, {s: None}, set()
    heap = [(float(heuristic(coords[s][None])[0]), 0.0, s)]
    while heap:
        _, neg_g, cell = heapq.heappop(heap)
        if cell in closed:
            continue
        if cell == t:
            return [tuple(int(v) - 1 for v in coords[c]) for c in walk_back(parent, cell)]
        closed.add(cell)
        allowed = ~blocked[cell + swept].any(axis=1)
        n_coords = coords[cell] + vectors[allowed]
        h = heuristic(n_coords).tolist()
        for i, (n, length) in enumerate(zip((cell + offsets[allowed]).tolist(), lengths[allowed].tolist())):
            g_next = -neg_g + length
            if n in closed or g.get(n, math.inf) <= g_next:
                continue
            g[n], parent[n], coords[n] = g_next, cell, n_coords[i]
            heapq.heappush(heap, (g_next + h[i], -g_next, n))
    return None
