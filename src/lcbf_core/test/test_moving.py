"""Moving cubes (docs/moving.md): the margin's gradient, D(q, t) and dD/dt against brute force, and closed
loops whose true h, worked out over the cubes' true positions, stays >= 0."""
import math

import numpy as np
import pytest

from lcbf_core import CubeWorld
from lcbf_core.factory import make_filter, make_planner
from lcbf_core.margin import BoxMargin
from lcbf_core.moving import MovingCubes, MovingMargin, MovingTruth, frozen, joined
from lcbf_core.params import load_config
from lcbf_core.sim import rk4_step, run_scenario

COUPLED = np.array([[2.0, 0.9, 0.3], [0.9, 1.5, -0.4], [0.3, -0.4, 1.0]])


@pytest.mark.parametrize('M', [COUPLED, np.diag([2.0, 1.5, 1.0])], ids=['coupled', 'diagonal'])
def test_the_margin_gradient_is_its_central_difference(M):
    margin = BoxMargin(M)
    rng = np.random.default_rng(1)
    dq = rng.uniform(-3, 3, (200, 3))
    half = rng.uniform(0.2, 1.0, 200)
    _, grad = margin.with_gradient(dq, half)
    h = 1e-6
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = h
        numeric = (margin(dq + step, half) - margin(dq - step, half)) / (2 * h)
        np.testing.assert_allclose(grad[:, axis], numeric, atol=1e-5)


def saturated(m, b):
    """s(m) of docs/moving.md, one value at a time: b (1 - exp(-m/b)) to 3b, then a line to b at 4b."""
    if m <= 3 * b:
        return b * (1 - math.exp(-m / b))
    return min(b, b * (1 - math.exp(-3)) + math.exp(-3) * (m - 3 * b))


def brute_D(M, b, eps, r, cubes, q, t, below, horizon=0.0):
    """min(below, min over every cube, inflated by |v| horizon, of s(m) - eps): every cube, no pruning."""
    margin = BoxMargin(M)
    half = cubes.sizes / 2 + r + horizon * np.linalg.norm(cubes.velocities, axis=1)
    return np.array([min(d, min(saturated(margin(c[None] - p, w)[0], b) - eps for c, w in zip(cubes.at(t), half)))
                     for p, d in zip(q, below)])


@pytest.mark.parametrize('horizon', [0.0, 0.6])
@pytest.mark.parametrize('M', [COUPLED, np.diag([2.0, 1.5, 1.0])], ids=['coupled', 'diagonal'])
def test_moving_D_and_its_rate_against_brute_force(M, horizon):
    rng = np.random.default_rng(2)
    cubes = MovingCubes(rng.uniform(0, 6, (6, 3)), rng.uniform(0.5, 2.0, 6), rng.uniform(-1, 1, (6, 3)), stamp=0.3)
    q = np.round(rng.uniform(-1, 7, (400, 3)) / 0.2) * 0.2
    below = rng.uniform(0.2, 1.5, 400) - 1e-3
    mm = MovingMargin(M, 1.5, 1e-3, 0.2, horizon)
    t = 1.1
    D, rate = mm(cubes, q, t, below)
    np.testing.assert_allclose(D, brute_D(M, 1.5, 1e-3, 0.2, cubes, q, t, below, horizon), atol=1e-12)
    h = 1e-6
    numeric = (brute_D(M, 1.5, 1e-3, 0.2, cubes, q, t + h, below, horizon) -
               brute_D(M, 1.5, 1e-3, 0.2, cubes, q, t - h, below, horizon)) / (2 * h)
    smooth = np.abs(numeric - rate) < 1e-3
    assert smooth.mean() > 0.97                  # the rest sit where the minimising piece changes
    assert np.count_nonzero(rate) > 50           # the moving cubes do attain the min at many points
    # One point at a time (the active q's, every step: its own path for a diagonal M), the same numbers.
    one = np.array([np.concatenate(mm(cubes, p[None], t, [d])) for p, d in zip(q, below)])
    np.testing.assert_allclose(one, np.column_stack([D, rate]), atol=1e-12)


def test_frozen_adds_the_cubes_where_they_are():
    world = CubeWorld([[1.0, 1.0, 1.0]], [1.0], bounds=(np.zeros(3), np.full(3, 5.0)))
    cubes = MovingCubes([[3.0, 3.0, 3.0]], [0.5], [[1.0, 0.0, 0.0]])
    both = frozen(world, cubes)
    assert len(both) == 2 and both.distance(np.array([[3.0, 3.0, 3.5]]))[0] == pytest.approx(0.25)


def test_cubes_bounce_off_the_bounds():
    cubes = MovingCubes([[4.5, 1.0]], [1.0], [[1.0, 0.0]])
    bounds = (np.zeros(2), np.full(2, 5.0))
    for _ in range(100):
        cubes = cubes.advanced(0.01, bounds)
    np.testing.assert_allclose(cubes.centers, [[3.5, 1.0]], atol=1e-9)   # touching the wall at 4.5: back 1 m
    np.testing.assert_allclose(cubes.velocities, [[-1.0, 0.0]])


CASES = {   # start, goal, cube centre, velocity: a cube that crosses the route as the robot gets there, one
            # that chases it from 2 m behind (the moving-aware planner lets it pass: 25 s to the goal, not 8)
    'crossing': ([2.5, 5.0, 5.0], [12.5, 5.0, 5.0], [7.0, 7.5, 5.1], [0.0, -0.5, 0.0]),
    'chasing': ([3.0, 5.0, 5.0], [12.5, 5.0, 5.0], [1.0, 5.0, 5.0], [0.6, 0.0, 0.0]),
}


def fly(case, frozen_cubes, ahead=False):
    """(result, deficits): per step that met the moving cubes' condition (status 'ok', the same q_j at the next
    step), how far h_j, by brute force over the cube where it truly was and with the filter's inflation, fell
    below the hold's bound (1 - gamma dt) h_j by the next step (positive: the condition failed).  The cube
    does not bounce within these flights; the map has no static cube, so D(q) = b - eps without it.
    ahead: the filter searches ahead, as the node runs it; else each switch searches in its step (Algorithm 1)."""
    config = load_config('config/uav3d_moving.yaml')
    world = CubeWorld(np.zeros((0, 3)), np.zeros(0), bounds=(np.zeros(3), np.full(3, 14.0)))
    start, goal, centre, velocity = (np.array(v, float) for v in CASES[case])
    cubes = MovingCubes([centre], [1.0], [velocity])
    filt, planner = make_filter(config, world), make_planner(config, world, seed=0)
    planner.set_goal(goal)
    dt = filt.switch_period
    result = run_scenario(planner.model, world, filt, planner, start, goal, 40.0,
                          moving=MovingTruth(cubes, 0.1, frozen_cubes), control_period=dt, ahead=ahead)

    def true_h(x, q, t):
        truth = MovingCubes(cubes.at(t), [1.0], [velocity], stamp=t)
        D = brute_D(filt.M, filt.b, filt.eps, 0.2, truth, q[None], t, [filt.b - filt.eps],
                    filt.moving_margin.horizon)[0]
        return D - filt.lattice.V_at(x, q)

    deficits = []
    for i in range(len(result.t) - 1):
        q, t = result.q[i], result.t[i]
        if result.status[i] == 'ok' and np.array_equal(q, result.q[i + 1]):
            h, h_next = true_h(result.x[i], q, t), true_h(result.x[i + 1], q, t + dt)
            deficits.append((1 - filt.gamma * dt) * h - h_next)
    return result, np.array(deficits)


@pytest.mark.parametrize('case', CASES)
def test_on_every_step_that_meets_the_moving_condition_the_true_h_keeps_it(case):
    result, deficits = fly(case, frozen_cubes=False)
    assert not result.collided and result.reached_goal
    assert len(deficits) > 300 and deficits.max() <= 1e-4, deficits.max()
    _, frozen = fly(case, frozen_cubes=True)     # the static filter, same updates: its steps break it
    assert frozen.max() > 1e-2, frozen.max()


@pytest.mark.parametrize('case', CASES)
def test_searched_ahead_as_the_node_runs_it_the_true_h_keeps_the_moving_condition_too(case):
    result, deficits = fly(case, frozen_cubes=False, ahead=True)
    assert not result.collided and result.reached_goal
    assert len(deficits) > 300 and deficits.max() <= 1e-4, deficits.max()


@pytest.mark.parametrize('k', [2, 3])
@pytest.mark.parametrize('M', [COUPLED, np.diag([2.0, 1.5, 1.0])], ids=['coupled', 'diagonal'])
def test_D_on_the_lattice_box_is_brute_force_at_every_point(M, k):
    """The switch's D over a lattice box (on_lattice: per-axis sums for a diagonal M, point by point otherwise)
    against brute force, with cubes near, across and far from the box, some of them still."""
    M = M[:k, :k]
    rng = np.random.default_rng(k)
    cubes = MovingCubes(rng.uniform(-2, 6, (8, k)), rng.uniform(0.5, 2.0, 8), rng.uniform(-1, 1, (8, k)), stamp=0.3)
    cubes.velocities[0] = 0.0
    mm = MovingMargin(M, 1.5, 1e-3, 0.2, 0.6)
    lo, hi, dq, t = np.full(k, 3), np.array([12, 9, 14][:k]), 0.2, 1.1
    below = rng.uniform(0.2, 1.5, tuple(hi - lo + 1)) - 1e-3
    q = (np.argwhere(np.ones(below.shape, bool)) + lo) * dq
    expected = brute_D(M, 1.5, 1e-3, 0.2, cubes, q, t, below.ravel(), 0.6).reshape(below.shape)
    D = mm.on_lattice(cubes, lo, hi, dq, t, below)
    np.testing.assert_allclose(D, expected, rtol=0, atol=1e-12)
    assert np.mean(D < below) > 0.3                               # the cubes do lower D over much of the box
    where = rng.uniform(size=below.shape) < 0.5                    # the points the switch needs
    D = mm.on_lattice(cubes, lo, hi, dq, t, below, where=where)
    np.testing.assert_allclose(D[where], expected[where], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(D[~where], below[~where])
    # Points a step_budget left uncomputed (nan) stay nan and do not hide the cubes from the others.
    partial = np.where(rng.uniform(size=below.shape) < 0.3, np.nan, below)
    known = ~np.isnan(partial)
    D = mm.on_lattice(cubes, lo, hi, dq, t, partial, where=known)
    assert np.isnan(D[~known]).all()
    np.testing.assert_allclose(D[known], expected[known], rtol=0, atol=1e-12)
    assert mm.on_lattice(None, lo, hi, dq, t, below) is not below and np.array_equal(
        mm.on_lattice(None, lo, hi, dq, t, below), below)


@pytest.mark.parametrize('M', [COUPLED, np.diag([2.0, 1.5, 1.0])], ids=['coupled', 'diagonal'])
def test_cubes_that_do_not_affect_a_box_change_no_D_in_it(M):
    """affects() (the switch's shortcut past far robots) against on_lattice's D at every point of the box, the
    static D at its cap b - eps: where it says no, no point's D is lowered; it says yes for cubes near."""
    rng = np.random.default_rng(5)
    mm = MovingMargin(M, 1.5, 1e-3, 0.2, 0.6)
    lo, hi, dq, t = np.array([3, 3, 3]), np.array([12, 9, 14]), 0.2, 0.4
    below = np.full(tuple(hi - lo + 1), 1.5 - 1e-3)
    said = []
    for _ in range(200):
        cube = MovingCubes(rng.uniform(-6, 10, (1, 3)), rng.uniform(0.2, 1.0, 1), rng.uniform(-1, 1, (1, 3)))
        said.append(mm.affects(cube, lo * dq, hi * dq, t))
        if not said[-1]:
            assert np.array_equal(mm.on_lattice(cube, lo, hi, dq, t, below), below)
    assert 20 < sum(said) < 180, sum(said)
    assert not mm.affects(None, lo * dq, hi * dq, t)


def test_a_filter_beside_a_far_robot_steps_as_if_alone():
    """The switch's shortcut end to end: a robot 30 m away (a moving cube) leaves every output as without it."""
    config = load_config('config/uav3d_sim.yaml')
    alone, beside = make_filter(config, CubeWorld([[3.0, 3.0, 3.0]], [1.0])), \
        make_filter(config, CubeWorld([[3.0, 3.0, 3.0]], [1.0]))
    beside.set_moving(MovingCubes([[40.0, 3.0, 3.0]], [0.4], [[-0.5, 0.0, 0.0]]))
    model, x, visited = alone.model, alone.model.equilibrium([0.0, 0.0, 0.0]), set()
    for i in range(100):
        t, u_nom = 0.01 * i, model.u_eq + np.array([0.1, 0.05, 0.5])
        a, b = alone.step(t, x, u_nom), beside.step(t, x, u_nom)
        assert a.status == b.status and np.array_equal(a.u, b.u) and np.array_equal(alone.active, beside.active)
        visited.add(tuple(alone.active))
        for _ in range(10):
            x = rk4_step(model, x, a.u, 0.001)
    assert len(visited) > 3, visited                     # the switch did search, step after step


def test_the_saturation_is_continuous_below_the_cap_and_the_margin_and_its_slope_is_its_derivative():
    mm = MovingMargin(np.eye(3), 1.5, 1e-3, 0.2)
    m = np.linspace(0.0, 8.0, 8001)
    s, ds = mm.saturate(m)
    assert np.all(s <= np.minimum(m, 1.5) + 1e-15) and np.max(np.abs(np.diff(s))) < 2e-3
    inner = (np.abs(m - 4.5) > 0.01) & (np.abs(m - 6.0) > 0.01)            # away from the ramp's ends
    np.testing.assert_allclose(np.gradient(s, m)[inner][1:-1], ds[inner][1:-1], atol=1e-6)


@pytest.mark.parametrize('k', [2, 3])
def test_the_sweep_is_the_union_of_the_cubes_over_each_points_time_window(k):
    rng = np.random.default_rng(k)
    velocities = rng.uniform(-1.0, 1.0, (6, k))
    velocities[0] = 0.0                                   # a still cube, and one still along an axis
    velocities[1, 0] = 0.0
    cubes = MovingCubes(rng.uniform(0.0, 6.0, (6, k)), rng.uniform(0.3, 1.2, 6), velocities, stamp=2.0)
    points = rng.uniform(-1.0, 7.0, (1500, k))
    start = rng.uniform(0.0, 1.0, len(points))
    end = start + rng.uniform(0.01, 2.0, len(points))        # each window holds sampled times
    swept = cubes.swept(points, start, end, inflation=0.2)
    taus = np.linspace(0.0, 3.0, 1501)

    def sampled(grow):            # at any sampled time in the point's window, within the grown cube (Chebyshev)
        centres = cubes.centers[None] + taus[:, None, None] * cubes.velocities[None]        # (T, N, k)
        reach = (cubes.sizes / 2 + 0.2)[None, :] + grow
        inside = np.abs(points[:, None, None, :] - centres[None]).max(axis=3) <= reach[None]
        in_window = (taus[None] >= start[:, None]) & (taus[None] <= end[:, None])
        return (inside.any(axis=2) & in_window).any(axis=1)

    step = np.abs(cubes.velocities).max() * (taus[1] - taus[0])
    assert np.all(swept[sampled(0.0)])                    # every sampled hit is swept
    assert np.all(sampled(step + 1e-9)[swept])            # and every swept point is one, within a time step
    assert 0.01 < swept.mean() < 0.95
    np.testing.assert_array_equal(cubes.swept(points, 0.0, 2.5), cubes.swept(points, np.zeros(1500), 2.5))


@pytest.mark.parametrize('k', [2, 3])
def test_the_bounced_cubes_sweep_where_the_truth_goes(k):
    rng = np.random.default_rng(10 + k)
    bounds = (np.zeros(k), np.full(k, 6.0))
    cubes = MovingCubes(rng.uniform(0.5, 5.5, (8, k)), rng.uniform(0.3, 1.0, 8), rng.uniform(-1.0, 1.0, (8, k)))
    cubes.centers[:] = np.clip(cubes.centers, cubes.sizes[:, None] / 2, 6.0 - cubes.sizes[:, None] / 2)
    points = rng.uniform(0.0, 6.0, (3000, k))
    truth, taus = cubes, np.arange(0.0, 3.0, 0.01)        # one bounce per axis at most
    hits_p, hits_t = [], []
    for tau in taus:               # the truth, bouncing: which points it covers (grown by 0.2) at each time
        inside = (np.abs(points[:, None] - truth.centers[None]).max(axis=2) <= truth.sizes / 2 + 0.2).any(axis=1)
        hits_p.append(np.flatnonzero(inside)), hits_t.append(np.full(inside.sum(), tau))
        truth = truth.advanced(0.01, bounds)
    hits_p, hits_t = np.concatenate(hits_p), np.concatenate(hits_t)
    bounced = cubes.bounced(bounds, 3.0)
    assert len(bounced) > len(cubes)
    assert bounced.swept(points[hits_p], hits_t, hits_t, 0.2 + 1e-6).all()
    assert not cubes.swept(points[hits_p], hits_t, hits_t, 0.2 + 1e-6).all()          # straight lines miss some


def test_reach_is_where_the_saturation_gets_below_a_bound():
    mm = MovingMargin(np.eye(3), 1.5, 1e-3, 0.2)
    m = np.linspace(0.0, 8.0, 8001)
    s = mm.saturate(m)[0]
    for c in (-0.1, 0.0, 0.3, 1.2, 1.43, 1.49, 1.5, 1.7):       # on the curve, on the ramp, at b and above
        np.testing.assert_array_equal(s < c, m < mm.reach(c), err_msg=str(c))


@pytest.mark.parametrize('speed', [0.5, 1.0])
@pytest.mark.parametrize('config_name', ['uav3d_moving.yaml', 'planar_moving.yaml'])
def test_a_cube_flying_at_a_waiting_robot_misses_it(config_name, speed):
    config = load_config(f'config/{config_name}')
    k = 3 if config_name.startswith('uav3d') else 2
    world = CubeWorld(np.zeros((0, k)), np.zeros(0), bounds=(np.zeros(k), np.full(k, 14.0)))
    start, centre, towards = np.full(k, 7.0), np.full(k, 7.0), np.zeros(k)
    centre[0], towards[0] = 3.0, speed                                  # 4 m away, straight at it
    cubes = MovingCubes([centre], [1.0], [towards])
    filt, planner = make_filter(config, world), make_planner(config, world, seed=0)      # no goal: it waits
    result = run_scenario(planner.model, world, filt, planner, start, np.full(k, 100.0), 14.0,
                          moving=MovingTruth(cubes, 0.1))
    assert not result.collided and result.min_clearance_m > 0.1, result.min_clearance_m
    assert result.moving[:, 0, 0].max() > start[0] + 1.5             # the cube went past the robot's place


def test_joined_parts_with_different_stamps_meet_at_the_latest():
    """A map's moving cubes stamped 1.0 and the robots' bodies stamped 1.5 (swarm.py): each part's cubes where
    its own constant velocity has them at 1.5, against MovingCubes.at of each part."""
    old = MovingCubes([[0.0, 0.0]], [1.0], [[2.0, 0.0]], stamp=1.0)
    new = MovingCubes([[5.0, 5.0]], [0.4], [[0.0, -1.0]], stamp=1.5)
    both = joined(old, None, new)
    assert both.stamp == 1.5
    for t in (1.5, 2.0, 3.0):
        np.testing.assert_allclose(both.at(t), np.vstack([old.at(t), new.at(t)]))
