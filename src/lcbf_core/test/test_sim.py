"""RK4 accuracy, the scenario runner's collision check, and short closed-loop flights."""
import itertools
import json
import pathlib

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp

from lcbf_core import CubeWorld, LyapunovCBFFilter, clf, cli, models
from lcbf_core.maps import load_map
from lcbf_core.params import load_config
from lcbf_core.planner import NominalPlanner
from lcbf_core.sim import rk4_step, run_scenario


def integrate(model, x0, u, T, dt):
    x = x0.copy()
    for _ in range(int(round(T / dt))):
        x = rk4_step(model, x, u, dt)
    return x


def test_rk4_is_fourth_order_against_a_tight_reference():
    model = models.get('planar_two_rotor')
    x0 = np.array([0.0, 0.5, 0.0, -0.3, 0.2, 0.8])
    u = np.array([1.3, 0.9])
    ref = solve_ivp(lambda t, x: model.dynamics(x, u), (0, 2.0), x0, rtol=1e-12, atol=1e-12).y[:, -1]
    errors = [np.abs(integrate(model, x0, u, 2.0, dt) - ref).max() for dt in (0.02, 0.01)]
    assert errors[1] < 1e-7
    assert 12 < errors[0] / errors[1] < 20          # halving the step divides the error by ~16
    assert np.abs(integrate(model, x0, u, 2.0, 1e-3) - ref).max() < 1e-10


class NoFilter:
    """Passes the nominal through: lets the runner's collision check be tested."""

    def __init__(self, model):
        self.model = model

    def step(self, t, x, u_nom, stamp=None):
        class Out:
            u, h, q, status = u_nom, 0.0, np.zeros(3), 'ok'
        return Out


def test_collision_is_detected_without_a_filter():
    model = models.get('uav10')
    world = CubeWorld([[4.0, 1.0, 1.0]], [2.0], bounds=([0, 0, 0], [10, 10, 10]))
    planner = NominalPlanner(model, world)
    planner.set_goal([8.0, 1.0, 1.0])
    push = np.array([np.deg2rad(10), 0.0, model.u_eq[2]])

    class Straight:
        def command(self, x, t=None):
            class C:
                u = push
            return C

    result = run_scenario(model, world, NoFilter(model), Straight(), [1.0, 1.0, 1.0], np.array([8.0, 1, 1]), 10.0)
    assert result.collided and result.min_clearance_m <= 0


@pytest.mark.parametrize('ahead', [True, False])
def test_the_runner_searches_ahead_after_each_step_as_the_node_does(ahead):
    """run_scenario has the filter search for its next switch after every step, off the step's clock, and the step
    then takes that search's point instead of searching (ahead=False: every switch searches inside its step)."""
    model = models.get('uav10')
    world = CubeWorld([[4.0, 1.0, 1.0]], [2.0], bounds=([0, 0, 0], [10, 10, 10]))
    filt = LyapunovCBFFilter(model, clf.lqr(model), world)
    searched, where = {'step': 0, 'ahead': 0}, []

    def counted(method, name):
        def call(*args, **kwargs):
            where.append(name)
            try:
                return method(*args, **kwargs)
            finally:
                where.pop()
        return call

    search = filt._search

    def counted_search(*args):
        searched[where[-1]] += 1
        return search(*args)

    filt._search = counted_search
    filt.step, filt.search_ahead = counted(filt.step, 'step'), counted(filt.search_ahead, 'ahead')
    planner = NominalPlanner(model, world)
    planner.set_goal([8.0, 1.0, 1.0])
    result = run_scenario(model, world, filt, planner, [1.0, 1.0, 1.0], np.array([8.0, 1, 1]), 0.5, ahead=ahead)
    steps = len(result.t)
    assert searched == ({'step': 1, 'ahead': steps} if ahead else {'step': steps, 'ahead': 0})
    assert ('filter_work_ms' in result.summary()) and np.all(result.work_ms >= result.step_ms)


def small_map(tmp_path, k):
    if k == 3:
        data = {'bounds': {'min': [0, 0, 0], 'max': [10, 10, 10]},
                'obstacles': [{'center': [5, 5, 5], 'size': 2.0}, {'center': [3, 7, 4], 'size': 2.0},
                              {'center': [7, 3, 6], 'size': 2.0}, {'center': [5, 5, 8.5], 'size': 2.0}]}
    else:
        data = {'bounds': {'min': [0, 0], 'max': [12, 12]},
                'obstacles': [{'center': [6, 6], 'size': 2.0}, {'center': [3, 8], 'size': 2.0},
                              {'center': [9, 4], 'size': 2.0}]}
    path = tmp_path / f'map{k}.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize('config, k, start, goal', [
    ('uav3d_sim.yaml', 3, [1.5, 1.5, 1.5], [8.5, 8.5, 8.5]),
    ('planar_sim.yaml', 2, [1.5, 1.5], [10.5, 10.5]),
])
def test_short_closed_loop_reaches_goal_without_collision(tmp_path, config, k, start, goal, capsys):
    import pathlib
    cfg = pathlib.Path(__file__).resolve().parents[3] / 'config' / config
    out = tmp_path / 'out'
    argv = ['--config', str(cfg), '--map', str(small_map(tmp_path, k)), '--start', *map(str, start),
            '--goal', *map(str, goal), '--seed', '3', '--duration', '80', '--out', str(out)]
    assert cli.main(argv) == 0
    summary = json.loads((out / 'summary.json').read_text())
    print(f"{config}: h_min {summary['h_min']}, min clearance {summary['min_clearance_m']} m, "
          f"time to goal {summary['time_to_goal_s']} s")
    assert not summary['collided']
    assert summary['min_clearance_m'] > 0
    assert summary['reached_goal']
    for name in ('trajectory.csv', 'trajectory.png', 'h.png'):
        assert (out / name).stat().st_size > 0
    rows = (out / 'trajectory.csv').read_text().splitlines()
    assert len(rows) == summary['steps'] + 1


def test_a_tiny_step_budget_defers_points_and_still_flies_safely_to_the_goal(tmp_path, monkeypatch):
    """step_budget 1 us and batches of 16 points: every switch computes one batch of D(q) (the lowest V first)
    and defers the rest, on the flight too; the active CBF is kept meanwhile, so the flight stays out of the
    cubes with h_j >= 0 at the true state (noise-free) and reaches the goal."""
    from lcbf_core import dcache
    monkeypatch.setattr(dcache, 'BUDGET_BATCH', 16)
    cfg = load_config(pathlib.Path(__file__).resolve().parents[3] / 'config' / 'uav3d_sim.yaml')
    cfg['safety_filter']['step_budget'] = 1e-3
    world = load_map(str(small_map(tmp_path, 3)))
    _, result = cli.simulate(cfg, world, np.array([1.5, 1.5, 1.5]), np.array([8.5, 8.5, 8.5]), 3, duration=80.0)
    summary = result.summary()
    print(summary)
    assert summary['deferred_steps'] >= 30
    assert summary['reached_goal'] and not summary['collided'] and summary['h_true_min'] >= 0


@pytest.mark.parametrize('argv, message', [
    (['--config', 'config/uav3d_sim.yaml', '--out', 'x', '--method', 'rrt'], 'invalid choice'),
    (['--config', 'config/uav3d_sim.yaml', '--out', 'x', '--start', '1', '2'], 'expected 3 coordinates'),
    (['--config', 'config/uav3d_sim.yaml', '--out', 'x', '--duration', '-1'], 'duration'),
    (['--config', 'config/uav3d_sim.yaml', '--out', 'x', '--duration', 'nan'], 'duration'),
    (['--config', 'config/uav3d_sim.yaml', '--out', 'x', '--delay', '1e9'], 'delay'),
    (['--config', 'missing.yaml', '--out', 'x'], 'cannot read config'),
    (['--out', 'x'], 'required'),
])
def test_bad_arguments_exit_2_with_one_line(argv, message, capsys, monkeypatch):
    import pathlib
    monkeypatch.chdir(pathlib.Path(__file__).resolve().parents[3])
    with pytest.raises(SystemExit) as e:
        code = cli.main(argv)
        raise SystemExit(code)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_start_inside_obstacle_is_refused(tmp_path, capsys):
    import pathlib
    cfg = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'uav3d_sim.yaml'
    code = cli.main(['--config', str(cfg), '--map', str(small_map(tmp_path, 3)), '--start', '5', '5', '5',
                     '--out', str(tmp_path / 'o')])
    assert code == 2
    assert 'start [5.0, 5.0, 5.0] lies inside an obstacle' in capsys.readouterr().err


def passage_map(tmp_path, k, width):
    """A wall of 0.5 m cubes across x = 10 of a 20 m map with a square window `width` wide in its middle."""
    centers = [[10.0, *c] for c in itertools.product(*[np.arange(0.25, 20, 0.5).tolist()] * (k - 1))
               if not all(abs(v - 10.0) < width / 2 for v in c)]
    data = {'bounds': {'min': [0.0] * k, 'max': [20.0] * k},
            'obstacles': [{'center': c, 'size': 0.5} for c in centers]}
    path = tmp_path / f'passage{k}.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def lcbf_sim(tmp_path, config, k, world, start, goal, *extra):
    cfg = pathlib.Path(__file__).resolve().parents[3] / 'config' / config
    out = tmp_path / 'out'
    argv = ['--config', str(cfg), '--map', str(world), '--start', *map(str, start), '--goal', *map(str, goal),
            '--out', str(out), *extra]
    return cli.main(argv), json.loads((out / 'summary.json').read_text())


@pytest.mark.parametrize('config, k', [('planar_sim.yaml', 2), ('uav3d_sim.yaml', 3)])
def test_a_1_m_passage_is_crossed(tmp_path, config, k, capsys):
    """The robot is 0.4 m across: no route at plan_clearance 0.5 m, one at a smaller clearance."""
    code, summary = lcbf_sim(tmp_path, config, k, passage_map(tmp_path, k, 1.0), [4.0] + [10.0] * (k - 1),
                             [16.0] + [10.0] * (k - 1), '--duration', '60')
    err = capsys.readouterr().err
    print(err, summary)
    assert code == 0 and 'no route at plan_clearance 0.5 m' in err
    assert summary['reached_goal'] and not summary['collided'] and summary['min_clearance_m'] > 0


def test_a_walled_in_goal_exits_3_with_one_line_and_no_route(tmp_path, capsys):
    code, summary = lcbf_sim(tmp_path, 'planar_sim.yaml', 2, passage_map(tmp_path, 2, 0.0), [4.0, 10.0],
                             [16.0, 10.0])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3 and summary['no_route'] is True and not summary['reached_goal']
    assert len(err) == 1 and err[0].startswith('lcbf-sim: error: no route from [4.0, 10.0] to [16.0, 10.0]')
    assert '0.5 m down to 0 m' in err[0]


def test_left_map_is_measured_and_a_missing_true_h_is_left_out():
    """What the node demo reports of a recorded track: leaving the map from the positions, no h_true_min without
    a true state (it used to write left_map false and an all-NaN h_true as constants)."""
    from lcbf_core.sim import ScenarioResult, outside_map
    world = CubeWorld([[4.0, 4.0]], [1.0], bounds=([0, 0], [10, 10]))
    assert not outside_map(world, np.array([[0.0, 0.0], [10.9, 5.0], [-0.9, 9.0]]))
    assert outside_map(world, np.array([[5.0, 5.0], [11.1, 5.0]]))
    assert outside_map(world, np.array([[5.0, -1.2]]))
    result = ScenarioResult(t=np.zeros(1), x=np.zeros((1, 6)), u=np.zeros((1, 2)), u_nom=np.zeros((1, 2)),
                            h=np.ones(1), h_true=None, status=['ok'], q=np.zeros((1, 2)), step_ms=np.ones(1),
                            reached_goal=False, collided=False, min_clearance_m=1.0, time_to_goal_s=np.nan,
                            left_map=True, method='lcbf', seed=0)
    summary = result.summary()
    assert 'h_true_min' not in summary and summary['left_map'] is True
