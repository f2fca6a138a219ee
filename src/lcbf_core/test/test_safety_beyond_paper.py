"""What the filter adds to the paper (docs/safety.md): the condition over the 10 ms hold, the delay
prediction, the observer and its noise margin, the walls of the Tello room in lcbf-sim."""
import numpy as np
import pytest

from lcbf_core import CubeWorld, LyapunovCBFFilter
from lcbf_core.estimator import StateEstimator
from lcbf_core.factory import make_filter, walled, world_from
from lcbf_core.params import ConfigError, check_hold, load_config
from lcbf_core.sim import rk4_step, run_scenario


class Constant:
    """A nominal that pushes one way, whatever the state: the planner of these tests."""

    def __init__(self, u):
        self.u = np.asarray(u, float)

    def command(self, x, t):
        return self


def push_at_a_cube(model, P, hold, seconds=8.0, delay=0.0, compensate=True, b=None, ahead=True):
    """Full push at a cube 4 m ahead (run_scenario, lcbf-sim's loop): the ScenarioResult."""
    k = model.k
    centre = np.zeros(k)
    centre[0] = 4.0
    world = CubeWorld([centre], [2.0])
    filt = LyapunovCBFFilter(model, P, world, b=b or (1.5 if k == 3 else 4.0), enforce_over_hold=hold,
                             compensate_delay=compensate)
    push = model.u_eq.copy()
    if model.name == 'uav10':
        push[:2] = model.u_max[:2]                # full tilt in x and y: past the cube's edge
    else:
        push[:] = [model.u_max[0], 0.0]           # (21): f1 alone tilts the planar robot toward +x
    return run_scenario(model, world, filt, Constant(push), np.zeros(k), np.full(k, 50.0), seconds, delay=delay,
                        ahead=ahead)


@pytest.mark.parametrize('fixture', ['uav', 'planar'])
def test_h_stays_non_negative_over_the_hold_at_every_integration_step(fixture, request):
    """enforce_over_hold: h_j >= 0 at every 1 ms step of the true state, each switch searched in its step
    (Algorithm 1) or ahead (the node); the paper's (18) alone dips below with Algorithm 1's switches.  Searched
    ahead, (18) alone does not dip on this push (its h settles 0.04-0.08 above 0): there the hold's check is
    one that did not regress, not one shown able to fail."""
    model, P = request.getfixturevalue(fixture)
    paper = push_at_a_cube(model, P, hold=False, ahead=False)
    print(f'{fixture}: h_true_min {paper.summary()["h_true_min"]} with (18) alone')
    for ahead in (False, True):
        held = push_at_a_cube(model, P, hold=True, ahead=ahead)
        print(f'{fixture}: h_true_min {held.summary()["h_true_min"]} with the hold condition (ahead {ahead})')
        assert not held.collided and np.nanmin(held.h_true) >= 0.0
        assert np.all(np.array(held.status) == 'ok')
    assert np.nanmin(paper.h_true) < 0.0               # the check can fail: without it, h dips


def test_the_hold_tightening_is_near_the_exact_nonlinear_optimum(uav, random_world):
    """Where _hold tightened (18), its u against SLSQP on the exact problem: min ||u - u_nom||^2 over the box
    subject to (18) and h_j(x(t + dt)) >= (1 - gamma dt) h_j(x(t)) on a 100-step RK4 prediction. Ours meets
    both conditions (on that finer prediction, to 1e-9). It tightens along Lg h, not along the end
    condition's own gradient, so it may cost more than the optimum: at the median step 2% at most, at the
    worst 50% (the optimum at every sixth such step: 0.5 s of SLSQP each)."""
    from scipy.optimize import minimize
    model, P = uav
    world = random_world(2, n=50, extent=7)
    filt = LyapunovCBFFilter(model, P, world)
    paper = LyapunovCBFFilter(model, P, world, enforce_over_hold=False)
    rng = np.random.default_rng(3)
    x = model.equilibrium([-9, -9, -9])
    ratios, tightened = [], 0
    for i in range(600):
        u_nom = np.array([rng.uniform(-0.17, 0.17), rng.uniform(-0.17, 0.17), rng.uniform(5, 14)])
        out, plain = filt.step(i * 0.01, x, u_nom), paper.step(i * 0.01, x, u_nom)
        if out.status == 'ok' and plain.status == 'ok' and np.abs(out.u - plain.u).max() > 1e-6:
            q, h, dt = out.q, out.h, filt.switch_period
            D = filt.cache.at(filt.active)

            def h_end(u):
                y = x.copy()
                for _ in range(100):
                    y = rk4_step(model, y, u, dt / 100)
                return D - filt.lattice.V_at(y, q)

            Py = P @ (x - model.T @ q)
            cons = [{'type': 'ineq', 'fun': lambda u: -(Py @ model.dynamics(x, u)) + filt.gamma * h},
                    {'type': 'ineq', 'fun': lambda u: h_end(u) - (1 - filt.gamma * dt) * h}]
            assert h_end(out.u) >= (1 - filt.gamma * dt) * h - 1e-9
            assert -(Py @ model.dynamics(x, out.u)) + filt.gamma * h >= -1e-9
            tightened += 1
            if tightened % 6 == 1:            # the optimum (0.5 s of SLSQP) at every sixth
                best = minimize(lambda u: np.sum((u - u_nom) ** 2), out.u, constraints=cons, method='SLSQP',
                                bounds=list(zip(model.u_min, model.u_max)), options={'ftol': 1e-12, 'maxiter': 200})
                ratios.append(np.sum((out.u - u_nom) ** 2) / max(best.fun, 1e-12))
        for _ in range(10):
            x = rk4_step(model, x, out.u, 0.001)
    print(f'hold tightened at {tightened} steps, against the optimum at {len(ratios)}: cost / optimum median '
          f'{np.median(ratios):.3f}, max {np.max(ratios):.3f}')
    assert tightened >= 60 and len(ratios) >= 10 and np.median(ratios) <= 1.02 and np.max(ratios) <= 1.5


def test_gamma_times_the_switch_period_must_stay_below_1(uav, tmp_path):
    model, P = uav
    with pytest.raises(ValueError, match='gamma'):
        LyapunovCBFFilter(model, P, CubeWorld(np.zeros((0, 3)), np.zeros(0)), gamma=100.0, switch_period=0.01)
    LyapunovCBFFilter(model, P, CubeWorld(np.zeros((0, 3)), np.zeros(0)), gamma=100.0, switch_period=0.01,
                      enforce_over_hold=False)
    values = {'gamma': 100.0, 'switch_period': 0.01, 'enforce_over_hold': True}
    with pytest.raises(ConfigError, match='gamma \\* switch_period'):
        check_hold(values, 'test')
    check_hold(values, 'test', gamma=50.0)


def test_the_prediction_matches_a_fine_integration_of_the_inputs_sent(uav):
    """StateEstimator.predict against RK4 at 0.1 ms through the same held inputs, irregular times."""
    model, _ = uav
    est = StateEstimator(model)
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.005, 0.015, 12))
    inputs = rng.uniform(model.u_min, model.u_max, (12, model.m))
    for t, u in zip(times, inputs):
        est.record(t, u)
    x0 = model.equilibrium([1.0, 2.0, 3.0])
    x0[[1, 5, 9]] = [0.5, -0.3, 0.2]
    t0, t1 = times[2] - 0.004, times[9] + 0.003          # between records at both ends
    reference = x0.copy()
    edges = [t0, *times[(times > t0) & (times < t1)], t1]
    for a, b in zip(edges[:-1], edges[1:]):
        held = inputs[np.searchsorted(times, a, side='right') - 1]     # the last input sent at or before a
        for _ in range(100):
            reference = rk4_step(model, reference, held, (b - a) / 100)
    assert np.allclose(est.predict(x0, t0, t1), reference, atol=1e-9)
    assert np.allclose(StateEstimator(model).predict(x0, 0.0, 0.05),              # nothing sent: hover input
                       rk4_step(model, x0, model.u_eq, 0.05), atol=1e-12)


@pytest.mark.parametrize('fixture', ['uav', 'planar'])
def test_a_known_delay_costs_nothing_with_the_prediction(fixture, request):
    """30 ms of state delay: with compensate_delay the filter acts on the true state (noise-free), so the flight
    is the undelayed one; without it the flight differs."""
    model, P = request.getfixturevalue(fixture)
    undelayed = push_at_a_cube(model, P, hold=True)
    on = push_at_a_cube(model, P, hold=True, delay=0.03)
    off = push_at_a_cube(model, P, hold=True, delay=0.03, compensate=False)
    gap_on, gap_off = (np.abs(r.x - undelayed.x).max() for r in (on, off))
    print(f'{fixture}, 30 ms delay: largest state difference from the undelayed flight {gap_on:.2e} predicted, '
          f'{gap_off:.2e} not; h_true_min {on.summary()["h_true_min"]} / {off.summary()["h_true_min"]}')
    assert gap_on < 1e-6 and gap_off > 1e-2
    assert not on.collided and np.nanmin(on.h_true) >= 0.0


def test_the_observer_smooths_noise_by_its_predicted_factor(uav):
    """measurement_weight w: the estimate's error variance is w / (2 - w) of the noise's (model exact), and
    error_variance() reports it from the innovations alone (mean over the components, within 20%)."""
    model, _ = uav
    w, sigma, dt = 0.3, 0.02, 0.01
    est = StateEstimator(model, compensate_delay=False, measurement_weight=w, track_error=True)
    rng = np.random.default_rng(1)
    x, errors = model.equilibrium([0.0, 0.0, 5.0]), []
    for i in range(3000):
        t = i * dt
        u = model.u_eq + rng.uniform(-0.5, 0.5, model.m) * (model.u_max - model.u_min) * 0.2
        estimate = est.state(x + rng.normal(0.0, sigma, model.n), t, t)
        est.record(t, u)
        if i > 300:
            errors.append(estimate - x)
        x = rk4_step(model, x, u, dt)
    variance = np.var(errors, axis=0)
    assert np.allclose(variance / sigma ** 2, w / (2 - w), rtol=0.25), variance / sigma ** 2
    assert np.mean(est.error_variance()) == pytest.approx(np.mean(variance), rel=0.2)


def test_the_noise_margin_keeps_h_at_the_true_state_above_zero(planar):
    """Noise 0.02 on every state component: the robot still avoids the cube; h_j at the true state dips well
    below zero without the observer and its margin, and stays above it with them."""
    model, P = planar
    centre = np.array([3.0, 0.0])
    world = CubeWorld([centre], [2.0])
    push = np.array([model.u_max[0], 0.0])
    least = {}
    for name, kwargs in (('plain', {}), ('observer', dict(measurement_weight=0.3, noise_margin=3.0))):
        filt = LyapunovCBFFilter(model, P, world, b=4.0, **kwargs)
        result = run_scenario(model, world, filt, Constant(push), np.zeros(2), np.full(2, 50.0), 8.0, noise=0.02)
        assert not result.collided
        least[name] = np.nanmin(result.h_true)
    print(f'noise 0.02: h_true_min {least}')
    assert least['plain'] < -0.02 and least['observer'] >= 0.0


TELLO_AIMS = {'floor': (2, -1), 'ceiling': (2, 1), 'wall': (0, 1)}


@pytest.mark.parametrize('aim', sorted(TELLO_AIMS))
def test_a_flight_aimed_at_the_tello_room_stops_short(aim):
    """tello_hw.yaml in lcbf-sim's loop: full stick at the floor, the ceiling or a wall for 6 s, from the middle
    of the room's free column at x = 0.5: the robot stays inside by its radius, with the walls as obstacles."""
    config = load_config('config/tello_hw.yaml')
    world = walled(world_from(config['map_server']), config['safety_filter'])
    filt = make_filter(config, world)
    axis, sign = TELLO_AIMS[aim]
    push = np.zeros(3)
    push[axis] = sign * filt.model.u_max[axis]
    start = np.array([0.5, 2.0, 2.0]) if aim != 'wall' else np.array([3.4, 0.5, 2.0])
    result = run_scenario(filt.model, world, filt, Constant(push), start, np.full(3, 50.0), 6.0)
    faces = np.concatenate([result.x[:, [0, 2, 4]] - world.bounds[0], world.bounds[1] - result.x[:, [0, 2, 4]]], 1)
    print(f'{aim}: closest to a face {faces.min():.3f} m, clearance {result.min_clearance_m:.3f} m')
    assert not result.collided and faces.min() > 0.2
    assert abs(result.x[-1, 2 * axis + 1]) < 0.1           # slowed to a stop, not crawling on
