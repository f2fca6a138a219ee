"""Grid A* routes and the nominal command along them: the paper's bang-bang, (21) and (25), or ours.

nominal 'bang_bang' (the paper's): a 4/6-connected A* route, and the model's bang-bang input toward
the next cell.  It is deliberately crude, as in the paper: full input along the next move, safety and
convergence left to the filter.  It never brakes, so near the goal it orbits it (once for 66 s in a
demo run) instead of settling: within `approach_radius` of the goal (our addition; 0 turns it off)
it switches to the LQR hold at the goal, which brakes and converges.

nominal 'path_following' (the default of the nodes and lcbf-sim): an 8/26-connected A* route
shortened by line of sight, and the CLF's own LQR law toward a carrot on the route, as far ahead as
keeps V(x - x_eq(carrot)) <= carrot_level and the carrot in line of sight: the carrot's lead, and so
the speed, is what the CLF's level set allows, and the law brakes by itself at the end of the route.

Both: within `goal_tolerance` the goal counts as reached; with no route at plan_clearance the
clearance is halved down to zero beyond the robot radius before "no route"; and with no progress
along the route for stall_time s the planner replans around the place, and after max_stalls
replans reports "stuck" (hover) instead of trying forever.  Moving cubes (set_moving): routes go
around where they will be when the robot gets there, and a waiting robot holds out of their way.
"""
import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np

from . import clf
from .moving import MovingCubes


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


@dataclass
class NominalCommand:
    u: np.ndarray
    status: str          # 'following', 'approach', 'at_goal', 'no_route', 'stuck', 'no_goal'
    replanned: bool


class NominalPlanner:
    """A* route to the goal and the nominal along it (see the module's docstring).

    grid_cell (m); plan_clearance (m): extra inflation beyond the robot radius, so that routes avoid
    gaps too narrow for the filter to let the robot through at speed (halved down to 0 when no route
    exists at it); replan_distance: leave the route by more than this (m) and it replans;
    approach_radius (m): within it, the LQR hold at the goal (status 'approach', and 'at_goal' within
    goal_tolerance); seed: the generator of the random delta in (25); nominal: 'path_following' or
    'bang_bang'; carrot_level: the CLF value at the carrot; stall_time (s, 0: off), stall_distance (m),
    max_stalls: the progress monitor.
    """

    RETRY_CALLS = 100      # after a failed search, calls before the next one (1 s at 100 Hz)
    CARROT_STEPS = np.linspace(0.0, 6.0, 31)      # leads (m) tried for the carrot, nearest first
    ASTAR_WEIGHT = 1.2             # routes within 20% of the shortest before the shortcut, in a tenth the time
    AVOID_AHEAD = (0.5, 2.0)       # a stall blocks the route from this far ahead of the robot to this far (m)
    SWEEP_TIME = 3.0               # s: routes go around where the moving cubes go in this time (docs/moving.md)
    SWEEP_CHECK = 2.0              # s: a route is replanned when a cube goes within this time where it is
    SWEEP_AHEAD = 5.0              # m of the route ahead of the robot so checked
    ARRIVAL = (0.5, 1.5, 1.0)      # a place d m away is reached between d / 1.5 and d / 0.5 + 1 s from now
    HOLD_SWEEP = 5.0               # s: a waiting robot holds out of where the cubes go in this time
    HOLD_REACH = 3.0               # m: and at most this far from where it would wait
    EVADE_TIME = 2.5               # s: a robot that would meet a cube within this holds out of its way instead
    EVADE_WEIGHT = 10.0            # its LQR's position weight (Q = I elsewhere): I's took a two-rotor 0.2 m in 2 s

    def __init__(self, model, world, grid_cell=0.5, robot_radius=0.2, plan_clearance=0.5, replan_distance=1.0,
                 goal_tolerance=0.5, approach_radius=2.0, seed=0, nominal='path_following', carrot_level=5.0,
                 stall_time=5.0, stall_distance=0.5, max_stalls=3):
        if nominal not in ('path_following', 'bang_bang'):
            raise ValueError(f"nominal must be 'path_following' or 'bang_bang', got {nominal!r}")
        self.model, self.nominal = model, nominal
        self.grid_cell, self.robot_radius = float(grid_cell), float(robot_radius)
        self.plan_clearance = float(plan_clearance)
        self.replan_distance, self.goal_tolerance = float(replan_distance), float(goal_tolerance)
        self.approach_radius = float(approach_radius)
        self.carrot_level = float(carrot_level)
        self.stall_time, self.stall_distance, self.max_stalls = float(stall_time), float(stall_distance), max_stalls
        self.rng = np.random.default_rng(seed)
        self.P = clf.lqr(model)                             # the hold and the carrot law: LQR with Q = I, R = I
        self.K = clf.lqr_gain(model, self.P)
        Q = np.eye(model.n)
        Q[list(model.position_index), list(model.position_index)] = self.EVADE_WEIGHT
        self.K_evade = clf.lqr_gain(model, clf.lqr(model, Q))       # the evasion's: faster out of a cube's way
        self.goal = None
        self.moving, self._paths, self._movers = None, None, None
        self._hold_target, self._hold_due, self._hold_trapped = None, False, False
        self.route = self.route_points = self.path = None
        self.clearance_used = None
        self._retry_in = 0
        self.set_world(world)

    def set_world(self, world):
        """Plan on `world` from now on; ValueError (the world kept) for one no grid can hold."""
        grid = OccupancyGrid(world, self.grid_cell, self.robot_radius + self.plan_clearance)
        self.world, self._grids, self.grid = world, {self.plan_clearance: grid}, grid
        self._forget_route()

    def update_world(self, world):
        """A map that grew or changed under way (a sensor's): plan on it from now on, but keep the route, and
        with it the progress monitor, while the route stays free at the clearance it was planned at.
        ValueError (the world kept) as set_world.  Returns whether the route was dropped (a replan follows)."""
        grid = OccupancyGrid(world, self.grid_cell, self.robot_radius + self.plan_clearance)
        old_clearance = self.clearance_used
        self.world, self._grids, self.grid = world, {self.plan_clearance: grid}, grid
        if self.path is None:
            return False
        used = self._grid(old_clearance)
        if all(segment_free(used, a, b) for a, b in zip(self.route_points[:-1], self.route_points[1:])):
            self.grid = used
            return False
        self.route = self.route_points = self.path = None
        return True

    def set_moving(self, moving):
        """Moving cubes (moving.MovingCubes, or None) from now on (docs/moving.md).  Routes go around the cells
        a cube will cover, within SWEEP_TIME, while the robot could be there (swept_cells; a robot already in
        one leaves it first), when some route does (else through them); the route is replanned when a cube will
        so cross its SWEEP_AHEAD m ahead within SWEEP_CHECK (shorter: a route just planned is not replanned at
        once); the carrot stops short of a cube near the route; and a waiting robot holds out of their way."""
        self.moving = moving if moving is not None and len(moving) else None
        # The sweeps follow them as they will go: bouncing off the bounds, as the map server's and the sim's do.
        self._paths = None if self.moving is None else self.moving.bounced(self.world.bounds, self.HOLD_SWEEP)
        # Those that move, for _threatened at every call (a still one: the route goes around it).
        self._movers = None if self._paths is None else self._paths.subset(self._paths.velocities.any(axis=1))
        self._sweep_due = self.moving is not None
        self._hold_due = self.moving is not None     # _hold_point works it out again for these cubes

    def set_goal(self, goal):
        self.goal = np.asarray(goal, float)
        self._forget_route()

    @property
    def stuck(self):
        """No progress along any route after max_stalls replans: it holds until a new goal or map."""
        return self._stuck

    def _forget_route(self):
        self.route = self.route_points = self.path = None
        self._retry_in, self._stalls, self._avoid, self._stuck = 0, 0, [], False
        self._dodge_in, self._sweep_due, self._clear_from = 0, self.moving is not None, 0.0
        self._best_s = self._best_t = None

    def clearances(self):
        """The clearances tried in turn: plan_clearance, halved while above 5 cm, then 0 (plan() first
        checks that 0 has a route at all, so that a goal with none costs one search, not five)."""
        c, out = self.plan_clearance, []
        while c > 0.05:
            out.append(c)
            c /= 2
        return out + [0.0]

    def _grid(self, clearance):
        if clearance not in self._grids:
            self._grids[clearance] = OccupancyGrid(self.world, self.grid_cell, self.robot_radius + clearance)
        return self._grids[clearance]

    def _free_cell_near(self, grid, point):
        """The free cell nearest `point`, if it lies within a cell and a half of it (a cell farther
        could be across a wall)."""
        cell = grid.nearest_free(grid.cell_of(point))
        if cell is None or np.linalg.norm(grid.centre(cell) - point) > 1.5 * grid.cell * math.sqrt(len(cell)):
            return None
        return cell

    def plan(self, position):
        """Route from `position` to the goal at the largest clearance that has one, around the moving cubes'
        sweeps if one does; False when none has."""
        self.route = self.route_points = self.path = self.clearance_used = None
        for dodge in ((True, False) if self.moving is not None else (False,)):
            if self._search(0.0, position, dodge) is None:         # none at 0: none at any clearance
                if dodge:
                    self._dodge_in = self.RETRY_CALLS             # through the sweeps, not around, for a while
                continue
            for clearance in self.clearances():
                found = self._search(clearance, position, dodge)
                if found is not None:
                    grid, path, swept = found
                    self.route, self.grid, self.clearance_used = path, grid, clearance
                    self.route_points = np.array([grid.centre(c) for c in path])
                    if self.nominal == 'path_following':
                        self.route_points = shortcut(grid, np.vstack([position, self.route_points[1:-1], self.goal]))
                    self.path = Route(self.route_points)
                    self._clear_from = 0.0 if swept is None else self._first_out(swept, grid)
                    return True
        return False

    def _first_out(self, swept, grid):
        """The arc length at which the route leaves the swept cells (mask) it starts in (0 if it starts out)."""
        s = np.arange(0.0, self.path.length, grid.cell / 4)
        points = np.array([self.path.at(v) for v in s])
        out = ~swept[tuple(np.array([grid.cell_of(p) for p in points]).T)]
        return float(s[np.argmax(out)]) if out.any() else self.path.length

    def _search(self, clearance, position, dodge=False):
        """(grid, cell path, swept) of the A* search at `clearance` (avoiding where the robot stalled and, dodge,
        the cells the moving cubes sweep: the mask swept, else None), or None."""
        grid = self._grid(clearance)
        if self._avoid:
            grid = self._with_avoided(grid)
        start, swept = self._free_cell_near(grid, position), None
        if dodge and start is not None:
            static, inflation = grid, self.robot_radius + clearance
            swept = swept_cells(grid, self._paths, position, self.ARRIVAL, self.SWEEP_TIME, inflation)
            grid = with_blocked(grid, swept)
            if swept[start]:                                                  # out of the sweep first
                reach = 1.5 * grid.cell * math.sqrt(len(position)) + inflation + float(self.moving.sizes.max()) / 2
                start = way_out(grid, static, self._paths, position, position, self.ARRIVAL,
                                self.SWEEP_TIME, self.robot_radius, reach)
        goal = self._free_cell_near(grid, self.goal)
        if start is None or goal is None:
            return None
        if self.nominal == 'path_following':
            path = astar_diagonal(grid, start, goal, self.ASTAR_WEIGHT)
        else:
            path = astar(grid, start, goal)
        return None if path is None else (grid, path, swept)

    def _with_avoided(self, grid):
        """A copy of `grid` with the places the robot stalled at blocked."""
        centres = grid.origin + (np.indices(grid.shape).reshape(len(grid.shape), -1).T + 0.5) * grid.cell
        blocked = np.zeros(grid.shape, bool)
        for point, radius in self._avoid:
            blocked.reshape(-1)[np.linalg.norm(centres - point, axis=1) <= radius] = True
        return with_blocked(grid, blocked)

    def hold(self, x, q):
        """LQR hold of state x at position q, clipped to the input box."""
        return clf.lqr_law(self.model, self.K, x, q)

    def command(self, x, t=None):
        """NominalCommand for state x (n,) at time t (s; None: no progress monitor)."""
        p = x[list(self.model.position_index)]
        if self.goal is None:
            return NominalCommand(self.hold(x, self._hold_point(p, p)), 'no_goal', False)
        to_goal = np.linalg.norm(p - self.goal)
        if to_goal <= max(self.goal_tolerance, self.approach_radius):
            status = 'at_goal' if to_goal <= self.goal_tolerance else 'approach'
            return NominalCommand(self.hold(x, self._hold_point(self.goal, p)), status, False)
        if self._stuck:
            return NominalCommand(self.hold(x, self._hold_point(p, p)), 'stuck', False)
        if self._threatened(x, p):
            target = self._hold_point(p, p)
            if not self._hold_trapped:                # a way out of theirs, or none needed: hold there
                if t is not None:
                    self._best_t = t              # no progress expected meanwhile: the stall timer waits
                return NominalCommand(clf.lqr_law(self.model, self.K_evade, x, target), 'evading', False)
        replanned = False
        where = None if self.route is None else self.path.project(p)       # (arc length, distance), once a call
        if where is None or self._off_route(p, where[1]) > self.replan_distance or self._stalled(where[0], t) \
                or self._swept_ahead(p, where[0]):
            if self._stuck:
                return NominalCommand(self.hold(x, p), 'stuck', True)
            if self._retry_in > 0:               # a search just failed: do not repeat it every call
                self._retry_in -= 1
                return NominalCommand(self.model.u_eq.copy(), 'no_route', False)
            replanned = True
            if not self.plan(p):
                if self._avoid:                  # the only routes pass where it stalled
                    self._stuck = True
                    return NominalCommand(self.hold(x, p), 'stuck', True)
                self._retry_in = self.RETRY_CALLS
                return NominalCommand(self.model.u_eq.copy(), 'no_route', True)
            self._best_s, self._best_t = None, t
            where = self.path.project(p)
        if self.nominal == 'bang_bang':
            return NominalCommand(self._bang_bang(p), 'following', replanned)
        return NominalCommand(self.hold(x, self._carrot(x, where[0])), 'following', replanned)

    def _hold_point(self, point, p):
        """Where to hold instead of `point` (the goal, or p, where the robot is): `point`, unless a moving cube
        will come within HOLD_SWEEP where the robot would wait, or meet it on its way there; then the nearest cell
        to `point`, within HOLD_REACH, where none will and that the robot reaches meeting none (way_out; the long
        horizon puts it to the side of a cube's path, not ahead of the cube).  Worked out once per set_moving."""
        if self.moving is None:
            return point
        if self._hold_due:
            self._hold_due = False
            grid, inflation = self._grid(self.plan_clearance), self.robot_radius + self.plan_clearance
            swept = swept_cells(grid, self._paths, p, self.ARRIVAL, self.HOLD_SWEEP, inflation, stay=True)
            self._hold_target, self._hold_trapped = None, False
            if swept[grid.cell_of(point)] or not flight_clear(self._paths, p, point, self.ARRIVAL,
                                                              self.HOLD_SWEEP, self.robot_radius):
                cell = way_out(with_blocked(grid, swept), grid, self._paths, p, point, self.ARRIVAL,
                               self.HOLD_SWEEP, self.robot_radius, self.HOLD_REACH)
                self._hold_target = None if cell is None else grid.centre(cell)
                self._hold_trapped = cell is None
        return point if self._hold_target is None else self._hold_target

    def _threatened(self, x, p):
        """Whether the robot, keeping its velocity, meets a cube that moves (grown by the clearance) within EVADE_TIME:
        then it holds out of their way as a waiting robot does (_hold_point; 'evading'), not along its route,
        which a robot as slow to turn as a cube is fast cannot fly out of the way in time."""
        if self.moving is None or not len(self._movers):
            return False
        paths = self._movers
        velocity = self.model.f(x)[list(self.model.position_index)]       # no input enters the positions' rate
        relative = MovingCubes(paths.centers, paths.sizes, paths.velocities - velocity, paths.stamp)
        return bool(relative.swept(p[None], 0.0, self.EVADE_TIME, self.robot_radius + self.plan_clearance).any())

    def _swept_ahead(self, p, s):
        """Whether a moving cube goes within SWEEP_CHECK where the route is, SWEEP_AHEAD m ahead of s (or of
        where it leaves the sweep the robot was in when it was planned: the robot is on its way out): checked
        once per set_moving, and not for RETRY_CALLS calls after the sweeps blocked every route."""
        if self._dodge_in > 0:
            self._dodge_in -= 1
            return False
        if not self._sweep_due:
            return False
        self._sweep_due = False
        s = max(s, self._clear_from)
        ahead = np.array([self.path.at(s + d) for d in np.arange(0.0, self.SWEEP_AHEAD, self.grid_cell / 4)])
        swept = swept_cells(self.grid, self._paths, p, self.ARRIVAL, self.SWEEP_CHECK,
                            self.robot_radius + self.clearance_used)
        return bool(swept[tuple(np.array([self.grid.cell_of(a) for a in ahead]).T)].any())

    def _off_route(self, p, distance):
        """How far p is from the route: from its nearest point for the bang-bang's cell route (as the
        paper's planner measured it), from the polyline (`distance`) for the path-following one."""
        if self.nominal == 'bang_bang':
            return float(np.min(np.linalg.norm(self.route_points - p, axis=1)))
        return distance

    def _stalled(self, s, t):
        """Progress monitor: True (once per stall) when the robot's place s along the route has not
        advanced by stall_distance for stall_time; it then avoids the route just ahead."""
        if t is None or self.stall_time <= 0:
            return False
        if self._best_s is None or s >= self._best_s + self.stall_distance or self._best_t is None:
            self._best_s, self._best_t = s, t
            return False
        if t - self._best_t < self.stall_time:
            return False
        self._stalls += 1
        if self._stalls > self.max_stalls:
            self._stuck = True
            return True
        lo, hi = self.AVOID_AHEAD
        ahead = self.path.at(s + 0.5 * (lo + hi))
        self._avoid.append((ahead, 0.5 * (hi - lo)))
        return True

    def _bang_bang(self, p):
        """(21)/(25) toward the route point after the nearest (the goal after the last)."""
        nearest = int(np.argmin(np.linalg.norm(self.route_points - p, axis=1)))
        target = self.route_points[min(nearest + 1, len(self.route_points) - 1)]
        if nearest == len(self.route_points) - 1:
            target = self.goal
        delta = target - p
        axis = int(np.argmax(np.abs(delta)))
        return self.model.bang_bang(axis, 1 if delta[axis] >= 0 else -1, self.rng)

    def _carrot(self, x, s):
        """The point of the route farthest ahead of the robot's place s on it (arc length), up to 6 m, with
        V(x - x_eq(carrot)) within carrot_level and, all the way there, a chord from s that stays as clear of
        the cubes as the route: the law toward it outruns neither the level set nor the route's clearance
        at a corner."""
        here = carrot = self.path.at(s)
        escaping = s < self._clear_from
        for lead in self.CARROT_STEPS[1:]:
            if escaping and s + lead > self._clear_from:         # out of the sweep first, the way it was planned
                break
            point = self.path.at(s + lead)
            y = x - self.model.equilibrium(point)
            if 0.5 * y @ self.P @ y > self.carrot_level or not segment_free(self.grid, here, point, leaving=True):
                break
            if self.moving is not None and not escaping and \
                    self.moving.distance(point[None])[0] <= self.robot_radius + self.plan_clearance:
                break
            carrot = point
            if s + lead >= self.path.length:
                break
        return carrot
