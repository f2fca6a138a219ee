"""Maps from sensors in the core: ray casting against a brute-force march, the voxel map's hits and
clearing, occupancy grids as cubes."""
import numpy as np
import pytest

from lcbf_core.maps import grid_to_cubes, random_cubes
from lcbf_core.sensing import (
    VoxelMap,
    camera_directions,
    cast_rays,
    lidar_directions,
    make_sensor,
    planar_directions,
)
from lcbf_core.world import CubeWorld


def marched(world, origin, direction, max_range, step=1e-3):
    """The slow, obvious range: walk the ray in 1 mm steps until a point is inside a cube or past a wall."""
    for t in np.arange(0.0, max_range, step):
        p = origin + t * direction
        inside = np.all(np.abs(world.centers - p) <= world.sizes[:, None] / 2, axis=1).any()
        if inside or (world.walls and (np.any(p <= world.bounds[0]) or np.any(p >= world.bounds[1]))):
            return t
    return np.inf


@pytest.mark.parametrize('k, walls', [(3, False), (3, True), (2, False)])
def test_cast_rays_matches_a_marched_ray(k, walls):
    bounds = (np.zeros(k), np.full(k, 12.0))
    centers, sizes = random_cubes(25, 2.0, bounds, seed=k, clear=[np.full(k, 6.0)], clear_radius=0.5)
    world = CubeWorld(centers, sizes, bounds=bounds, walls=walls)
    directions = (lidar_directions(36, 5, 60.0) if k == 3 else planar_directions(72))
    ranges = cast_rays(world, np.full(k, 6.0), directions, 6.0)
    assert np.isfinite(ranges).sum() >= 10
    for d, r in zip(directions[::3], ranges[::3]):
        slow = marched(world, np.full(k, 6.0), d, 6.0)
        if np.isinf(slow):
            assert np.isinf(r)
        else:
            assert r == pytest.approx(slow, abs=2e-3)


def test_directions_are_unit_and_cover_their_field():
    for rays in (lidar_directions(), camera_directions(), planar_directions()):
        assert np.allclose(np.linalg.norm(rays, axis=1), 1.0)
    lidar = lidar_directions(360, 16, 30.0)
    assert lidar.shape == (5760, 3) and np.degrees(np.arcsin(lidar[:, 2])).max() == pytest.approx(15.0)
    assert np.all(camera_directions()[:, 0] > 0)
    with pytest.raises(ValueError, match='pattern'):
        make_sensor(3, 'sonar')


def test_a_voxel_needs_its_hits_and_is_cleared_by_rays_through_it():
    vm = VoxelMap((np.zeros(3), np.full(3, 10.0)), 0.5, hit_threshold=2)
    origin, wall = np.array([1.0, 5.0, 5.0]), np.array([[6.1, 5.1, 5.1]])
    assert not vm.integrate(origin, wall)                      # one hit: not yet
    assert vm.integrate(origin, wall)                          # two: occupied
    assert np.allclose(vm.occupied_centers(), [[6.25, 5.25, 5.25]])
    assert not vm.integrate(origin, wall)                      # saturates at threshold + 1
    beyond = np.array([[9.1, 5.1, 5.1]])                       # the obstacle moved away: rays pass through
    assert not vm.integrate(origin, beyond)                    # threshold + 1 -> threshold: still there
    assert vm.integrate(origin, beyond)                        # below the threshold: gone, and the new place in
    assert np.allclose(vm.occupied_centers(), [[9.25, 5.25, 5.25]])
    keep = VoxelMap((np.zeros(3), np.full(3, 10.0)), 0.5, hit_threshold=1, clear_by_rays=False)
    keep.integrate(origin, wall)
    keep.integrate(origin, beyond)
    assert len(keep.occupied_centers()) == 2


def test_scanned_voxels_cover_what_the_sensor_sees_of_the_cubes():
    """Every return lies in an occupied voxel, and every occupied voxel touches a true cube."""
    bounds = (np.zeros(3), np.full(3, 20.0))
    centers, sizes = random_cubes(40, 2.0, bounds, seed=4, clear=[np.full(3, 10.0)], clear_radius=1.0)
    world = CubeWorld(centers, sizes, bounds=bounds)
    sensor = make_sensor(3, max_range=8.0)
    vm = VoxelMap(bounds, 0.25, hit_threshold=1)
    points = sensor.scan(world, np.full(3, 10.0)) + 10.0
    vm.integrate(np.full(3, 10.0), points)
    voxels = vm.world()
    assert len(voxels) > 0
    assert np.all(voxels.distance(points) <= 1e-9)
    assert np.all(world.distance(voxels.centers) <= 0.25 * np.sqrt(3) / 2 + 1e-9)


def test_an_occupancy_grid_becomes_squares_or_columns():
    occupied = np.zeros((4, 5), bool)
    occupied[1, 3] = occupied[2, 0] = True                     # row = y, column = x
    centers, sizes = grid_to_cubes(occupied, 0.5, (-1.0, 2.0), k=2)
    assert sorted(map(tuple, centers)) == [(-0.75, 3.25), (0.75, 2.75)] and np.all(sizes == 0.5)
    centers, sizes = grid_to_cubes(occupied, 0.5, (-1.0, 2.0), k=3, height=1.2)
    assert len(centers) == 6 and centers[:, 2].max() == pytest.approx(1.25)


def write_nav2_map(tmp_path, plain=False):
    """A 12 x 12 m room in Nav2's map format at 0.1 m: walls all round, a wall at x = 5 m with a 2 m door,
    and one occupied pixel at the image's top-left corner (row 0 is the top: y high, x low)."""
    img = np.full((120, 120), 254, np.uint8)                       # free
    img[:, :2] = img[:, -2:] = img[:2, :] = img[-2:, :] = 0       # occupied
    img[:, 60:62] = 0
    img[50:70, 60:62] = 254                                        # the door: image rows 50-70 are y 4 .. 6 m
    img[2:4, 2:4] = 205                                            # unknown: not an obstacle
    img[5, 10] = 0                                                 # y = 12 - 0.55 m, x = 1.05 m (origin -1, -1)
    header = b'P5\n# room\n120 120\n255\n' if not plain else b'P2\n120 120\n255\n'
    body = img.tobytes() if not plain else ' '.join(map(str, img.reshape(-1))).encode()
    (tmp_path / 'room.pgm').write_bytes(header + body)
    (tmp_path / 'room.yaml').write_text('image: room.pgm\nmode: trinary\nresolution: 0.1\norigin: [-1.0, -1.0, 0.0]\n'
                                        'negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n')
    return tmp_path / 'room.yaml'


@pytest.mark.parametrize('plain', [False, True])
def test_a_nav2_map_file_loads_as_nav2_reads_it(tmp_path, plain):
    from lcbf_core.maps import load_map
    world = load_map(write_nav2_map(tmp_path, plain))
    assert world.k == 2 and np.allclose(world.bounds[0], [-1, -1]) and np.allclose(world.bounds[1], [11, 11])
    assert world.distance([[0.05, 11.0 - 0.55]])[0] <= 0.0         # the top-left pixel, row 0 = the top
    assert world.distance([[0.05, 0.55]])[0] > 0.0                 # not mirrored
    assert world.distance([[-0.75, -0.75]])[0] > 0.0               # unknown (205) is no obstacle
    assert world.distance([[5.1, 5.0]])[0] > 0.5                   # the door
    assert world.distance([[5.1, 2.0]])[0] <= 0.0                  # the wall
    assert len(load_map(tmp_path / 'room.yaml', k=3).centers) == 20 * len(world.centers)   # 2 m columns


def test_the_planar_robot_flies_through_a_nav2_map_in_lcbf_sim(tmp_path, capsys):
    import json

    from lcbf_core.cli import main
    path = write_nav2_map(tmp_path)
    code = main(['--config', 'config/planar_sim.yaml', '--map', str(path), '--start', '2', '3',
                 '--goal', '8', '3', '--duration', '60', '--out', str(tmp_path / 'out')])
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    print(f"nav2 map: {summary['time_to_goal_s']} s, clearance {summary['min_clearance_m']} m")
    assert code == 0 and summary['reached_goal'] and not summary['collided'] and summary['min_clearance_m'] > 0


def test_the_planar_robot_flies_a_room_it_only_knows_through_its_scanner(tmp_path):
    """lcbf-sim --unknown: the Nav2 room of the test above, known only through a planar scanner (6 m)
    voxelised into 0.5 m squares; the door is found and flown through without a collision."""
    import json

    from lcbf_core.cli import main
    path = write_nav2_map(tmp_path)
    code = main(['--config', 'config/planar_sim.yaml', '--map', str(path), '--start', '2', '3', '--goal', '8', '3',
                 '--duration', '60', '--unknown', '--out', str(tmp_path / 'out')])
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    print(f"unknown nav2 room: {summary['time_to_goal_s']} s, clearance {summary['min_clearance_m']} m, "
          f"h_true_min {summary['h_true_min']}")
    assert code == 0 and summary['reached_goal'] and not summary['collided'] and summary['min_clearance_m'] > 0


def test_the_shipped_unknown_config_holds_the_truth_for_sim_plant():
    from lcbf_core.factory import truth_from, world_from
    from lcbf_core.params import load_config
    config = load_config('config/uav3d_unknown.yaml')
    assert config['map_server']['source'] == 'pointcloud' and config['sim_plant']['sensor'] == 'lidar'
    truth = truth_from(config)
    assert len(truth) == len(world_from(load_config('config/uav3d_sim.yaml')['map_server'])) > 100
