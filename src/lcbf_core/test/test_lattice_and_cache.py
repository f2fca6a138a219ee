"""The q lattice (12)/App. B and the D(q) cache (11) against brute-force enumeration."""
import itertools

import numpy as np
import pytest

from lcbf_core import CubeWorld, LyapunovCBFFilter, clf
from lcbf_core import dcache as dcache_module
from lcbf_core.dcache import DCache
from lcbf_core.lattice import Lattice
from lcbf_core.margin import BoxMargin
from lcbf_core.reference import candidates


def brute_force_candidates(x, P, T, b, dq, world, r, eps, span=40):
    """Every lattice point in a wide cube around the position, kept if V < b and D > 0, eq. (12)."""
    margin = BoxMargin(clf.schur_complement(P, T))
    centre = np.round(T.T @ x / dq).astype(int)
    k = T.shape[1]
    grid = np.stack(np.meshgrid(*[np.arange(c - span, c + span + 1) for c in centre], indexing='ij'), -1)
    q = grid.reshape(-1, k) * dq
    y = x[None] - q @ T.T
    V = 0.5 * np.einsum('pi,ij,pj->p', y, P, y)
    q = q[V < b]
    D = np.array([min(b, margin(world.centers - p, world.sizes / 2 + r).min()) - eps for p in q])
    return {tuple(np.round(p / dq).astype(int)): h for p, h in zip(q[D > 0], (D - V[V < b])[D > 0])}


def sample_states(model, rng, n, scale):
    xs = []
    for _ in range(n):
        x = model.equilibrium(rng.uniform(-6, 6, model.k))
        xs.append(x + rng.normal(size=model.n) * scale)
    return xs


@pytest.mark.parametrize('fixture', ['uav', 'planar'])
def test_candidates_match_brute_force(fixture, request, random_world):
    model, P = request.getfixturevalue(fixture)
    b = 1.5 if model.k == 3 else 4.0
    world = random_world(1, n=40, k=model.k, extent=8)
    rng = np.random.default_rng(2)
    filt = LyapunovCBFFilter(model, P, world, b=b)
    for x in sample_states(model, rng, 8, 0.3):
        expected = brute_force_candidates(x, P, model.T, b, 0.2, world, 0.2, 1e-3,
                                          span=25 if model.k == 3 else 60)
        filt.reset()
        out = filt.step(0.0, x, model.u_eq)
        # The switch computes D only where a point can beat the best found: fewer candidates, the same argmax.
        assert out.n_candidates <= len(expected)
        if expected:
            assert expected[tuple(np.round(out.q / 0.2).astype(int))] == pytest.approx(max(expected.values()),
                                                                                      abs=1e-12)
        qs, _, _ = candidates(x, P, model.T, b, 0.2, world, 0.2, 1e-3)
        assert {tuple(np.round(q / 0.2).astype(int)) for q in qs} == set(expected)


def test_lattice_is_world_fixed(uav):
    """The candidates are world-fixed multiples of dq: moving the state by whole steps moves the box by as
    many indices with the same values; moving it by a fraction of a step changes the values (a lattice
    that followed the robot would give the same ones)."""
    model, P = uav
    lattice = Lattice(P, model.T, 1.5, 0.2)
    x = model.equilibrium([0.05, 0.3, -0.1])
    box = lattice.box(x)
    whole = lattice.box(x + model.T @ np.array([0.6, -0.4, 0.2]))          # +3, -2, +1 steps
    np.testing.assert_array_equal(whole.lo, box.lo + [3, -2, 1])
    np.testing.assert_array_equal(whole.hi, box.hi + [3, -2, 1])
    np.testing.assert_allclose(whole.values, box.values, atol=1e-9)
    part = lattice.box(x + model.T @ np.array([0.07, 0.0, 0.0]))
    assert part.values.shape != box.values.shape or not np.allclose(part.values, box.values, atol=1e-3)


@pytest.mark.parametrize('coupled', [False, True])
def test_box_values_are_v_at_each_point(uav, coupled):
    """The box's V by broadcasting, eq. (40) about q0, equals V(x - Tq) (10) point by point, for the uav's P
    (whose ~1e-16 off-diagonal terms of H are left out) and for one whose position block couples the axes."""
    model, P = uav
    if coupled:
        A = np.random.default_rng(3).normal(size=(model.n, model.n))
        P = P + 0.3 * A @ A.T
    lattice = Lattice(P, model.T, 1.5, 0.2)
    assert len(lattice.coupled) == (3 if coupled else 0)
    x = model.equilibrium([0.05, 0.3, -0.1]) + 0.02 * np.arange(model.n)
    box = lattice.box(x)
    slow = [lattice.V_at(x, (box.lo + np.array(i)) * 0.2) for i in np.ndindex(*box.values.shape)]
    np.testing.assert_allclose(box.values, np.reshape(slow, box.values.shape), rtol=1e-12, atol=1e-12)


def test_cache_equals_uncached_computation(uav, random_world):
    model, P = uav
    M = clf.schur_complement(P, model.T)
    world = random_world(3, n=80)
    cache = DCache(world, M, 1.5, 1e-3, 0.2, 0.2)
    lo, hi = np.array([-10, -5, -3]), np.array([5, 7, 4])
    D = cache.lookup(lo, hi)
    grid = np.stack(np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(lo, hi)], indexing='ij'), -1)
    q = grid.reshape(-1, 3) * 0.2
    margin = BoxMargin(M)
    expected = np.array([min(1.5, margin(world.centers - p, world.sizes / 2 + 0.2).min()) - 1e-3 for p in q])
    np.testing.assert_allclose(D.reshape(-1), expected, atol=1e-12)
    before = cache.points_computed
    np.testing.assert_array_equal(cache.lookup(lo, hi), D)
    assert cache.points_computed == before     # served from the cache


@pytest.mark.parametrize('dense_pairs, nearest', [(10 ** 9, 8), (0, 8), (0, 1), (0, 10 ** 4)],
                         ids=['every cube near the batch', 'the nearest 8, then balls', 'the nearest, then balls',
                              'every cube as the nearest'])
@pytest.mark.parametrize('coupled', [True, False])
def test_pruned_compute_equals_the_min_over_every_cube_of_a_voxel_map(coupled, dense_pairs, nearest, monkeypatch):
    """compute() skips cubes whose lower bound 0.5 lam |gap|^2 exceeds another cube's upper bound, or b; on a
    dense voxel shell (where that prunes most) it must equal the plain min over all cubes, eq. (11), whichever
    way it finds the cubes near the points."""
    monkeypatch.setattr(dcache_module, 'DENSE_PAIRS', dense_pairs)
    monkeypatch.setattr(dcache_module, 'NEAREST', nearest)
    M = np.array([[2.0, 0.9, 0.3], [0.9, 1.5, -0.4], [0.3, -0.4, 1.0]]) if coupled else np.diag([2.0, 1.5, 1.0])
    rng = np.random.default_rng(3)
    axes = np.arange(-1.0, 1.01, 0.25)
    shell = np.array([p for p in itertools.product(axes, axes, axes) if np.abs(p).max() > 0.8])
    centers = np.vstack([shell + [2.0, 0.0, 0.0], shell + [-1.0, 2.5, 0.5]])
    world = CubeWorld(centers, np.full(len(centers), 0.25))
    cache = DCache(world, M, 1.5, 1e-3, 0.2, 0.2)
    q = np.round(rng.uniform(-3, 4, (300, 3)) / 0.2) * 0.2
    margin = BoxMargin(M)
    expected = np.array([min(1.5, margin(centers - p, 0.125 + 0.2).min()) - 1e-3 for p in q])
    np.testing.assert_allclose(cache.compute(q), expected, atol=1e-12)


def test_a_slab_of_the_lattice_box_takes_one_ball_and_equals_the_min_over_every_cube(random_world):
    """A miss of the control loop: a 13 x 13 slab among 2 m cubes, within DENSE_PAIRS, against brute force."""
    M = np.diag([1.1, 1.1, 1.2])
    world = random_world(7, n=300, extent=15, size=2.0)
    cache = DCache(world, M, 1.5, 1e-3, 0.2, 0.2)
    tree, asked = world.centre_tree, []

    class Counting:
        def query(self, x, **kwargs):
            return tree.query(x, **kwargs)

        def query_ball_point(self, x, r):
            asked.append(np.shape(x))
            return tree.query_ball_point(x, r)
    world.__dict__['centre_tree'] = Counting()            # the cached property's slot
    q = np.array([[0.0, y, z] for y in np.arange(13) * 0.2 - 1.2 for z in np.arange(13) * 0.2 - 1.2])
    margin = BoxMargin(M)
    expected = np.array([min(1.5, margin(world.centers - p, world.sizes / 2 + 0.2).min()) - 1e-3 for p in q])
    np.testing.assert_allclose(cache.compute(q), expected, atol=1e-12)
    assert asked == [(3,)] and expected.min() < 1.0                # one ball, and cubes near enough to count


def test_map_change_recomputes_only_near_the_change(uav, random_world):
    model, P = uav
    M = clf.schur_complement(P, model.T)
    world = random_world(4, n=80)
    cache = DCache(world, M, 1.5, 1e-3, 0.2, 0.2)
    lo, hi = np.array([-40, -40, -10]), np.array([40, 40, 10])
    n_points = int(np.prod(hi - lo + 1))
    cache.lookup(lo, hi)
    new_cube = np.array([[3.0, -2.0, 0.5]])
    bigger = CubeWorld(np.vstack([world.centers[1:], new_cube]), np.r_[world.sizes[1:], 1.0])
    before = cache.points_computed
    assert cache.set_world(bigger) == 2
    recomputed = cache.points_computed - before
    assert 0 < recomputed < 0.2 * n_points          # by prepare(), for the points known near the change
    D = cache.lookup(lo, hi)
    assert cache.points_computed == before + recomputed      # nothing left to the control path
    fresh = DCache(bigger, M, 1.5, 1e-3, 0.2, 0.2).lookup(lo, hi)
    np.testing.assert_allclose(D, fresh, atol=1e-12)


def test_an_update_prepared_while_the_cache_is_used_adopts_correctly(uav, random_world):
    """prepare() on one world while lookups go on (as the map worker and the control loop do): chunks
    filled, evicted and created in between still end up with the new world's D."""
    model, P = uav
    M = clf.schur_complement(P, model.T)
    world = random_world(4, n=80)
    cache = DCache(world, M, 1.5, 1e-3, 0.2, 0.2, max_chunks=40)
    cache.lookup(np.array([-20, -20, -5]), np.array([10, 10, 5]))
    moved = CubeWorld(np.vstack([world.centers[2:], [[1.0, 1.0, 0.0], [-2.0, 3.0, 0.5]]]),
                      np.r_[world.sizes[2:], 1.0, 2.0])
    update = cache.prepare(moved)
    assert cache.world is world                                   # prepare() alone changes nothing
    lo, hi = np.array([-40, -30, -10]), np.array([20, 30, 10])
    cache.lookup(lo, hi)                                          # fills, evicts and creates chunks
    assert cache.adopt(update) == 4 and cache.world is moved
    np.testing.assert_allclose(cache.lookup(lo, hi), DCache(moved, M, 1.5, 1e-3, 0.2, 0.2).lookup(lo, hi),
                               atol=1e-12)
    stale = cache.prepare(world)                                  # against `moved`...
    cache.set_world(CubeWorld(world.centers[:5], world.sizes[:5]))
    cache.adopt(stale)                                            # ...adopted after another: prepared again
    np.testing.assert_allclose(cache.lookup(lo, hi), DCache(world, M, 1.5, 1e-3, 0.2, 0.2).lookup(lo, hi),
                               atol=1e-12)


def test_a_lookup_past_its_deadline_computes_one_batch_lowest_order_first(random_world):
    """With a deadline already past: the BUDGET_BATCH points of least `order` get their D, the others stay nan
    (and the box is not kept as complete); a lookup without one then fills the rest, equal to compute()."""
    M = np.diag([1.1, 1.1, 1.2])
    world = random_world(7, n=300, extent=15, size=2.0)
    cache = DCache(world, M, 1.5, 1e-3, 0.2, 0.2)
    lo, hi = np.array([-6, -6, -6]), np.array([6, 6, 6])
    order = np.random.default_rng(4).uniform(size=(13, 13, 13))
    D = cache.lookup(lo, hi, order, deadline=0.0)
    done = ~np.isnan(D)
    assert done.sum() == dcache_module.BUDGET_BATCH
    assert order[done].max() < order[~done].min()                   # the least order first
    full = cache.lookup(lo, hi)
    np.testing.assert_array_equal(full[done], D[done])
    idx = np.argwhere(np.ones(order.shape, bool))
    np.testing.assert_allclose(full.reshape(-1), cache.compute((idx + lo) * 0.2), atol=1e-12)


def test_a_pruned_lookup_leaves_only_points_that_cannot_win(random_world):
    """lookup(beat=...) computes the points in increasing order until none left can beat the best D - order: every
    point it leaves nan has D - order below the argmax over the full box (and its bound() too), and that argmax
    is among the computed ones; a high beat leaves every point whose bound b - eps - order is below it."""
    M = np.diag([1.1, 1.1, 1.2])
    world = random_world(8, n=300, extent=15, size=2.0)
    lo, hi = np.array([-6, -6, -6]), np.array([6, 6, 6])
    order = np.random.default_rng(5).uniform(0, 2.0, size=(13, 13, 13))
    full = DCache(world, M, 1.5, 1e-3, 0.2, 0.2).lookup(lo, hi)
    h = np.where((order < 1.5) & (full > 0), full - order, -np.inf)
    cache = DCache(world, M, 1.5, 1e-3, 0.2, 0.2)
    D = cache.lookup(lo, hi, order, beat=-np.inf)
    left = np.isnan(D)
    assert 0 < left.sum() < left.size
    np.testing.assert_allclose(D[~left], full[~left], atol=1e-12)      # batch sizes differ in the last bit
    assert np.all(full[left & (order < 1.5)] - order[left & (order < 1.5)] <= h.max())
    assert np.all(cache.bound(D)[left] >= full[left])
    assert not np.isnan(D.flat[np.argmax(h)])
    assert not cache.needed(D, order, -np.inf)[left].any()
    beaten = DCache(world, M, 1.5, 1e-3, 0.2, 0.2).lookup(lo, hi, order, beat=1.0)
    assert not np.isnan(beaten[(order < 1.5) & (1.5 - 1e-3 - order >= 1.0)]).all()
    assert np.isnan(beaten[(order >= 1.5) | (1.5 - 1e-3 - order < 1.0)]).all()


@pytest.mark.parametrize('M', [np.diag([1.1, 1.1, 1.2]), np.array([[1.0, 0.4, 0.1], [0.4, 0.8, 0.2], [0.1, 0.2, 0.6]])],
                         ids=['diagonal', 'coupled'])
def test_the_bound_from_computed_points_is_above_d_everywhere(random_world, M):
    """bound(): sqrt(2 (D + eps)) is sqrt(lambda_max)-Lipschitz, cubes and walls alike; from a few computed points it
    bounds D (the full computation) at every point of the box, and is D itself at the computed ones."""
    cubes = random_world(9, n=200, extent=8, size=1.5)
    world = CubeWorld(cubes.centers, cubes.sizes, bounds=(np.full(3, -8.0), np.full(3, 8.0)), walls=True)
    lo, hi = np.array([-10, -10, -10]), np.array([10, 10, 10])
    full = DCache(world, M, 1.5, 1e-3, 0.2, 0.2).lookup(lo, hi)
    cache = DCache(world, M, 1.5, 1e-3, 0.2, 0.2)
    rng = np.random.default_rng(1)
    for known in (0.001, 0.02, 0.3):
        D = np.where(rng.uniform(size=full.shape) < known, full, np.nan)
        bound = cache.bound(D)
        assert np.all(bound >= full - 1e-12)
        np.testing.assert_allclose(bound[~np.isnan(D)], full[~np.isnan(D)], atol=1e-9)
    assert (cache.bound(D) < 1.5 - 1e-3).mean() > 0.2                      # it does prune


def test_spatial_index_matches_brute_force(random_world):
    world = random_world(5, n=500, extent=50, size=2.0)
    rng = np.random.default_rng(6)
    for _ in range(100):
        lo = rng.uniform(-50, 50, 3)
        hi = lo + rng.uniform(0, 8, 3)
        got = set(world.query_box(lo, hi).tolist())
        half = world.sizes[:, None] / 2
        hit = np.all((world.centers - half <= hi) & (world.centers + half >= lo), axis=1)
        assert got == set(np.nonzero(hit)[0].tolist())


def test_distance_within_a_range_matches_the_full_distance_capped(random_world):
    """distance(points, max_range): one index query over the points' box, against every cube per point."""
    world = random_world(5, n=500, extent=50, size=2.0)
    rng = np.random.default_rng(7)
    for spread in (0.05, 3.0):
        for _ in range(50):
            points = rng.uniform(-50, 50, 3) + rng.uniform(0, spread, (10, 3))
            np.testing.assert_array_equal(world.distance(points, max_range=1.2),
                                          np.minimum(1.2, world.distance(points)))


def test_cost_per_point_independent_of_map_size(uav, random_world):
    """The cubes examined for a batch of points depend on the neighbourhood, not on N."""
    model, P = uav
    M = clf.schur_complement(P, model.T)
    small = random_world(7, n=300, extent=15)
    rng = np.random.default_rng(8)
    tiles = [small.centers + 30.0 * np.array([i, j, 0]) for i in range(-3, 4) for j in range(-3, 4)]
    large = CubeWorld(np.vstack(tiles), np.full(300 * 49, 2.0))
    q = rng.uniform(-5, 5, (50, 3))
    near_small = small.query_box(q.min(0), q.max(0), margin=3.0)
    near_large = large.query_box(q.min(0), q.max(0), margin=3.0)
    assert len(near_small) == len(near_large)
    np.testing.assert_allclose(DCache(small, M, 1.5, 1e-3, 0.2, 0.2).compute(q),
                               DCache(large, M, 1.5, 1e-3, 0.2, 0.2).compute(q))


@pytest.mark.parametrize('far', [1e6, -1e9, 1e12])
def test_far_states_give_the_same_small_box(uav, far):
    """App. B's r^2 = 2b - c + d'H^-1 d cancels two numbers of the size of |x|^2: at 1e12 m it once asked
    for a 437 GiB box.  Far from the origin the box and the candidates are those of a state near it."""
    model, P = uav
    empty = CubeWorld(np.zeros((0, 3)), np.zeros(0))
    near = model.equilibrium([0.3, -0.2, 0.1])
    near[1], near[5] = 0.4, -0.3
    shift = np.round(far / 0.2) * 0.2
    x_far = near + model.T @ np.full(3, shift)
    counts = []
    for x in (near, x_far):
        filt = LyapunovCBFFilter(model, P, empty)
        box = filt.lattice.box(x)
        out = filt.step(0.0, x, model.u_eq)
        assert out.status == 'ok'
        counts.append((box.values.size, out.n_candidates))
        np.testing.assert_allclose(box.values.min(), min(filt.lattice.V_at(x, q) for q in [out.q]), atol=1e-3)
    (size_near, n_near), (size_far, n_far) = counts
    assert abs(size_far - size_near) <= 0.05 * size_near and abs(n_far - n_near) <= 0.05 * n_near, counts


@pytest.mark.parametrize('far', [1e15, -1e100, 1e300, -1.7e308])
def test_absurd_but_finite_states_never_raise(uav, far):
    """Past 1e15 m a double cannot resolve the 0.2 m lattice; the step still returns a bounded input."""
    model, P = uav
    filt = LyapunovCBFFilter(model, P, CubeWorld([[2.0, 0, 0]], [1.0]))
    x = model.equilibrium(np.full(3, far))
    out = filt.step(0.0, x, model.u_eq)
    assert np.all(np.isfinite(out.u)) and np.all(out.u >= model.u_min) and np.all(out.u <= model.u_max)
    box = filt.lattice.box(x)
    assert box is None or box.values.size < 10 ** 6
