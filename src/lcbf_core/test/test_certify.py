"""The certificate of b, eq. (9): its bounds against dense sampling, its verdicts, and lcbf-check's exit codes."""
import os

import numpy as np
import pytest

from lcbf_core import certificates, certify, clf, models
from lcbf_core.factory import model_and_clf
from lcbf_core.params import load_config

CONFIG = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'config')


def shipped(name):
    section = load_config(os.path.join(CONFIG, f'{name}.yaml'))['safety_filter']
    return (*model_and_clf(section), section['b'])


def min_decrease(model, P, x, samples=2000, seed=0):
    """min over inputs drawn densely from the box (its corners included) of dV/dt at x: the slow reference."""
    rng = np.random.default_rng(seed)
    U = rng.uniform(model.u_min, model.u_max, (samples, model.m))
    corners = np.array(np.meshgrid(*zip(model.u_min, model.u_max))).reshape(model.m, -1).T
    grad = P @ x
    return min(grad @ model.dynamics(x, u) for u in np.vstack([U, corners]))


@pytest.mark.parametrize('name', models.names())
def test_the_decrease_bound_holds_at_every_sampled_state_of_its_box(name):
    """Every model's box bound of dV/dt (f_box, g_box, interval products) is above dV/dt at 300 states of
    each of 30 random boxes, for a corner input and an interior one."""
    model = models.get(name)
    P = clf.lqr(model)
    rng = np.random.default_rng(1)
    for states, inputs in certify.blocks(model, P):
        block = certify._Block(model, P, states, inputs, np.eye(model.m))
        for _ in range(30):
            c = rng.normal(0.0, 0.5, len(states))
            half = rng.uniform(0.01, 0.4, len(states))
            for u in (block.u_max, 0.5 * (block.u_min + block.u_max) + 0.1 * (block.u_max - block.u_min)):
                bound = block.decrease_bound(c - half, c + half, u)
                X = rng.uniform(c - half, c + half, (300, len(states)))
                for x in X:
                    full = block.full(x)
                    G = model.g(full)[np.ix_(block.S, block.I)]
                    assert (block.P @ x) @ (model.f(full)[block.S] + G @ u) <= bound + 1e-9


def test_least_on_box_is_below_the_least_value_and_closes_the_centre_planes_gap():
    """least_on_box (V's lower bound on a box, and the law's quadratic) against scipy's bounded minimiser of
    0.5 x'Mx, the slow reference, on 200 random boxes (a quarter near the origin; M well- and ill-conditioned, a
    fifth singular): never above it, never below the centre's tangent plane, and closing at least 90% of that
    plane's gap to the least value in 90% of the boxes."""
    from scipy.optimize import minimize
    rng = np.random.default_rng(7)
    closed = []
    for i in range(200):
        basis = np.linalg.qr(rng.normal(size=(6, 6)))[0]
        eig = rng.uniform(1.0, 10.0, 6) if i % 3 == 0 else 10 ** rng.uniform(-3.0, 3.0, 6)
        eig[0] = 0.0 if i % 5 == 0 else eig[0]
        M = basis @ np.diag(eig) @ basis.T
        M = 0.5 * (M + M.T)
        c, half = rng.normal(0.0, 0.1 if i % 4 == 0 else 1.0, 6), rng.uniform(0.01, 1.0, 6)
        least = minimize(lambda x: 0.5 * x @ M @ x, np.clip(0.0, c - half, c + half), jac=lambda x: M @ x,
                         bounds=list(zip(c - half, c + half)), method='L-BFGS-B',
                         options={'ftol': 1e-15, 'gtol': 1e-12, 'maxiter': 10_000}).fun
        lam = np.linalg.eigvalsh(M)
        bound = certify.least_on_box(M, c - half, c + half, lam[0], lam[-1])
        plane = 0.5 * c @ M @ c - np.abs(M @ c) @ half
        slack = 1e-12 * (1.0 + lam[-1] * np.sum((np.abs(c) + half) ** 2))        # least_on_box's rounding slack
        assert plane - slack <= bound <= least + 1e-9 * max(1.0, abs(least))
        if least - plane > 1e-9:
            closed.append((bound - plane) / (least - plane))
    assert np.quantile(closed, 0.1) >= 0.9


@pytest.mark.parametrize('name', [n for n in models.names() if models.get(n).blocks])
def test_a_models_blocks_are_independent_subsystems(name):
    """Each block's rows of f and g depend on its own states only and take its own inputs only, at sampled
    states (what certifying the blocks one at a time rests on); the blocks cover every state and input once."""
    model = models.get(name)
    states = sorted(i for s, _ in model.blocks for i in s)
    inputs = sorted(i for _, u in model.blocks for i in u)
    assert states == list(range(model.n)) and inputs == list(range(model.m))
    rng = np.random.default_rng(6)
    for x in rng.normal(0.0, 0.5, (50, model.n)):
        for rows, own in model.blocks:
            others = [i for i in range(model.n) if i not in rows]
            y = x.copy()
            y[others] = rng.normal(0.0, 0.5, len(others))
            assert np.allclose(model.f(x)[list(rows)], model.f(y)[list(rows)])
            assert np.allclose(model.g(x)[list(rows)], model.g(y)[list(rows)])
            assert np.all(model.g(x)[np.ix_(rows, [i for i in range(model.m) if i not in own])] == 0)


@pytest.mark.parametrize('name', [n for n in models.names() if models.get(n).linear_split is not None])
def test_the_linear_split_is_the_drift_and_the_law_bound_holds_at_every_sampled_state(name):
    """Under a linear law u = u_eq - K x (K random), f(x) + g(x) u = (A - g(0) K) x + r(x) with r in remainder_box
    at sampled states, A the Jacobian at hover; and where the LQR law stays in the input box over a box,
    dV/dt + beta V under it is below law_bound at 300 states."""
    model = models.get(name)
    A, remainder_box = model.linear_split
    assert np.allclose(A, model.linearize()[0], atol=1e-6)
    P = clf.lqr(model)
    rng = np.random.default_rng(3)
    G0, proven = model.g(np.zeros(model.n)), 0
    for i in range(80):
        c, half = rng.normal(0.0, 0.3, model.n), rng.uniform(0.01, 0.3, model.n)
        if i % 2:                     # wide boxes too: an angle's interval with an extremum of sin or cos inside
            c, half = rng.normal(0.0, 2.0, model.n), rng.uniform(0.01, 4.0, model.n)
        K = rng.normal(0.0, 1.0, (model.m, model.n))
        X = rng.uniform(c - half, c + half, (300, model.n))
        rlo, rhi = remainder_box(c - half, c + half, K)
        r = np.array([model.dynamics(x, model.u_eq - K @ x) - (A - G0 @ K) @ x for x in X])
        assert np.all(r >= rlo - 1e-12) and np.all(r <= rhi + 1e-12)
    for states, inputs in certify.blocks(model, P):
        block = certify._Block(model, P, states, inputs, np.eye(model.m))
        K = block.law[0]
        for _ in range(200):
            c = rng.normal(0.0, 0.05, len(states))
            half = rng.uniform(0.001, 0.05, len(states))
            bound = block.law_bound(c, half)
            if bound is None:
                continue
            proven += 1
            for x in rng.uniform(c - half, c + half, (300, len(states))):
                full = block.full(x)
                u = model.u_eq[block.I] - K @ x
                G = model.g(full)[np.ix_(block.S, block.I)]
                value = (block.P @ x) @ (model.f(full)[block.S] + G @ u) + certify.BETA * block.V(x)
                assert value <= bound + 1e-9
    assert proven > 100


@pytest.mark.parametrize('config', ['tello_hw', 'velocity_sim'])
def test_the_linear_models_shipped_b_is_certified_and_holds_at_sampled_states_core_included(config):
    model, P, R, b = shipped(config)
    cert = certify.certify(model, P, b, R)
    assert cert.verdict == 'certified' and cert.seconds < 30
    rng = np.random.default_rng(2)
    L = np.linalg.cholesky(P)
    for scale in (1.0, 1e-3):                  # the shell, and the core the scaling argument covers
        z = rng.normal(size=(300, model.n))
        z *= rng.uniform(size=(300, 1)) ** (1 / model.n) / np.linalg.norm(z, axis=1, keepdims=True)
        for x in np.linalg.solve(L.T, np.sqrt(2 * b * scale) * z.T).T:
            assert min_decrease(model, P, x, samples=50) <= -cert.beta * 0.5 * x @ P @ x + 1e-12


def test_the_uav_shipped_b_is_refuted_by_a_state_that_really_has_no_decreasing_input():
    """Table I's b 1.5 with Q = R = I: the counter-example is in the level set and no input of the box,
    densely sampled, decreases V there at all (beta 0: (9) itself fails)."""
    model, P, R, b = shipped('uav3d_sim')
    cert = certify.certify(model, P, b, R, beta=0.0)
    assert cert.verdict == 'refuted' and cert.decrease > 0
    x = cert.counterexample
    assert 0.5 * x @ P @ x <= b
    assert min_decrease(model, P, x) > 0
    assert min_decrease(model, P, x) == pytest.approx(cert.decrease, rel=1e-6)     # the corner is the minimiser


def test_the_uav_weights_docs_give_certify_table_ones_b():
    """docs/lcbf-sim.md's lqr_q_diag and lqr_r_diag for uav10: b 1.5 certified (not shipped: they fly worse)."""
    model = models.uav10()
    Q, R = np.diag([1.0, 0.01, 100.0, 0.01] * 2 + [1.0, 1.0]), np.diag([300.0, 300.0, 1.0])
    assert certify.certify(model, clf.lqr(model, Q, R), 1.5, R).verdict == 'certified'


def test_the_planar_closed_loop_split_certifies_a_small_b_that_boxes_alone_do_not():
    """planar_sim.yaml's P at b 0.001: certified within 20 000 boxes with the model's linear split (its g turns with
    theta), undecided without it; and every sampled state of the shell has an input decreasing V as asked."""
    import dataclasses
    model, P, R, _ = shipped('planar_sim')
    b, budget = 0.001, 20_000
    cert = certify.certify(model, P, b, R, budget=budget)
    assert cert.verdict == 'certified'
    assert certify.certify(dataclasses.replace(model, linear_split=None), P, b, R, budget=budget).verdict == 'undecided'
    rng = np.random.default_rng(5)
    L = np.linalg.cholesky(P)
    z = rng.normal(size=(300, model.n))
    z *= np.sqrt(rng.uniform(certify.CORE, 1.0, (300, 1))) / np.linalg.norm(z, axis=1, keepdims=True)
    for x in np.linalg.solve(L.T, np.sqrt(2 * b) * z.T).T:
        assert min_decrease(model, P, x, samples=50) <= -cert.beta * 0.5 * x @ P @ x + 1e-12


def test_a_budget_too_small_is_undecided_and_a_coupled_P_is_one_block():
    model, P, R, b = shipped('velocity_sim')
    assert certify.certify(model, P, b, R, budget=5).verdict == 'undecided'
    assert len(certify.blocks(model, P)) == 3
    coupled = P + 0.01 * np.ones_like(P)
    assert certify.blocks(model, coupled) == [(tuple(range(model.n)), tuple(range(model.m)))]


def test_the_largest_certified_b_is_below_a_refuted_one():
    model, P, R, _ = shipped('uav3d_sim')
    b, cert = certify.largest_b(models.uav10(), clf.lqr(models.uav10()), 0.1, np.eye(3), budget=2000, steps=3)
    assert b == 0.0 and cert is None                   # nothing in (0, 0.1] proven within 2 000 boxes
    model, P, R, b_shipped = shipped('tello_hw')
    b, cert = certify.largest_b(model, P, b_shipped, R)
    assert b == b_shipped and cert.verdict == 'certified'


@pytest.mark.parametrize('config, code', [('tello_hw', 0), ('uav3d_sim', 1)])
def test_lcbf_check_exit_codes(config, code, capsys):
    assert certificates.main(['--config', os.path.join(CONFIG, f'{config}.yaml')]) == code
    out = capsys.readouterr().out
    assert ('certified' if code == 0 else 'refuted') in out
    if code == 1:
        assert 'thx' in out                            # the counter-example, by state name


def test_lcbf_check_undecided_and_bad_config(tmp_path, capsys):
    assert certificates.main(['--config', os.path.join(CONFIG, 'velocity_sim.yaml'), '--budget', '5']) == 2
    bad = tmp_path / 'bad.yaml'
    bad.write_text('safety_filter:\n  ros__parameters:\n    b: -1.0\n')
    assert certificates.main(['--config', str(bad)]) == certificates.BAD_CONFIG
    assert 'error' in capsys.readouterr().err
    for option in (['--beta', 'nan'], ['--budget', '0']):
        with pytest.raises(SystemExit):
            certificates.main(['--config', os.path.join(CONFIG, 'velocity_sim.yaml'), *option])
