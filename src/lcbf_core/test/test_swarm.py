"""Several robots: the bodies they send each other, the swap's starts and goals, the swap flown (lcbf-sim --swarm)."""
import csv
import itertools
import json
import pathlib

import numpy as np
import pytest

from lcbf_core import CubeWorld, cli
from lcbf_core.factory import make_filter
from lcbf_core.maps import load_map
from lcbf_core.moving import MovingCubes, joined
from lcbf_core.params import ConfigError, load_config
from lcbf_core.swarm import STILL_SPEED, Bodies, fly_swarm, separation, swap_points

CONFIG = pathlib.Path(__file__).resolve().parents[3] / 'config'


def test_a_fresh_body_moves_on_and_a_stale_one_stays_and_grows():
    bodies = Bodies(stale_after=0.5)
    bodies.update('/a', [1.0, 2.0, 3.0], [1.0, 0.0, 0.0], 0.4, stamp=10.0)
    cubes = bodies.cubes(10.2, own='/me')
    np.testing.assert_allclose(cubes.centers, [[1.2, 2.0, 3.0]])
    np.testing.assert_allclose(cubes.velocities, [[1.0, 0.0, 0.0]])
    assert cubes.stamp == 10.2 and cubes.sizes.tolist() == [0.4]
    cube = MovingCubes([[0.0, 0.0, 0.0]], [1.0], [[1.0, 0.0, 0.0]], 10.2)       # robots, to the filter, when joined
    assert cubes.robots and not cube.robots and joined(cube, cubes).robots and not joined(cube, cube.still()).robots
    assert cubes.still().robots and cubes.subset([0]).robots and cubes.bounced((np.zeros(3), np.full(3, 9.0)), 1).robots
    assert bodies.stale(10.2) == [] and bodies.stale(11.0) == ['/a'] and bodies.stale(11.0, own='/a') == []
    cubes = bodies.cubes(12.0, own='/me')       # 2 s old: where it was last seen, grown by 1 m/s * 2 s a side
    np.testing.assert_allclose(cubes.centers, [[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(cubes.velocities, [[0.0, 0.0, 0.0]])
    np.testing.assert_allclose(cubes.sizes, [0.4 + 2 * 2.0])
    # It covers every place the robot can have reached at its last speed: the brute force, a ball of that radius.
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(500, 3))
    reach = np.array([1.0, 2.0, 3.0]) + 2.0 * directions / np.linalg.norm(directions, axis=1)[:, None]
    assert np.all(np.abs(reach - cubes.centers[0]) <= cubes.sizes[0] / 2 + 1e-12)
    bodies.remove('/a')
    assert bodies.cubes(12.0, own='/me') is None


def test_the_bodies_grow_by_the_robot_s_own_uncertainty():
    """grow (body_sigmas std. devs. of the robot's own position): every other body is that much larger on every side,
    fresh or stale; the same object comes back while grow is the same, a new one when it changes."""
    bodies = Bodies(stale_after=0.5)
    bodies.update('/a', [1.0, 2.0, 3.0], [1.0, 0.0, 0.0], 0.4, stamp=10.0)
    bodies.update('/b', [5.0, 2.0, 3.0], [0.0, 0.0, 0.0], 0.6, stamp=10.0)
    plain, grown = bodies.cubes(10.2, own='/me'), bodies.cubes(10.2, own='/me', grow=0.15)
    np.testing.assert_allclose(grown.sizes, [0.7, 0.9])
    np.testing.assert_allclose(grown.centers, plain.centers)
    assert bodies.cubes(10.2, own='/me', grow=0.15) is grown and bodies.cubes(10.2, own='/me') is not grown
    np.testing.assert_allclose(bodies.cubes(12.0, own='/me', grow=0.15).sizes, [0.4 + 2 * (2.0 + 0.15), 0.9])


def test_a_robot_does_not_see_itself_and_its_planner_yields_by_name():
    bodies = Bodies()
    for name, speed in (('/a', 1.0), ('/b', 1.0), ('/c', 1.0), ('/d', 0.5 * STILL_SPEED)):
        bodies.update(name, [0.0, 0.0], [speed, 0.0], 0.4, stamp=0.0)
    assert len(bodies.cubes(0.0, own='/b')) == 3                         # the filter: every other robot
    planner = bodies.cubes(0.0, own='/b', planner=True)                  # the planner: /a (before it), /d (still)
    np.testing.assert_allclose(planner.velocities[:, 0], [1.0, 0.5 * STILL_SPEED])
    assert bodies.cubes(0.0, own='/a', planner=True).velocities[:, 0].tolist() == [0.5 * STILL_SPEED]


@pytest.mark.parametrize('body', [dict(centre=[0.0, np.nan], velocity=[0.0, 0.0], size=0.4),
                                  dict(centre=[0.0, 0.0], velocity=[0.0, 0.0, 0.0], size=0.4),
                                  dict(centre=[0.0, 0.0], velocity=[0.0, 0.0], size=0.0)])
def test_a_bad_body_is_refused_and_the_last_good_one_kept(body):
    bodies = Bodies()
    bodies.update('/a', [1.0, 1.0], [0.0, 0.0], 0.4, stamp=0.0)
    with pytest.raises(ValueError, match="body '/a'"):
        bodies.update('/a', stamp=1.0, **body)
    np.testing.assert_allclose(bodies.cubes(0.0, own='/me').centers, [[1.0, 1.0]])


@pytest.mark.parametrize('k', [2, 3])
def test_the_swap_puts_robots_evenly_on_a_circle_each_opposite_its_goal(k):
    world = CubeWorld(np.zeros((0, k)), np.zeros(0), bounds=(np.zeros(k), np.r_[20.0, 20.0, 10.0][:k]))
    starts, goals = swap_points(world, 6, robot_radius=0.2, seed=3)
    centre = np.r_[10.0, 10.0, 5.0][:k]
    np.testing.assert_allclose(starts + goals, 2 * np.tile(centre, (6, 1)))           # opposite through the centre
    np.testing.assert_allclose(np.linalg.norm((starts - centre)[:, :2], axis=1), 8.0)  # 40% of 20 m
    gaps = np.linalg.norm(np.diff(np.vstack([starts, starts[:1]]), axis=0)[:, :2], axis=1)
    np.testing.assert_allclose(gaps, gaps[0])                                         # evenly
    if k == 3:
        np.testing.assert_allclose(starts[:, 2] - 5.0, [1.0, -1.0] * 3)               # two heights, swapped
    assert not np.allclose(starts, swap_points(world, 6, robot_radius=0.2, seed=4)[0])    # the seed turns it


def test_the_swap_keeps_starts_and_goals_off_the_cubes_and_refuses_a_crowd():
    world = CubeWorld([[18.0, 10.0], [2.0, 10.0]], [2.0, 2.0], bounds=([0.0, 0.0], [20.0, 20.0]))
    starts, goals = swap_points(world, 4, robot_radius=0.2, seed=0)
    assert np.all(world.distance(np.vstack([starts, goals])) > 0.5)
    with pytest.raises(ConfigError, match='within two bodies'):
        swap_points(world, 40, robot_radius=0.2, radius=2.0)


def test_three_robots_swap_through_each_other_without_touching(tmp_path):
    """The swap over lcbf-sim --swarm: every robot arrives, none touches a robot, and the summary's separation is
    the trajectories' (recomputed from trajectory.csv, whose control-step samples cannot see closer than the
    summary's integration steps)."""
    out = tmp_path / 'swap'
    assert cli.main(['--config', str(CONFIG / 'planar_sim.yaml'), '--map', str(CONFIG / 'maps/arena_2d.yaml'),
                     '--swarm', '3', '--swarm-radius', '4', '--duration', '40', '--out', str(out)]) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['robot_collisions'] == 0 and not summary['collided']
    assert [r['reached_goal'] for r in summary['robots']] == [True] * 3
    assert summary['min_separation_m'] > 0.0
    rows = list(csv.DictReader(open(out / 'trajectory.csv')))
    by_time = {}
    for row in rows:
        by_time.setdefault(row['t'], {})[row['robot']] = np.array([float(row['px']), float(row['py'])])
    apart = [min(np.linalg.norm(p[a] - p[b]) for a in p for b in p if a < b) for p in by_time.values() if len(p) == 3]
    sampled = min(apart) - 2 * 0.2
    assert summary['min_separation_m'] <= sampled + 1e-4 and summary['min_separation_m'] >= sampled - 0.05
    assert {row['robot'] for row in rows} == {'0', '1', '2'}
    assert (out / 'trajectory.png').stat().st_size > 0 and (out / 'h.png').stat().st_size > 0


@pytest.mark.parametrize('name', ['planar_sim', 'uav3d_sim'])
def test_with_no_input_meeting_a_robot_s_condition_the_filter_comes_nearest_to_it(name):
    """A body closing in at 1 m/s on a hovering robot leaves no input meeting the moving condition (over the hold).
    A moving cube's: the nominal, which meets the static cubes' condition (the planner routes around the cube).  A
    robot's: an input with a larger Lg h u than the nominal's, no larger than the box's corners allow, and on the
    axes the body does not bear on (Lg h a rounding error there, of either sign) the nominal's."""
    config = load_config(str(CONFIG / f'{name}.yaml'))
    k = 2 if name == 'planar_sim' else 3
    world = CubeWorld([[30.0] * k], [1.0], bounds=(np.zeros(k), np.full(k, 40.0)))
    centre, velocity = np.full(k, 5.0), np.zeros(k)
    centre[0], velocity[0] = 5.6, -1.0
    out = {}
    for robots in (False, True):
        filt = make_filter(config, world)
        model = filt.model
        x = model.equilibrium(np.full(k, 5.0))
        filt.set_moving(MovingCubes([centre], [0.4], [velocity], 0.0, robots=robots))
        out[robots] = filt.step(0.0, x, model.u_eq)
        assert out[robots].status == 'moving_infeasible'
    np.testing.assert_array_equal(out[False].u, model.u_eq)
    Lg_h = -(filt.P @ (x - filt.T @ (filt.active * filt.dq))) @ model.g(x)                  # h = D - V(x - Tq)
    corners = np.array(list(itertools.product(*zip(model.u_min, model.u_max))))
    assert Lg_h @ model.u_eq < Lg_h @ out[True].u <= (corners @ Lg_h).max() + 1e-12
    if k == 3:                 # uav10's input: the tilts about y and x, the thrust
        assert out[True].u[1] == pytest.approx(0.0, abs=1e-9) and out[True].u[2] == pytest.approx(model.u_eq[2])


def test_a_robot_keeps_off_one_its_planner_does_not_route_around():
    """The planar swap of 8 robots, seed 14 (make swarm's one contact until 2026-12-25): /robot01 came down on
    /robot02, which its planner does not route around (a later name, moving), while the robots near left its
    filter no input meeting the moving condition: it flew its nominal within the static cubes' condition alone,
    and touched /robot02 at 22.98 s.  Among robots the filter now comes as near that condition as the box allows."""
    config = load_config(str(CONFIG / 'planar_sim.yaml'))
    world = load_map(str(CONFIG / 'maps/arena_2d.yaml'))
    starts, goals = swap_points(world, 8, config['sim_plant']['robot_radius'], seed=14)
    summary = fly_swarm(config, world, starts, goals, 14, duration=24.0)[1].summary()
    assert summary['robot_collisions'] == 0 and summary['min_separation_m'] > 0.1


def test_the_swarm_refuses_what_it_does_not_fly(tmp_path, capsys):
    assert cli.main(['--config', str(CONFIG / 'planar_sim.yaml'), '--swarm', '3', '--start', '1', '1',
                     '--out', str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert '--swarm' in err and '--start' in err
    assert cli.main(['--config', str(CONFIG / 'planar_sim.yaml'), '--swarm-radius', '3', '--out', str(tmp_path)]) == 2


def test_the_separation_of_recorded_tracks_is_the_brute_force_pairing():
    """separation (the demos' and the DDS test's figure) against loops over every sample and every bracket of
    the other track's samples, interpolated by hand."""
    rng = np.random.default_rng(2)
    tracks = {}
    for name in ('/a', '/b', '/c'):
        t = np.cumsum(rng.uniform(0.005, 0.06, 150))           # some gaps over max_gap: those are not used
        tracks[name] = (t, rng.uniform(0, 6, (150, 3)))
    least = np.inf
    for a in tracks:
        for b in tracks:
            if a >= b:
                continue
            tb, pb = tracks[b]
            for t, p in zip(*tracks[a]):
                for i in range(len(tb) - 1):
                    if tb[i] <= t <= tb[i + 1] and tb[i + 1] - tb[i] <= 0.05:
                        w = (t - tb[i]) / (tb[i + 1] - tb[i])
                        least = min(least, np.linalg.norm((1 - w) * pb[i] + w * pb[i + 1] - p) - 0.4)
    assert np.isfinite(least) and separation(tracks, 0.2) == pytest.approx(least)
    assert separation({'/a': tracks['/a']}, 0.2) == np.inf
