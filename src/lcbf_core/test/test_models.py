import numpy as np
import pytest

from lcbf_core import clf, models


def test_planar_two_rotor_is_eq_19():
    m = models.get('planar_two_rotor')
    assert (m.n, m.m, m.k) == (6, 2, 2)
    rng = np.random.default_rng(1)
    for _ in range(20):
        px, vx, py, vy, th, om = rng.normal(size=6)
        f1, f2 = rng.uniform(0, 2, 2)
        expected = [vx, (f1 + f2) * np.sin(th), vy, (f1 + f2) * np.cos(th) - 2, om, f1 - f2]
        np.testing.assert_allclose(m.dynamics(np.array([px, vx, py, vy, th, om]), np.array([f1, f2])),
                                   expected, atol=1e-12)
    np.testing.assert_allclose(m.dynamics(m.equilibrium([3.0, -1.0]), m.u_eq), 0, atol=1e-12)
    np.testing.assert_array_equal(m.u_min, [0, 0])
    np.testing.assert_array_equal(m.u_max, [2, 2])


def test_uav10_is_eq_24():
    m = models.get('uav10')
    assert (m.n, m.m, m.k) == (10, 3, 3)
    k0, k1, n0, kT, g = 10, 8, 10, 0.91, 9.81
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = rng.normal(size=10) * 0.3
        u = rng.uniform(m.u_min, m.u_max)
        px, vx, tx, wx, py, vy, ty, wy, pz, vz = x
        expected = [vx, g * np.tan(tx), -k1 * tx + wx, -k0 * tx + n0 * u[0],
                    vy, g * np.tan(ty), -k1 * ty + wy, -k0 * ty + n0 * u[1], vz, kT * u[2] - g]
        np.testing.assert_allclose(m.dynamics(x, u), expected, atol=1e-12)
    assert m.u_eq[2] == pytest.approx(g / kT)
    np.testing.assert_allclose(m.u_max[:2], np.deg2rad(10))
    np.testing.assert_allclose(m.u_min[2], 0.5 * g)
    np.testing.assert_allclose(m.u_max[2], 1.5 * g)
    np.testing.assert_allclose(m.dynamics(m.equilibrium([1, 2, 3]), m.u_eq), 0, atol=1e-12)


@pytest.mark.parametrize('name', models.names())
def test_translational_symmetry_eq_2(name):
    m = models.get(name)
    rng = np.random.default_rng(3)
    for _ in range(10):
        x, q = rng.normal(size=m.n) * 0.3, rng.normal(size=m.k) * 10
        np.testing.assert_allclose(m.f(x), m.f(x - m.T @ q))
        np.testing.assert_allclose(m.g(x), m.g(x - m.T @ q))


def test_constants_are_parameters():
    m = models.get('uav10', kT=1.0)
    assert m.u_eq[2] == pytest.approx(9.81)
    with pytest.raises(ValueError, match='unknown model'):
        models.get('blimp')


def test_linearization_matches_analytic_uav10():
    m = models.get('uav10')
    A, B = m.linearize()
    assert A[1, 2] == pytest.approx(9.81, rel=1e-8)
    assert A[2, 2] == pytest.approx(-8, rel=1e-8) and A[3, 2] == pytest.approx(-10, rel=1e-8)
    assert B[3, 0] == 10 and B[9, 2] == 0.91


@pytest.mark.parametrize('name', models.names())
def test_lqr_solves_riccati(name):
    m = models.get(name)
    P = clf.lqr(m)
    A, B = m.linearize()
    residual = A.T @ P + P @ A - P @ B @ B.T @ P + np.eye(m.n)
    assert np.abs(residual).max() < 1e-8
    assert np.all(np.linalg.eigvalsh(P) > 0)
    K = clf.lqr_gain(m, P)
    assert np.all(np.linalg.eigvals(A - B @ K).real < 0)


def test_check_spd_rejects():
    with pytest.raises(ValueError, match='symmetric'):
        clf.check_spd([[1, 2], [0, 1]])
    with pytest.raises(ValueError, match='positive definite'):
        clf.check_spd([[1, 0], [0, -1]])
    with pytest.raises(ValueError, match='square'):
        clf.check_spd(np.ones((2, 3)))


def test_schur_complement_is_min_over_the_rest_eq_26():
    m = models.get('uav10')
    P = clf.lqr(m)
    M = clf.schur_complement(P, m.T)
    a = list(m.position_index)
    b = [i for i in range(m.n) if i not in a]
    expected = P[np.ix_(a, a)] - P[np.ix_(a, b)] @ np.linalg.solve(P[np.ix_(b, b)], P[np.ix_(b, a)])
    np.testing.assert_allclose(M, expected, atol=1e-12)
    rng = np.random.default_rng(4)
    z = rng.normal(size=3)
    # the minimiser (15) gives the value 0.5 z'Mz, and random other completions give more
    x = np.zeros(m.n)
    x[a] = z
    x[b] = -np.linalg.solve(P[np.ix_(b, b)], P[np.ix_(b, a)] @ z)
    assert 0.5 * x @ P @ x == pytest.approx(0.5 * z @ M @ z)
    for _ in range(100):
        x2 = x.copy()
        x2[b] += rng.normal(size=len(b)) * 0.1
        assert 0.5 * x2 @ P @ x2 >= 0.5 * z @ M @ z - 1e-12


def test_sampled_decrease_check_supports_the_planar_weights():
    """The planar config's Q, R make b = 4 pass the sampled check (9); identity weights do not."""
    m = models.get('planar_two_rotor')
    tuned = clf.lqr(m, np.diag([1, 1, 1, 1, 10, 10.0]), 10 * np.eye(2))
    assert clf.decrease_violations(m, tuned, 4.0, samples=5000) == 0.0
    assert clf.decrease_violations(m, clf.lqr(m), 4.0, samples=5000) > 0.02
