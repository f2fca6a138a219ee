"""LyapunovCBFFilter: argument checks, statuses, switching, agreement with Algorithm 1, closed-loop safety."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lcbf_core import CubeWorld, LyapunovCBFFilter, clf
from lcbf_core.reference import ReferenceFilter, candidates
from lcbf_core.sim import rk4_step

EMPTY3 = CubeWorld(np.zeros((0, 3)), np.zeros(0))


@pytest.mark.parametrize('kwargs, name', [
    ({'b': 0.0}, 'b'), ({'b': -1.0}, 'b'), ({'dq': 0.0}, 'dq'), ({'gamma': 0.0}, 'gamma'),
    ({'eps': 2.0}, 'eps'), ({'eps': 0.0}, 'eps'), ({'robot_radius': -0.1}, 'robot_radius'),
    ({'switch_period': 1e-4}, 'switch_period'), ({'b': math.nan}, 'b'), ({'qp_solver': 'osqp'}, 'qp_solver'),
])
def test_bad_arguments_raise_naming_them(uav, kwargs, name):
    model, P = uav
    with pytest.raises(ValueError, match=name):
        LyapunovCBFFilter(model, P, EMPTY3, **kwargs)


def test_bad_P_and_world_raise(uav):
    model, P = uav
    with pytest.raises(ValueError, match='P'):
        LyapunovCBFFilter(model, -P, EMPTY3)
    with pytest.raises(ValueError, match='P'):
        LyapunovCBFFilter(model, P[:6, :6], EMPTY3)
    with pytest.raises(ValueError, match='world'):
        LyapunovCBFFilter(model, P, CubeWorld(np.zeros((1, 2)), np.ones(1)))


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_invalid_input_gives_equilibrium_input(uav, bad):
    model, P = uav
    filt = LyapunovCBFFilter(model, P, EMPTY3)
    x = model.equilibrium([1, 1, 1])
    x[3] = bad
    out = filt.step(0.0, x, model.u_eq)
    assert out.status == 'invalid_input'
    np.testing.assert_array_equal(out.u, model.u_eq)
    out = filt.step(0.01, model.equilibrium([1, 1, 1]), np.array([0, bad, 10.0]))
    assert out.status == 'invalid_input'
    assert filt.step(0.02, model.equilibrium([1, 1, 1]), model.u_eq).status == 'ok'


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=13, max_size=13))
def test_step_never_raises_on_numbers(uav, values):
    model, P = uav
    filt = LyapunovCBFFilter(model, P, CubeWorld([[2.0, 0, 0]], [1.0]))
    out = filt.step(0.0, np.array(values[:10]), np.array(values[10:]))
    assert out.status in ('ok', 'hold_limited', 'fallback_infeasible', 'fallback_outside', 'invalid_input')
    assert np.all(np.isfinite(out.u))
    assert np.all(out.u >= model.u_min - 1e-12) and np.all(out.u <= model.u_max + 1e-12)


def test_outside_every_level_set_falls_back_to_clipped_lqr(uav):
    model, P = uav
    filt = LyapunovCBFFilter(model, P, EMPTY3)
    filt.step(0.0, model.equilibrium([0, 0, 0]), model.u_eq)
    x = model.equilibrium([0, 0, 0])
    x[1] = 30.0                                   # 30 m/s: V far above b for every q
    out = filt.step(0.01, x, model.u_eq)
    assert out.status == 'fallback_outside'
    K = clf.lqr_gain(model, P)
    expected = np.clip(model.u_eq - K @ (x - model.equilibrium(out.q)), model.u_min, model.u_max)
    np.testing.assert_allclose(out.u, expected)


def test_infeasible_qp_falls_back_to_clipped_lqr(uav):
    model, P = uav
    world = CubeWorld([[3.0, 0.0, 0.0]], [2.0])
    K = clf.lqr_gain(model, P)
    rng = np.random.default_rng(0)
    seen = limited = 0
    filt = LyapunovCBFFilter(model, P, world)
    for _ in range(3000):
        x = model.equilibrium([rng.uniform(-1, 1.5), rng.uniform(-1, 1), rng.uniform(-1, 1)])
        x += rng.normal(size=10) * np.array([0, 1.5, 0.2, 2, 0, 0.3, 0.05, 0.5, 0, 0.3])
        filt.reset()                               # each state a first step (its D cache kept: exact either way)
        out = filt.step(0.0, x, model.u_eq)
        if out.status == 'fallback_infeasible':
            seen += 1
            expected = np.clip(model.u_eq - K @ (x - model.equilibrium(out.q)), model.u_min, model.u_max)
            np.testing.assert_allclose(out.u, expected)
        elif out.status == 'hold_limited':        # (18) can be met, the hold not: the LQR law as well
            expected = np.clip(model.u_eq - K @ (x - model.equilibrium(out.q)), model.u_min, model.u_max)
            np.testing.assert_allclose(out.u, expected)
            limited += 1
        else:
            assert out.status in ('ok', 'fallback_outside')
    assert seen > 0 and limited > 0


def test_switching_at_most_once_per_period(uav, random_world):
    model, P = uav
    filt = LyapunovCBFFilter(model, P, random_world(1, n=30, extent=6), switch_period=0.05)
    x = model.equilibrium([-8, -8, -8])
    u_nom = np.array([0.1, 0.1, 11.5])
    last_switch, q = None, None
    for i in range(200):
        t = i * 0.01
        out = filt.step(t, x, u_nom)
        if out.switched:
            assert last_switch is None or t - last_switch >= 0.05 - 1e-9
            last_switch, q = t, out.q
        else:
            np.testing.assert_array_equal(out.q, q)
        x = rk4_step(model, x, out.u, 0.01)
    assert last_switch is not None


@pytest.mark.parametrize('qp_solver, period', [('closed_form', 0.01), ('proxsuite', 0.01), ('closed_form', 0.002)])
def test_agrees_with_reference_algorithm_1(uav, random_world, qp_solver, period):
    """The paper's filter (18) at the instant, as Algorithm 1 has it, switching every step; the hold's tightening is
    checked in test_safety_beyond_paper.py against its own reference.  Most switches keep q_j on the last search's
    lead (lead.py) without searching, the more so at the shorter period: the argmax is the brute force's all the
    same."""
    model, P = uav
    world = random_world(2, n=50, extent=7)
    filt = LyapunovCBFFilter(model, P, world, qp_solver=qp_solver, enforce_over_hold=False, switch_period=period)
    ref = ReferenceFilter(model, P, world)
    x = model.equilibrium([-9, -9, -9])
    rng = np.random.default_rng(3)
    for i in range(150):
        u_nom = np.array([rng.uniform(-0.17, 0.17), rng.uniform(-0.17, 0.17), rng.uniform(5, 14)])
        skipped = filt.searches_skipped
        out = filt.step(i * period, x, u_nom)
        u_ref, q_ref, h_ref, n_ref, feasible = ref.step(x, u_nom)
        if filt.searches_skipped == skipped:      # a search at this state (else the count is the last search's)
            assert out.n_candidates <= n_ref      # D only where a point can beat the best: the same argmax
        if out.status == 'ok':
            assert feasible
            np.testing.assert_allclose(out.q, q_ref, atol=1e-12)
            assert out.h == pytest.approx(h_ref, abs=1e-9)
            np.testing.assert_allclose(out.u, u_ref, atol=1e-6)
            assert out.constraint_residual >= -1e-9
        x = rk4_step(model, x, out.u, period)
    assert filt.searches_skipped >= (30 if period == 0.01 else 75)


@pytest.mark.parametrize('fixture, b, u_push', [
    ('uav', 1.5, np.array([np.deg2rad(10), 0.0, 9.81 / 0.91])),
    ('planar', 4.0, np.array([2.0, 0.0])),
])
def test_closed_loop_pushing_into_a_cube_never_collides(fixture, b, u_push, request):
    """Nominal drives straight at a cube; the filter must keep the centre out of the inflated cube."""
    model, P = request.getfixturevalue(fixture)
    k = model.k
    centre = np.zeros(k)
    centre[0] = 3.0
    world = CubeWorld([centre], [2.0])
    filt = LyapunovCBFFilter(model, P, world, b=b)
    x = model.equilibrium(np.zeros(k))
    min_gap, h_min = np.inf, np.inf
    for i in range(800):
        out = filt.step(i * 0.01, x, u_push)
        assert out.status == 'ok'
        h_min = min(h_min, out.h)
        for _ in range(10):
            x = rk4_step(model, x, out.u, 0.001)
            min_gap = min(min_gap, world.distance(x[list(model.position_index)])[0] - 0.2)
    assert min_gap > 0
    assert h_min > -1e-6
    print(f'{fixture}: minimum clearance {min_gap:.3f} m, h_min {h_min:.4f}')


@pytest.mark.parametrize('k', [2, 3])
def test_wall_margin_is_the_numerical_minimum_over_the_half_spaces(k):
    """0.5 d^2 / (M^-1)_ii (docs/safety.md) against SLSQP's minimum of 0.5 z'Mz over each face's half-space."""
    from scipy.optimize import minimize

    from lcbf_core.margin import BoxMargin
    rng = np.random.default_rng(k)
    lo, hi, radius = np.zeros(k), np.full(k, 4.0), 0.2
    for _ in range(10):
        A = rng.normal(size=(k, k))
        M = A @ A.T + 0.3 * np.eye(k)
        q = rng.uniform(0.3, 3.7, k)
        best = np.inf
        for i in range(k):
            for side, face in ((-1, lo[i] + radius), (1, hi[i] - radius)):
                # the robot at q + z touches or passes the face: side * (q_i + z_i - face) >= 0
                con = {'type': 'ineq', 'fun': lambda z, i=i, s=side, f=face: s * (q[i] + z[i] - f)}
                start = np.zeros(k)
                start[i] = face - q[i]
                res = minimize(lambda z: 0.5 * z @ M @ z, start, constraints=[con], method='SLSQP',
                               options={'ftol': 1e-14, 'maxiter': 500})
                best = min(best, res.fun)
        assert BoxMargin(M).walls(q, lo, hi, radius)[0] == pytest.approx(best, rel=1e-6, abs=1e-10)
    assert BoxMargin(np.eye(k)).walls(np.full(k, 0.1), lo, hi, radius)[0] == 0.0      # too close to a face


@pytest.mark.parametrize('walls', [True, False])
def test_the_floor_holds_when_the_bounds_are_walls(uav, walls):
    """Full throttle down toward the floor of an empty room: with walls the robot stays above it by its
    radius (and h >= 0 up to the hold); without them it falls through."""
    model, P = uav
    room = CubeWorld(np.zeros((0, 3)), np.zeros(0), bounds=([0, 0, 0], [6, 6, 6]), walls=walls)
    filt = LyapunovCBFFilter(model, P, room, b=1.5)
    x = model.equilibrium([3.0, 3.0, 1.5])
    down = np.array([0.0, 0.0, model.u_min[2]])
    lowest, h_min = np.inf, np.inf
    for i in range(500):
        out = filt.step(i * 0.01, x, down)
        h_min = min(h_min, out.h)
        for _ in range(10):
            x = rk4_step(model, x, out.u, 0.001)
            lowest = min(lowest, x[8])
    if walls:
        assert lowest > 0.2 and h_min > -1e-3, (lowest, h_min)
        assert filt.cache.at(np.array([15, 15, 0])) < 0              # q on the floor: no CBF there
    else:
        assert lowest < 0.0


def test_a_switch_searched_ahead_takes_the_larger_h_of_the_search_and_the_active_q(uav, random_world):
    """search_ahead() after each step (as the node runs it, once the command is out): every later switch takes
    the argmax found at the state before (brute force, reference.candidates) or keeps q_j, whichever has the
    larger h at its own state; the step itself never searches the lattice again, and h_j >= 0 throughout."""
    model, P = uav
    world = random_world(4, n=50, extent=7)
    filt = LyapunovCBFFilter(model, P, world)
    searched_in_step = []
    search = filt._search

    def counted(x, t):
        searched_in_step.append(in_step[0])
        return search(x, t)
    filt._search, in_step = counted, [False]
    x = model.equilibrium([-9, -9, -9])
    u_nom = np.array([0.12, 0.1, 10.9])

    def h_at(index, x):
        y = x - model.T @ (index * filt.dq)
        return filt.cache.at(index) - 0.5 * y @ P @ y
    expected_ahead, changes = None, 0
    for i in range(150):
        t = i * 0.01
        before = None if filt.active is None else filt.active.copy()
        in_step[0] = True
        out = filt.step(t, x, u_nom)
        in_step[0] = False
        assert out.status == 'ok' and out.h >= -1e-9
        if expected_ahead is not None:
            chosen = expected_ahead if h_at(expected_ahead, x) > h_at(before, x) else before
            np.testing.assert_array_equal(np.rint(out.q / filt.dq), chosen)
            changes += not np.array_equal(chosen, before)
        filt.search_ahead()
        qs, Ds, Vs = candidates(x, P, model.T, filt.b, filt.dq, world, 0.2, filt.eps)
        best = int(np.argmax(Ds - Vs))
        h_active = h_at(filt.active, x)
        expected_ahead = np.rint(qs[best] / filt.dq).astype(int) if Ds[best] - Vs[best] > h_active else filt.active
        x = rk4_step(model, x, out.u, 0.01)
    print(f'{changes} switches to the point searched ahead')
    assert changes >= 5 and searched_in_step.count(True) == 1        # the first step's alone


def test_a_point_searched_ahead_is_taken_only_where_its_h_beats_the_active_one_s(uav):
    """_adopt_ahead's rule at a fresh state: a point with the lower h there is not taken; the higher one is; one
    searched more than two switch periods before, or an active q whose h is negative there, makes the step
    search itself."""
    model, P = uav
    filt = LyapunovCBFFilter(model, P, CubeWorld([[2.0, 0.0, 0.0]], [2.0]))
    x = model.equilibrium([0.0, 0.0, 0.0])
    u = np.array([0.0, 0.0, 9.81 / 0.91])
    active = np.rint(filt.step(0.0, x, u).q / filt.dq).astype(int)
    worse = active + [-1, 0, 0]
    h = [filt.active_h(x) for filt.active in (worse, active)]
    assert 0 <= h[0] < h[1]
    searched = []
    search = filt._search
    filt._search = lambda x, t: searched.append(t) or search(x, t)
    for t, start, ahead in ((0.01, active, (0.0, worse)),        # the worse is not taken
                            (0.02, worse, (0.01, active)),      # the better is
                            (0.05, worse, (0.02, active)),      # too old: the step's own search finds it
                            (0.07, active + [12, 0, 0], (0.06, active))):   # an active with h < 0 there: too
        filt.active, filt._ahead = start, ahead
        np.testing.assert_array_equal(np.rint(filt.step(t, x, u).q / filt.dq), active)
    assert searched == [0.05, 0.07]
