"""The YAML map format, read by load_map (lcbf-sim and the map server).

    frame_id: map
    bounds: {min: [0, 0, 0], max: [30, 30, 30]}
    obstacles:                       # optional
      - {center: [5, 5, 5], size: 2.0}
    random:                          # optional: seeded random cubes
      {count: 300, size: 2.0, seed: 1, clear: [[1, 1, 1], [29, 29, 29]], clear_radius: 2.0}

Every error names the file, the entry and the problem.
"""
import numpy as np

from .checks import positive, read_yaml
from .world import CubeWorld, cube_gaps


class MapError(ValueError):
    """A map file that cannot be used; the message names the file, the entry and the problem."""


def _vector(value, k, where):
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise MapError(f'{where}: expected a list of {k} numbers, got {value!r}') from None
    if v.shape != (k,) or not np.all(np.isfinite(v)):
        raise MapError(f'{where}: expected a list of {k} finite numbers, got {value!r}')
    return v


def random_cubes(count, size, bounds, seed, clear=(), clear_radius=0.0):
    """`count` cubes of edge `size` inside bounds, centres uniform, none within clear_radius of a clear point."""
    lo, hi = bounds
    rng = np.random.default_rng(seed)
    clear = np.asarray(clear, float).reshape(-1, len(lo))
    centers = []
    for _ in range(100 * count + 100):
        if len(centers) == count:
            break
        c = rng.uniform(lo + size / 2, hi - size / 2)
        if len(clear):
            gap = cube_gaps(clear - c, size / 2)
            if np.linalg.norm(gap, axis=1).min() <= clear_radius:
                continue
        centers.append(c)
    if len(centers) < count:
        raise MapError(f'could place only {len(centers)} of {count} random cubes away from the clear points')
    return np.array(centers).reshape(-1, len(lo)), np.full(count, float(size))


def parse_map(data, source='<map>'):
    """A CubeWorld from the parsed YAML `data`; MapError names `source` and the bad entry."""
    if not isinstance(data, dict):
        raise MapError(f'{source}: expected a mapping at the top level, got {type(data).__name__}')
    for key in ('bounds',):
        if key not in data:
            raise MapError(f'{source}: missing key {key!r}')
    bounds = data['bounds']
    if not isinstance(bounds, dict) or 'min' not in bounds or 'max' not in bounds:
        raise MapError(f'{source}: bounds: expected {{min: [...], max: [...]}}, got {bounds!r}')
    k = len(bounds['min']) if isinstance(bounds['min'], (list, tuple)) else 0
    if k not in (2, 3):
        raise MapError(f'{source}: bounds.min: expected 2 or 3 coordinates, got {bounds["min"]!r}')
    lo = _vector(bounds['min'], k, f'{source}: bounds.min')
    hi = _vector(bounds['max'], k, f'{source}: bounds.max')
    if np.any(hi <= lo):
        raise MapError(f'{source}: bounds: max {hi.tolist()} must exceed min {lo.tolist()} on every axis')
    centers, sizes = [], []
    obstacles = data.get('obstacles') or []
    if not isinstance(obstacles, list):
        raise MapError(f'{source}: obstacles: expected a list, got {obstacles!r}')
    for i, ob in enumerate(obstacles):
        where = f'{source}: obstacles[{i}]'
        if not isinstance(ob, dict) or 'center' not in ob or 'size' not in ob:
            raise MapError(f'{where}: expected {{center: [...], size: edge}}, got {ob!r}')
        c = _vector(ob['center'], k, f'{where}.center')
        s = positive(f'{where}.size', ob['size'], MapError)
        if np.any(c - s / 2 < lo) or np.any(c + s / 2 > hi):
            raise MapError(f'{where}: cube at {c.tolist()} of size {s} lies outside the bounds')
        centers.append(c)
        sizes.append(s)
    if data.get('random') is not None:
        rnd = data['random']
        where = f'{source}: random'
        if not isinstance(rnd, dict):
            raise MapError(f'{where}: expected a mapping, got {rnd!r}')
        for key in ('count', 'size', 'seed'):
            if key not in rnd:
                raise MapError(f'{where}: missing key {key!r}')
        count = rnd['count']
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            raise MapError(f'{where}.count: expected a non-negative integer, got {count!r}')
        size = positive(f'{where}.size', rnd['size'], MapError)
        clear = [_vector(p, k, f'{where}.clear[{j}]') for j, p in enumerate(rnd.get('clear') or [])]
        radius = float(rnd.get('clear_radius', 0.0))
        rc, rs = random_cubes(count, size, (lo, hi), rnd['seed'], clear, radius)
        centers.extend(rc)
        sizes.extend(rs)
    walls = data.get('walls', False)
    if not isinstance(walls, bool):
        raise MapError(f'{source}: walls: expected true or false, got {walls!r}')
    return CubeWorld(np.array(centers).reshape(-1, k), np.array(sizes), bounds=(lo, hi),
                     frame_id=str(data.get('frame_id', 'map')), walls=walls)


def load_map(path):
    """CubeWorld from a YAML map file; MapError on a missing, unreadable or invalid file."""
    return parse_map(read_yaml(path, 'map', MapError), str(path))


def check_free(world, point, robot_radius, what, source='<map>'):
    """MapError if `point` (a start or goal) lies within robot_radius of a cube."""
    if world.distance(point)[0] <= robot_radius:
        raise MapError(f'{source}: {what} {np.asarray(point).tolist()} lies inside an obstacle '
                       f'(inflated by the robot radius {robot_radius} m)')
