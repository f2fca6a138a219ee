"""Grid A* against breadth-first search and Dijkstra, the bang-bang nominals (21) and (25), the any-angle
route, the clearance that degrades and the progress monitor."""
import itertools
from collections import deque

import numpy as np
import pytest

from lcbf_core import CubeWorld, clf, models
from lcbf_core.moving import STILL_SPEED, MovingCubes
from lcbf_core.planner import NominalPlanner, OccupancyGrid, Route, arrival, astar, way_out, with_blocked
from lcbf_core.planner.laws import CARROT_LEADS, carrot
from lcbf_core.planner.route import segment_clear, segment_free


def bfs_length(blocked, start, goal):
    """Moves on the shortest 4/6-connected path by plain breadth-first search, or None."""
    if blocked[start] or blocked[goal]:
        return None
    dist = {start: 0}
    todo = deque([start])
    while todo:
        c = todo.popleft()
        if c == goal:
            return dist[c]
        for axis in range(len(c)):
            for step in (-1, 1):
                n = c[:axis] + (c[axis] + step,) + c[axis + 1:]
                if 0 <= n[axis] < blocked.shape[axis] and not blocked[n] and n not in dist:
                    dist[n] = dist[c] + 1
                    todo.append(n)
    return None


class FakeGrid(OccupancyGrid):
    def __init__(self, blocked):
        self.blocked, self.shape = blocked, blocked.shape


@pytest.mark.parametrize('shape', [(12, 12), (7, 6, 5)])
def test_astar_matches_bfs_on_random_grids(shape):
    rng = np.random.default_rng(len(shape))
    for _ in range(150):
        grid = FakeGrid(rng.random(shape) < 0.3)
        start = tuple(int(rng.integers(0, s)) for s in shape)
        goal = tuple(int(rng.integers(0, s)) for s in shape)
        expected = bfs_length(grid.blocked, start, goal)
        path = astar(grid, start, goal)
        if expected is None:
            assert path is None
            continue
        assert len(path) - 1 == expected
        assert path[0] == start and path[-1] == goal
        for a, b in zip(path, path[1:]):
            assert sum(abs(i - j) for i, j in zip(a, b)) == 1
            assert not grid.blocked[b]


def test_occupancy_inflates_by_radius():
    world = CubeWorld([[5.0, 5.0]], [2.0], bounds=([0, 0], [10, 10]))
    grid = OccupancyGrid(world, 0.5, 0.2)                # the cube inflated to x <= 6.2
    assert grid.blocked[grid.cell_of([5.0, 5.0])]
    assert grid.blocked[grid.cell_of([5.9, 5.0])]       # cell centre 5.75
    assert not grid.blocked[grid.cell_of([6.1, 5.0])]   # cell centre 6.25
    assert OccupancyGrid(world, 0.5, 0.3).blocked[grid.cell_of([6.1, 5.0])]


def test_bang_bang_tables():
    planar = models.get('planar_two_rotor')
    rng = np.random.default_rng(0)
    assert planar.bang_bang(1, 1, rng).tolist() == [2, 2]      # up
    assert planar.bang_bang(1, -1, rng).tolist() == [0, 0]     # down
    assert planar.bang_bang(0, 1, rng).tolist() == [2, 0]      # right
    assert planar.bang_bang(0, -1, rng).tolist() == [0, 2]     # left
    uav = models.get('uav10')
    ten, five = np.deg2rad(10), np.deg2rad(5)
    up = uav.bang_bang(2, 1, rng)
    assert up[2] == pytest.approx(1.5 * 9.81) and abs(up[0]) <= five and abs(up[1]) <= five
    assert uav.bang_bang(2, -1, rng)[2] == pytest.approx(0.5 * 9.81)
    fwd = uav.bang_bang(0, 1, rng)
    assert fwd[0] == pytest.approx(ten) and fwd[2] == pytest.approx(9.81 / 0.91) and abs(fwd[1]) <= five
    assert uav.bang_bang(0, -1, rng)[0] == pytest.approx(-ten)
    assert uav.bang_bang(1, 1, rng)[1] == pytest.approx(ten)
    assert uav.bang_bang(1, -1, rng)[1] == pytest.approx(-ten)
    deltas = np.array([uav.bang_bang(0, 1, rng)[1] for _ in range(2000)])
    assert deltas.min() >= -five and deltas.max() <= five and deltas.std() > 0.5 * five / np.sqrt(3)


def test_seeded_nominal_repeats_exactly():
    uav = models.get('uav10')
    world = CubeWorld([[5.0, 5.0, 5.0]], [2.0], bounds=([0, 0, 0], [10, 10, 10]))
    runs = []
    for _ in range(2):
        planner = NominalPlanner(uav, world, seed=42, nominal='bang_bang')
        planner.set_goal([9, 9, 9])
        runs.append([planner.command(uav.equilibrium([1, 1, 1])).u for _ in range(20)])
    np.testing.assert_array_equal(runs[0], runs[1])


def test_replans_when_off_route_and_reports_no_route():
    uav = models.get('uav10')
    world = CubeWorld([[5.0, 5.0, 5.0]], [2.0], bounds=([0, 0, 0], [10, 10, 10]))
    planner = NominalPlanner(uav, world, seed=1)
    planner.set_goal([9, 9, 9])
    assert planner.command(uav.equilibrium([1, 1, 1])).replanned
    assert not planner.command(uav.equilibrium([1.1, 1, 1])).replanned
    assert planner.command(uav.equilibrium([8, 1, 1])).replanned
    walled = CubeWorld([[5.0, y, z] for y in range(1, 10, 2) for z in range(1, 10, 2)], [2.0] * 25,
                       bounds=([0, 0, 0], [10, 10, 10]))
    planner = NominalPlanner(uav, walled, seed=1)
    planner.set_goal([9, 5, 5])
    cmd = planner.command(uav.equilibrium([1, 5, 5]))
    assert cmd.status == 'no_route'
    np.testing.assert_array_equal(cmd.u, uav.u_eq)


def test_at_goal_holds_with_lqr():
    uav = models.get('uav10')
    world = CubeWorld(np.zeros((0, 3)), np.zeros(0), bounds=([0, 0, 0], [10, 10, 10]))
    planner = NominalPlanner(uav, world)
    planner.set_goal([5, 5, 5])
    cmd = planner.command(uav.equilibrium([5.1, 5, 5]))
    assert cmd.status == 'at_goal'
    assert cmd.u[0] < 0      # pitches back toward the goal


def test_within_the_approach_radius_the_lqr_brakes_instead_of_the_bang_bang():
    uav = models.get('uav10')
    world = CubeWorld(np.zeros((0, 3)), np.zeros(0), bounds=([0, 0, 0], [10, 10, 10]))
    planner = NominalPlanner(uav, world, approach_radius=2.0)
    planner.set_goal([5, 5, 5])
    x = uav.equilibrium([6.5, 5, 5])
    x[1] = -1.0                       # flying at 1 m/s toward the goal, 1.5 m short of it
    cmd = planner.command(x)
    assert cmd.status == 'approach'
    np.testing.assert_allclose(cmd.u, planner.hold(x, planner.goal))
    assert planner.command(uav.equilibrium([7.5, 5, 5])).status == 'following'
    planner.approach_radius = 0.0
    assert planner.command(x).status == 'following'


def test_the_approach_settles_at_the_goal_where_the_bang_bang_orbits():
    """Planner and plant alone (no filter, empty world), from 3 m away at rest: the robot must end
    inside goal_tolerance and nearly at rest, which the bang-bang alone (it never brakes) does not.
    (Without the filter nothing caps the speed: from farther away the bang-bang arrives too fast for
    the input box to stop it within the radius; in closed loop the filter keeps it near 1.5 m/s.)"""
    from lcbf_core.sim import rk4_step
    uav = models.get('uav10')
    world = CubeWorld(np.zeros((0, 3)), np.zeros(0), bounds=([0, 0, 0], [20, 20, 20]))

    def fly(approach_radius):
        planner = NominalPlanner(uav, world, approach_radius=approach_radius, seed=3, nominal='bang_bang')
        planner.set_goal([10, 10, 10])
        x = uav.equilibrium([7, 10, 10])
        for _ in range(3000):                 # 30 s at the 10 ms switch period, 1 ms RK4
            u = planner.command(x).u
            for _ in range(10):
                x = rk4_step(uav, x, u, 0.001)
        pos, vel = x[list(uav.position_index)], x[[i + 1 for i in uav.position_index]]
        return np.linalg.norm(pos - planner.goal), np.linalg.norm(vel)

    distance, speed = fly(2.0)
    assert distance <= 0.5 and speed <= 0.1, (distance, speed)
    distance, speed = fly(0.0)
    assert distance > 0.5 or speed > 0.1, (distance, speed)


def test_a_robot_over_a_cubes_edge_goes_round_it_to_a_goal_beside_it():
    """Over a cube's top, its goal beside the cube and within approach_radius (make swarm's map rows, moved: 13
    robots there did not arrive, nor alone): the straight line to the goal cuts the cube's edge, so the planner
    neither holds straight for the goal (the approach) nor puts the carrot behind the edge (the robot, within the
    route's clearance of the cube, starts every chord blocked on the route's grid, where every chord passes).
    Both pushed the robot at the edge, where the filter held it, 5 cm off, for good.  In closed loop with the
    filter it now arrives, and not by that edge."""
    from lcbf_core.factory import make_filter, make_planner
    from lcbf_core.params import load_config
    from lcbf_core.sim import run_scenario
    config = load_config('config/uav3d_sim.yaml')
    world = CubeWorld([[5.0, 5.0, 5.0]], [2.0], bounds=(np.zeros(3), np.full(3, 12.0)))      # faces at 4 and 6
    start, goal = np.array([5.55, 5.9, 6.65]), np.array([6.9, 6.0, 5.5])
    planner = make_planner(config, world, seed=0)
    planner.set_goal(goal)
    filt = make_filter(config, world)
    result = run_scenario(planner.model, world, filt, planner, start, goal, 20.0, control_period=filt.switch_period)
    assert result.reached_goal and not result.collided, result.summary()
    assert result.min_clearance_m > 0.15, result.min_clearance_m           # 0.046 m, held there, before
    planner = make_planner(config, world, seed=0)
    planner.set_goal(goal)
    assert planner.command(planner.model.equilibrium([5.97, 5.96, 6.22]), 0.0).status == 'following'  # held there


def test_segment_clear_against_dense_sampling():
    """segment_clear (5 cm samples, with half a step more) against the segment's distance to the cubes at 1 mm: a
    segment it passes keeps the radius everywhere past its start's own stretch, and one that keeps the radius
    and a step more everywhere passes."""
    rng = np.random.default_rng(7)
    seen = {True: 0, False: 0}
    for _ in range(300):
        world = CubeWorld(rng.uniform(0, 6, (3, 3)), rng.uniform(0.5, 2.0, 3), bounds=(np.zeros(3), np.full(3, 6.0)))
        a, b = rng.uniform(0, 6, (2, 3))
        dense = world.distance(a + np.linspace(0, 1, int(np.linalg.norm(b - a) / 1e-3) + 2)[:, None] * (b - a))
        got = segment_clear(world, a, b, 0.2)
        seen[got] += 1
        if dense[0] > 0.25:                           # a starts clear: no start's stretch to leave
            assert not got or dense.min() > 0.2
        if dense.min() > 0.25:
            assert got
    assert min(seen.values()) >= 30, seen


@pytest.mark.timing
def test_planning_a_30m_map_is_fast_enough():
    """Generous sanity bound only; the 100 ms p95 target lives in make bench."""
    import pathlib
    import time

    from lcbf_core.maps import load_map
    world = load_map(pathlib.Path(__file__).resolve().parents[3] / 'config/maps/uav3d_cluttered_a.yaml')
    planner = NominalPlanner(models.get('uav10'), world)
    planner.set_goal([27, 27, 27])
    t0 = time.perf_counter()
    assert planner.plan(np.array([2.0, 2.0, 2.0]))
    assert time.perf_counter() - t0 < 5.0


def dijkstra_length(grid, start, goal):
    """The slow reference: Dijkstra over every allowed 8/26-connected move (scipy), in cells."""
    import scipy.sparse
    import scipy.sparse.csgraph

    from lcbf_core.planner import diagonal_moves
    index = np.arange(grid.blocked.size).reshape(grid.shape)
    rows, cols, costs = [], [], []
    for cell in np.argwhere(~grid.blocked):
        cell = tuple(cell)
        for offset, length, swept in diagonal_moves(len(cell)):
            cells = [tuple(c + o for c, o in zip(cell, sub)) for sub in swept]
            if all(all(0 <= v < m for v, m in zip(c, grid.shape)) and not grid.blocked[c] for c in cells):
                rows.append(index[cell])
                cols.append(index[tuple(c + o for c, o in zip(cell, offset))])
                costs.append(length)
    graph = scipy.sparse.csr_matrix((costs, (rows, cols)), shape=(grid.blocked.size,) * 2)
    return scipy.sparse.csgraph.dijkstra(graph, indices=index[start])[index[goal]]


@pytest.mark.parametrize('k', [2, 3])
def test_diagonal_astar_is_as_short_as_dijkstra_and_cuts_no_corner(k):
    from lcbf_core.planner import astar_diagonal
    rng = np.random.default_rng(k)
    for trial in range(6):
        grid = FakeGrid(rng.random((12,) * k) < 0.3)
        free = np.argwhere(~grid.blocked)
        start, goal = (tuple(int(v) for v in free[i]) for i in rng.choice(len(free), 2, replace=False))
        path = astar_diagonal(grid, start, goal)
        reference = dijkstra_length(grid, start, goal)
        if path is None:
            assert np.isinf(reference)
            continue
        steps = np.diff(np.array(path), axis=0)
        assert np.all(np.abs(steps) <= 1) and np.all(np.any(steps != 0, axis=1))
        for a, step in zip(path, steps):          # every cell a move sweeps is free
            for sub in itertools.product(*[(0, s) if s else (0,) for s in step]):
                assert not grid.blocked[tuple(np.array(a) + sub)]
        assert np.linalg.norm(steps, axis=1).sum() == pytest.approx(reference)
        weighted = np.diff(np.array(astar_diagonal(grid, start, goal, 1.2)), axis=0)
        assert reference - 1e-9 <= np.linalg.norm(weighted, axis=1).sum() <= 1.2 * reference + 1e-9


def test_any_angle_route_is_near_the_straight_line_and_stays_free():
    uav = models.get('uav10')
    world = CubeWorld([[10.0, 10.0, 10.0]], [4.0], bounds=([0, 0, 0], [20, 20, 20]))
    planner = NominalPlanner(uav, world)
    planner.set_goal([18, 17, 16])
    assert planner.plan(np.array([1.0, 2.0, 3.0]))
    straight = np.linalg.norm(np.array([18, 17, 16]) - [1, 2, 3])
    assert planner.path.length <= 1.05 * straight
    old = NominalPlanner(uav, world, nominal='bang_bang')
    old.set_goal([18, 17, 16])
    old.plan(np.array([1.0, 2.0, 3.0]))
    assert Route(old.route_points).length >= 1.5 * straight     # the 6-connected staircase
    points = np.concatenate([np.linspace(a, b, 50) for a, b in zip(planner.route_points[:-1],
                                                                   planner.route_points[1:])])
    assert world.distance(points).min() >= planner.robot_radius + planner.clearance_used - 0.5 * np.sqrt(3) * 0.5


def passage_world(k, width, extent):
    """A wall of 0.5 m cubes across the middle of an `extent` m map with one square window `width` (a multiple of
    0.5 m) wide at its middle."""
    mid = extent / 2
    centers = [[mid, *c] for c in itertools.product(*[np.arange(0.25, extent, 0.5)] * (k - 1))
               if not all(abs(v - mid) < width / 2 for v in c)]
    return CubeWorld(centers, [0.5] * len(centers), bounds=([0.0] * k, [extent] * k))


@pytest.mark.parametrize('k, extent', [(2, 20.0), (3, 10.0)])      # a 20 m cube's failed searches took 60 s
def test_a_narrow_passage_is_planned_at_a_smaller_clearance_and_says_so(k, extent):
    model = models.get('uav10' if k == 3 else 'planar_two_rotor')
    start, goal = np.array([2.0] + [extent / 2] * (k - 1)), np.array([extent - 2.0] + [extent / 2] * (k - 1))
    planner = NominalPlanner(model, passage_world(k, 1.0, extent), grid_cell=0.25)
    planner.set_goal(goal)
    assert planner.plan(start)
    assert planner.clearance_used < planner.plan_clearance
    assert planner.clearances()[0] == 0.5 and planner.clearances()[-1] == 0.0
    walled = NominalPlanner(model, passage_world(k, 0.0, extent), grid_cell=0.25)
    walled.set_goal(goal)
    assert not walled.plan(start) and walled.clearance_used is None


def test_no_progress_replans_around_the_place_then_reports_stuck():
    uav = models.get('uav10')
    world = CubeWorld(np.zeros((0, 3)), np.zeros(0), bounds=([0, 0, 0], [20, 20, 20]))
    planner = NominalPlanner(uav, world, stall_time=2.0, max_stalls=2)
    planner.set_goal([18, 10, 10])
    x = uav.equilibrium([2, 10, 10])            # held in place, as at a gap the filter will not pass
    statuses = [(t, planner.command(x, t)) for t in np.arange(0.0, 12.0, 0.1)]
    replans = [t for t, cmd in statuses if cmd.replanned]
    assert replans[0] == 0.0 and len(replans) >= 3
    assert replans[1] == pytest.approx(2.0, abs=0.11) and planner.progress.avoid
    assert statuses[-1][1].status == 'stuck'
    np.testing.assert_allclose(statuses[-1][1].u, planner.hold(x, x[[0, 4, 8]]))
    moving = NominalPlanner(uav, world, stall_time=2.0)
    moving.set_goal([18, 10, 10])
    for i, t in enumerate(np.arange(0.0, 12.0, 0.1)):
        cmd = moving.command(uav.equilibrium([2 + 0.1 * i, 10, 10]), t)       # 1 m/s along the route
        assert cmd.status == 'following' and (not cmd.replanned or t == 0.0)


def test_a_stuck_planner_tries_afresh_after_stuck_retry():
    """stuck_retry 3 s: held in place until stuck (the other robots in its way, say), then 3 s later it forgets its
    stalls and plans again, following a route; with 0 it holds for good."""
    uav = models.get('uav10')
    world = CubeWorld(np.zeros((0, 3)), np.zeros(0), bounds=([0, 0, 0], [20, 20, 20]))
    x = uav.equilibrium([2, 10, 10])
    for retry in (3.0, 0.0):
        planner = NominalPlanner(uav, world, stall_time=2.0, max_stalls=2, stuck_retry=retry)
        planner.set_goal([18, 10, 10])
        statuses = [(round(t, 1), planner.command(x, t)) for t in np.arange(0.0, 15.0, 0.1)]
        stuck = min(t for t, cmd in statuses if cmd.status == 'stuck')
        after = [(t, cmd) for t, cmd in statuses if t > stuck]
        if retry:
            again = min(t for t, cmd in after if cmd.status != 'stuck')
            assert again == pytest.approx(stuck + retry, abs=0.11)
            assert dict(after)[again].replanned and dict(after)[again].status == 'following'
        else:
            assert all(cmd.status == 'stuck' for _, cmd in after)


def swept_on_the_way(planner, cubes, start=0.0):
    """Whether `cubes` are, at the robot's earliest to latest arrival, on the planner's route from arc length start."""
    s = np.arange(start, planner.path.length, 0.05)
    window = arrival(s, planner.ARRIVAL, planner.SWEEP_TIME)
    return cubes.swept(np.array([planner.path.at(v) for v in s]), *window, 0.2).any()


def test_a_route_goes_around_where_a_moving_cube_will_be_and_leaves_its_way_first():
    planar = models.get('planar_two_rotor')
    world = CubeWorld(np.zeros((0, 2)), np.zeros(0), bounds=([0, 0], [20, 10]))
    planner = NominalPlanner(planar, world, plan_clearance=0.3)
    planner.set_goal([17, 5])
    x = planar.equilibrium([3, 5])
    assert planner.command(x, 0.0).replanned
    head_on = MovingCubes([[6.6, 5.0]], [1.0], [[-1.0, 0.0]])     # 2.6 s from meeting it: no evading yet
    planner.set_moving(head_on.still())            # frozen where it is: the route meets it on the way
    assert planner.command(x, 0.1).replanned
    assert swept_on_the_way(planner, head_on)
    planner.set_moving(head_on)
    assert planner.command(x, 0.2).replanned       # it will cross the route: around where it will be
    assert not swept_on_the_way(planner, head_on)
    assert not planner.command(x, 0.3).replanned   # the same cube a moment later: no replan
    planner.set_moving(head_on)
    assert not planner.command(x, 0.4).replanned
    chasing = MovingCubes([[1.0, 5.0]], [1.0], [[0.5, 0.0]])      # slower than the robot: no detour
    planner.set_goal([17, 5])
    planner.set_moving(chasing)
    x_fast = x.copy()
    x_fast[1] = 1.0                                               # flying on at 1 m/s: it will not meet it
    assert planner.command(x_fast, 0.5).replanned and planner.path.length == pytest.approx(14.0)
    in_its_way = MovingCubes([[5.0, 5.0]], [1.0], [[-1.0, 0.0]])  # the robot is in its sweep already
    planner.set_moving(in_its_way)
    x_up = x.copy()
    x_up[3] = 1.5                                                 # leaving at 1.5 m/s: it will not meet it
    assert planner.command(x_up, 0.6).replanned
    assert planner._clear_from > 0.0
    assert np.linalg.norm(planner.path.at(planner._clear_from) - [3, 5]) <= 1.5      # out of it, near by
    assert not swept_on_the_way(planner, in_its_way, planner._clear_from)


def test_the_way_out_of_a_sweep_does_not_go_through_the_cube():
    grid = OccupancyGrid(CubeWorld(np.zeros((0, 2)), np.zeros(0), bounds=([0, 0], [20, 10])), 0.5, 0.2)
    robot = np.array([5.0, 5.0])
    swept = np.ones(grid.shape, bool)
    behind, aside = grid.cell_of([7.25, 5.25]), grid.cell_of([5.25, 7.75])      # 2.26 and 2.76 m away
    swept[behind] = swept[aside] = False
    out = with_blocked(grid, swept)
    between = MovingCubes([[6.2, 5.0]], [1.0], [[0.0, 0.0]])
    pace = NominalPlanner.ARRIVAL
    assert way_out(out, grid, between, robot, robot, pace, 3.0, 0.2, 3.0) == aside
    elsewhere = MovingCubes([[15.0, 5.0]], [1.0], [[0.0, 0.0]])
    assert way_out(out, grid, elsewhere, robot, robot, pace, 3.0, 0.2, 3.0) == behind
    assert way_out(out, grid, elsewhere, robot, robot, pace, 3.0, 0.2, 2.0) is None          # beyond reach


def test_a_robot_waiting_where_a_cube_will_come_holds_out_of_its_way():
    planar = models.get('planar_two_rotor')
    world = CubeWorld(np.zeros((0, 2)), np.zeros(0), bounds=([0, 0], [20, 10]))
    planner = NominalPlanner(planar, world, plan_clearance=0.3)
    x = planar.equilibrium([10, 5])
    np.testing.assert_allclose(planner.command(x, 0.0).u, planner.hold(x, [10, 5]))       # no goal: holds
    far = MovingCubes([[2.0, 5.0]], [1.0], [[1.0, 0.0]])          # 7 s from coming within 1 m: no matter
    planner.set_moving(far)
    np.testing.assert_allclose(planner.command(x, 0.1).u, planner.hold(x, [10, 5]))
    coming = MovingCubes([[7.5, 5.0]], [1.0], [[1.0, 0.0]])       # 1.5 s
    planner.set_moving(coming)
    cmd = planner.command(x, 0.2)
    target = planner._hold_target
    assert cmd.status == 'no_goal' and abs(target[1] - 5.0) >= 1.0 and abs(target[0] - 10.0) <= 1.0
    assert not coming.swept(target[None], *arrival(np.linalg.norm(target - [10, 5]), planner.ARRIVAL,
                                                   planner.HOLD_SWEEP, stay=True), 0.5).any()
    np.testing.assert_allclose(cmd.u, planner.hold(x, target))
    planner.set_goal([10, 5])                       # holding at the goal: the same
    assert planner.command(x, 0.3).status == 'at_goal' and planner._hold_target is not None


def test_the_evasion_moves_a_two_rotor_out_of_a_cubes_column_faster_than_the_hold():
    """make moving, planar 1 m/s, seed 22: the hold's LQR (Q = I) took the robot 0.2 m aside in the 2 s before a
    falling cube hit it, its hold target 1 m aside.  From hover, the evasion's gain goes nearly twice as far
    in 2 s (0.65 against 0.34 m); with it that run missed the cube."""
    from lcbf_core.sim import rk4_step
    planar = models.get('planar_two_rotor')
    planner = NominalPlanner(planar, CubeWorld(np.zeros((0, 2)), np.zeros(0), bounds=([0, 0], [20, 10])))
    moved = {}
    for name, K in (('hold', planner.K), ('evade', planner.K_evade)):
        x = planar.equilibrium([10.0, 5.0])
        for _ in range(2000):
            x = rk4_step(planar, x, clf.lqr_law(planar, K, x, [9.0, 5.0]), 1e-3)
        moved[name] = 10.0 - x[0]
    assert moved['evade'] > max(0.6, 1.8 * moved['hold']), moved


def test_a_robot_flying_at_a_moving_cube_evades_it_and_not_a_still_one():
    planar = models.get('planar_two_rotor')
    world = CubeWorld(np.zeros((0, 2)), np.zeros(0), bounds=([0, 0], [20, 10]))
    x = planar.equilibrium([5, 5])
    x[1] = 1.0                                                     # flying +x at 1 m/s
    for velocity, evades in (([-1.0, 0.0], True), ([0.0, 0.0], False), ([0.0, 1.0], False)):
        planner = NominalPlanner(planar, world, plan_clearance=0.3)
        planner.set_goal([17, 5])
        cube = MovingCubes([[8.5, 5.0]], [1.0], [velocity])        # head-on: they meet in 1.2 s
        if velocity[1]:
            cube = MovingCubes([[10.0, 1.0]], [1.0], [velocity])   # crossing 5 m ahead, after the robot passed
        planner.set_moving(cube)
        cmd = planner.command(x, 0.0)
        assert (cmd.status == 'evading') == evades
        if evades:
            target = planner._hold_target
            assert abs(target[1] - 5.0) >= 1.0 and abs(target[0] - 5.0) <= 1.5          # aside, not ahead
            np.testing.assert_allclose(cmd.u, clf.lqr_law(planar, planner.K_evade, x, target))


def test_two_robots_hovering_side_by_side_go_on_and_do_not_hold_for_good():
    """make swarm's 3D swap of two robots, seeds 7 and 9: they came to hover 1.24 m apart, each inside the other's
    evasion reach (its cube grown by the clearance), and each planner, taking the other's drift of a few mm/s for
    motion, held out of its way for good: neither arrived in 90 s.  One within the reach, slower than STILL_SPEED
    and not closing in faster (the two robots' velocities), is routed around; one that closes or passes is evaded,
    as one that will meet it."""
    uav = models.get('uav10')
    world = CubeWorld(np.zeros((0, 3)), np.zeros(0), bounds=([0, 0, 0], [20, 20, 10]))
    a, b = [10.46, 9.24, 4.73], [11.35, 9.62, 5.51]
    velocity_rows, drift = [1, 5, 9], [0.004, -0.002, 0.001]
    for here, other, goal in ((a, b, [13.06, 2.61, 4.0]), (b, a, [6.94, 17.39, 6.0])):
        planner = NominalPlanner(uav, world)
        reach = 0.4 / 2 + planner.robot_radius + planner.plan_clearance
        assert np.all(np.abs(np.subtract(here, other)) <= reach)                    # within each other's reach
        toward = np.subtract(here, other) / np.linalg.norm(np.subtract(here, other))    # from the other to here
        for centre, velocity, own, status in (
                (other, drift, 0.0, 'following'),
                (other, [0.0, 0.0, 0.0], 0.0, 'following'),                   # still: not a mover at all
                (other, 0.5 * STILL_SPEED * toward, 0.0, 'following'),        # closing, slowly
                (other, 0.5 * STILL_SPEED * toward, -0.3 * STILL_SPEED, 'following'),  # both, still too slowly
                (other, drift, -3.0 * STILL_SPEED, 'evading'),                 # this one flies at the other
                (other, drift, 3.0 * STILL_SPEED, 'following'),                # and away from it
                (other, 2.0 * STILL_SPEED * toward, 0.0, 'evading'),           # not still
                (other, 0.5 * np.cross(toward, [0.0, 0.0, 1.0]), 0.0, 'evading'),   # passing
                (np.add(here, [0.0, 0.0, 1.0]), [0.0, 0.0, -0.5], 0.0, 'evading')):     # coming down from above
            planner = NominalPlanner(uav, world)
            planner.set_goal(goal)
            planner.set_moving(MovingCubes([centre], [0.4], [velocity]))
            x = uav.equilibrium(here)
            x[velocity_rows] = own * toward                        # along `toward`: away from the other
            assert planner.command(x, 0.0).status == status, (here, velocity, own)


def carrot_by_lead(model, P, level, x, path, s, grid, clear_from=0.0, moving=None, clearance=0.0, world=None,
                   radius=0.0):
    """laws.carrot's reference: every lead in turn, nearest first, until one fails; then, from a blocked cell,
    back from the last that passed to the first whose chord keeps `radius` from the cubes of `world`."""
    here = path.at(s)
    passed = [here]
    escaping = s < clear_from
    for lead in CARROT_LEADS[1:]:
        if escaping and s + lead > clear_from:
            break
        point = path.at(s + lead)
        y = x - model.equilibrium(point)
        if 0.5 * y @ P @ y > level or not segment_free(grid, here, point, leaving=True):
            break
        if moving is not None and not escaping and moving.distance(point[None])[0] <= clearance:
            break
        passed.append(point)
        if s + lead >= path.length:
            break
    while len(passed) > 1 and world is not None and grid.blocked[grid.cell_of(here)] \
            and not segment_clear(world, here, passed[-1], radius):
        passed.pop()
    return passed[-1]


@pytest.mark.parametrize('k', [2, 3])
def test_the_carrot_tests_every_lead_at_once_as_one_by_one(k):
    """carrot (all leads in one pass) against carrot_by_lead, on random cluttered maps, routes, states, moving
    cubes and sweeps left: the same point every time, including routes that start in a blocked cell (leaving),
    carrots cut short by a corner, a chord nearer a cube than the robot radius, the level set (also at exactly a
    lead's V), a cube or the sweep, routes shorter than the leads, and NaN states."""
    rng = np.random.default_rng(5)
    model = models.get('uav10' if k == 3 else 'planar_two_rotor')
    P = clf.lqr(model)
    cut = {'level': 0, 'corner': 0, 'end': 0, 'chord': 0}
    for trial in range(500):
        world = CubeWorld(rng.uniform(0, 12, (12, k)), rng.uniform(0.5, 2.0, 12),
                          bounds=(np.zeros(k), np.full(k, 12.0)))
        grid = OccupancyGrid(world, 0.5, 0.7 if trial % 2 else 0.2)      # 0.7: a route's clearance, as planned
        route = Route(rng.uniform(0, 12, (rng.integers(1, 5), k)))
        s = rng.uniform(0, route.length + 1.0)
        if trial % 2:         # as A* routes are: through cell centres, samples on the cells' faces
            route = Route(0.25 + 0.5 * rng.integers(0, 24, (rng.integers(1, 5), k)))
            s = 0.125 * rng.integers(0, 8 * int(route.length) + 8)
        x = model.equilibrium(route.at(s) + rng.normal(0, 0.3, k))
        x[k:] += rng.normal(0, 0.5, model.n - k)
        moving = MovingCubes(rng.uniform(0, 12, (3, k)), [1.0] * 3, rng.normal(0, 1, (3, k))) if trial % 3 else None
        level = rng.choice([2.0, 5.0, 50.0])
        if trial % 5 == 1:    # the level exactly one lead's V: the same rounding must decide
            y = x - model.equilibrium(route.at(s + CARROT_LEADS[rng.integers(1, len(CARROT_LEADS))]))
            level = 0.5 * y @ P @ y
        if trial % 7 == 3:    # a state gone NaN: what the lead-by-lead loop does with it
            x[k] = np.nan
        args = (model, P, level, x, route, s, grid, rng.uniform(0, route.length + 1.0) * (trial % 4 == 0), moving, 0.7,
                *((world, 0.3) if trial % 3 != 1 else ()))
        got, want = carrot(*args), carrot_by_lead(*args)
        assert np.array_equal(got, want), (trial, got, want)
        lead = float(np.linalg.norm(want - route.at(s)))
        cut['end'] += bool(np.allclose(want, route.at(route.length)))
        cut['chord'] += len(args) > 10 and not np.array_equal(want, carrot_by_lead(*args[:10]))
        cut['corner'] += 0.0 < lead < 5.9 and not segment_free(grid, route.at(s), route.at(s + lead + 0.2), True)
        y = x - model.equilibrium(route.at(s + lead + 0.2))
        cut['level'] += 0.0 < lead < 5.9 and 0.5 * y @ P @ y > args[2]
    assert min(cut.values()) >= 10, cut                  # every way a carrot is cut short was met
