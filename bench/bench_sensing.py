"""Benchmark of maps from sensors: ray casting a 10 000-ray lidar scan of a 300-cube 30 m map, voxelising a
20 000-point cloud (hits alone, and with the rays' clearing), and the filter step while the map it knows
is updated at 2 Hz from such scans, against the same flight on the static map (same run, interleaved).
As in the safety_filter node, each map update is prepared off the control path (the map worker's half,
not timed) and adopted inside the timed step (the adoption is also timed alone).  Last, reading a
100 000-cube map message from its serialised bytes into a CubeWorld, as planner and sim_plant do in their
map callback.
"""
import sys
import time

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message

from lcbf_core import CubeWorld, LyapunovCBFFilter, clf, models
from lcbf_core.maps import random_cubes
from lcbf_core.sensing import RangeSensor, VoxelMap, cast_rays, lidar_directions
from lcbf_core.sim import rk4_step
from lcbf_ros.conversions import world_from_markers, world_to_markers
from lcbf_ros.marker_cdr import read_marker_array

BOUNDS = (np.zeros(3), np.full(3, 30.0))


def timed(f, repeats):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        out.append((time.perf_counter() - t0) * 1e3)
    return np.array(out)


def main():
    centers, sizes = random_cubes(300, 2.0, BOUNDS, seed=1, clear=[[15.0, 15.0, 15.0]], clear_radius=1.0)
    world = CubeWorld(centers, sizes, bounds=BOUNDS)
    origin = np.array([15.0, 15.0, 15.0])
    rays = lidar_directions(500, 20, 30.0)
    t_cast = timed(lambda: cast_rays(world, origin, rays, 6.0), 50)
    dense = lidar_directions(1000, 40, 90.0)
    ranges = cast_rays(world, origin, dense, 30.0)
    hit = np.isfinite(ranges)
    cloud = (origin + dense[hit] * ranges[hit, None])[:20000]
    hits_only = VoxelMap(BOUNDS, 0.25, clear_by_rays=False)
    clearing = VoxelMap(BOUNDS, 0.25)
    t_hits = timed(lambda: hits_only.integrate(origin, cloud), 30)
    t_clear = timed(lambda: clearing.integrate(origin, cloud), 30)

    model = models.get('uav10')
    P = clf.lqr(model)
    static = LyapunovCBFFilter(model, P, world)
    sensed = LyapunovCBFFilter(model, P, VoxelMap(BOUNDS, 0.25).world())
    voxels, sensor = VoxelMap(BOUNDS, 0.25), RangeSensor(lidar_directions(360, 16, 90.0), 6.0)
    K = clf.lqr_gain(model, P)
    goal = np.array([27.0, 27.0, 27.0])
    x = model.equilibrium([2.0, 2.0, 2.0])
    steps_static, steps_sensed, adopts = [], [], []
    update = None
    for i in range(3000):
        t = i * 0.01
        if i % 10 == 0:                                        # a scan at 10 Hz, the map to the filter at 2 Hz
            p = x[[0, 4, 8]]
            voxels.integrate(p, sensor.scan(world, p) + p)
            if i % 50 == 0:
                update = sensed.prepare_world(voxels.world(), x=x)
        carrot = x[[0, 4, 8]] + np.clip(goal - x[[0, 4, 8]], -3, 3)
        u_nom = np.clip(model.u_eq - K @ (x - model.equilibrium(carrot)), model.u_min, model.u_max)
        for filt, times in ((static, steps_static), (sensed, steps_sensed)) if i % 2 else \
                ((sensed, steps_sensed), (static, steps_static)):
            t0 = time.perf_counter()
            if filt is sensed and update is not None:
                sensed.adopt_world(update)
                adopts.append((time.perf_counter() - t0) * 1e3)
                update = None
            out = filt.step(t, x, u_nom)
            times.append((time.perf_counter() - t0) * 1e3)
            if filt is sensed:
                u = out.u
        for _ in range(10):
            x = rk4_step(model, x, u, 0.001)
    p99_static, p99_sensed = np.percentile(steps_static, 99), np.percentile(steps_sensed, 99)

    rng = np.random.default_rng(0)
    big = CubeWorld(rng.uniform(20, 300, (100000, 3)), np.full(100000, 2.0), bounds=(np.zeros(3), np.full(3, 300.0)))
    data = serialize_message(world_to_markers(big, Time()))
    t_read = timed(lambda: world_from_markers(3, read_marker_array(data)), 10)
    rows = [('ray casting, 10 000 rays, 300 cubes (ms)', t_cast, 95),
            (f'voxelising {len(cloud)} points, hits only (ms)', t_hits, 95),
            (f'voxelising {len(cloud)} points, with clearing (ms)', t_clear, 95)]
    for name, t, pct in rows:
        print(f'{name:<52} p50 {np.percentile(t, 50):8.2f}  p95 {np.percentile(t, pct):8.2f}')
    print(f'filter step, static map:             p50 {np.percentile(steps_static, 50):.3f}  p99 {p99_static:.3f} ms')
    print(f'filter step, map from the lidar, 2 Hz: p50 {np.percentile(steps_sensed, 50):.3f}  p99 {p99_sensed:.3f} '
          f'ms ({len(voxels.occupied_centers())} voxels at the end)')
    print(f'adopting a prepared map update (DCache.adopt), {len(adopts)} updates: p50 {1e3 * np.median(adopts):.0f} '
          f'max {1e3 * np.max(adopts):.0f} us')
    print(f'reading a 100 000-cube map message ({len(data) / 1e6:.1f} MB) into a CubeWorld: p50 '
          f'{np.percentile(t_read, 50):.0f} max {t_read.max():.0f} ms')
    checks = [('ray casting p95 <= 20 ms', np.percentile(t_cast, 95) <= 20.0),
              ('voxelising 20 000 points p95 <= 10 ms (hits only)', np.percentile(t_hits, 95) <= 10.0),
              ('filter p99 <= 1 ms with the map updated at 2 Hz', p99_sensed <= 1.0),
              (f'... and <= 1.3x the static map (got {p99_sensed / p99_static:.2f}x)', p99_sensed <= 1.3 * p99_static)]
    for text, ok in checks:
        print(f'{"PASS" if ok else "FAIL"}  {text}')
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == '__main__':
    sys.exit(main())
