"""Benchmark of LyapunovCBFFilter.step (issue: filter core speed targets).

The 10-state quadrotor with Table I(b) parameters flies a straight corridor
through a 30 x 30 x 30 m world of 300 random 2 m cubes that crowd the
corridor, under an LQR nominal chasing a carrot.  The recorded states and
nominals are then replayed, on one core, through
  - the filter in the small world, its bounds as walls, with the condition over the hold (the defaults),
  - the same in a 300 x 300 x 30 m world of the same cubes tiled 10 x 10
    (100x the cubes at the same density, the trajectory in a middle tile),
  - the paper's filter in the small world: no walls, (18) at the instant only,
  - the first filter with 10 cubes of 1 m moving at 1 m/s across the corridor (docs/moving.md),
  - the first filter with 8 other robots near (docs/swarm.md): bodies 2.6 m from it on the corners of a cube,
    flying with it, heard at 20 Hz and taken from swarm.Bodies at every step as the node does (on the clock),
  - the straightforward Algorithm 1 (lcbf_core.reference), every 10th step.
The five filters step in turn along the same states, so noise hits them alike.
Then cold steps: each a jump to an unseen free place (a reset first), as after a reset, a teleport of the
estimate or a map change that clears the D(q) cache: every point of the switch's lattice box is computed.
In the small world, in the 100x world and in a voxel map (the cubes near the corridor as 0.25 m surface
voxels, as a sensor builds them), against the flight p50 of the same run: in full (no step_budget: the
speed of D(q)) and as shipped (the default step_budget).  Then the flight with a map change every second
(prepared off the clock, as the map worker does).  The worst step (max) of each series as shipped must fit
in half the 10 ms period.
All figures come from the same run; the targets are ratios and absolute bounds.
"""
import argparse
import gc
import os
import sys
import time

import numpy as np

from lcbf_core import CubeWorld, LyapunovCBFFilter, clf, models
from lcbf_core.maps import random_cubes
from lcbf_core.moving import MovingCubes
from lcbf_core.params import SECTIONS
from lcbf_core.reference import ReferenceFilter
from lcbf_core.sim import rk4_step
from lcbf_core.swarm import Bodies

TABLE_I_B = dict(b=1.5, dq=0.2, robot_radius=0.2, gamma=1.0, eps=1e-3, switch_period=0.01)
SHIPPED = {**TABLE_I_B, 'step_budget': next(p.default for p in SECTIONS['safety_filter'] if p.name == 'step_budget')}
WORST = 5.0              # ms: the worst step's target, half the period
START, GOAL = np.array([2.0, 2.0, 2.0]), np.array([28.0, 27.0, 26.0])


def corridor_world(seed):
    line = START + np.linspace(0, 1, 400)[:, None] * (GOAL - START)
    centers, sizes = random_cubes(300, 2.0, (np.zeros(3), np.full(3, 30.0)), seed, clear=line,
                                  clear_radius=0.35)
    return centers, sizes


def crossing_cubes(xs, model, count=10, speed=1.0, seed=3):
    """`count` 1 m cubes that cross the recorded flight: each is 3 m to the side of a point of it and
    heads back across it at `speed`, so it passes near the robot during the replay."""
    rng = np.random.default_rng(seed)
    path = xs[:, list(model.position_index)]
    at = path[np.linspace(0, len(path) - 1, count + 2).astype(int)[1:-1]]
    side = rng.normal(size=at.shape)
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    return MovingCubes(at + 3.0 * side, np.ones(count), -speed * side)


ESCORT = 1.5 * np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])   # 8 robots, 2.6 m off


def escorted(filt, model):
    """(heard, hand_over) for time_filters: 8 other robots' bodies (0.4 m) on the corners of a cube around x with
    its velocity, heard every 5th step (their body_period, off the clock: the node's callbacks), and handed to
    `filt` from swarm.Bodies before every step, as the safety filter node does (on the clock)."""
    bodies, pos = Bodies(), list(model.position_index)

    def heard(i, x):
        if i % 5 == 0:
            for j, offset in enumerate(ESCORT):
                bodies.update(f'/robot{j}', x[pos] + offset, model.f(x)[pos], 0.4, i * 0.01)

    def hand_over(i, x):
        filt.set_moving(bodies.cubes(i * 0.01, '/me'))
    return heard, hand_over


def record_trajectory(model, P, world, steps):
    """States and nominals of a closed-loop flight: LQR toward a carrot moving at 1.5 m/s, filtered."""
    K = clf.lqr_gain(model, P)
    filt = LyapunovCBFFilter(model, P, world, **TABLE_I_B)
    direction = (GOAL - START) / np.linalg.norm(GOAL - START)
    x = model.equilibrium(START)
    xs, us = [], []
    for i in range(steps):
        carrot = np.minimum(START + direction * 1.5 * i * 0.01, GOAL) if i else START
        u_nom = np.clip(model.u_eq - K @ (x - model.equilibrium(carrot)), model.u_min, model.u_max)
        xs.append(x.copy())
        us.append(u_nom)
        out = filt.step(i * 0.01, x, u_nom)
        for _ in range(10):
            x = rk4_step(model, x, out.u, 0.001)
    return np.array(xs), np.array(us)


def time_filters(cases, xs, us):
    """Step times (ms) of each (filter, position offset[, off_clock, on_clock]) case along the same states,
    interleaved step by step, in alternating order, so that the machine's noise hits every case alike.
    off_clock(i, x) and on_clock(i, x), if given, run before each step, the second timed with it."""
    times = np.empty((len(cases), len(xs)))
    for i, (x, u) in enumerate(zip(xs, us)):
        for c in (range(len(cases)) if i % 2 == 0 else reversed(range(len(cases)))):
            filt, offset, *hooks = cases[c]
            xc = x.copy()
            xc[list(filt.model.position_index)] += offset
            if hooks:
                hooks[0](i, xc)
            t0 = time.perf_counter()
            if hooks:
                hooks[1](i, xc)
            filt.step(i * 0.01, xc, u)
            times[c, i] = time.perf_counter() - t0
    return times * 1e3


def surface_voxels(centers, sizes, near, reach, voxel=0.25):
    """The cubes within `reach` of the points `near` as the voxels (centres, sizes) of their surfaces."""
    keep = np.min(np.linalg.norm(centers[:, None] - near[None], axis=2), axis=1) < reach
    out = []
    for c, s in zip(centers[keep], sizes[keep]):
        ticks = np.arange(-s / 2 + voxel / 2, s / 2, voxel)
        grid = np.array(np.meshgrid(ticks, ticks, ticks, indexing='ij')).reshape(3, -1).T
        out.append(c + grid[np.abs(grid).max(axis=1) > s / 2 - voxel])
    points = np.vstack(out)
    return points, np.full(len(points), voxel)


def time_cold(filt, solid, model, steps, seed=0, offset=np.zeros(3)):
    """Step times (ms) of `steps` cold steps: each a reset and a jump to a place not seen before, free in the
    world of solid cubes `solid` (offset: where the flight's tile is in it)."""
    rng, times = np.random.default_rng(seed), []
    lo, hi = (np.array([1.0, 1.0, 1.0]), np.array([29.0, 29.0, 29.0]))
    for i in range(steps):
        p = rng.uniform(lo, hi)
        while solid.distance(p + offset, max_range=1.0)[0] < 0.6:
            p = rng.uniform(lo, hi)
        filt.reset()
        x = model.equilibrium(p + offset)
        t0 = time.perf_counter()
        filt.step(i * 0.01, x, model.u_eq)
        times.append(time.perf_counter() - t0)
    return np.array(times) * 1e3


def time_map_changes(filt, world, xs, us, model, every=100):
    """Step times (ms) along the flight with the map changed every `every` steps (1 s at 10 ms): a 1 m cube
    appears 2.5 m to the side of the robot, or goes again.  Each change is prepared off the clock, as the
    node's map worker does, and adopted in the timed step."""
    times, pos = [], list(model.position_index)
    for i, (x, u) in enumerate(zip(xs, us)):
        update = None
        if i and i % every == 0:
            new = world
            if filt.world is world:
                side = np.cross(GOAL - START, [0.0, 0.0, 1.0])
                new = CubeWorld(np.vstack([world.centers, x[pos] + 2.5 * side / np.linalg.norm(side)]),
                                np.append(world.sizes, 1.0), bounds=world.bounds, walls=world.walls)
            update = filt.prepare_world(new, x=x)
        t0 = time.perf_counter()
        if update is not None:
            filt.adopt_world(update)
        filt.step(i * 0.01, x, u)
        times.append(time.perf_counter() - t0)
    return np.array(times) * 1e3


def time_reference(ref, xs, us, every):
    times = []
    for x, u in zip(xs[::every], us[::every]):
        t0 = time.perf_counter()
        ref.step(x, u)
        times.append(time.perf_counter() - t0)
    return np.array(times) * 1e3


def row(name, t, base=None):
    p50, p99, mx = np.percentile(t, 50), np.percentile(t, 99), t.max()
    ratio = '' if base is None else f'{p50 / base:8.2f}x'
    return f'| {name:<34} | {len(t):5d} | {p50:8.3f} | {p99:8.3f} | {mx:8.3f} | {ratio:>9} |'


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=2500)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--cold', type=int, default=300, help='cold steps per world')
    args = parser.parse_args()
    if hasattr(os, 'sched_setaffinity'):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    model = models.get('uav10')
    P = clf.lqr(model)
    centers, sizes = corridor_world(args.seed)
    small = CubeWorld(centers, sizes, bounds=(np.zeros(3), np.full(3, 30.0)))
    walled = small.with_walls(True)
    tiles = [centers + np.array([30.0 * i, 30.0 * j, 0.0]) for i in range(10) for j in range(10)]
    large = CubeWorld(np.vstack(tiles), np.tile(sizes, 100), bounds=(np.zeros(3), np.array([300.0, 300, 30])),
                      walls=True)
    offset = np.array([150.0, 150.0, 0.0])           # the tile at (5, 5)

    xs, us = record_trajectory(model, P, small, args.steps)
    clearance = small.distance(xs[:, list(model.position_index)]) - TABLE_I_B['robot_radius']
    gc.collect()
    with_moving = LyapunovCBFFilter(model, P, walled, **SHIPPED)
    with_moving.set_moving(crossing_cubes(xs, model))
    with_robots = LyapunovCBFFilter(model, P, walled, **SHIPPED)
    t_small, t_large, t_paper, t_moving, t_robots = time_filters(
        [(LyapunovCBFFilter(model, P, walled, **SHIPPED), np.zeros(3)),
         (LyapunovCBFFilter(model, P, large, **SHIPPED), offset),
         (LyapunovCBFFilter(model, P, small, enforce_over_hold=False, **TABLE_I_B), np.zeros(3)),
         (with_moving, np.zeros(3)),
         (with_robots, np.zeros(3), *escorted(with_robots, model))], xs, us)
    t_ref = time_reference(ReferenceFilter(model, P, small, **{k: TABLE_I_B[k] for k in
                                                               ('b', 'dq', 'robot_radius', 'gamma', 'eps')}),
                           xs, us, every=10)
    p50_small = np.percentile(t_small, 50)
    voxels = CubeWorld(*surface_voxels(centers, sizes, xs[::50][:, list(model.position_index)], 8.0),
                       bounds=(np.zeros(3), np.full(3, 30.0)), walls=True)
    worlds = (('small', walled, walled, np.zeros(3)), ('large', large, large, offset),
              ('voxels', voxels, walled, np.zeros(3)))
    # Cold steps computed in full (no budget: the speed of D(q) itself), then as shipped (step_budget).
    cold = {name: time_cold(LyapunovCBFFilter(model, P, world, **TABLE_I_B), solid, model, args.cold, offset=off)
            for name, world, solid, off in worlds}
    cold_budget = {name: time_cold(LyapunovCBFFilter(model, P, world, **SHIPPED), solid, model, args.cold,
                                   offset=off) for name, world, solid, off in worlds}
    t_changes = time_map_changes(LyapunovCBFFilter(model, P, walled, **SHIPPED), walled, xs, us, model)

    print(f'trajectory: {len(xs)} steps of 10 ms, minimum clearance {clearance.min():.3f} m, '
          f'{np.mean(clearance < 1.0) * 100:.0f}% of steps within 1 m of a cube')
    print('| case (times in ms)                 | steps |      p50 |      p99 |      max | p50 ratio |')
    print('|------------------------------------|-------|----------|----------|----------|-----------|')
    print(row(f'filter, 30 m world, {len(small)} cubes', t_small, p50_small))
    print(row(f'filter, 300 m world, {len(large)} cubes', t_large, p50_small))
    print(row("paper's filter, 30 m world", t_paper, p50_small))
    print(row('filter, 30 m world, 10 moving cubes', t_moving, p50_small))
    print(row('filter, 30 m world, 8 robots near', t_robots, p50_small))
    print(row('reference Algorithm 1, 30 m world', t_ref, p50_small))
    print(row(f'cold, 30 m world, {len(small)} cubes', cold['small'], p50_small))
    print(row(f'cold, 300 m world, {len(large)} cubes', cold['large'], p50_small))
    print(row(f'cold, voxel map, {len(voxels)} voxels', cold['voxels'], p50_small))
    budget = f"{SHIPPED['step_budget']:g} ms"
    print(row(f'cold, 30 m world, budget {budget}', cold_budget['small'], p50_small))
    print(row(f'cold, 300 m world, budget {budget}', cold_budget['large'], p50_small))
    print(row(f'cold, voxel map, budget {budget}', cold_budget['voxels'], p50_small))
    print(row('filter, 30 m world, a map change/s', t_changes, p50_small))

    speedup = np.percentile(t_ref, 50) / p50_small
    scale = np.percentile(t_large, 50) / p50_small
    checks = [
        ('filter p50 <= 0.3 ms', p50_small <= 0.3),
        ('filter p99 <= 1 ms', np.percentile(t_small, 99) <= 1.0),
        (f'speed-up over reference >= 30x (got {speedup:.0f}x)', speedup >= 30),
        (f'300 m world p50 <= 1.3x the 30 m world (got {scale:.2f}x)', scale <= 1.3),
        (f'10 moving cubes: p99 <= 1 ms (got {np.percentile(t_moving, 99):.3f}; static '
         f'{np.percentile(t_small, 99):.3f})', np.percentile(t_moving, 99) <= 1.0),
        (f'8 robots near: p99 <= 1.3x the same step with none (got '
         f'{np.percentile(t_robots, 99) / np.percentile(t_small, 99):.2f}x)',
         np.percentile(t_robots, 99) <= 1.3 * np.percentile(t_small, 99)),
    ]
    for name, t in cold.items():
        checks += [(f'cold steps, {name}: p50 <= 5x the flight p50 (got {np.percentile(t, 50) / p50_small:.1f}x)',
                    np.percentile(t, 50) <= 5 * p50_small),
                   (f'cold steps, {name}: p99 <= 10x the flight p50 (got {np.percentile(t, 99) / p50_small:.1f}x)',
                    np.percentile(t, 99) <= 10 * p50_small)]
    cold_scale = np.percentile(cold['large'], 50) / np.percentile(cold['small'], 50)
    checks.append((f'cold steps: 300 m world p50 <= 1.3x the 30 m world (got {cold_scale:.2f}x)', cold_scale <= 1.3))
    worst = {'flight': t_small, 'flight, 300 m world': t_large, '10 moving cubes': t_moving, '8 robots near': t_robots,
             'a map change/s': t_changes, **{f'cold, {name}, budget': t for name, t in cold_budget.items()}}
    for name, t in worst.items():
        checks.append((f'worst step, {name}: max <= {WORST:g} ms, half the period (got {t.max():.2f} ms, '
                       f'{t.max() / p50_small:.0f}x the flight p50)', t.max() <= WORST))
    for text, ok in checks:
        print(f'{"PASS" if ok else "FAIL"}  {text}')
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == '__main__':
    sys.exit(main())
