"""safety_margin against a brute-force minimum: it must be exact and never above the true minimum."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear

from lcbf_core import BoxMargin, safety_margin


def brute_force_min(dq, M, hw):
    """min 0.5 z'Mz over |z - dq| <= hw by bounded least squares on the Cholesky factor (BVLS)."""
    L = np.linalg.cholesky(M)
    res = lsq_linear(L.T, np.zeros(len(dq)), bounds=(dq - hw, dq + hw), method='bvls', tol=1e-15)
    return 0.5 * res.x @ M @ res.x


def grid_min(dq, M, hw, n=201):
    axes = [np.linspace(c - hw, c + hw, n) for c in dq]
    Z = np.stack(np.meshgrid(*axes, indexing='ij'), -1).reshape(-1, len(dq))
    return 0.5 * np.einsum('pi,ij,pj->p', Z, M, Z).min()


def random_spd(rng, k, coupling):
    A = rng.normal(size=(k, k))
    M = A @ A.T + 0.05 * np.eye(k)
    d = np.sqrt(np.diag(M))
    C = M / np.outer(d, d)
    C = (1 - coupling) * np.eye(k) + coupling * C
    return C * np.outer(d, d)


def test_counter_example_from_algorithm_notes():
    M = np.array([[1.0, 0.9], [0.9, 1.0]])
    m = safety_margin(np.array([[3.0, 0.0]]), M, 1.0)
    assert m[0] == pytest.approx(0.7, abs=1e-12)
    # the paper's (16) would claim 2.0, which is above the true minimum
    p = np.array([2.0, 0.0])
    assert 0.5 * p @ M @ p == pytest.approx(2.0)
    assert grid_min(np.array([3.0, 0.0]), M, 1.0) == pytest.approx(0.7, abs=1e-9)


@pytest.mark.parametrize('k', [2, 3])
def test_random_cases_against_brute_force(k):
    rng = np.random.default_rng(10 + k)
    n = 3000
    for _ in range(n // 100):
        M = random_spd(rng, k, rng.uniform(0, 1))
        dq = rng.normal(size=(100, k)) * 3
        hw = rng.uniform(0.05, 2.0, 100)
        got = safety_margin(dq, M, hw)
        for i in range(100):
            true = brute_force_min(dq[i], M, hw[i])
            assert got[i] <= true + 1e-9
            assert abs(got[i] - true) <= 1e-6 * max(true, 1e-12) + 1e-12


@settings(max_examples=300, deadline=None)
@given(st.integers(2, 3), st.integers(0, 2**31), st.floats(0.0, 1.0), st.floats(0.01, 3.0))
def test_property_exact_minimum(k, seed, coupling, hw):
    rng = np.random.default_rng(seed)
    M = random_spd(rng, k, coupling)
    dq = rng.normal(size=k) * 4
    got = safety_margin(dq[None], M, hw)[0]
    true = brute_force_min(dq, M, hw)
    assert got <= true + 1e-9
    assert abs(got - true) <= 1e-6 * max(true, 1e-12) + 1e-12
    if k == 2:
        assert got <= grid_min(dq, M, hw, 101) + 1e-9


def test_zero_when_box_holds_origin():
    rng = np.random.default_rng(5)
    M = random_spd(rng, 3, 0.8)
    dq = rng.uniform(-1, 1, size=(50, 3))
    np.testing.assert_array_equal(safety_margin(dq, M, 1.0), 0.0)


def test_closed_form_16_only_for_diagonal_M():
    rng = np.random.default_rng(6)
    M = np.diag([1.1, 1.1, 1.17])
    fast = BoxMargin(M)
    assert fast.is_diagonal
    dq = rng.normal(size=(500, 3)) * 4
    got = fast(dq, 1.2)
    for i in range(0, 500, 10):
        assert got[i] == pytest.approx(brute_force_min(dq[i], M, 1.2), rel=1e-9, abs=1e-12)
    coupled = BoxMargin(np.array([[1.0, 0.9], [0.9, 1.0]]))
    assert not coupled.is_diagonal


def test_nearly_diagonal_M_keeps_a_lower_bound():
    M = np.diag([1.0, 2.0, 3.0])
    M[0, 1] = M[1, 0] = 1e-13
    fast = BoxMargin(M)
    assert fast.is_diagonal
    rng = np.random.default_rng(7)
    dq = rng.normal(size=(200, 3)) * 4
    got = fast(dq, 0.5)
    for i in range(200):
        assert got[i] <= brute_force_min(dq[i], M, 0.5) + 1e-12


def test_vectorised_shapes_and_errors():
    M = np.eye(2)
    assert safety_margin(np.zeros((7, 2)), M, 1.0).shape == (7,)
    assert safety_margin(np.ones((4, 2)) * 5, M, np.array([1, 2, 3, 4.0])).shape == (4,)
    with pytest.raises(ValueError):
        safety_margin(np.zeros((3, 3)), M, 1.0)
    with pytest.raises(ValueError):
        safety_margin(np.zeros((3, 2)), np.array([[1, 2], [2, 1.0]]), 1.0)
