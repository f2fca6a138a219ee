"""A plant that is not the model: the mismatch's factors, the gusts, and lcbf-sim flying them."""
import json
import os

import numpy as np
import pytest

from lcbf_core import cli, models
from lcbf_core.model_error import GUST_PERIOD, Gust, disturbance, mismatched, plant_with_error

CONFIG = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'config', 'planar_sim.yaml')


@pytest.mark.parametrize('name', models.names())
def test_each_constant_is_scaled_by_a_seeded_factor_within_the_spread(name):
    model = models.get(name)
    plant, factors = mismatched(model, 0.2, np.random.default_rng(4))
    assert set(factors) == set(models.constant_names(name))
    assert all(0.8 <= f <= 1.2 for f in factors.values()) and len(set(factors.values())) == len(factors)
    assert all(plant.params[c] == pytest.approx(model.params[c] * f) for c, f in factors.items())
    assert mismatched(model, 0.2, np.random.default_rng(4))[1] == factors
    with pytest.raises(ValueError, match='mismatch'):
        mismatched(model, 1.0, np.random.default_rng(4))


def test_a_gust_holds_a_second_then_changes_and_never_exceeds_its_amplitude():
    gust = Gust(3, 2.0, np.random.default_rng(5))
    values = np.array([gust.at(t) for t in np.arange(0.0, 20.0, 0.01)])
    per_period = int(round(GUST_PERIOD / 0.01))
    sizes = np.linalg.norm(values, axis=1)
    assert sizes.max() <= 2.0 and sizes.max() > 1.0
    for start in range(0, len(values), per_period):
        assert np.all(values[start:start + per_period] == values[start])
    assert len({tuple(v) for v in values}) == 20
    again = Gust(3, 2.0, np.random.default_rng(5))
    assert np.array_equal(again.at(7.5), values[750])          # the sequence is the seed's, whatever is asked


def test_the_gust_enters_the_velocity_states():
    model = models.uav10()
    d = disturbance(model, np.array([1.0, 2.0, 3.0]))
    assert d[[1, 5, 9]].tolist() == [1.0, 2.0, 3.0] and np.count_nonzero(d) == 3
    plant, gust, record = plant_with_error(model, 0.0, 0.0, 0)
    assert plant is model and gust is None and record is None


def fly(tmp_path, *args):
    out = tmp_path / '_'.join(a.strip('-') for a in args)
    assert cli.main(['--config', CONFIG, '--duration', '3', '--out', str(out), *args]) == 0
    summary = json.loads((out / 'summary.json').read_text())
    final = np.loadtxt(out / 'trajectory.csv', delimiter=',', skiprows=1, usecols=range(1, 7))[-1]
    return summary, final


def test_lcbf_sim_flies_the_plant_with_its_error_and_records_the_draw(tmp_path):
    """The same 3 s planar flight: without model error no record; with a 20% mismatch or a 1 m/s^2 gust
    the plant flies elsewhere (the filter keeps the nominal constants), and summary.json says what was drawn."""
    clean, x_clean = fly(tmp_path)
    assert 'model_error' not in clean
    mismatch, x_mismatch = fly(tmp_path, '--mismatch', '0.2')
    gust, x_gust = fly(tmp_path, '--gust', '1.0')
    assert set(mismatch['model_error']['factors']) == {'gravity', 'thrust_max'}
    assert mismatch['model_error']['mismatch'] == 0.2 and gust['model_error']['gust'] == 1.0
    assert set(gust['model_error']['factors'].values()) == {1.0}
    for x in (x_mismatch, x_gust):
        assert np.linalg.norm(x[[0, 2]] - x_clean[[0, 2]]) > 0.01


def test_lcbf_sim_refuses_an_infinite_gust(tmp_path):
    assert cli.main(['--config', CONFIG, '--gust', 'inf', '--duration', '1', '--out', str(tmp_path)]) == 2


@pytest.mark.parametrize('name', ['uav10', 'planar_two_rotor', 'tello_translational'])
def test_the_disturbance_bound_keeps_the_condition_under_every_acceleration_within_it(name):
    """The robust (18) against its slow reference: at the filter's output, Lf h + Lg h u + gamma h + dh/dx d
    >= 0 for every sampled acceleration d of norm up to A (500 directions, and the worst one), at random
    states near a cube and random nominals; without the bound some outputs leave it below zero."""
    from lcbf_core import CubeWorld, LyapunovCBFFilter, clf
    model = models.get(name)
    P = clf.lqr(model)
    k, A = model.k, 1.0
    velocity = [i + 1 for i in model.position_index]
    world = CubeWorld([[3.0] + [1.0] * (k - 1)], [2.0])
    rng = np.random.default_rng(3)
    directions = rng.normal(size=(500, k))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    worst = {0.0: [], A: []}
    for _ in range(60):
        x = model.equilibrium(np.r_[rng.uniform(0.5, 1.2), np.full(k - 1, 1.0)])
        x[velocity] += rng.normal(0.0, 0.5, k)
        u_nom = rng.uniform(model.u_min, model.u_max)
        for bound in worst:
            filt = LyapunovCBFFilter(model, P, world, enforce_over_hold=False, disturbance_bound=bound)
            out = filt.step(0.0, x, u_nom)
            if out.status != 'ok':
                continue
            grad_h = -(P @ (x - model.T @ (filt.active * filt.dq)))
            rate = grad_h @ model.dynamics(x, out.u) + filt.gamma * out.h
            kicks = [grad_h @ disturbance(model, A * d) for d in directions]
            kicks.append(-A * np.linalg.norm(grad_h[velocity]))                    # the worst direction
            worst[bound].append(rate + min(kicks))
    assert len(worst[A]) >= 20 and min(worst[A]) >= -1e-9
    assert min(worst[0.0]) < 0


@pytest.mark.parametrize('name', models.names())
def test_the_disturbance_observer_learns_a_constant_acceleration_and_nothing_from_an_exact_model(name):
    """Measurements of a plant pushed by a constant acceleration d (fine RK4 at 1 ms, random inputs held 10 ms):
    after 10 time constants the estimate is d to 0.5%; a plant that is the model leaves it at zero."""
    from lcbf_core.estimator import StateEstimator
    from lcbf_core.sim import rk4_step
    model = models.get(name)
    rng = np.random.default_rng(4)
    for push in (rng.uniform(-1.0, 1.0, model.k), np.zeros(model.k)):
        d = disturbance(model, push)
        estimator = StateEstimator(model, disturbance_time=0.3)
        x = model.equilibrium(np.ones(model.k))
        for step in range(300):
            t = 0.01 * step
            estimator.state(x, t, t)
            u = np.clip(model.u_eq + rng.normal(0.0, 0.02, model.m) * (model.u_max - model.u_min),
                        model.u_min, model.u_max)
            estimator.record(t, u)
            for _ in range(10):
                x = rk4_step(model, x, u, 1e-3, d)
        learnt = estimator.disturbance[[i + 1 for i in model.position_index]]
        assert np.allclose(learnt, push, atol=5e-3 * max(1.0, np.abs(push).max()))


@pytest.mark.parametrize('name', ['uav10', 'planar_two_rotor'])
def test_the_fallback_law_cancels_the_learnt_disturbance_where_the_inputs_reach_it(name):
    """With d^ pushing down, the LQR fallback about the hover input adds what cancels it: g(x) times the change
    equals -d^ in the velocity rows the inputs reach (the thrust's)."""
    from lcbf_core import CubeWorld, LyapunovCBFFilter, clf
    model = models.get(name)
    filt = LyapunovCBFFilter(model, clf.lqr(model), CubeWorld([[9.0] * model.k], [1.0]), disturbance_observer=0.3)
    x, q = model.equilibrium(np.zeros(model.k)), np.zeros(model.k)
    plain = filt._lqr_law(x, q)
    push = np.zeros(model.k)
    push[-1] = -0.3 * model.params['gravity']
    filt.estimator.disturbance[:] = disturbance(model, push)
    change = filt._lqr_law(x, q) - plain
    assert np.allclose(model.g(x) @ change, -disturbance(model, push), atol=1e-9)


def test_the_disturbance_observer_keeps_h_true_non_negative_over_a_robot_short_of_thrust():
    """A uav10 whose thrust constant is 20% short hovers 0.8 m above a cube, its nominal the model's hover: the
    filter alone lets h_true settle below zero (its (18) believes the hover input holds the robot up); with the
    disturbance observer (time constant 0.1 s: it learns the push before the robot has sunk to the cube) h_true
    stays >= 0 at every 1 ms integration step."""
    from lcbf_core import CubeWorld, LyapunovCBFFilter, clf
    from lcbf_core.sim import rk4_step
    model = models.uav10()
    plant = models.uav10(kT=0.8 * model.params['kT'])
    world = CubeWorld([[0.0, 0.0, -1.5]], [2.0])
    lowest = {}
    for tau in (0.0, 0.1):
        filt = LyapunovCBFFilter(model, clf.lqr(model), world, disturbance_observer=tau)
        x, h_true = model.equilibrium([0.0, 0.0, 0.5]), []
        for step in range(400):
            t = 0.01 * step
            u = filt.step(t, x, model.u_eq, stamp=t).u
            for i in range(10):
                x = rk4_step(plant, x, u, 1e-3)
                h_true.append(filt.active_h(x, t + 1e-3 * (i + 1)))
        lowest[tau] = min(h_true)
    assert lowest[0.0] < -0.01 and lowest[0.1] >= 0.0, lowest


def test_the_disturbance_observer_learns_only_from_stamped_measurements():
    """A step without a stamp (its state's time unknown: the node's odom on another clock) teaches it nothing:
    the same measurement sent twice would read as a robot that stopped against the model's prediction."""
    from lcbf_core import CubeWorld, LyapunovCBFFilter, clf
    model = models.uav10()
    filt = LyapunovCBFFilter(model, clf.lqr(model), CubeWorld([[9.0, 9.0, 9.0]], [1.0]), disturbance_observer=0.1)
    x = model.equilibrium([0.0, 0.0, 0.0])
    x[2] = 0.1                               # tilted: the model predicts vx grows
    for step in range(10):
        filt.step(0.01 * step, x, model.u_eq)
    assert not filt.estimator.disturbance.any()
    for step in range(10, 20):
        filt.step(0.01 * step, x, model.u_eq, stamp=0.01 * step)
    assert filt.estimator.disturbance[1] < 0         # stamped, the same state again is a robot held back


def test_one_absurd_measurement_does_not_poison_the_disturbance_observer():
    """A finite but absurd odometry (vz 1e307) once: the estimate stays within DISTURBANCE_LIMIT, never inf or nan,
    and a few good measurements later the filter steps 'ok' again (an unbounded d^ went inf, then nan, and every
    step after it was invalid_input)."""
    from lcbf_core import CubeWorld, LyapunovCBFFilter, clf
    from lcbf_core.estimator import DISTURBANCE_LIMIT
    model = models.uav10()
    filt = LyapunovCBFFilter(model, clf.lqr(model), CubeWorld([[9.0, 9.0, 9.0]], [1.0]), disturbance_observer=0.3)
    x = model.equilibrium([0.0, 0.0, 0.0])
    glitch = x.copy()
    glitch[9] = 1e307
    statuses = []
    for step in range(60):
        t = 0.01 * step
        statuses.append(filt.step(t, glitch if step == 10 else x, model.u_eq, stamp=t).status)
        assert np.all(np.abs(filt.estimator.disturbance) <= DISTURBANCE_LIMIT)
    assert statuses[-10:] == ['ok'] * 10
