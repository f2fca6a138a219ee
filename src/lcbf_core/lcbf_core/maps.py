"""The YAML map format, read by load_map (lcbf-sim and the map server).

    frame_id: map
    bounds: {min: [0, 0, 0], max: [30, 30, 30]}
    obstacles:                       # optional
      - {center: [5, 5, 5], size: 2.0}
    random:                          # optional: seeded random cubes
      {count: 300, size: 2.0, seed: 1, clear: [[1, 1, 1], [29, 29, 29]], clear_radius: 2.0}

load_map also reads a map in Nav2 map_server's format (a YAML with `image:`, and its PGM): parse_nav2_map.
Every error names the file, the entry and the problem.
"""
import math
import os

import numpy as np

from .checks import positive, read_yaml
from .moving import MovingCubes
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


def random_moving(count, speed, size, bounds, seed, clear=(), clear_radius=0.0):
    """MovingCubes: `count` cubes of edge `size` at `speed` (m/s) in uniformly random directions, inside
    bounds, none within clear_radius of a clear point (the robot's start)."""
    centers, sizes = random_cubes(count, size, bounds, seed, clear, clear_radius)
    directions = np.random.default_rng(seed + 1).normal(size=centers.shape)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return MovingCubes(centers, sizes, speed * directions)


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
    centers, sizes, moving = [], [], []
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
        if 'velocity' in ob:
            moving.append((c, s, _vector(ob['velocity'], k, f'{where}.velocity')))
            continue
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
    world = CubeWorld(np.array(centers).reshape(-1, k), np.array(sizes), bounds=(lo, hi),
                      frame_id=str(data.get('frame_id', 'map')), walls=walls)
    # Cubes with a velocity move (docs/moving.md): they are not in the world, which is static.
    world.moving = MovingCubes(*map(np.array, zip(*moving))) if moving else None
    return world


def grid_to_cubes(occupied, resolution, origin, k=2, height=2.0):
    """Cells of a 2-D occupancy grid (occupied: bool (rows, cols), row = y, col = x, as nav_msgs/OccupancyGrid
    and Nav2's map files have them) as squares of edge `resolution` (k = 2), or as columns of cubes of that
    edge from z = 0 up to `height` (k = 3).  origin: the (x, y) of cell (0, 0)'s corner.
    Returns (centers (N, k), sizes (N,))."""
    rows, cols = np.nonzero(np.asarray(occupied, bool))
    xy = np.asarray(origin, float)[:2] + (np.stack([cols, rows], axis=1) + 0.5) * resolution
    if k == 2:
        return xy, np.full(len(xy), float(resolution))
    layers = max(1, int(math.ceil(height / resolution - 1e-9)))
    z = (np.arange(layers) + 0.5) * resolution
    centers = np.concatenate([np.column_stack([xy, np.full(len(xy), zi)]) for zi in z]) if len(xy) else \
        np.zeros((0, 3))
    return centers, np.full(len(centers), float(resolution))


def read_pgm(path):
    """The pixels (rows, cols) of a binary (P5) or plain (P2) PGM image, 8 or 16 bit, scaled to 0..255."""
    with open(path, 'rb') as fh:
        data = fh.read()
    tokens, pos = [], 0
    while len(tokens) < 4:                       # magic, width, height, maxval; '#' starts a comment
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b'#':
            pos = data.index(b'\n', pos) + 1
            continue
        end = pos
        while end < len(data) and not data[end:end + 1].isspace():
            end += 1
        if end == pos:
            raise MapError(f'{path}: not a PGM image (header cut short)')
        tokens.append(data[pos:end])
        pos = end
    magic, (width, height, maxval) = tokens[0], (int(t) for t in tokens[1:])
    if magic == b'P5':
        dtype = np.uint8 if maxval < 256 else np.dtype('>u2')
        pixels = np.frombuffer(data, dtype, width * height, pos + 1) if len(data) >= pos + 1 + width * height * \
            np.dtype(dtype).itemsize else None
    elif magic == b'P2':
        values = data[pos:].split()
        pixels = np.array(values[:width * height], int) if len(values) >= width * height else None
    else:
        raise MapError(f'{path}: not a PGM image (magic {magic!r}; P5 or P2 expected)')
    if pixels is None:
        raise MapError(f'{path}: PGM data shorter than {width} x {height} pixels')
    return pixels.reshape(height, width).astype(float) * (255.0 / maxval)


def parse_nav2_map(data, source, k=2, occupied_threshold=65, height=2.0):
    """A CubeWorld from a map in Nav2 map_server's format (YAML with image, resolution, origin, negate,
    occupied_thresh; the PGM beside it), read as Nav2 reads it in trinary mode: a pixel's occupancy is
    (255 - value) / 255 (negate: value / 255), over occupied_thresh is 100, and image row 0 is the top.
    Cells at or above occupied_threshold (0-100) become squares (k = 2) or columns of cubes `height`
    tall (k = 3); the bounds are the image's extent (and 0 .. height in z)."""
    for key in ('image', 'resolution', 'origin'):
        if key not in data:
            raise MapError(f'{source}: missing key {key!r} of a Nav2 map')
    resolution = positive(f'{source}: resolution', data['resolution'], MapError)
    origin = _vector(list(data['origin'])[:2], 2, f'{source}: origin') if isinstance(data['origin'], list) else None
    if origin is None:
        raise MapError(f'{source}: origin: expected [x, y, yaw], got {data["origin"]!r}')
    image = os.path.join(os.path.dirname(os.path.abspath(source)), str(data['image']))
    if not os.path.isfile(image):
        raise MapError(f'{source}: image {image} not found')
    pixels = read_pgm(image)[::-1]                                     # row 0 at the origin, as the grid has it
    occupancy = pixels / 255.0 if data.get('negate', 0) else (255.0 - pixels) / 255.0
    grid = np.where(occupancy > float(data.get('occupied_thresh', 0.65)), 100, 0)
    centers, sizes = grid_to_cubes(grid >= occupied_threshold, resolution, origin, k, height)
    top = origin + resolution * np.array(grid.shape[::-1])
    lo, hi = (origin, top) if k == 2 else (np.append(origin, 0.0), np.append(top, height))
    return CubeWorld(centers, sizes, bounds=(lo, hi), frame_id=str(data.get('frame_id', 'map')))


def load_map(path, k=None):
    """CubeWorld from a YAML map file, ours or Nav2's (a YAML with `image:`; k: 2 or 3 for it, default 2);
    MapError on a missing, unreadable or invalid file."""
    data = read_yaml(path, 'map', MapError)
    if isinstance(data, dict) and 'image' in data:
        return parse_nav2_map(data, str(path), k or 2)
    return parse_map(data, str(path))


def check_free(world, point, robot_radius, what, source='<map>'):
    """MapError if `point` (a start or goal) lies within robot_radius of a cube."""
    if world.distance(point)[0] <= robot_radius:
        raise MapError(f'{source}: {what} {np.asarray(point).tolist()} lies inside an obstacle '
                       f'(inflated by the robot radius {robot_radius} m)')
