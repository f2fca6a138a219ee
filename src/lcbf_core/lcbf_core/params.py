"""The parameters of every node and of lcbf-sim, declared once: name, default, range, unit, meaning.

The config files in config/ are ROS 2 parameter files
(`node_name: ros__parameters: {...}`); `load_config` reads one, fills the
defaults and checks every value, so lcbf-sim and the ROS nodes read one
source of truth.  The ROS nodes declare the same parameters with these
descriptions and ranges.
"""
import math
import os
from dataclasses import dataclass

from . import models
from .checks import read_yaml


@dataclass(frozen=True)
class Param:
    name: str
    default: object
    description: str
    low: float = None          # inclusive range for numbers, or per element for lists
    high: float = None
    choices: tuple = None
    length: tuple = None       # allowed list lengths
    read_only: bool = False    # a change at run time would be unsafe


MODEL = Param('model', 'uav10', f"robot model: {', '.join(models.names())}", choices=tuple(models.names()),
              read_only=True)
CONSTANTS = Param('model_constants', [], "the model's constants in the order of models.constant_names; "
                  'empty: the defaults (the paper\'s values)', -1e6, 1e6, read_only=True)
RADIUS = Param('robot_radius', 0.2, 'robot radius r (m), Table I', 0.0, 5.0, read_only=True)
WALLS = Param('bounds_are_walls', False, "the map's bounds are obstacles too (floor, ceiling, walls), as a map's "
              '`walls: true` makes them', read_only=True)
BODIES = Param('bodies_topic', '/swarm/bodies', "shared topic of the robots' bodies (MarkerArray, docs/swarm.md): the "
               "safety filter publishes its robot's and, with the planner, takes the other robots' as moving cubes; "
               'empty: off', read_only=True)
BODY_STALE = Param('body_stale', 0.5, "another robot's body older than this (s) is kept where it was last seen, "
                   'still, its cube growing by its last speed', 0.01, 60.0, read_only=True)
STAMPED = Param('enable_stamped_cmd_vel', True, 'velocity models: cmd_vel and cmd_vel_nominal are TwistStamped '
                '(false: plain Twist, in base_link)', read_only=True)

SECTIONS = {
    'map_server': (
        Param('source', 'file', 'where the map comes from: file (map_file; empty: a random map), random (random_*), '
              'pointcloud (PointCloud2 on points, voxelised), occupancy_grid (nav_msgs/OccupancyGrid on map)',
              choices=('file', 'random', 'pointcloud', 'occupancy_grid'), read_only=True),
        Param('map_file', '', 'YAML map file (relative paths: to the config file); empty: random map',
              read_only=True),
        Param('random_count', 0, 'cubes of a random map when map_file is empty', 0, 100000, read_only=True),
        Param('random_size', 2.0, 'edge of the random cubes (m)', 0.01, 100.0, read_only=True),
        Param('random_seed', 0, 'seed of the random map', 0, 2**31 - 1, read_only=True),
        Param('bounds_min', [0.0, 0.0, 0.0], 'lower corner of a random map (m)', -1e6, 1e6, length=(2, 3),
              read_only=True),
        Param('bounds_max', [30.0, 30.0, 30.0], 'upper corner of a random map (m)', -1e6, 1e6, length=(2, 3),
              read_only=True),
        Param('reveal_radius', 0.0, 'publish only cubes seen within this distance of the robot (m); 0: all',
              0.0, 1e6, read_only=True),
        Param('publish_period', 0.5, 'reveal and pointcloud sources: how often the map is checked and, if it changed, '
              'published (s)', 0.01, 60.0, read_only=True),
        Param('voxel_size', 0.5, 'pointcloud: edge of a voxel (m); the voxel map spans bounds_min .. bounds_max',
              0.01, 10.0, read_only=True),
        Param('hit_threshold', 2, 'pointcloud: returns in a voxel before it counts as occupied', 1, 100,
              read_only=True),
        Param('clear_by_rays', True, 'pointcloud: each scan whose rays pass through a voxel takes a count off it, '
              'so an obstacle that moved away disappears', read_only=True),
        Param('occupied_threshold', 65, 'occupancy_grid: cells at or above this (0-100) are obstacles', 0, 100,
              read_only=True),
        Param('grid_height', 2.0, 'occupancy_grid, 3-D robots: each occupied cell becomes a column of cubes this tall '
              '(m)', 0.01, 1000.0, read_only=True),
        Param('moving_count', 0, 'random moving cubes (besides those with a velocity in map_file), bouncing off '
              'the bounds', 0, 1000, read_only=True),
        Param('moving_speed', 0.5, 'speed of the random moving cubes (m/s)', 0.0, 100.0, read_only=True),
        Param('moving_size', 1.0, 'edge of the random moving cubes (m)', 0.01, 100.0, read_only=True),
        Param('moving_period', 0.1, 'how often the moving cubes are published, with their velocities (s)', 0.01, 10.0,
              read_only=True),
    ),
    'planner': (
        MODEL,
        CONSTANTS,
        Param('grid_cell', 0.5, 'A* grid cell (m), Table I', 0.01, 10.0, read_only=True),
        RADIUS,
        WALLS,
        Param('plan_clearance', 0.5, 'extra inflation of obstacles for A* beyond the robot radius (m)',
              0.0, 10.0, read_only=True),
        Param('replan_distance', 1.0, 'replan when farther than this from the route (m)', 0.01, 100.0),
        Param('goal_tolerance', 0.5, 'within this distance the goal is reached (m)', 0.01, 100.0),
        Param('approach_radius', 2.0, 'within this distance of the goal, and with the straight line to it clear of '
              'the cubes by the robot radius, the LQR hold at the goal instead of the nominal along the route '
              '(m; 0: off)', 0.0, 100.0),
        Param('nominal', 'path_following', "path_following (LQR toward a carrot on an any-angle route) or "
              "bang_bang (the paper's (21), (25) on a 4/6-connected route)",
              choices=('path_following', 'bang_bang'), read_only=True),
        Param('carrot_level', 5.0, 'path_following: the CLF value V(x - x_eq(carrot)) that sets how far ahead '
              'the carrot runs', 0.01, 100.0),
        Param('stall_time', 5.0, 'replan around a place where the robot made no progress for this long '
              '(s; 0: off)', 0.0, 600.0),
        Param('stall_distance', 0.5, 'progress along the route that counts as progress (m)', 0.01, 100.0),
        Param('max_stalls', 3, 'stalls replanned around before the planner reports stuck', 0, 100),
        Param('stuck_retry', 10.0, 'stuck this long (s), the planner forgets its stalls and plans afresh (what '
              'blocked it, another robot, may have moved); 0: it holds until a new goal or map', 0.0, 3600.0),
        Param('seed', 0, 'seed of the random delta of the nominal (25)', 0, 2**31 - 1, read_only=True),
        Param('command_period', 0.01, 'period of the nominal command (s)', 0.001, 1.0, read_only=True),
        BODIES,
        BODY_STALE,
        STAMPED,
    ),
    'safety_filter': (
        MODEL,
        CONSTANTS,
        Param('b', 1.5, 'CLF level bound b, Table I', 1e-6, 1e6, read_only=True),
        Param('dq', 0.2, 'lattice step dq (m), Table I', 1e-3, 10.0, read_only=True),
        RADIUS,
        WALLS,
        Param('gamma', 1.0, 'CBF rate gamma in alpha(h) = gamma h, Table I; with enforce_over_hold, gamma * '
              'switch_period must stay below 1', 1e-6, 1e6),
        Param('eps', 1e-3, 'strictness margin eps of D(q), eq. (11)', 1e-9, 1e6, read_only=True),
        Param('switch_period', 0.01, 'CBF switching and output period dt (s), Table I', 1e-4, 1.0,
              read_only=True),
        Param('dt_min', 1e-3, 'lower bound of the switch period (s)', 1e-5, 1.0, read_only=True),
        Param('step_budget', 3.0, 'time a switch may spend computing D(q) of points not cached (ms); the rest '
              'waits for later steps, the active CBF kept meanwhile (docs/speed.md); about 30% of switch_period '
              '(0.3 at 1 kHz); 0: no limit', 0.0, 1e3,
              read_only=True),
        Param('qp_solver', 'closed_form', 'QP backend: closed_form or proxsuite',
              choices=('closed_form', 'proxsuite'), read_only=True),
        Param('lqr_q_diag', [], 'diagonal of the LQR state weight Q; empty: identity', 1e-9, 1e9,
              read_only=True),
        Param('lqr_r_diag', [], 'diagonal of the LQR input weight R; empty: identity', 1e-9, 1e9,
              read_only=True),
        Param('uncertified_b', 'refuse', 'a b whose certificate of eq. (9) is refuted at start-up: refuse (the '
              'node does not start) or warn (it flies, logging the counter-example at ERROR; docs/nodes.md)',
              choices=('refuse', 'warn'), read_only=True),
        Param('enforce_over_hold', True, 'keep the CBF condition over the whole switch period on the '
              "model's one-period prediction, not only at its start (docs/safety.md)", read_only=True),
        Param('compensate_delay', True, 'predict the state from its stamp to now with the model and the inputs '
              'sent (docs/safety.md)', read_only=True),
        Param('measurement_weight', 1.0, "weight of a new state measurement against the model's prediction of it; "
              '1: the measurement as it is; lower smooths white noise (docs/safety.md)', 0.01, 1.0, read_only=True),
        Param('noise_margin', 0.0, 'enforce the CBF condition on h minus this many std. devs. of its error from '
              'the state estimate, sized from the innovations; 0: off (docs/safety.md)', 0.0, 10.0, read_only=True),
        Param('disturbance_bound', 0.0, 'unmodelled acceleration (m/s^2, a norm) the CBF condition is robust to: '
              "(18) tightened by it times |dV/dv|, the hold by its drift; set it from the model's fit residual "
              '(scripts/fit_tello.py); 0: off (docs/safety.md)', 0.0, 50.0, read_only=True),
        Param('disturbance_observer', 0.0, 'time constant (s) of an estimate of the unmodelled acceleration from the '
              "state measurements, added to the model's drift; disturbance_bound then bounds what it has not learnt; "
              '0: off (docs/safety.md)', 0.0, 100.0, read_only=True),
        Param('moving_horizon', 0.6, 'moving cubes are inflated by how far they go in this time (s), a buffer for '
              'the steps where no input meets the condition with dD/dt (docs/moving.md)', 0.0, 10.0, read_only=True),
        BODIES,
        BODY_STALE,
        Param('body_size', 0.0, "edge of this robot's body cube on bodies_topic (m); 0: twice robot_radius", 0.0, 100.0,
              read_only=True),
        Param('body_period', 0.05, "how often this robot's body goes out on bodies_topic (s)", 0.005, 10.0,
              read_only=True),
        Param('body_sigmas', 3.0, "this robot's body, and the others' bodies it avoids, grow on every side by this "
              "many std. devs. of its odom's position (its pose covariance: a dead-reckoned robot drifts); 0: off "
              '(docs/swarm.md)', 0.0, 10.0, read_only=True),
        Param('state_timeout', 0.05, 'state older than this is stale: fallback (s)', 1e-3, 10.0),
        Param('nominal_timeout', 0.0, 'nominal older than this is stale: filter hover (s); 0: the interface '
              'default, 0.05 for cmd/nominal, 0.5 for cmd_vel_nominal', 0.0, 10.0),
        STAMPED,
    ),
    'sim_plant': (
        MODEL,
        CONSTANTS,
        Param('start', [2.0, 2.0, 2.0], 'initial position, at rest (m); a change applies at the next ~/reset',
              -1e6, 1e6, length=(2, 3)),
        Param('integration_step', 1e-3, 'RK4 step (s)', 1e-5, 0.1),
        Param('odom_rate', 100.0, 'rate of odom (Hz, simulated time)', 1.0, 1000.0, read_only=True),
        Param('noise', 0.0, 'std. dev. of the noise added to every state component on /odom', 0.0, 10.0),
        Param('delay', 0.0, 'age of the state published on odom (s)', 0.0, 1.0),
        Param('mismatch', 0.0, "model error: each of the plant's constants scaled by a factor drawn from "
              "[1 - mismatch, 1 + mismatch] (seeded by model_error_seed); the filter keeps the nominal ones",
              0.0, 0.9, read_only=True),
        Param('gust', 0.0, 'unmodelled acceleration of up to this (m/s^2), its direction and size drawn anew '
              'every second (seeded by model_error_seed)', 0.0, 50.0, read_only=True),
        Param('model_error_seed', 0, 'seed of the mismatch factors and the gusts', 0, 2**31 - 1, read_only=True),
        RADIUS,
        WALLS,
        Param('map_file', '', 'the true map for the collision check and the sensor (YAML, ours or Nav2\'s; relative '
              'paths: to the config file); empty: the cubes on map/obstacles', read_only=True),
        Param('sensor', 'none', 'simulated range sensor, PointCloud2 on points in base_link: none, lidar (all '
              'around, sensor_fov high; planar robots: a planar scan) or camera (a forward depth frustum)',
              choices=('none', 'lidar', 'camera'), read_only=True),
        Param('sensor_range', 6.0, 'range of the simulated sensor (m)', 0.1, 100.0, read_only=True),
        Param('sensor_rate', 10.0, 'scans per second of the simulated sensor (Hz, simulated time)', 0.1, 100.0,
              read_only=True),
        Param('sensor_noise', 0.0, 'std. dev. of the simulated range noise (m)', 0.0, 1.0, read_only=True),
        Param('sensor_fov', 30.0, 'vertical field of view of the simulated lidar (degrees)', 1.0, 180.0,
              read_only=True),
        Param('cmd_timeout', 0.1, 'a command older than this is not obeyed: hover (the equilibrium input), as an '
              "autopilot's command timeout does (s)", 1e-3, 10.0),
        Param('publish_clock', False, 'publish simulated time on /clock (run the other nodes with use_sim_time)',
              read_only=True),
        Param('real_time_factor', 1.0, 'simulated seconds per wall-clock second (with publish_clock)', 0.01, 100.0,
              read_only=True),
        STAMPED,
    ),
    'tello_bridge': (
        Param('tello_host', '192.168.10.1', "the drone's address (its own Wi-Fi network gives 192.168.10.1)",
              read_only=True),
        Param('drones', [''], "several drones from one process (station mode: each its own address), one entry "
              "each: 'ADDRESS NAMESPACE [X Y Z]' (the take-off point; default origin); each drone gets a node "
              "tello_bridge in NAMESPACE with these parameters (docs/swarm.md); empty: one, at tello_host",
              read_only=True),
        Param('rc_rate', 20.0, 'rate of rc stick commands (Hz)', 1.0, 100.0, read_only=True),
        Param('cmd_timeout', 0.1, 'no fresh cmd/safe or cmd_vel for this long: rc 0 0 0 0 (hover) and WARN (s)',
              0.01, 5.0),
        Param('link_timeout', 0.5, 'no state packet for this long: link lost, ERROR, reconnect (s)', 0.1, 10.0),
        Param('command_timeout', 2, 'wait for one reply to takeoff/land/... (s, whole)', 1, 10, read_only=True),
        Param('command_retries', 2, 'tries after the first before a command is reported failed', 0, 10,
              read_only=True),
        Param('battery_land_threshold', 15, 'battery below this while flying: land (%)', 0, 100),
        Param('keepalive_period', 5.0, "keepalive while flying, well inside the Tello's 15 s auto-land (s)",
              0.5, 14.0, read_only=True),
        Param('pose_source', 'velocity', 'where /odom position comes from: velocity (integrated, growing '
              'covariance), external (pose_topic), or mission_pad',
              choices=('velocity', 'external', 'mission_pad'), read_only=True),
        Param('pose_topic', 'tello/external_pose', 'geometry_msgs/PoseStamped of motion capture (external)',
              read_only=True),
        Param('origin', [0.0, 0.0, 0.0], 'map position of the take-off point (and of the mission pad) (m)',
              -1e6, 1e6, length=(3,), read_only=True),
        Param('model_constants', [], 'tello_translational constants (models.constant_names); its stick gains turn '
              'cmd_vel (m/s) into sticks; empty: the defaults', -1e6, 1e6, read_only=True),
        STAMPED,
    ),
    'lcbf_sim': (
        Param('goal', [27.0, 27.0, 27.0], 'goal position (m)', -1e6, 1e6, length=(2, 3)),
        Param('duration', 150.0, 'longest flight (s)', 0.01, 1e5),
        Param('seed', 0, 'seed of the nominal and the noise', 0, 2**31 - 1),
    ),
}


class ConfigError(ValueError):
    """A config file or parameter value that cannot be used; the message names file, node and parameter."""


def check_value(param, value, where):
    """The value, type-converted, or ConfigError naming `where`, the parameter and the problem."""
    label = f'{where}: {param.name}'
    default = param.default
    if isinstance(default, list):
        element = default[0] if default else 0.0        # a list of strings has one in its default
        kind = 'strings' if isinstance(element, str) else 'numbers'
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f'{label}: expected a list of {kind}, got {value!r}')
        if param.length and len(value) not in param.length:
            raise ConfigError(f'{label}: expected {" or ".join(map(str, param.length))} {kind}, got {len(value)}')
        return [check_value(Param(param.name, type(element)(), '', param.low, param.high), v, where) for v in value]
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f'{label}: expected true or false, got {value!r}')
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f'{label}: expected a string, got {value!r}')
        if param.choices and value not in param.choices:
            raise ConfigError(f'{label}: expected one of {list(param.choices)}, got {value!r}')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{label}: expected a number, got {value!r}')
    if isinstance(default, int) and not isinstance(value, int):
        raise ConfigError(f'{label}: expected an integer, got {value!r}')
    if not math.isfinite(value):
        raise ConfigError(f'{label}: expected a finite number, got {value!r}')
    if (param.low is not None and value < param.low) or (param.high is not None and value > param.high):
        raise ConfigError(f'{label}: {value!r} is outside [{param.low}, {param.high}]')
    return type(default)(value)


def section_values(section, given, where):
    """Defaults of `section` overridden by the dict `given`, every value checked."""
    params = {p.name: p for p in SECTIONS[section]}
    unknown = sorted(set(given) - set(params))
    if unknown:
        raise ConfigError(f'{where}: unknown parameter {unknown[0]!r} (known: {sorted(params)})')
    return {name: check_value(p, given.get(name, p.default), where) for name, p in params.items()}


def check_hold(values, where, gamma=None):
    """enforce_over_hold's target (1 - gamma switch_period) h needs gamma switch_period < 1 (docs/safety.md)."""
    gamma = values['gamma'] if gamma is None else gamma
    if values['enforce_over_hold'] and gamma * values['switch_period'] >= 1.0:
        raise ConfigError(f"{where}: gamma * switch_period must be below 1 with enforce_over_hold, got {gamma} * "
                          f"{values['switch_period']}")


def load_config(path):
    """{section: {parameter: value}} for every section of SECTIONS, from a ROS 2 parameter file; a section is
    keyed by the node's name or /**/<name>, the key that reaches the node in any namespace (docs/nodes.md)."""
    data = read_yaml(path, 'config', ConfigError) or {}
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected node sections at the top level')
    config = {}
    for section in SECTIONS:
        keys = [key for key in (section, f'/**/{section}') if key in data]
        if len(keys) > 1:
            raise ConfigError(f'{path}: both {keys[0]} and {keys[1]}: give the section once')
        body = data[keys[0]] if keys else {}
        body = body or {}
        given = body.get('ros__parameters', {}) if isinstance(body, dict) else None
        if not isinstance(given, dict):
            raise ConfigError(f'{path}: {section}: expected "ros__parameters:" with a mapping')
        config[section] = section_values(section, given, f'{path}: {section}')
    check_hold(config['safety_filter'], f'{path}: safety_filter')
    for section in ('map_server', 'sim_plant'):
        map_file = config[section]['map_file']
        if map_file and not os.path.isabs(map_file):
            config[section]['map_file'] = os.path.join(os.path.dirname(os.path.abspath(path)), map_file)
    return config
