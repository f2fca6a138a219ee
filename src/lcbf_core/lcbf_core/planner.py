"""Grid A* and the paper's bang-bang nominal commands, (21) and (25).

The nominal is deliberately crude, as in the paper: it points the robot along
the next A* move at full input and leaves safety and convergence to the filter.
It never brakes, so near the goal it orbits it (once for 66 s in a demo run)
instead of settling: within `approach_radius` of the goal (our addition; 0
turns it off) it switches to the LQR hold at the goal, which brakes and
converges, and within `goal_tolerance` the goal counts as reached.
"""
import heapq
import math
from dataclasses import dataclass

import numpy as np

from . import clf


class OccupancyGrid:
    """Cells of edge `cell` over the world bounds; a cell is blocked when its centre lies in a cube
    inflated by `inflation` (the robot radius) on every side."""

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

    def cell_of(self, p):
        idx = np.floor((np.asarray(p, float) - self.origin) / self.cell).astype(int)
        return tuple(int(v) for v in np.clip(idx, 0, np.array(self.shape) - 1))

    def centre(self, cell):
        return self.origin + (np.asarray(cell, float) + 0.5) * self.cell

    def nearest_free(self, cell):
        """The free cell nearest `cell` by breadth-first search, or None if all are blocked."""
        if not self.blocked[cell]:
            return cell
        seen, frontier = {cell}, [cell]
        while frontier:
            nxt = []
            for c in frontier:
                for n in self.neighbours(c):
                    if n not in seen:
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
            path = []
            while cell is not None:
                path.append(cell)
                cell = parent[cell]
            return path[::-1]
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


def bang_bang(model, axis, sign, rng):
    """The nominal input for a move along +-axis: (21) planar, (25) quadrotor, full stick or speed for the
    velocity-tracking models."""
    if model.name == 'planar_two_rotor':
        top = model.u_max[0]
        table = {(0, 1): [top, 0.0], (0, -1): [0.0, top], (1, 1): [top, top], (1, -1): [0.0, 0.0]}   # (21)
        return np.array(table[(axis, sign)])
    if model.name == 'uav10':
        tilt = model.u_max[0]
        delta = rng.uniform(-np.deg2rad(5), np.deg2rad(5), 2)
        u = np.array([delta[0], delta[1], model.u_eq[2]])                                           # (25)
        if axis == 2:
            u[2] = model.u_max[2] if sign > 0 else model.u_min[2]
        else:
            u[axis] = sign * tilt
        return u
    if model.name in ('tello_translational', 'velocity_setpoint'):
        u = np.zeros(3)                   # full stick (full speed) along the move, like (25) without the delta
        u[axis] = sign * model.u_max[axis]
        return u
    raise ValueError(f'no bang-bang nominal for model {model.name!r}')


@dataclass
class NominalCommand:
    u: np.ndarray
    status: str          # 'following', 'approach', 'at_goal', 'no_route', 'no_goal'
    replanned: bool


class NominalPlanner:
    """A* route to the goal and the bang-bang nominal along it.

    grid_cell (m); plan_clearance (m): extra inflation beyond the robot radius, so that
    routes avoid gaps too narrow for the filter to let the robot through at speed;
    replan_distance: leave the route by more than this (m) and
    it replans; approach_radius (m): within it, the LQR hold at the goal (status 'approach',
    and 'at_goal' within goal_tolerance); seed: the generator of the random delta in (25).
    """

    RETRY_CALLS = 100      # after a failed search, calls before the next one (1 s at 100 Hz)

    def __init__(self, model, world, grid_cell=0.5, robot_radius=0.2, plan_clearance=0.5, replan_distance=1.0,
                 goal_tolerance=0.5, approach_radius=2.0, seed=0):
        self.model = model
        self.grid_cell, self.robot_radius = float(grid_cell), float(robot_radius)
        self.plan_clearance = float(plan_clearance)
        self.replan_distance, self.goal_tolerance = float(replan_distance), float(goal_tolerance)
        self.approach_radius = float(approach_radius)
        self.rng = np.random.default_rng(seed)
        self.K = clf.lqr_gain(model, clf.lqr(model))       # the hold: LQR with Q = I, R = I
        self.goal = None
        self.route = None
        self.route_points = None
        self._retry_in = 0
        self.set_world(world)

    def set_world(self, world):
        self.grid = OccupancyGrid(world, self.grid_cell, self.robot_radius + self.plan_clearance)
        self.route, self._retry_in = None, 0

    def set_goal(self, goal):
        self.goal = np.asarray(goal, float)
        self.route, self._retry_in = None, 0

    def plan(self, position):
        """Route from `position` to the goal; False when there is none."""
        start = self.grid.nearest_free(self.grid.cell_of(position))
        goal = self.grid.nearest_free(self.grid.cell_of(self.goal))
        path = astar(self.grid, start, goal) if start is not None and goal is not None else None
        self.route = path
        self.route_points = None if path is None else np.array([self.grid.centre(c) for c in path])
        return path is not None

    def hold(self, x, q):
        """LQR hold of state x at position q, clipped to the input box."""
        u = self.model.u_eq - self.K @ (x - self.model.equilibrium(q))
        return np.clip(u, self.model.u_min, self.model.u_max)

    def command(self, x):
        """NominalCommand for state x (n,)."""
        p = x[list(self.model.position_index)]
        if self.goal is None:
            return NominalCommand(self.hold(x, p), 'no_goal', False)
        to_goal = np.linalg.norm(p - self.goal)
        if to_goal <= max(self.goal_tolerance, self.approach_radius):
            status = 'at_goal' if to_goal <= self.goal_tolerance else 'approach'
            return NominalCommand(self.hold(x, self.goal), status, False)
        replanned = False
        if self.route is None or np.min(np.linalg.norm(self.route_points - p, axis=1)) > self.replan_distance:
            if self._retry_in > 0:               # a search just failed: do not repeat it every call
                self._retry_in -= 1
                return NominalCommand(self.model.u_eq.copy(), 'no_route', False)
            replanned = True
            if not self.plan(p):
                self._retry_in = self.RETRY_CALLS
                return NominalCommand(self.model.u_eq.copy(), 'no_route', True)
        nearest = int(np.argmin(np.linalg.norm(self.route_points - p, axis=1)))
        target = self.route_points[min(nearest + 1, len(self.route_points) - 1)]
        if nearest == len(self.route_points) - 1:
            target = self.goal
        delta = target - p
        axis = int(np.argmax(np.abs(delta)))
        return NominalCommand(bang_bang(self.model, axis, 1 if delta[axis] >= 0 else -1, self.rng),
                              'following', replanned)
