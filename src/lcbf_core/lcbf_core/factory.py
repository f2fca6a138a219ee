"""Objects built from a checked config (params.load_config): model, CLF, world, filter, planner."""
import numpy as np

from . import clf, models
from .baselines import ApfECBF, DistanceECBF
from .filter import LyapunovCBFFilter
from .maps import MapError, load_map, random_cubes, random_moving
from .moving import joined
from .planner import NominalPlanner
from .sensing import SensedMap, VoxelMap, make_sensor
from .world import CubeWorld


def walled(world, section):
    """`world`, with its bounds as walls when the map (`walls: true`) or the section's bounds_are_walls
    says so: one rule for the filter, the planner and lcbf-sim's collision check."""
    return world.with_walls(world.walls or section['bounds_are_walls'])


def clf_weights(model, filter_cfg):
    """(Q, R) of the LQR behind the CLF, from lqr_q_diag and lqr_r_diag (identity when empty)."""
    return (clf.weight(filter_cfg['lqr_q_diag'], model.n, 'lqr_q_diag'),
            clf.weight(filter_cfg['lqr_r_diag'], model.m, 'lqr_r_diag'))


def world_from(map_cfg):
    """The map file's world, or the random world the map_server section describes."""
    if map_cfg['map_file'] and map_cfg['source'] != 'random':
        return load_map(map_cfg['map_file'])
    lo, hi = np.array(map_cfg['bounds_min']), np.array(map_cfg['bounds_max'])
    if lo.shape != hi.shape or np.any(hi <= lo):
        raise MapError(f'map_server: bounds_max {hi.tolist()} must exceed bounds_min {lo.tolist()} on every axis')
    centers, sizes = random_cubes(map_cfg['random_count'], map_cfg['random_size'], (lo, hi),
                                  map_cfg['random_seed'])
    return CubeWorld(centers, sizes, bounds=(lo, hi))


def truth_from(config):
    """The world as it is: sim_plant's map_file when set (the map server then builds its own from a sensor),
    else the map server's."""
    path = config['sim_plant']['map_file']
    return load_map(path, model_from(config['sim_plant']).k) if path else world_from(config['map_server'])


def model_from(section):
    """The section's model with its model_constants."""
    return models.from_constants(section['model'], section['model_constants'])


def model_and_clf(filter_cfg):
    """(model, P, R) for the safety_filter section: the model and the LQR CLF of eq. (20)."""
    model = model_from(filter_cfg)
    Q, R = clf_weights(model, filter_cfg)
    return model, clf.lqr(model, Q, R), R


def make_filter(config, world, clf_of_model=None):
    """The safety_filter section's filter; clf_of_model: its model_and_clf, if already computed."""
    f = config['safety_filter']
    model, P, R = clf_of_model or model_and_clf(f)
    world = walled(world, f)
    return LyapunovCBFFilter(model, P, world, b=f['b'], dq=f['dq'], robot_radius=f['robot_radius'],
                             gamma=f['gamma'], eps=f['eps'], switch_period=f['switch_period'],
                             dt_min=f['dt_min'], qp_solver=f['qp_solver'], R=R,
                             enforce_over_hold=f['enforce_over_hold'], compensate_delay=f['compensate_delay'],
                             measurement_weight=f['measurement_weight'], noise_margin=f['noise_margin'],
                             moving_horizon=f['moving_horizon'], step_budget=f['step_budget'],
                             disturbance_bound=f['disturbance_bound'], disturbance_observer=f['disturbance_observer'])


def make_planner(config, world, seed=None):
    """The planner section's NominalPlanner."""
    p = config['planner']
    world = walled(world, p)
    return NominalPlanner(model_from(p), world, grid_cell=p['grid_cell'], robot_radius=p['robot_radius'],
                          plan_clearance=p['plan_clearance'], replan_distance=p['replan_distance'],
                          goal_tolerance=p['goal_tolerance'], approach_radius=p['approach_radius'],
                          seed=p['seed'] if seed is None else seed, nominal=p['nominal'],
                          carrot_level=p['carrot_level'], stall_time=p['stall_time'],
                          stall_distance=p['stall_distance'], max_stalls=p['max_stalls'],
                          stuck_retry=p['stuck_retry'])


def make_baseline(method, config, world):
    """'cbf_qp' or 'apf_cbf_qp' for the config's model (planar two-rotor only)."""
    model = model_from(config['safety_filter'])
    radius = config['safety_filter']['robot_radius']
    if method == 'cbf_qp':
        return DistanceECBF(model, world, robot_radius=radius)
    if method == 'apf_cbf_qp':
        return ApfECBF(model, world, robot_radius=radius)
    raise ValueError(f'unknown method {method!r}')


def make_sensed_map(config, truth, seed=0):
    """lcbf-sim's unknown-map mode: the sim_plant section's sensor (a lidar if it has none) over `truth`,
    voxelised as the map_server section says, over the truth's bounds."""
    sim, server = config['sim_plant'], config['map_server']
    sensor = make_sensor(truth.k, 'lidar' if sim['sensor'] == 'none' else sim['sensor'], sim['sensor_range'],
                         sim['sensor_noise'], sim['sensor_fov'])
    voxels = VoxelMap(truth.bounds, server['voxel_size'], server['hit_threshold'], server['clear_by_rays'])
    return SensedMap(truth, sensor, voxels, 1.0 / sim['sensor_rate'], server['publish_period'], seed)


MOVING_CLEAR = 2.0      # m: no random moving cube starts closer than this to the robot


def make_moving(config, world, start, seed):
    """The moving cubes: the map file's (world.moving) and the map_server section's random ones (moving_count
    of moving_size at moving_speed) inside the world's bounds, none within MOVING_CLEAR of the start; None
    when there are none."""
    server = config['map_server']
    extra = random_moving(server['moving_count'], server['moving_speed'], server['moving_size'], world.bounds,
                          seed, clear=[start], clear_radius=MOVING_CLEAR) if server['moving_count'] else None
    return joined(world.moving, extra)
