"""Reachable sets of a model under every input in its box, and the proof that a collision was unavoidable.

A collision counts against the filter unless `prove_unavoidable` shows that, from a true state the caller picks
(sim.run_scenario: the first update after the last bounce of a cube near the robot, from when the filter knew the
cubes' motion exactly), no input signal in the box keeps the robot out of every obstacle: at some
time t*, the box that holds every reachable position lies inside the union of the obstacles (each cube grown by
the robot's radius, the walls), so every trajectory is in collision by t*.  Sound, not complete: an
unproven collision may still have been unavoidable, and then it counts against the filter all the same.
"""
import itertools

import numpy as np

from . import interval
from .world import cube_gaps

PAD = 1e-12          # outward rounding of each enclosure step (float interval arithmetic rounds to nearest)
SPLIT = 4            # cells per axis when a position box is checked against the obstacles
GROW_TRIES = 8


def enclosures(model, x0, h, steps):
    """Boxes (lo, hi) that hold x(i h) for i = 1..steps, from x(0) = x0, for every measurable input signal in
    [u_min, u_max]: first-order validated integration.  Each step finds an a priori box E over [t, t + h] with
    X + [0, h] F(E) inside E (then every solution stays in E, by Picard-Lindelof), F = model.dynamics_box,
    and takes X + h F(E).  Stops early (fewer boxes) where no such E is found, as where tan is unbounded, and
    gives none for a model without f_box and g_box."""
    if model.f_box is None or model.g_box is None:
        return
    lo = hi = np.asarray(x0, float)
    for _ in range(steps):
        flo, fhi = model.dynamics_box(lo, hi)
        e_lo, e_hi = lo + h * np.minimum(flo, 0.0), hi + h * np.maximum(fhi, 0.0)
        for _ in range(GROW_TRIES):
            widen = 0.1 * (e_hi - e_lo) + 1e-9
            e_lo, e_hi = e_lo - widen, e_hi + widen
            with np.errstate(invalid='ignore'):
                flo, fhi = model.dynamics_box(e_lo, e_hi)
                y_lo, y_hi = lo + h * np.minimum(flo, 0.0), hi + h * np.maximum(fhi, 0.0)
            if not (np.all(np.isfinite(y_lo)) and np.all(np.isfinite(y_hi))):
                return
            if interval.contains(e_lo, e_hi, y_lo, y_hi):
                break
            e_lo, e_hi = np.minimum(e_lo, y_lo), np.maximum(e_hi, y_hi)
        else:
            return
        lo, hi = lo + h * flo - PAD, hi + h * fhi + PAD
        yield lo, hi


def _inside_obstacles(lo, hi, centers, halves, radius, walls):
    """Whether the box [lo, hi] lies in the union of the cubes (centres (N, k), half-edges (N,)) grown by
    radius and the walls' half-spaces (walls: the bounds, or None): each of SPLIT^k cells must have all its
    corners within radius of one cube, or of one face or beyond it (each such set is convex)."""
    k = len(lo)
    edges = np.linspace(lo, hi, SPLIT + 1)                                             # (SPLIT + 1, k)
    corner_sets = np.array(list(itertools.product((0, 1), repeat=k)))                  # (2^k, k)
    for cell in itertools.product(range(SPLIT), repeat=k):
        cell = np.array(cell)
        corners = edges[cell + corner_sets, np.arange(k)]                               # (2^k, k)
        if len(centers):
            gaps = cube_gaps(corners[:, None, :] - centers[None], halves[None, :, None])
            if np.any(np.all(np.linalg.norm(gaps, axis=2) < radius, axis=0)):
                continue
        if walls is not None and (np.any(np.all(corners - walls[0] < radius, axis=0))
                                  or np.any(np.all(walls[1] - corners < radius, axis=0))):
            continue
        return False
    return True


def prove_unavoidable(model, x0, t0, world, cubes, radius, horizon, dt=1e-3):
    """The time t* in (t0, t0 + horizon] at which every position reachable from the true state x0 at t0 lies
    inside an obstacle, or None where none is found.  world: the true static CubeWorld (its walls count when it
    has them); cubes: the true MovingCubes at t0 (or None), advanced by dt as the simulation advances them,
    bouncing off world.bounds.  Every trajectory from x0 then collides by t*: the collision was unavoidable."""
    pos = list(model.position_index)
    walls = world.bounds if world.walls else None
    widest = 2 * (max(world.sizes.max(initial=0.0), 0.0 if cubes is None else cubes.sizes.max()) / 2 + radius)
    for i, (lo, hi) in enumerate(enclosures(model, x0, dt, int(round(horizon / dt))), start=1):
        if cubes is not None:
            cubes = cubes.advanced(dt, world.bounds)
        p_lo, p_hi = lo[pos], hi[pos]
        if walls is None and np.any(p_hi - p_lo > SPLIT * widest):
            return None                                  # a cell no longer fits in any cube: give up
        near = world.query_box(p_lo, p_hi, radius)
        centers, halves = world.centers[near], world.sizes[near] / 2
        if cubes is not None:
            centers, halves = np.vstack([centers, cubes.centers]), np.concatenate([halves, cubes.sizes / 2])
        if _inside_obstacles(p_lo, p_hi, centers, halves, radius, walls):
            return t0 + i * dt
    return None
