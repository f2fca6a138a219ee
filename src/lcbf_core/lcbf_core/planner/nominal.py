"""NominalPlanner: the route to the goal and the nominal command along it (see the package docstring)."""
import math
from dataclasses import dataclass

import numpy as np

from .. import clf
from ..moving import STILL_SPEED, MovingCubes
from .grid import OccupancyGrid, with_blocked
from .laws import bang_bang, carrot
from .progress import ProgressMonitor
from .route import Route, segment_clear, segment_free, shortcut
from .search import astar, astar_diagonal
from .sweeps import flight_clear, swept_cells, way_out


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
    approach_radius (m): within it, with the goal in sight (_goal_in_sight), the LQR hold at the goal (status
    'approach'; 'at_goal' within goal_tolerance); seed: the generator of the random delta in (25); nominal:
    'path_following' or 'bang_bang'; carrot_level: the CLF value at the carrot; stall_time (s, 0: off),
    stall_distance (m), max_stalls, stuck_retry (s, 0: never): the progress monitor.
    """

    RETRY_CALLS = 100      # after a failed search, calls before the next one (1 s at 100 Hz)
    ASTAR_WEIGHT = 1.2             # routes within 20% of the shortest before the shortcut, in a tenth the time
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
                 stall_time=5.0, stall_distance=0.5, max_stalls=3, stuck_retry=0.0):
        if nominal not in ('path_following', 'bang_bang'):
            raise ValueError(f"nominal must be 'path_following' or 'bang_bang', got {nominal!r}")
        self.model, self.nominal = model, nominal
        self.grid_cell, self.robot_radius = float(grid_cell), float(robot_radius)
        self.plan_clearance = float(plan_clearance)
        self.replan_distance, self.goal_tolerance = float(replan_distance), float(goal_tolerance)
        self.approach_radius = float(approach_radius)
        self.carrot_level = float(carrot_level)
        self.progress = ProgressMonitor(stall_time, stall_distance, max_stalls, stuck_retry)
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
        """No progress along any route after max_stalls replans: it holds until a new goal or map, or stuck_retry."""
        return self.progress.stuck

    def _forget_route(self):
        self.route = self.route_points = self.path = None
        self._retry_in = 0
        self.progress.reset()
        self._dodge_in, self._sweep_due, self._clear_from = 0, self.moving is not None, 0.0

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
        if self.progress.avoid:
            grid = self.progress.avoided(grid)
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

    def hold(self, x, q):
        """LQR hold of state x at position q, clipped to the input box."""
        return clf.lqr_law(self.model, self.K, x, q)

    def command(self, x, t=None):
        """NominalCommand for state x (n,) at time t (s; None: no progress monitor)."""
        p = x[list(self.model.position_index)]
        if self.goal is None:
            return NominalCommand(self.hold(x, self._hold_point(p, p)), 'no_goal', False)
        to_goal = np.linalg.norm(p - self.goal)
        if to_goal <= self.goal_tolerance or (to_goal <= self.approach_radius and self._goal_in_sight(p)):
            status = 'at_goal' if to_goal <= self.goal_tolerance else 'approach'
            return NominalCommand(self.hold(x, self._hold_point(self.goal, p)), status, False)
        if self.progress.retry(t):
            self.route = None            # a fresh search: what blocked the robot (another robot) may have moved
        if self.progress.stuck:
            return NominalCommand(self.hold(x, self._hold_point(p, p)), 'stuck', False)
        if self._threatened(x, p):
            target = self._hold_point(p, p)
            if not self._hold_trapped:                # a way out of theirs, or none needed: hold there
                if t is not None:
                    self.progress.wait(t)
                return NominalCommand(clf.lqr_law(self.model, self.K_evade, x, target), 'evading', False)
        replanned = False
        where = None if self.route is None else self.path.project(p)       # (arc length, distance), once a call
        if where is None or self._off_route(p, where[1]) > self.replan_distance \
                or self.progress.stalled(self.path, where[0], t) \
                or self._swept_ahead(p, where[0]):
            if self.progress.stuck:
                return NominalCommand(self.hold(x, p), 'stuck', True)
            if self._retry_in > 0:               # a search just failed: do not repeat it every call
                self._retry_in -= 1
                return NominalCommand(self.model.u_eq.copy(), 'no_route', False)
            replanned = True
            if not self.plan(p):
                if self.progress.avoid:          # the only routes pass where it stalled
                    self.progress.give_up(t)
                    return NominalCommand(self.hold(x, p), 'stuck', True)
                self._retry_in = self.RETRY_CALLS
                return NominalCommand(self.model.u_eq.copy(), 'no_route', True)
            self.progress.restart(t)
            where = self.path.project(p)
        if self.nominal == 'bang_bang':
            return NominalCommand(bang_bang(self.model, self.route_points, self.goal, p, self.rng), 'following',
                                  replanned)
        target = carrot(self.model, self.P, self.carrot_level, x, self.path, where[0], self.grid, self._clear_from,
                        self.moving, self.robot_radius + self.plan_clearance, self.world, self.robot_radius)
        return NominalCommand(self.hold(x, target), 'following', replanned)

    def _goal_in_sight(self, p):
        """Whether the straight line from p to the goal keeps the robot radius from the cubes: else the approach's
        straight hold would push the robot at a cube between the two, where the filter holds it off for good,
        and the route goes on around."""
        return segment_clear(self.world, p, self.goal, self.robot_radius)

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
        relative = paths.velocities - velocity
        reach = self.robot_radius + self.plan_clearance
        offset = paths.centers - p
        # A still one (STILL_SPEED) already within the reach threatens only while the two close in: two robots
        # hovering side by side, each inside the other's reach and evading the other's drift of a few mm/s, held
        # for good.
        inside = np.all(np.abs(offset) <= paths.sizes[:, None] / 2 + reach, axis=1)
        still = np.linalg.norm(paths.velocities, axis=1) < STILL_SPEED
        closing = np.einsum('ij,ij->i', offset, relative) < -STILL_SPEED * np.linalg.norm(offset, axis=1)
        keep = ~(inside & still) | closing
        threats = MovingCubes(paths.centers[keep], paths.sizes[keep], relative[keep], paths.stamp)
        return bool(threats.swept(p[None], 0.0, self.EVADE_TIME, reach).any())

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
