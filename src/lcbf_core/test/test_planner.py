"""Grid A* against breadth-first search, and the bang-bang nominals (21) and (25)."""
from collections import deque

import numpy as np
import pytest

from lcbf_core import CubeWorld, models
from lcbf_core.planner import NominalPlanner, OccupancyGrid, astar, bang_bang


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
    assert bang_bang(planar, 1, 1, rng).tolist() == [2, 2]      # up
    assert bang_bang(planar, 1, -1, rng).tolist() == [0, 0]     # down
    assert bang_bang(planar, 0, 1, rng).tolist() == [2, 0]      # right
    assert bang_bang(planar, 0, -1, rng).tolist() == [0, 2]     # left
    uav = models.get('uav10')
    ten, five = np.deg2rad(10), np.deg2rad(5)
    up = bang_bang(uav, 2, 1, rng)
    assert up[2] == pytest.approx(1.5 * 9.81) and abs(up[0]) <= five and abs(up[1]) <= five
    assert bang_bang(uav, 2, -1, rng)[2] == pytest.approx(0.5 * 9.81)
    fwd = bang_bang(uav, 0, 1, rng)
    assert fwd[0] == pytest.approx(ten) and fwd[2] == pytest.approx(9.81 / 0.91) and abs(fwd[1]) <= five
    assert bang_bang(uav, 0, -1, rng)[0] == pytest.approx(-ten)
    assert bang_bang(uav, 1, 1, rng)[1] == pytest.approx(ten)
    assert bang_bang(uav, 1, -1, rng)[1] == pytest.approx(-ten)
    deltas = np.array([bang_bang(uav, 0, 1, rng)[1] for _ in range(2000)])
    assert deltas.min() >= -five and deltas.max() <= five and deltas.std() > 0.5 * five / np.sqrt(3)


def test_seeded_nominal_repeats_exactly():
    uav = models.get('uav10')
    world = CubeWorld([[5.0, 5.0, 5.0]], [2.0], bounds=([0, 0, 0], [10, 10, 10]))
    runs = []
    for _ in range(2):
        planner = NominalPlanner(uav, world, seed=42)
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
        planner = NominalPlanner(uav, world, approach_radius=approach_radius, seed=3)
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


def test_planning_a_30m_map_is_fast_enough():
    """Generous sanity bound only; the 100 ms p95 target lives in make bench."""
    import time
    from lcbf_core.maps import load_map
    import pathlib
    world = load_map(pathlib.Path(__file__).resolve().parents[3] / 'config/maps/uav3d_cluttered_a.yaml')
    planner = NominalPlanner(models.get('uav10'), world)
    planner.set_goal([27, 27, 27])
    t0 = time.perf_counter()
    assert planner.plan(np.array([2.0, 2.0, 2.0]))
    assert time.perf_counter() - t0 < 5.0
