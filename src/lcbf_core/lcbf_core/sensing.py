"""Maps from sensors: what a range sensor on the robot sees of a CubeWorld (ray casting) and the voxel map
built from such points.  Voxels are cubes, so the filter's margins and its D(q) cache apply to them as
they are.
"""
import math

import numpy as np

from .world import CubeWorld


def lidar_directions(azimuths=360, elevations=16, fov_deg=30.0):
    """Unit rays (N, 3) of a spinning lidar: `azimuths` around, `elevations` lines spread over a vertical
    field of view of fov_deg centred on the horizon (one line, the horizon, if elevations is 1)."""
    az = np.linspace(0.0, 2 * math.pi, azimuths, endpoint=False)
    half = math.radians(fov_deg) / 2
    el = np.linspace(-half, half, elevations) if elevations > 1 else np.zeros(1)
    a, e = np.meshgrid(az, el, indexing='ij')
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)


def camera_directions(width=80, height=60, hfov_deg=87.0, vfov_deg=58.0):
    """Unit rays (N, 3) of a forward depth camera looking along +x, a pinhole of width x height pixels."""
    u = np.tan(math.radians(hfov_deg) / 2) * np.linspace(-1, 1, width)
    v = np.tan(math.radians(vfov_deg) / 2) * np.linspace(-1, 1, height)
    yy, zz = np.meshgrid(u, v, indexing='ij')
    rays = np.stack([np.ones_like(yy), yy, zz], axis=-1).reshape(-1, 3)
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def planar_directions(count=360):
    """Unit rays (N, 2) of a planar scanner, all around."""
    a = np.linspace(0.0, 2 * math.pi, count, endpoint=False)
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def cast_rays(world, origin, directions, max_range):
    """Range (N,) along each unit ray from `origin` (k,) to the first cube (or wall, if the world has walls),
    inf where nothing lies within max_range.

    Each cube near the origin is first tested by its bounding sphere: only the rays inside the cone the
    sphere subtends (one matrix product for all pairs) get the exact slab test."""
    origin = np.asarray(origin, float)
    d = np.asarray(directions, float)
    ranges = np.full(len(d), np.inf)
    near = world.query_box(origin - max_range, origin + max_range)
    if len(near):
        half = world.sizes[near] / 2
        rel = world.centers[near] - origin                              # (C, k)
        dist = np.linalg.norm(rel, axis=1)
        radius = half * math.sqrt(world.k)
        keep = dist - radius <= max_range
        rel, dist, radius, half = rel[keep], dist[keep], radius[keep], half[keep]
        inside = dist <= radius
        with np.errstate(divide='ignore', invalid='ignore'):
            cos_cone = np.where(inside, -1.0, np.sqrt(np.maximum(1.0 - (radius / dist) ** 2, 0.0)))
            toward = d @ (rel / np.where(inside, 1.0, dist)[:, None]).T     # (N, C) cosines
        rays, cubes = np.nonzero(toward >= cos_cone[None, :] - 1e-12)
        if len(rays):
            dr = d[rays]
            lo, hi = rel[cubes] - half[cubes, None], rel[cubes] + half[cubes, None]
            with np.errstate(divide='ignore', invalid='ignore'):
                t1, t2 = lo / dr, hi / dr
            t1 = np.where(np.isnan(t1), -np.inf, t1)                    # 0 / 0: the ray runs inside the slab
            t2 = np.where(np.isnan(t2), np.inf, t2)
            t_near = np.minimum(t1, t2).max(axis=1)
            t_far = np.maximum(t1, t2).min(axis=1)
            t = np.where((t_near <= t_far) & (t_far >= 0.0), np.maximum(t_near, 0.0), np.inf)
            np.minimum.at(ranges, rays, t)
    if world.walls:
        lo, hi = world.bounds[0] - origin, world.bounds[1] - origin
        with np.errstate(divide='ignore', invalid='ignore'):
            t_wall = np.where(d > 0, hi / d, np.where(d < 0, lo / d, np.inf)).min(axis=1)
        ranges = np.minimum(ranges, np.maximum(t_wall, 0.0))
    return np.where(ranges <= max_range, ranges, np.inf)


class RangeSensor:
    """A sensor fixed to the robot (no rotation: our models have no yaw): rays in the map's axes, range
    max_range (m), Gaussian range noise (m).  scan(world, position, rng) -> points (M, k) it returned, in the
    sensor's frame (relative to the position); rays with no return give no point."""

    def __init__(self, directions, max_range=6.0, noise=0.0):
        self.directions = np.asarray(directions, float)
        self.max_range, self.noise = float(max_range), float(noise)
        if not self.max_range > 0 or self.noise < 0:
            raise ValueError(f'sensor range must be positive and noise non-negative, got {max_range}, {noise}')

    def scan(self, world, position, rng=None):
        ranges = cast_rays(world, position, self.directions, self.max_range)
        seen = np.isfinite(ranges)
        r = ranges[seen]
        if self.noise > 0 and rng is not None:
            r = np.maximum(r + rng.normal(0.0, self.noise, r.shape), 0.0)
        return self.directions[seen] * r[:, None]


def make_sensor(k, pattern='lidar', max_range=6.0, noise=0.0, fov_deg=30.0):
    """The sensor of a k-D robot: 'lidar' (360 x fov_deg; in 2D, a planar scanner) or 'camera' (3D only)."""
    if k == 2:
        return RangeSensor(planar_directions(), max_range, noise)
    if pattern == 'lidar':
        return RangeSensor(lidar_directions(fov_deg=fov_deg), max_range, noise)
    if pattern == 'camera':
        return RangeSensor(camera_directions(), max_range, noise)
    raise ValueError(f"sensor pattern must be 'lidar' or 'camera', got {pattern!r}")


class VoxelMap:
    """Occupancy of `voxel_size` cubes inside `bounds`: a voxel is occupied once `hit_threshold` returns fell
    in it; with clear_by_rays every scan whose rays pass through a voxel takes one count off it (counts
    saturate at hit_threshold + 1), so an obstacle that moved away disappears after two scans."""

    def __init__(self, bounds, voxel_size, hit_threshold=2, clear_by_rays=True):
        self.lo = np.asarray(bounds[0], float)
        self.hi = np.asarray(bounds[1], float)
        self.size = float(voxel_size)
        if not self.size > 0 or np.any(self.hi <= self.lo):
            raise ValueError(f'voxel_size must be positive and the bounds non-empty, got {voxel_size}, {bounds}')
        self.k = len(self.lo)
        self.dims = np.maximum(np.ceil((self.hi - self.lo) / self.size).astype(int), 1)
        if int(np.prod(self.dims)) > 50_000_000:
            raise ValueError(f'{self.dims.tolist()} voxels of {voxel_size} m: too many; use larger voxels')
        self.threshold = int(hit_threshold)
        self.clear_by_rays = bool(clear_by_rays)
        self.counts = np.zeros(self.dims, np.int16)

    def _index(self, points):
        """Flat voxel indices of the points inside the bounds."""
        cells = np.floor((points - self.lo) / self.size).astype(np.int64)
        inside = np.all((cells >= 0) & (cells < self.dims), axis=1)
        return np.ravel_multi_index(cells[inside].T, self.dims)

    def integrate(self, origin, points):
        """Add one scan: points (M, k) in the map frame, returned from `origin` (k,; None: unknown, so nothing
        is cleared).  Returns whether the occupied set changed."""
        flat = self.counts.reshape(-1)
        hit = self._index(points)
        changed = False
        if self.clear_by_rays and origin is not None and len(points):
            passed = np.zeros(flat.size, bool)
            passed[self._passed(np.asarray(origin, float), points)] = True
            passed[hit] = False
            lowered = passed & (flat > 0)
            changed = bool(np.any(flat[lowered] == self.threshold))      # occupied, now one count short
            flat[lowered] -= 1
        rising = flat[hit] == self.threshold - 1
        flat[hit] = np.minimum(flat[hit] + 1, self.threshold + 1)
        return changed or bool(np.any(rising))

    def _passed(self, origin, points):
        """Flat indices of the voxels the rays from origin to the points cross before their last voxel:
        samples at half a voxel along each ray, stopping one voxel short of the return (repeats left in)."""
        offsets = points - origin
        lengths = np.linalg.norm(offsets, axis=1)
        steps = np.arange(0.0, lengths.max(initial=0.0), self.size / 2)
        rays, samples = np.nonzero(steps[None, :] < (lengths - self.size)[:, None])
        where = origin + offsets[rays] * (steps[samples] / lengths[rays])[:, None]
        return self._index(where)

    def occupied_centers(self):
        cells = np.argwhere(self.counts >= self.threshold)
        return self.lo + (cells + 0.5) * self.size

    def world(self, frame_id='map', walls=False):
        centers = self.occupied_centers()
        return CubeWorld(centers, np.full(len(centers), self.size), bounds=(self.lo, self.hi), frame_id=frame_id,
                         walls=walls)


class SensedMap:
    """lcbf-sim's map server in unknown-map mode: every sensor_period it scans the true world from the true
    position into a VoxelMap, and every publish_period hands out the voxel world if the occupied set changed
    (what map_server with source pointcloud publishes).  update(t, position) -> CubeWorld or None."""

    def __init__(self, truth, sensor, voxels, sensor_period=0.1, publish_period=0.5, seed=0):
        self.truth, self.sensor, self.voxels = truth, sensor, voxels
        self.sensor_period, self.publish_period = float(sensor_period), float(publish_period)
        self.rng = np.random.default_rng(seed + 104729)
        self.next_scan = self.next_publish = 0.0
        self.changed = False

    def empty(self):
        return self.voxels.world(self.truth.frame_id, self.truth.walls)

    def update(self, t, position):
        if t + 1e-9 >= self.next_scan:
            self.next_scan = t + self.sensor_period
            points = self.sensor.scan(self.truth, position, self.rng) + position
            self.changed |= self.voxels.integrate(position, points)
        if t + 1e-9 >= self.next_publish and self.changed:
            self.next_publish, self.changed = t + self.publish_period, False
            return self.voxels.world(self.truth.frame_id, self.truth.walls)
        return None
