"""The interval enclosures (interval.py, each model's f_box / g_box) against dense sampling, the reachable-set
enclosure against simulated trajectories, and the proof of an unavoidable collision (reach.py, sim.py)."""
import numpy as np
import pytest

from lcbf_core import CubeWorld, interval, models
from lcbf_core.moving import MovingCubes, MovingTruth
from lcbf_core.reach import enclosures, prove_unavoidable
from lcbf_core.sim import rk4_step, run_scenario

MODELS = [name for name in models.names() if models.get(name).f_box is not None]     # every shipped model


def random_box(model, rng, width):
    centre = rng.normal(size=model.n) * 0.5
    half = rng.uniform(0, width, model.n)
    return centre - half, centre + half


def samples(lo, hi, rng, count=400):
    return np.vstack([lo, hi, lo + (hi - lo) * rng.uniform(size=(count, len(lo)))])


@pytest.mark.parametrize('name', ['sin', 'cos', 'tan'])
def test_interval_trigonometry_holds_every_sample(name):
    rng = np.random.default_rng(1)
    for _ in range(300):
        lo = rng.uniform(-8, 8)
        hi = lo + rng.choice([rng.uniform(0, 0.3), rng.uniform(0, 7)])
        x = np.linspace(lo, hi, 2001)
        y = getattr(np, name)(x)
        out_lo, out_hi = getattr(interval, name)(np.array(lo), np.array(hi))
        if name == 'tan' and np.isfinite(out_lo):
            assert -np.pi / 2 < lo and hi < np.pi / 2
        assert np.all(y >= out_lo - 1e-12) and np.all(y <= out_hi + 1e-12)
        if name != 'tan':                     # sin, cos: the bounds are attained (tight) up to the sampling
            assert out_hi - y.max() < 1e-5 and y.min() - out_lo < 1e-5


@pytest.mark.parametrize('name', MODELS)
def test_each_models_boxes_hold_f_g_and_the_dynamics_at_every_sample(name):
    assert len(MODELS) == 4
    model, rng = models.get(name), np.random.default_rng(2)
    for width in (0.01, 0.3, 1.5):
        for _ in range(20):
            lo, hi = random_box(model, rng, width)
            flo, fhi = model.f_box(lo, hi)
            glo, ghi = model.g_box(lo, hi)
            dlo, dhi = model.dynamics_box(lo, hi)
            u = samples(model.u_min, model.u_max, rng, 50)
            for x in samples(lo, hi, rng):
                f, g = model.f(x), model.g(x)
                assert np.all(flo <= f + 1e-12) and np.all(f <= fhi + 1e-12)
                assert np.all(glo <= g + 1e-12) and np.all(g <= ghi + 1e-12)
                dx = f[None] + u @ g.T
                assert np.all(dlo <= dx + 1e-12) and np.all(dx <= dhi + 1e-12)


@pytest.mark.parametrize('name', MODELS)
def test_the_enclosure_holds_trajectories_under_random_and_bang_bang_inputs(name):
    model, rng, dt = models.get(name), np.random.default_rng(3), 1e-3
    x0 = model.equilibrium(np.zeros(model.k))
    x0[1] = 0.4                                  # moving, not at rest
    boxes = list(enclosures(model, x0, dt, 400))
    assert len(boxes) == 400
    for trial in range(12):
        x = x0.copy()
        u = rng.choice([model.u_min, model.u_max], axis=0) if trial < 6 else None
        for i, (lo, hi) in enumerate(boxes):
            if trial >= 6 and i % 50 == 0:
                u = rng.uniform(model.u_min, model.u_max)
            x = rk4_step(model, x, u if trial >= 6 else np.where(rng.uniform(size=model.m) < 0.5,
                                                                  model.u_min, model.u_max), dt)
            assert np.all(lo <= x + 1e-9) and np.all(x <= hi + 1e-9), (trial, i)


def test_a_cube_arriving_fast_at_a_robot_at_rest_is_proven_unavoidable_and_every_input_collides():
    model = models.get('planar_two_rotor')
    world = CubeWorld(np.zeros((0, 2)), [], bounds=([0, 0], [20, 20]))
    x0 = model.equilibrium([10.0, 10.0])
    cube = MovingCubes([[11.5, 10.0]], [1.0], [[-2.0, 0.0]])        # 0.8 m of gap, closing at 2 m/s
    t_hit = prove_unavoidable(model, x0, 3.0, world, cube, 0.2, horizon=2.0)
    assert t_hit is not None and 3.0 < t_hit < 4.0
    rng = np.random.default_rng(4)
    for _ in range(20):                               # what the proof says, seen: random inputs all collide
        x, cubes, hit = x0.copy(), cube, False
        for i in range(int(round((t_hit - 3.0) / 1e-3))):
            if i % 20 == 0:
                u = rng.choice([model.u_min, model.u_max], axis=0) if rng.uniform() < 0.5 else \
                    rng.uniform(model.u_min, model.u_max)
            x, cubes = rk4_step(model, x, u, 1e-3), cubes.advanced(1e-3, world.bounds)
            hit = hit or cubes.distance(x[[0, 2]])[0] <= 0.2
        assert hit


def test_a_cube_the_robot_can_leave_is_not_proven_and_an_input_escapes_it():
    model = models.get('planar_two_rotor')
    world = CubeWorld(np.zeros((0, 2)), [], bounds=([0, 0], [20, 20]))
    x0 = model.equilibrium([10.0, 10.0])
    cube = MovingCubes([[10.0, 14.0]], [1.0], [[0.0, -1.0]])        # falls on the robot in 3.3 s
    assert prove_unavoidable(model, x0, 0.0, world, cube, 0.2, horizon=4.0) is None
    x, cubes = x0.copy(), cube
    for i in range(4000):                          # tilt by 0.32 rad, then hold the height: out of the cube's column
        u = np.array([2.0, 0.0]) if i < 400 else (np.array([0.0, 2.0]) if i < 800 else
                                                   np.full(2, 1.0 / np.cos(x[4])))
        x, cubes = rk4_step(model, x, u, 1e-3), cubes.advanced(1e-3, world.bounds)
        assert cubes.distance(x[[0, 2]])[0] > 0.2


class NoFilter:
    def step(self, t, x, u_nom, stamp=None):
        class Out:
            u, h, q, status = u_nom, 0.0, np.zeros(2), 'ok'
        return Out

    def set_moving(self, cubes):
        pass


class Hover:
    def __init__(self, model):
        self.model = model

    def command(self, x, t=None):
        class C:
            u = self.model.u_eq
        return C

    def set_moving(self, cubes):
        pass


@pytest.mark.parametrize('bounce', [False, True])
def test_the_scenario_proves_from_the_first_update_after_the_last_bounce(bounce):
    """A cube flying straight at a hovering robot from 3.5 m: the filter knew its motion from the start, so the
    collision is no surprise and is not proven unavoidable.  A cube that bounces off the floor (at 1.02 s) and
    hits the robot 0.37 s later: the update at 1.1 s is the first to tell the new velocity, too late, and the
    proof holds from there."""
    model = models.get('planar_two_rotor')
    world = CubeWorld(np.zeros((0, 2)), [], bounds=([0, 0], [20, 20]))
    start, cube = (([10.8, 1.2], MovingCubes([[8.0, 3.05]], [1.0], [[1.5, -2.5]])) if bounce else
                   ([10.0, 10.0], MovingCubes([[14.0, 10.0]], [1.0], [[-1.5, 0.0]])))
    result = run_scenario(model, world, NoFilter(), Hover(model), np.array(start), np.array([1.0, 15.0]), 4.0,
                          moving=MovingTruth(cube))
    assert result.collided
    if bounce:
        assert result.unavoidable == {'from_s': 1.1, 'at_s': pytest.approx(1.404, abs=0.01)}
    else:
        assert result.unavoidable is None
