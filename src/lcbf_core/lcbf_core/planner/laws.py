"""The two nominal laws along a route: the paper's bang-bang (21)/(25), and the CLF's LQR law toward a carrot
(ours: the target it holds, from carrot())."""
import numpy as np

from .route import segment_free

CARROT_LEADS = np.linspace(0.0, 6.0, 31)      # leads (m) tried for the carrot, nearest first


def bang_bang(model, route_points, goal, p, rng):
    """(21)/(25) toward the route point after the one nearest p (the goal after the last)."""
    nearest = int(np.argmin(np.linalg.norm(route_points - p, axis=1)))
    target = route_points[min(nearest + 1, len(route_points) - 1)]
    if nearest == len(route_points) - 1:
        target = goal
    delta = target - p
    axis = int(np.argmax(np.abs(delta)))
    return model.bang_bang(axis, 1 if delta[axis] >= 0 else -1, rng)


def carrot(model, P, level, x, path, s, grid, clear_from=0.0, moving=None, clearance=0.0):
    """The point of the route `path` farthest ahead of the robot's place s on it (arc length), up to 6 m, with
    V(x - x_eq(carrot)) = 0.5 y'Py within `level` and, all the way there, a chord from s that stays free on
    `grid` (as clear of the cubes as the route): the law toward it outruns neither the level set nor the
    route's clearance at a corner.  Short of clear_from (the route leaves a moving cube's sweep there) it goes
    no farther, the way the route was planned; past it, it stops short of a moving cube within `clearance`."""
    here = point = chosen = path.at(s)
    escaping = s < clear_from
    for lead in CARROT_LEADS[1:]:
        if escaping and s + lead > clear_from:
            break
        point = path.at(s + lead)
        y = x - model.equilibrium(point)
        if 0.5 * y @ P @ y > level or not segment_free(grid, here, point, leaving=True):
            break
        if moving is not None and not escaping and moving.distance(point[None])[0] <= clearance:
            break
        chosen = point
        if s + lead >= path.length:
            break
    return chosen
