"""lcbf-sim: fly one scenario in simulation and write summary.json, trajectory.csv, trajectory.png, h.png."""
import argparse
import json
import os
import sys

import numpy as np

from .certificates import check_at_start
from .factory import (
    make_baseline,
    make_filter,
    make_moving,
    make_planner,
    make_sensed_map,
    model_from,
    truth_from,
    walled,
)
from .maps import MapError, check_free, load_map
from .model_error import plant_with_error
from .moving import MovingTruth
from .params import ConfigError, load_config, section_values
from .report import write_run, write_swarm
from .sim import run_scenario
from .swarm import fly_swarm, swap_points

METHODS = ('lcbf', 'cbf_qp', 'apf_cbf_qp')


NO_ROUTE = 3          # the exit code when no route joins start and goal


class NoRoute(Exception):
    pass


class OneLineParser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f'lcbf-sim: error: {message}\n')


def parser():
    p = OneLineParser(prog='lcbf-sim', description=__doc__)
    p.add_argument('--config', required=True, help='parameter file, e.g. config/uav3d_sim.yaml')
    p.add_argument('--map', help="map file replacing the config's map (ours, or Nav2's YAML + PGM)")
    p.add_argument('--start', nargs='+', type=float, metavar='X', help='start position X Y [Z] (m)')
    p.add_argument('--goal', nargs='+', type=float, metavar='X', help='goal position X Y [Z] (m)')
    p.add_argument('--seed', type=int, help='seed of the nominal and the noise')
    p.add_argument('--method', choices=METHODS, default='lcbf', help='safety filter (baselines: planar only)')
    p.add_argument('--nominal', choices=('path_following', 'bang_bang'),
                   help="nominal command (default: the config's planner.nominal)")
    p.add_argument('--duration', type=float, help='longest flight (s)')
    p.add_argument('--noise', type=float, help='std. dev. of the measurement noise')
    p.add_argument('--delay', type=float, help='measurement delay (s)')
    p.add_argument('--mismatch', type=float, metavar='F',
                   help="the plant's constants each scaled by a seeded factor in [1 - F, 1 + F] (sim_plant's "
                        'mismatch); the filter keeps the nominal ones')
    p.add_argument('--gust', type=float, metavar='A',
                   help="an unmodelled acceleration of up to A m/s^2, new direction and size every second "
                        "(sim_plant's gust)")
    p.add_argument('--unknown', action='store_true',
                   help="start with an empty map and build it from the simulated sensor (sim_plant's sensor_*; "
                        "map_server's voxel_size, hit_threshold, clear_by_rays, publish_period)")
    p.add_argument('--moving', type=int, metavar='N', help="random moving cubes (map_server's moving_count)")
    p.add_argument('--moving-speed', type=float, metavar='S', help="their speed (m/s; map_server's moving_speed)")
    p.add_argument('--moving-size', type=float, metavar='D', help="their edge (m; map_server's moving_size)")
    p.add_argument('--frozen', action='store_true',
                   help='the static filter: the moving cubes as static ones where they are at each update')
    p.add_argument('--swarm', type=int, metavar='N',
                   help='N robots swap places across a circle centred in the map (docs/swarm.md); --start and --goal '
                        'do not apply')
    p.add_argument('--swarm-radius', type=float, metavar='R',
                   help="the swap circle's radius (m; default 40%% of the map's smaller horizontal extent)")
    p.add_argument('--out', required=True, help='output directory')
    return p


def make_safety(method, config, world):
    if method == 'lcbf':
        return make_filter(config, world)
    return make_baseline(method, config, world)


def simulate(config, world, start, goal, seed, method='lcbf', duration=None, noise=None, delay=None,
             progress=None, unknown=False, frozen=False, mismatch=None, gust=None, check_b=False, ahead=True):
    """One scenario from a loaded config: returns (model, ScenarioResult).  unknown: the filter and the planner
    know only what the simulated sensor has shown them of `world`.  The map_server section's moving_* add
    moving cubes, told every moving_period as velocities (frozen: as static cubes where they are).
    mismatch, gust (default: sim_plant's): the plant's model error (model_error.py), seeded by `seed`.  check_b:
    the start-up check of b (certificates.py), as lcbf-sim does it; ConfigError when b is refuted and refused.
    ahead: the filter searches for its next switch after each step, as safety_filter does (run_scenario)."""
    sim, scen = config['sim_plant'], config['lcbf_sim']
    duration = scen['duration'] if duration is None else duration
    noise = sim['noise'] if noise is None else noise
    delay = sim['delay'] if delay is None else delay
    mismatch = sim['mismatch'] if mismatch is None else mismatch
    gust = sim['gust'] if gust is None else gust
    if not (0 < duration < float('inf') and 0 <= noise < float('inf') and 0 <= delay <= duration):
        raise ConfigError(f'--duration must be positive and finite, --noise finite and non-negative, --delay in '
                          f'[0, duration]; got {duration}, {noise} and {delay}')
    if not (0 <= mismatch < 1 and 0 <= gust < float('inf')):
        raise ConfigError(f'--mismatch must be in [0, 1) and --gust finite and non-negative, got {mismatch} and {gust}')
    if unknown and method != 'lcbf':
        raise ConfigError('--unknown flies the lcbf filter only: the baselines take no map updates')
    if (config['map_server']['moving_count'] or world.moving is not None) and method != 'lcbf':
        raise ConfigError('--moving flies the lcbf filter only: the baselines take no map updates')
    world = walled(world, config['safety_filter'])          # the collision check counts them too
    cubes = make_moving(config, world, start, seed)
    moving = None if cubes is None else MovingTruth(cubes, config['map_server']['moving_period'], frozen)
    sensed = make_sensed_map(config, world, seed) if unknown else None
    known = sensed.empty() if unknown else world
    safety = make_safety(method, config, known)
    planner = make_planner(config, known, seed=seed)
    planner.set_goal(goal)
    if not planner.plan(start):
        raise NoRoute(f'no route from {start.tolist()} to {goal.tolist()} at any clearance from '
                      f"{config['planner']['plan_clearance']} m down to 0 m beyond the robot radius "
                      f"({config['planner']['robot_radius']} m)")
    if planner.clearance_used < config['planner']['plan_clearance']:
        print(f"lcbf-sim: no route at plan_clearance {config['planner']['plan_clearance']} m: flying one at "
              f'{planner.clearance_used} m', file=sys.stderr)
    if check_b and method == 'lcbf':       # the baselines have no b
        report_b_check(config)
    planner.set_goal(goal)         # the flight plans from the state it measures, as the planner node does
    plant, gusts, model_error = plant_with_error(planner.model, mismatch, gust, seed)
    result = run_scenario(planner.model, world, safety, planner, start, goal, duration,
                          control_period=config['safety_filter']['switch_period'],
                          dt=sim['integration_step'], robot_radius=sim['robot_radius'],
                          goal_tolerance=config['planner']['goal_tolerance'], noise=noise, delay=delay,
                          seed=seed, method=method, progress=progress, sensed=sensed, moving=moving,
                          plant=plant, gust=gusts, ahead=ahead)
    result.model_error = model_error
    return planner.model, result


def report_b_check(config):
    """The start-up check of b (certificates.py) on stderr; ConfigError when b is refuted and refused."""
    level, message = check_at_start(config['safety_filter'], 'safety_filter')
    print(f"lcbf-sim: {'' if level == 'info' else 'warning: '}{message}", file=sys.stderr)     # it flies


def apply_moving_args(args, config):
    """--moving, --moving-speed and --moving-size into the config's map_server section, checked."""
    given = {name: value for name, value in (('moving_count', args.moving), ('moving_speed', args.moving_speed),
                                              ('moving_size', args.moving_size)) if value is not None}
    config['map_server'] = section_values('map_server', dict(config['map_server'], **given), 'lcbf-sim')


def print_progress(fraction):
    print(f'\rlcbf-sim: {fraction * 100:5.1f}% of the longest flight', end='', file=sys.stderr, flush=True)


def run(args):
    config = load_config(args.config)
    world = load_map(args.map, model_from(config['safety_filter']).k) if args.map else truth_from(config)
    world = walled(world, config['safety_filter'])
    if args.swarm is not None:
        return run_swarm_args(args, config, world)
    if args.swarm_radius is not None:
        raise ConfigError('--swarm-radius needs --swarm')
    k = world.k
    start = np.array(args.start if args.start else config['sim_plant']['start'], float)
    goal = np.array(args.goal if args.goal else config['lcbf_sim']['goal'], float)
    for name, point in (('start', start), ('goal', goal)):
        if point.shape != (k,):
            raise ConfigError(f'--{name}: expected {k} coordinates for this {k}-D map, got {len(point)}')
        check_free(world, point, config['sim_plant']['robot_radius'], name,
                   args.map or config['map_server']['map_file'])
    seed = config['lcbf_sim']['seed'] if args.seed is None else args.seed
    if args.nominal:
        config['planner']['nominal'] = args.nominal
    apply_moving_args(args, config)
    progress = print_progress if sys.stderr.isatty() else None
    model, result = simulate(config, world, start, goal, seed, args.method, args.duration, args.noise,
                             args.delay, progress, args.unknown, args.frozen, args.mismatch, args.gust, check_b=True)
    if progress:
        print(file=sys.stderr)
    return write_run(args.out, model, world, result, start, goal, title=f'{args.method}, seed {seed}')


SWARM_ALONE = ('start', 'goal', 'unknown', 'frozen', 'noise', 'delay', 'mismatch', 'gust', 'nominal')


def run_swarm_args(args, config, world):
    """lcbf-sim --swarm N: the swap (swarm.py), every robot with the config's filter and planner."""
    given = [name for name in SWARM_ALONE if getattr(args, name) not in (None, False)]
    if given or args.method != 'lcbf':
        raise ConfigError(f"--swarm flies the lcbf filter, noise- and delay-free, on the swap's own starts and goals: "
                          f"drop --{', --'.join(given or ['method'])}")
    apply_moving_args(args, config)
    seed = config['lcbf_sim']['seed'] if args.seed is None else args.seed
    starts, goals = swap_points(world, args.swarm, config['sim_plant']['robot_radius'], args.swarm_radius, seed)
    report_b_check(config)
    progress = print_progress if sys.stderr.isatty() else None
    model, result = fly_swarm(config, world, starts, goals, seed, args.duration, progress)
    if progress:
        print(file=sys.stderr)
    return write_swarm(args.out, model, world, result, starts, goals, title=f'swap of {args.swarm}, seed {seed}')


def write_no_route(out, message):
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, 'summary.json'), 'w') as fh:
        json.dump({'no_route': True, 'reached_goal': False, 'collided': False, 'error': message}, fh, indent=2)


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        summary = run(args)
    except NoRoute as e:
        print(f'lcbf-sim: error: {e}', file=sys.stderr)
        write_no_route(args.out, str(e))
        return NO_ROUTE
    except (ConfigError, MapError, ValueError) as e:
        print(f'lcbf-sim: error: {e}', file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
