"""lead.Lead: the switch's argmax kept from one lattice search to later states, against the brute force."""
import numpy as np
import pytest

from lcbf_core import CubeWorld, LyapunovCBFFilter
from lcbf_core.dcache import DCache
from lcbf_core.lead import Lead
from lcbf_core.reference import candidates

EMPTY3 = CubeWorld(np.zeros((0, 3)), np.zeros(0))


def brute_force_argmax(filt, x):
    """The lattice index of argmax h_q(x) over every candidate (reference.candidates), and its lead over the next."""
    qs, D, V = candidates(x, filt.P, filt.T, filt.b, filt.dq, filt.world, 0.2, filt.eps)
    h = D - V
    order = np.argsort(h)
    lead = h[order[-1]] - (h[order[-2]] if len(h) > 1 else 0.0)
    return np.round(qs[order[-1]] / filt.dq).astype(int), lead


@pytest.mark.parametrize('cold', [False, True])
def test_a_lead_keeps_its_point_only_where_the_brute_force_argmax_is_it(uav, random_world, cold):
    """From one search at x_s, Lead.keeps at states ever farther from it (position, velocity, tilt): wherever it
    keeps c, c is the brute-force argmax; it keeps c near x_s and gives up far from it.  cold: the search's box
    was pruned (D bounded, not computed, at most of its points), so the lead ranks them by the bound."""
    model, P = uav
    world = random_world(4, n=25, extent=7)
    filt = LyapunovCBFFilter(model, P, world)
    rng = np.random.default_rng(5)
    kept = refused = pruned = 0
    for trial in range(16):
        x_s = model.equilibrium(rng.uniform(-4, 4, 3))
        x_s[[1, 5, 9]] = rng.uniform(-0.3, 0.3, 3)
        if cold:
            filt = LyapunovCBFFilter(model, P, world)                      # nothing cached
        else:
            filt.reset()
            filt.cache.lookup(*filt.lattice.extent(x_s)[:2])               # every point of the box computed
        out = filt.step(0.0, x_s, model.u_eq)
        lead = filt._lead
        if lead is None:                                                   # no point with h > 0
            continue
        pruned += filt.cache.points_computed < np.prod(lead.hi - lead.lo + 1)     # only cold: a fresh cache
        np.testing.assert_array_equal(lead.index * filt.dq, out.q)
        for scale in np.geomspace(1e-4, 3.0, 30):
            x = x_s + scale * rng.normal(size=model.n)
            extent = filt.lattice.extent(x)
            if extent is None:                                              # outside every level set
                continue
            if lead.keeps(x, *extent[:2]):
                kept += 1
                index, margin = brute_force_argmax(filt, x)
                np.testing.assert_array_equal(index, lead.index)
                assert margin > 0
            else:
                refused += 1
    assert kept >= 100 and refused >= 50
    assert pruned >= 5 or not cold


def test_a_lead_with_no_point_ahead_gives_up_where_a_point_outside_its_box_could_overtake(uav):
    """Every point but c behind by more than h_c(x_s) (none kept): the lead still gives up once the state has moved
    so far that the bound -h_c(x_s) + max (x - x_s)'PT(q - q_c) over both boxes lets a point outside the box
    overtake c."""
    model, P = uav
    filt = LyapunovCBFFilter(model, P, EMPTY3)
    lattice, dq = filt.lattice, filt.dq
    x_s = model.equilibrium([0.0, 0.0, 0.0])
    lo, hi = lattice.extent(x_s)[:2]
    index, h = np.zeros(3, int), 0.5
    lead = Lead(lattice.TtP, dq, x_s, index, h, np.full(tuple(hi - lo + 1), -h - 0.1), lo, hi)
    assert len(lead.behind) == 0
    move = model.T @ np.array([1.0, 0.0, 0.0])
    for s in np.geomspace(1e-3, 1.0, 40):
        x = x_s + s * move
        lo_x, hi_x = lattice.extent(x)[:2]
        w = lattice.TtP @ (x - x_s)
        corner = np.where(w > 0, np.maximum(hi, hi_x), np.minimum(lo, lo_x)) * dq        # the farthest along w
        bound = w @ (corner - index * dq)
        assert lead.keeps(x, lo_x, hi_x) == (bound < h - 1e-9)
    assert not lead.keeps(x_s + move, *lattice.extent(x_s + move)[:2])


def test_a_map_change_drops_the_lead(uav, random_world):
    """The lead holds for one D: after a map change the next switch searches again."""
    model, P = uav
    filt = LyapunovCBFFilter(model, P, random_world(4, n=25, extent=7))
    x = model.equilibrium([8.0, 8.0, 8.0])
    filt.step(0.0, x, model.u_eq)
    filt.step(0.01, x, model.u_eq)
    assert filt.searches_skipped == 1
    filt.set_world(random_world(5, n=25, extent=7))
    filt.step(0.02, x, model.u_eq)
    assert filt.searches_skipped == 1
    filt.step(0.03, x, model.u_eq)
    assert filt.searches_skipped == 2


def test_moved_in_position_a_lead_never_keeps_a_point_that_a_full_search_drops(uav):
    """Random states and moves (every state, or the position alone, 1 mm to 1 m): wherever c's h is positive at x
    (the filter's condition to ask) and the lead keeps c, c leads every other point of the full box, D computed
    everywhere by a cache of its own.  Fails without the bound for the points not kept, or with w's sign flipped."""
    model, P = uav
    rng = np.random.default_rng(7)
    world = CubeWorld(rng.uniform(-7, 7, (60, 3)), np.full(60, 1.5))
    filt = LyapunovCBFFilter(model, P, world)
    full = DCache(world, filt.M, filt.b, filt.eps, filt.dq, 0.2)
    kept = 0
    for trial in range(300):
        x_s = model.equilibrium(rng.uniform(-5, 5, 3)) + rng.normal(size=model.n) * 0.3
        filt.reset()
        filt.step(0.0, x_s, model.u_eq)
        lead = filt._lead
        if lead is None:
            continue
        for move in (rng.normal(size=model.n), model.T @ rng.normal(size=3)):
            for scale in np.geomspace(1e-3, 1.0, 25):
                x = x_s + scale * move
                extent = filt.lattice.extent(x)
                if extent is None:
                    continue
                lo, hi = extent[:2]
                V = filt.lattice.values(*extent)
                D = full.lookup(lo, hi)
                h = np.where((V < filt.b) & (D > 0), D - V, -np.inf)
                place = tuple(lead.index - lo)
                if not all(0 <= i < n for i, n in zip(place, h.shape)) or not h[place] > 0:
                    continue
                if lead.keeps(x, lo, hi):
                    kept += 1
                    others = h.copy()
                    others[place] = -np.inf
                    assert others.max() < h[place] - 1e-9
    assert kept >= 1000
