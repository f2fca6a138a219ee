"""Map files: the YAML format and its errors, which name the file, the entry and the problem."""
import numpy as np
import pytest
import yaml

from lcbf_core import MapError
from lcbf_core.maps import check_free, load_map

GOOD = {'frame_id': 'map', 'bounds': {'min': [0, 0, 0], 'max': [10, 10, 10]},
        'obstacles': [{'center': [5, 5, 5], 'size': 2.0}]}


def write(tmp_path, data, name='map.yaml'):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def test_shipped_maps_load():
    import pathlib
    maps = sorted((pathlib.Path(__file__).resolve().parents[3] / 'config' / 'maps').glob('*.yaml'))
    assert len(maps) >= 4
    for path in maps:
        world = load_map(path)
        empty = path.name.startswith('arena_')           # the swap's arenas: robots among robots alone
        assert (len(world) == 0) == empty and world.bounds is not None, path.name


def test_good_map_and_random_block_repeat(tmp_path):
    data = dict(GOOD, random={'count': 30, 'size': 1.0, 'seed': 4, 'clear': [[1, 1, 1]], 'clear_radius': 1.0})
    a = load_map(write(tmp_path, data))
    b = load_map(write(tmp_path, data, 'again.yaml'))
    assert len(a) == 31
    np.testing.assert_array_equal(a.centers, b.centers)
    assert a.distance([[1, 1, 1]])[0] > 1.0
    lo, hi = a.bounds
    assert np.all(a.centers - a.sizes[:, None] / 2 >= lo) and np.all(a.centers + a.sizes[:, None] / 2 <= hi)


@pytest.mark.parametrize('change, message', [
    (lambda d: d.pop('bounds'), "missing key 'bounds'"),
    (lambda d: d['bounds'].update(min=[0, 0, 0, 0]), 'bounds.min: expected 2 or 3'),
    (lambda d: d['bounds'].update(max=[10, 10]), 'bounds.max: expected a list of 3'),
    (lambda d: d['bounds'].update(max=[10, -1, 10]), 'must exceed min'),
    (lambda d: d['obstacles'][0].update(size=-1), r'obstacles\[0\].size: expected a positive number'),
    (lambda d: d['obstacles'][0].update(center=[5, 5]), r'obstacles\[0\].center: expected a list of 3'),
    (lambda d: d['obstacles'][0].update(center=[9.5, 5, 5]), r'obstacles\[0\]: .* outside the bounds'),
    (lambda d: d['obstacles'].append({'size': 1}), r'obstacles\[1\]: expected'),
    (lambda d: d.update(random={'count': 3, 'size': 1}), "random: missing key 'seed'"),
    (lambda d: d.update(random={'count': -3, 'size': 1, 'seed': 0}), 'random.count'),
])
def test_bad_maps_are_refused_with_a_message(tmp_path, change, message):
    data = yaml.safe_load(yaml.safe_dump(GOOD))
    change(data)
    path = write(tmp_path, data)
    with pytest.raises(MapError, match=message) as err:
        load_map(path)
    assert str(path) in str(err.value)


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(MapError, match='cannot read map'):
        load_map(tmp_path / 'missing.yaml')
    with pytest.raises(MapError, match='not valid YAML'):
        load_map(write(tmp_path, 'bounds: [unclosed'))
    with pytest.raises(MapError, match='mapping at the top level'):
        load_map(write(tmp_path, '- 1\n- 2\n'))


def test_start_or_goal_inside_an_obstacle(tmp_path):
    world = load_map(write(tmp_path, GOOD))
    check_free(world, [1.0, 1.0, 1.0], 0.2, 'start')
    with pytest.raises(MapError, match='goal .* inside an obstacle'):
        check_free(world, [5.0, 5.0, 6.1], 0.2, 'goal')


def test_walls_key_makes_the_bounds_obstacles(tmp_path):
    from lcbf_core.planner import OccupancyGrid
    data = dict(GOOD, walls=True)
    world = load_map(write(tmp_path, data))
    assert world.walls and world.distance([[1.0, 5.0, 5.0]])[0] == pytest.approx(1.0)     # the wall x = 0
    assert not load_map(write(tmp_path, GOOD)).walls
    grid = OccupancyGrid(world, 0.5, 0.3)
    assert grid.blocked[0, 10, 10] and not grid.blocked[1, 10, 10]
    with pytest.raises(MapError, match='walls: expected true or false'):
        load_map(write(tmp_path, dict(GOOD, walls='yes')))


def test_a_cube_with_a_velocity_moves_and_is_not_in_the_static_world(tmp_path):
    path = tmp_path / 'moving.yaml'
    path.write_text(yaml.safe_dump({'bounds': {'min': [0, 0, 0], 'max': [10, 10, 10]},
                                    'obstacles': [{'center': [5, 5, 5], 'size': 2.0},
                                                  {'center': [2, 2, 2], 'size': 1.0, 'velocity': [0.5, 0, 0]}]}))
    world = load_map(path)
    assert len(world) == 1 and world.moving is not None and len(world.moving) == 1
    np.testing.assert_allclose(world.moving.at(2.0), [[3.0, 2.0, 2.0]])
    path.write_text(yaml.safe_dump({'bounds': {'min': [0, 0, 0], 'max': [10, 10, 10]},
                                    'obstacles': [{'center': [2, 2, 2], 'size': 1.0, 'velocity': [0.5, 0]}]}))
    with pytest.raises(MapError, match=r'obstacles\[0\].velocity'):
        load_map(path)
