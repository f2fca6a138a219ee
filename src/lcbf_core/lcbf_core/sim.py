"""Simulation of the full nonlinear model: fixed-step RK4, collision checks, the scenario runner."""
import time
from dataclasses import dataclass

import numpy as np

from .model_error import disturbance
from .moving import frozen
from .reach import prove_unavoidable
from .world import cube_gaps

# How long past the collision's own time the proof of an unavoidable collision may look (reach.py).
PROOF_SLACK = 0.5
# The moving cubes within this distance (m) of the robot when it collides are the ones it may have been hit by.
NEAR_COLLISION = 2.0
# m: how far beyond the robot's radius the clearance to the static cubes is looked for; a min_clearance_m of this
# means none came nearer.
CLEARANCE_RANGE = 2.0


def rk4_step(model, x, u, dt, d=None):
    """One classical Runge-Kutta step of x' = f(x) + g(x) u (+ d, an unmodelled term), eq. (1), with u and d
    held over dt."""
    def rate(x):
        return model.dynamics(x, u) if d is None else model.dynamics(x, u) + d
    k1 = rate(x)
    k2 = rate(x + 0.5 * dt * k1)
    k3 = rate(x + 0.5 * dt * k2)
    k4 = rate(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def timed_step(safety, t, x, u_nom, stamp, ahead=True):
    """safety.step, then (ahead) its search for the next switch (search_ahead; baselines have none), as
    safety_filter runs them: the command first, the lattice search once it is out.  (out, the step's ms, the
    search's ms)."""
    t0 = time.perf_counter()
    out = safety.step(t, x, u_nom, stamp=stamp)
    t1 = time.perf_counter()
    search = getattr(safety, 'search_ahead', None) if ahead else None
    if search is None:
        return out, (t1 - t0) * 1e3, 0.0
    search()
    return out, (t1 - t0) * 1e3, (time.perf_counter() - t1) * 1e3


@dataclass
class ScenarioResult:
    """Per control step: t (s), state x, input u, nominal u_nom, h (at the measured state), h_true (the
    active CBF's h at the true state, least over the step's integration steps), filter status, active q,
    step time (ms, state to command), the moving cubes' centres (empty without); h_true None where no true
    state was at hand (the node demo), and then the summary leaves h_true_min out.  unavoidable: for a
    collision, the proof that no input could have avoided it (reach.prove_unavoidable), {'from_s': t0,
    'at_s': t*}, or None.  deferred_steps: steps whose last search (searched ahead, the one after the step
    before) left points for later (the filter's step_budget).  model_error: the plant's constant factors and
    gust amplitude when it is not the filter's model (model_error.py), or None.  work_ms: per step, the step
    and the search ahead after it (ms), or None."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_nom: np.ndarray
    h: np.ndarray
    h_true: np.ndarray
    status: list
    q: np.ndarray
    step_ms: np.ndarray
    reached_goal: bool
    collided: bool
    min_clearance_m: float
    time_to_goal_s: float
    left_map: bool
    method: str
    seed: int
    moving: np.ndarray = None
    unavoidable: dict = None
    deferred_steps: int = 0
    model_error: dict = None
    work_ms: np.ndarray = None

    def summary(self):
        statuses = np.array(self.status)
        return {
            'no_route': False,
            'reached_goal': bool(self.reached_goal),
            'collided': bool(self.collided),
            'unavoidable': self.unavoidable,
            'left_map': bool(self.left_map),
            'min_clearance_m': round(float(self.min_clearance_m), 4),
            'time_to_goal_s': None if not self.reached_goal else round(float(self.time_to_goal_s), 3),
            'h_min': least(self.h),
            'filter_step_ms': percentiles(self.step_ms),
            'fallback_steps': int(np.sum((statuses != 'ok') & (statuses != 'hold_limited'))),
            'hold_limited_steps': int(np.sum(statuses == 'hold_limited')),
            'deferred_steps': int(self.deferred_steps),
            'steps': len(self.t),
            'method': self.method,
            'seed': int(self.seed),
            **({} if self.h_true is None else {'h_true_min': least(self.h_true)}),
            **({} if self.model_error is None else {'model_error': self.model_error}),
            **({} if self.work_ms is None else {'filter_work_ms': percentiles(self.work_ms)}),
        }


def outside_map(world, points):
    """Whether any of the positions (..., k) lies more than 1 m outside the map's bounds (left_map)."""
    return world.bounds is not None and bool(np.any(points < world.bounds[0] - 1.0) or
                                             np.any(points > world.bounds[1] + 1.0))


def least(values):
    return None if not np.isfinite(values).any() else round(float(np.nanmin(values)), 5)


def percentiles(ms):
    """p50, p99 and max of times (ms), for summary.json."""
    return {name: round(float(np.percentile(ms, pct)), 4) for name, pct in (('p50', 50), ('p99', 99), ('max', 100))}


def run_scenario(model, world, safety, planner, start, goal, duration, control_period=0.01, dt=1e-3,
                 robot_radius=0.2, goal_tolerance=0.5, noise=0.0, delay=0.0, seed=0, method='lcbf',
                 progress=None, sensed=None, moving=None, plant=None, gust=None, ahead=True):
    """Fly start -> goal for at most `duration` s; stops at the goal, on a collision, or more than
    1 m outside the map's bounds (left_map).

    safety: anything with step(t, x, u_nom, stamp) -> (u, h, q, status) fields (LyapunovCBFFilter or a baseline).
    planner: NominalPlanner with the goal set.  The filter runs every control_period, the input is
    held in between, and RK4 integrates at dt; the clearance is checked after every RK4 step.
    noise: standard deviation of the noise added to every measured state component; delay (s): age of
    the state the controller sees.  progress(fraction) is called about once a second of sim time.
    sensed: a sensing.SensedMap; then the filter and the planner know only the map it builds from the true
    position (safety.set_world, planner.update_world), while collisions are checked against `world`.
    moving: a moving.MovingTruth; its cubes move (and count for collisions) at every integration step and
    are told to the filter and the planner every update_period (docs/moving.md).
    plant: the model the true state flies (default `model`, the filter's); gust: a model_error.Gust, an
    unmodelled acceleration held over each control step.  ahead: the filter's next switch searched after each
    step, as safety_filter runs it (timed_step); without, each switch searches in its own step (Algorithm 1).
    A collision is checked for a proof that it was unavoidable (reach.prove_unavoidable) from the true state
    at the last time the filter was told something it could not have predicted of the cubes near the robot:
    the first update after the last change of such a cube's velocity (a bounce; every later update only
    repeats the constant-velocity motion the filter assumes).  Without moving cubes near, that is the start.
    """
    rng = np.random.default_rng(seed + 7919)
    plant = model if plant is None else plant
    substeps = max(1, int(round(control_period / dt)))
    delay_steps = int(round(delay / control_period))
    pos = list(model.position_index)
    x = model.equilibrium(np.asarray(start, float))
    history = [x.copy()] * (delay_steps + 1)
    rows = {key: [] for key in ('t', 'x', 'u', 'u_nom', 'h', 'h_true', 'status', 'q', 'ms', 'work_ms', 'moving')}
    cubes, next_update, known = (moving.cubes if moving else None), 0.0, world
    updates = [(0.0, x.copy(), cubes)]               # every update of the cubes: time, true state, the truth
    news = np.zeros(len(cubes) if cubes is not None else 0, int)   # per cube: the update of its last new velocity
    unavoidable = None
    active_h = getattr(safety, 'active_h', lambda x, t: np.nan)          # baselines have no active CBF
    min_clearance, collided, reached, t_goal, left, deferred = np.inf, False, False, np.nan, False, 0
    search = CLEARANCE_RANGE + robot_radius
    n_steps = int(round(duration / control_period))
    for i in range(n_steps):
        t = i * control_period
        if sensed is not None:
            seen = sensed.update(t, x[pos])
            if seen is not None:
                known = seen
                safety.set_world(seen)
                planner.update_world(seen)
        if moving is not None and t >= next_update - 1e-9:
            next_update = t + moving.update_period
            if t > 0:
                news[np.any(cubes.velocities != updates[-1][2].velocities, axis=1)] = len(updates)
                updates.append((t, x.copy(), cubes))
            if moving.frozen:
                safety.set_world(frozen(known, cubes))
                planner.set_moving(cubes.still())
            else:
                safety.set_moving(cubes)
                planner.set_moving(cubes)
        measured = history[0] + rng.normal(size=model.n) * noise if noise > 0 else history[0]
        u_nom = planner.command(measured, t).u
        out, step_ms, ahead_ms = timed_step(safety, t, measured, u_nom, t - delay_steps * control_period, ahead)
        rows['ms'].append(step_ms)
        rows['work_ms'].append(step_ms + ahead_ms)
        deferred += getattr(out, 'deferred', 0) > 0
        for key, value in (('t', t), ('x', x.copy()), ('u', out.u), ('u_nom', u_nom), ('h', out.h),
                           ('status', out.status), ('q', out.q)):
            rows[key].append(value)
        if moving is not None:
            rows['moving'].append(cubes.centers.copy())
        h_true = active_h(x, t)
        d = None if gust is None else disturbance(plant, gust.at(t))
        u = out.u if plant is model else np.clip(out.u, plant.u_min, plant.u_max)     # the plant's own box
        for j in range(substeps):
            x = rk4_step(plant, x, u, dt, d)
            h_true = min(h_true, active_h(x, t + (j + 1) * dt))
            clearance = world.distance(x[pos], max_range=search)[0] - robot_radius
            if moving is not None:
                cubes = cubes.advanced(dt, world.bounds)
                clearance = min(clearance, cubes.distance(x[pos])[0] - robot_radius)
            min_clearance = min(min_clearance, clearance)
            if clearance <= 0:
                collided = True
                near = [] if cubes is None else news[np.linalg.norm(cube_gaps(
                    x[pos] - cubes.centers, cubes.sizes[:, None] / 2), axis=1) < NEAR_COLLISION]
                t_told, x_told, cubes_told = updates[max(near, default=0)]
                # The proof holds for the model's own dynamics: none with a plant that is not it.
                t_hit = None if plant is not model or gust is not None else prove_unavoidable(
                    model, x_told, t_told, world, cubes_told, robot_radius,
                    horizon=t + (j + 1) * dt - t_told + PROOF_SLACK, dt=dt)
                unavoidable = None if t_hit is None else {'from_s': round(t_told, 3), 'at_s': round(t_hit, 3)}
                break
        rows['h_true'].append(h_true)
        history = history[1:] + [x.copy()]
        if progress and i % 100 == 0:
            progress(i / n_steps)
        if collided:
            break
        if np.linalg.norm(x[pos] - goal) <= goal_tolerance:
            reached, t_goal = True, t + control_period
            break
        if not np.all(np.isfinite(x)) or outside_map(world, x[pos]):
            left = True
            break
    return ScenarioResult(
        t=np.array(rows['t']), x=np.array(rows['x']), u=np.array(rows['u']), u_nom=np.array(rows['u_nom']),
        h=np.array(rows['h'], float), h_true=np.array(rows['h_true'], float), status=rows['status'],
        q=np.array(rows['q']), step_ms=np.array(rows['ms']), work_ms=np.array(rows['work_ms']),
        reached_goal=reached, collided=collided, min_clearance_m=min_clearance, time_to_goal_s=t_goal,
        left_map=left, method=method, seed=seed, moving=np.array(rows['moving']), unavoidable=unavoidable,
        deferred_steps=deferred)
