"""Several robots in one airspace (docs/swarm.md): each robot a moving cube to the others, and the swap.

Every robot sends its body (a cube of edge body_size at its position, with its velocity) every body_period;
each robot's filter takes the others' bodies as moving cubes (D(q, t) and dD/dt, moving.py), each planner
those it yields to (Bodies.cubes).  The nodes and `lcbf-sim --swarm` (run_swarm: every robot in one process)
share this code.
"""
import math
from dataclasses import dataclass

import numpy as np

from .factory import make_filter, make_moving, make_planner, walled
from .moving import STILL_SPEED, MovingCubes, MovingTruth, joined
from .params import ConfigError
from .sim import CLEARANCE_RANGE, ScenarioResult, outside_map, percentiles, rk4_step, timed_step

# m beyond the robot radius that every start and goal of the swap keeps from the cubes.
SWAP_CLEARANCE = 0.3
# m: how far along its diameter, in or out, a pair of start and goal may slide off the circle to be free.
SWAP_SLIDE = np.array([0.0, -0.5, 0.5, -1.0, 1.0, -1.5, 1.5, -2.0, 2.0])


class Bodies:
    """The robots' bodies by name, each (centre (k,), velocity (k,), edge, stamp), as last received.

    A body is fresh for stale_after s after its stamp, and moves on at its velocity meanwhile; older, it stays
    where it was last seen, still, its cube grown on every side by its last speed times its age: the robot may
    be anywhere within, and is not forgotten.  A robot that signs off (remove) is."""

    def __init__(self, stale_after=0.5):
        self.stale_after = float(stale_after)
        self._bodies = {}
        self._built = {}          # (own, planner) -> (bodies as they were, the oldest stamp, MovingCubes)

    def __len__(self):
        return len(self._bodies)

    def update(self, name, centre, velocity, size, stamp):
        """ValueError (the body kept as it was) for a body that cannot be used, naming the problem."""
        centre, velocity = np.asarray(centre, float).reshape(-1), np.asarray(velocity, float).reshape(-1)
        if centre.shape != velocity.shape:
            raise ValueError(f'body {name!r}: a {centre.size}-D centre with a {velocity.size}-D velocity')
        if not (np.isfinite(centre).all() and np.isfinite(velocity).all() and math.isfinite(stamp)):
            raise ValueError(f'body {name!r}: centre, velocity and stamp must be finite')
        if not (math.isfinite(size) and size > 0):
            raise ValueError(f'body {name!r}: its edge must be positive and finite, got {size}')
        self._bodies = {**self._bodies, name: (centre, velocity, float(size), float(stamp))}

    def remove(self, name):
        self._bodies = {key: body for key, body in self._bodies.items() if key != name}

    def stale(self, now, own=None):
        """The names of the bodies other than `own`'s older than stale_after at `now`."""
        return sorted(name for name, body in self._bodies.items() if now - body[3] > self.stale_after and name != own)

    def cubes(self, now, own, planner=False, grow=0.0):
        """MovingCubes of the bodies other than `own`'s (None when there are none), each grown by `grow` (m) on
        every side (own's position uncertainty: body_sigmas).  planner: only those the
        planner of `own` routes around: the robots whose names sort before `own` and every robot that is still
        (STILL_SPEED).  A swap in which every robot routed around every other would have them all wait for each
        other; this way the later names get out of the earlier ones' way, and no one waits for one that is
        coming (the filters, which take every body, keep them apart meanwhile).
        While no body came, went or went stale, the same object comes back: under constant velocity its cubes
        at any time are the ones a new one would give (the filter keeps D per object)."""
        bodies = self._bodies                      # replaced, never changed in place: a callback may swap it
        built = self._built.get((own, planner))
        if built is not None and built[0] is bodies and now - built[1] <= self.stale_after and built[3] == grow:
            return built[2]
        centres, sizes, velocities = [], [], []
        for name, (centre, velocity, size, stamp) in sorted(bodies.items()):
            speed = float(np.linalg.norm(velocity))
            if name == own or (planner and name > own and speed >= STILL_SPEED):
                continue
            age = max(now - stamp, 0.0)
            if age > self.stale_after:
                centres.append(centre), sizes.append(size + 2 * (speed * age + grow)), velocities.append(0 * velocity)
            else:
                centres.append(centre + velocity * age), sizes.append(size + 2 * grow), velocities.append(velocity)
        cubes = MovingCubes(np.array(centres), sizes, np.array(velocities), now, robots=True) if centres else None
        oldest = min((body[3] for body in bodies.values()), default=math.inf)
        # A stale body grows with time: rebuilt at every call (oldest -inf) while there is one.
        self._built[own, planner] = bodies, (oldest if now - oldest <= self.stale_after else -math.inf), cubes, grow
        return cubes


def body_size(section):
    """The edge of the robot's body cube: body_size, or twice robot_radius when 0 (a cube around the ball)."""
    return section['body_size'] or 2 * section['robot_radius']


def swap_points(world, n, robot_radius, radius=None, seed=0):
    """(starts (n, k), goals (n, k)) of the swap: n robots evenly on a circle of `radius` (default 40% of the
    smaller horizontal extent of the bounds; the plane's smaller extent in 2D) centred in the bounds, each
    flying to the point opposite.  In 3D the circle lies at two heights, the robots alternately a tenth of the
    height above and below the centre, so each also swaps heights.  The circle starts turned by a seeded angle (the
    seeds of a benchmark differ in it) and is turned a degree at a time until every start and goal keeps
    SWAP_CLEARANCE beyond robot_radius from the cubes, each pair allowed to slide up to 2 m along its diameter
    (SWAP_SLIDE: in a cluttered map few circles are free); ConfigError if no turn does, or if neighbours on the
    circle would start within two bodies of each other."""
    if world.bounds is None:
        raise ConfigError('the swap needs a map with bounds')
    lo, hi = world.bounds
    centre, k = (lo + hi) / 2, world.k
    radius = 0.4 * float(np.min((hi - lo)[:2])) if radius is None else float(radius)
    if n < 1 or radius <= 0 or (n > 1 and 2 * radius * math.sin(math.pi / n) <= 4 * robot_radius + SWAP_CLEARANCE):
        raise ConfigError(f'--swarm {n} on a circle of radius {radius} m: neighbours would start within two bodies '
                          'of each other (a larger --swarm-radius, or fewer robots)')
    height = np.zeros(n) if k == 2 else 0.1 * (hi[2] - lo[2]) * np.where(np.arange(n) % 2, -1.0, 1.0)
    first = np.random.default_rng(seed).uniform(0.0, 2 * math.pi / n)

    def free(points):
        inside = np.all((points >= lo + robot_radius) & (points <= hi - robot_radius), axis=1)
        return inside & (world.distance(points) > robot_radius + SWAP_CLEARANCE if len(world) else True)

    for turn in range(360):
        angle = first + 2 * math.pi * np.arange(n) / n + math.radians(turn)
        direction = np.column_stack([np.cos(angle), np.sin(angle)])
        starts, goals = [], []
        for i in range(n):                  # the pair nearest the circle, along its diameter, that is free
            for r in radius + SWAP_SLIDE:
                offset = np.r_[r * direction[i], [height[i]] * (k == 3)]
                pair = centre + np.array([offset, -offset])
                if free(pair).all():
                    starts.append(pair[0]), goals.append(pair[1])
                    break
            else:
                break
        else:
            return np.array(starts), np.array(goals)
    raise ConfigError(f'no turn of the swap circle (radius {radius} m, {n} robots) keeps every start and goal '
                      f'{SWAP_CLEARANCE} m clear of the cubes and inside the bounds: another --swarm-radius')


@dataclass
class SwarmResult:
    """One ScenarioResult per robot, what each hit ('cube', 'robot' or None), the robot pairs that touched, and
    the least centre distance minus two robot radii over the flight (m)."""

    robots: list
    hits: list
    robot_collisions: int
    min_separation_m: float

    def summary(self):
        each = [r.summary() for r in self.robots]
        steps = np.concatenate([r.step_ms for r in self.robots])
        return {
            'no_route': False,
            'reached_goal': all(s['reached_goal'] for s in each),
            'collided': any(s['collided'] for s in each),
            'robot_collisions': int(self.robot_collisions),
            'min_separation_m': round(float(self.min_separation_m), 4),
            'min_clearance_m': min(s['min_clearance_m'] for s in each),
            'filter_step_ms': percentiles(steps),
            'filter_work_ms': percentiles(np.concatenate([r.work_ms for r in self.robots])),
            'robots': [{'robot': i, **{key: s[key] for key in (
                'reached_goal', 'collided', 'time_to_goal_s', 'min_clearance_m', 'h_min', 'fallback_steps',
                'deferred_steps')}, 'hit': hit} for i, (s, hit) in enumerate(zip(each, self.hits))],
            'method': each[0]['method'],
            'seed': each[0]['seed'],
        }


def run_swarm(model, world, filters, planners, starts, goals, duration, control_period=0.01, dt=1e-3,
              robot_radius=0.2, body_edge=0.4, body_period=0.05, body_stale=0.5, goal_tolerance=0.5, seed=0,
              moving=None, progress=None):
    """Fly robot i from starts[i] to goals[i] with filters[i] and planners[i] (their goals set), all at once, for
    at most `duration` s; stops when every robot has arrived or collided.

    Every body_period each robot sends its body (Bodies: a cube of edge body_edge with its true position and
    velocity); every control_period each filter takes the other robots' bodies (and the moving cubes of
    `moving`, a moving.MovingTruth, as lcbf-sim flies them), and every moving_period (0.1 s without moving
    cubes) each planner takes those it yields to.  No noise, no delay: what this measures is the robots
    among each other.  A robot that collides (with a cube, or a robot: centres nearer than two radii) stops
    where it is, an obstacle to the others; one that arrived hovers at its goal and still gets out of the
    others' way.  The clearances are checked after every RK4 step at dt."""
    n, pos = len(starts), list(model.position_index)
    names = [f'/robot{i:02d}' for i in range(n)]
    substeps = max(1, int(round(control_period / dt)))
    x = [model.equilibrium(np.asarray(s, float)) for s in starts]
    u = [model.u_eq.copy() for _ in range(n)]
    bodies = Bodies(body_stale)
    rows = [{key: [] for key in ('t', 'x', 'u', 'u_nom', 'h', 'status', 'q', 'ms', 'work_ms')} for _ in range(n)]
    clearance = np.full(n, np.inf)
    collided, reached, t_goal, left, deferred = np.zeros(n, bool), np.zeros(n, bool), np.full(n, np.nan), \
        np.zeros(n, bool), np.zeros(n, int)
    touching, robot_collisions, separation, hits = np.zeros((n, n), bool), 0, np.inf, [None] * n
    cubes = None if moving is None else moving.cubes
    plan_period = 0.1 if moving is None else moving.update_period
    next_body = next_plan = 0.0
    search = CLEARANCE_RANGE + robot_radius
    n_steps = int(round(duration / control_period))
    for step in range(n_steps):
        t = step * control_period
        if t >= next_body - 1e-9:
            next_body = t + body_period
            for i in range(n):
                bodies.update(names[i], x[i][pos], model.f(x[i])[pos], body_edge, t)
        if t >= next_plan - 1e-9:
            next_plan = t + plan_period
            told = cubes                                  # the moving cubes as last told, as lcbf-sim tells them
            for i in range(n):
                planners[i].set_moving(joined(told, bodies.cubes(t, names[i], planner=True)))
        for i in np.flatnonzero(~collided):
            filters[i].set_moving(joined(told, bodies.cubes(t, names[i])))
            u_nom = planners[i].command(x[i], t).u
            out, step_ms, ahead_ms = timed_step(filters[i], t, x[i], u_nom, t)
            record = rows[i]
            record['ms'].append(step_ms)
            record['work_ms'].append(step_ms + ahead_ms)
            for key, value in (('t', t), ('x', x[i].copy()), ('u', out.u), ('u_nom', u_nom), ('h', out.h),
                               ('status', out.status), ('q', out.q)):
                record[key].append(value)
            deferred[i] += out.deferred > 0
            u[i] = out.u                                # held over the integration below
        for _ in range(substeps):
            flying = np.flatnonzero(~collided)
            for i in flying:
                x[i] = rk4_step(model, x[i], u[i], dt)
            if cubes is not None:
                cubes = cubes.advanced(dt, world.bounds)
            p = np.array([state[pos] for state in x])
            for i in flying:
                c = world.distance(p[i], max_range=search)[0] - robot_radius
                if cubes is not None:
                    c = min(c, cubes.distance(p[i])[0] - robot_radius)
                clearance[i] = min(clearance[i], c)
                if c <= 0:
                    collided[i], hits[i] = True, 'cube'
            apart = np.linalg.norm(p[:, None] - p[None], axis=2) - 2 * robot_radius
            np.fill_diagonal(apart, np.inf)
            separation = min(separation, float(apart.min()))
            touch = apart <= 0
            robot_collisions += int(np.triu(touch & ~touching).sum())
            touching |= touch
            for i in np.flatnonzero(touch.any(axis=1) & ~collided):
                collided[i], hits[i] = True, 'robot'
            for i in np.flatnonzero(collided):
                x[i] = model.equilibrium(x[i][pos])           # a wreck stays where it is
        for i in np.flatnonzero(~collided):
            if np.linalg.norm(x[i][pos] - goals[i]) <= goal_tolerance and not reached[i]:
                reached[i], t_goal[i] = True, t + control_period
            if not np.all(np.isfinite(x[i])) or outside_map(world, x[i][pos]):
                left[i] = collided[i] = True             # out of the flight: it counts as no arrival
        if progress and step % 100 == 0:
            progress(step / n_steps)
        if np.all(reached | collided):
            break
    results = [ScenarioResult(
        t=np.array(r['t']), x=np.array(r['x']), u=np.array(r['u']), u_nom=np.array(r['u_nom']),
        h=np.array(r['h'], float), h_true=None, status=r['status'], q=np.array(r['q']), step_ms=np.array(r['ms']),
        work_ms=np.array(r['work_ms']), reached_goal=bool(reached[i]), collided=bool(collided[i] and not left[i]),
        min_clearance_m=float(clearance[i]), time_to_goal_s=float(t_goal[i]), left_map=bool(left[i]),
        method='lcbf', seed=seed, deferred_steps=int(deferred[i])) for i, r in enumerate(rows)]
    return SwarmResult(results, hits, robot_collisions, separation)


def fly_swarm(config, world, starts, goals, seed, duration=None, progress=None):
    """run_swarm from a loaded config: every robot with the config's filter and planner (planner seed: seed + i)
    and the map_server section's moving cubes; ConfigError naming a robot with no route.
    Returns (model, SwarmResult)."""
    f, sim = config['safety_filter'], config['sim_plant']
    world = walled(world, f)
    duration = config['lcbf_sim']['duration'] if duration is None else duration
    filters = [make_filter(config, world) for _ in starts]
    planners = []
    for i, (start, goal) in enumerate(zip(starts, goals)):
        planner = make_planner(config, world, seed=seed + i)
        planner.set_goal(goal)
        if not planner.plan(start):
            raise ConfigError(f'robot {i}: no route from {np.round(start, 3).tolist()} to '
                              f'{np.round(goal, 3).tolist()}')
        planner.set_goal(goal)             # the flight plans from the state it measures, as the planner node does
        planners.append(planner)
    cubes = make_moving(config, world, starts[0], seed)
    moving = None if cubes is None else MovingTruth(cubes, config['map_server']['moving_period'])
    result = run_swarm(planners[0].model, world, filters, planners, starts, goals, duration,
                       control_period=f['switch_period'], dt=sim['integration_step'], robot_radius=sim['robot_radius'],
                       body_edge=body_size(f), body_period=f['body_period'], body_stale=f['body_stale'],
                       goal_tolerance=config['planner']['goal_tolerance'], seed=seed, moving=moving,
                       progress=progress)
    return planners[0].model, result


def separation(tracks, robot_radius, max_gap=0.05):
    """The least centre distance minus two robot radii between any two of `tracks` ({name: (times (T,),
    positions (T, k))}, each sorted by time, recorded apart: over DDS, by emulators): each sample of one robot
    against the other's position interpolated linearly to its time, between two samples no more than max_gap s
    apart (odom at 100 Hz: 0.05 s covers a lost message); inf without such a pair."""
    least, names = math.inf, sorted(tracks)
    for a in names:
        for b in names:
            (ta, pa), (tb, pb) = tracks[a], tracks[b]
            if a >= b or len(ta) == 0 or len(tb) < 2:
                continue
            j = np.clip(np.searchsorted(tb, ta, 'right') - 1, 0, len(tb) - 2)
            inside = (ta >= tb[j]) & (ta <= tb[j + 1]) & (tb[j + 1] - tb[j] <= max_gap)
            if inside.any():
                j, t = j[inside], ta[inside]
                w = ((t - tb[j]) / np.maximum(tb[j + 1] - tb[j], 1e-12))[:, None]
                gaps = np.linalg.norm((1 - w) * pb[j] + w * pb[j + 1] - pa[inside], axis=1)
                least = min(least, float(gaps.min()) - 2 * robot_radius)
    return least
