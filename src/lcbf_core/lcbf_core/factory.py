"""Objects built from a checked config (params.load_config): model, CLF, world, filter, planner."""
import numpy as np

from . import clf, models
from .filter import LyapunovCBFFilter
from .maps import MapError, load_map, random_cubes
from .planner import NominalPlanner
from .world import CubeWorld


def _weight(diag, size, name):
    if not diag:
        return np.eye(size)
    if len(diag) != size:
        raise ValueError(f'{name}: expected {size} numbers for this model, got {len(diag)}')
    return np.diag(diag)


def clf_weights(model, filter_cfg):
    """(Q, R) of the LQR behind the CLF, from lqr_q_diag and lqr_r_diag (identity when empty)."""
    return (_weight(filter_cfg['lqr_q_diag'], model.n, 'lqr_q_diag'),
            _weight(filter_cfg['lqr_r_diag'], model.m, 'lqr_r_diag'))


def world_from(map_cfg):
    """The map file's world, or the random world the map_server section describes."""
    if map_cfg['map_file']:
        return load_map(map_cfg['map_file'])
    lo, hi = np.array(map_cfg['bounds_min']), np.array(map_cfg['bounds_max'])
    if lo.shape != hi.shape or np.any(hi <= lo):
        raise MapError(f'map_server: bounds_max {hi.tolist()} must exceed bounds_min {lo.tolist()} on every axis')
    centers, sizes = random_cubes(map_cfg['random_count'], map_cfg['random_size'], (lo, hi),
                                  map_cfg['random_seed'])
    return CubeWorld(centers, sizes, bounds=(lo, hi))


def model_from(section):
    """The section's model with its model_constants."""
    return models.from_constants(section['model'], section['model_constants'])


def model_and_clf(filter_cfg):
    """(model, P, R) for the safety_filter section: the model and the LQR CLF of eq. (20)."""
    model = model_from(filter_cfg)
    Q, R = clf_weights(model, filter_cfg)
    return model, clf.lqr(model, Q, R), R


def make_filter(config, world):
    f = config['safety_filter']
    model, P, R = model_and_clf(f)
    return LyapunovCBFFilter(model, P, world, b=f['b'], dq=f['dq'], robot_radius=f['robot_radius'],
                             gamma=f['gamma'], eps=f['eps'], switch_period=f['switch_period'],
                             dt_min=f['dt_min'], qp_solver=f['qp_solver'], R=R)


def make_planner(config, world, seed=None):
    """The planner section's NominalPlanner."""
    p = config['planner']
    return NominalPlanner(model_from(p), world, grid_cell=p['grid_cell'], robot_radius=p['robot_radius'],
                          plan_clearance=p['plan_clearance'], replan_distance=p['replan_distance'],
                          goal_tolerance=p['goal_tolerance'], approach_radius=p['approach_radius'],
                          seed=p['seed'] if seed is None else seed)
