"""Benchmark of the A* nominal planner: plans across the 30 x 30 x 30 m maps at 0.5 m cells.

Target: p95 <= 100 ms per plan.  The baseline, timed in the same run on the same
queries, is a plain breadth-first search over the same grid.
"""
import os
import sys
import time
from collections import deque

import numpy as np

from lcbf_core import models
from lcbf_core.maps import load_map
from lcbf_core.planner import NominalPlanner

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def bfs(grid, start, goal):
    seen = {start}
    todo = deque([start])
    while todo:
        c = todo.popleft()
        if c == goal:
            return True
        for n in grid.neighbours(c):
            if n not in seen and not grid.blocked[n]:
                seen.add(n)
                todo.append(n)
    return False


def main():
    if hasattr(os, 'sched_setaffinity'):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    model = models.get('uav10')
    rng = np.random.default_rng(0)
    t_astar, t_bfs = [], []
    for name in ('uav3d_cluttered_a.yaml', 'uav3d_cluttered_b.yaml'):
        world = load_map(os.path.join(ROOT, 'config/maps', name))
        planner = NominalPlanner(model, world, grid_cell=0.5)
        free = np.argwhere(~planner.grid.blocked)
        for _ in range(50):
            start, goal = (planner.grid.centre(free[i]) for i in rng.integers(0, len(free), 2))
            planner.set_goal(goal)
            t0 = time.perf_counter()
            found = planner.plan(start)
            t_astar.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            assert bfs(planner.grid, planner.grid.cell_of(start), planner.grid.cell_of(goal)) == found
            t_bfs.append(time.perf_counter() - t0)
    a, b = np.array(t_astar) * 1e3, np.array(t_bfs) * 1e3
    print('| planner, 30 m maps, 0.5 m cells (ms) | plans |   p50 |   p95 |   max | p50 ratio |')
    print('|--------------------------------------|-------|-------|-------|-------|-----------|')
    for label, t in (('A* (lcbf_core.planner)', a), ('breadth-first search baseline', b)):
        print(f'| {label:<36} | {len(t):5d} | {np.percentile(t, 50):5.1f} | {np.percentile(t, 95):5.1f} | '
              f'{t.max():5.1f} | {np.percentile(t, 50) / np.percentile(a, 50):8.2f}x |')
    ok = np.percentile(a, 95) <= 100.0
    print(f'{"PASS" if ok else "FAIL"}  A* p95 <= 100 ms (got {np.percentile(a, 95):.1f} ms)')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
