"""The closed-form CBF-QP (18) solver against proxsuite on random instances."""
import numpy as np
import pytest

from lcbf_core.qp import HalfSpaceQP, ProxsuiteQP, make_solver, max_constraint_value, solve_closed_form


def random_instance(rng):
    m = int(rng.integers(1, 5))
    u_min = rng.uniform(-2, 0, m)
    u_max = u_min + rng.uniform(0.1, 3, m)
    u_nom = rng.uniform(u_min - 1, u_max + 1)
    a = rng.normal(size=m) * rng.choice([0.0, 1.0], size=m, p=[0.15, 0.85])
    top = max_constraint_value(a, u_min, u_max)
    span = top - max_constraint_value(-a, u_min, u_max) * -1.0     # range of a'u over the box
    beta = top - span * rng.uniform(-0.2, 1.2)                        # some infeasible, some inactive
    return u_nom, a, beta, u_min, u_max


def bisection_reference(u_nom, a, beta, u_min, u_max):
    """The projection clip(u_nom + lam a) with the smallest lam >= 0 meeting a'u >= beta, by bisection."""
    def u_of(lam):
        return np.clip(u_nom + lam * a, u_min, u_max)
    if a @ u_of(0.0) >= beta:
        return u_of(0.0)
    lo, hi = 0.0, 1.0
    while a @ u_of(hi) < beta:
        hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if a @ u_of(mid) >= beta else (mid, hi)
    return u_of(hi)


def test_closed_form_matches_proxsuite_on_10k_instances():
    rng = np.random.default_rng(0)
    backends = {}
    compared, worst, proxsuite_failed = 0, 0.0, 0
    for _ in range(10_000):
        u_nom, a, beta, u_min, u_max = random_instance(rng)
        u, feasible = solve_closed_form(u_nom, a, beta, u_min, u_max)
        assert feasible == (max_constraint_value(a, u_min, u_max) >= beta)
        if not feasible:
            continue
        assert a @ u >= beta - 1e-9
        assert np.all(u >= u_min) and np.all(u <= u_max)
        backend = backends.setdefault(len(u_nom), ProxsuiteQP(len(u_nom), eps=1e-12, max_iter=20000))
        ref, solved = backend.solve(u_nom, a, beta, u_min, u_max)
        if not solved:
            # ProxQP occasionally gives up on a feasible instance; bisection on the KKT multiplier decides.
            proxsuite_failed += 1
            np.testing.assert_allclose(u, bisection_reference(u_nom, a, beta, u_min, u_max), atol=1e-9)
            continue
        compared += 1
        worst = max(worst, np.abs(u - ref).max())
        assert np.abs(u - ref).max() <= 1e-7
    assert compared >= 7000 and proxsuite_failed <= 10
    print(f'{compared} compared, worst |u_closed - u_proxsuite| = {worst:.2e}, '
          f'{proxsuite_failed} left to bisection')


def test_one_problem_solved_for_several_betas_is_each_solved_afresh():
    """The hold re-solves (18) with larger beta from the breakpoints kept by HalfSpaceQP: the same numbers as a
    fresh solve (and as bisection), in any order of beta."""
    rng = np.random.default_rng(2)
    for _ in range(2000):
        u_nom, a, beta, u_min, u_max = random_instance(rng)
        qp = HalfSpaceQP(u_nom, a, u_min, u_max)
        top = max_constraint_value(a, u_min, u_max)
        for b in rng.permutation(np.r_[beta, np.linspace(beta, top + 0.1, 4), top]):
            u, feasible = qp.solve(b)
            fresh, fresh_feasible = solve_closed_form(u_nom, a, b, u_min, u_max)
            assert feasible == fresh_feasible and np.array_equal(u, fresh)
            if feasible:
                np.testing.assert_allclose(u, bisection_reference(u_nom, a, b, u_min, u_max), atol=1e-9)


def test_closed_form_is_optimal_against_perturbations():
    rng = np.random.default_rng(1)
    for _ in range(500):
        u_nom, a, beta, u_min, u_max = random_instance(rng)
        u, feasible = solve_closed_form(u_nom, a, beta, u_min, u_max)
        if not feasible:
            continue
        cost = np.sum((u - u_nom) ** 2)
        for _ in range(20):
            v = np.clip(u + rng.normal(size=len(u)) * 0.05, u_min, u_max)
            if a @ v >= beta:
                assert np.sum((v - u_nom) ** 2) >= cost - 1e-12


def test_infeasible_reports_and_returns_least_violating_input():
    u, feasible = solve_closed_form(np.zeros(2), np.array([1.0, -1.0]), 5.0, -np.ones(2), np.ones(2))
    assert not feasible
    np.testing.assert_array_equal(u, [1, -1])


def test_unconstrained_is_clip_of_nominal():
    u, feasible = solve_closed_form(np.array([3.0, -3.0]), np.array([1.0, 0.0]), -10.0, -np.ones(2), np.ones(2))
    assert feasible
    np.testing.assert_array_equal(u, [1, -1])


def test_proxsuite_backend_is_selectable():
    solve = make_solver('proxsuite', 2)(np.zeros(2), np.array([1.0, 1.0]), -np.ones(2), np.ones(2))
    u, feasible = solve(1.0)
    assert feasible
    np.testing.assert_allclose(u, [0.5, 0.5], atol=1e-7)
    _, feasible = solve(3.0)
    assert not feasible
    with pytest.raises(ValueError, match='qp_solver'):
        make_solver('cvxpy', 2)


def test_proxsuite_handles_several_constraints():
    qp = ProxsuiteQP(2)
    u, solved = qp.solve(np.zeros(2), np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([0.5, 0.25]),
                         -np.ones(2), np.ones(2))
    assert solved
    np.testing.assert_allclose(u, [0.5, 0.25], atol=1e-7)
