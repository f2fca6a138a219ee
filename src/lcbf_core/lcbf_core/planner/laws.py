"""The two nominal laws along a route: the paper's bang-bang (21)/(25), and the CLF's LQR law toward a carrot
(ours: the target it holds, from carrot())."""
import numpy as np

from .route import segment_clear, segments_free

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


def carrot(model, P, level, x, path, s, grid, clear_from=0.0, moving=None, clearance=0.0, world=None, radius=0.0):
    """The point of the route `path` farthest ahead of the robot's place s on it (arc length), up to 6 m, with
    V(x - x_eq(carrot)) = 0.5 y'Py within `level` and, all the way there, a chord from s that stays free on
    `grid` (as clear of the cubes as the route): the law toward it outruns neither the level set nor the
    route's clearance at a corner.  From a place s in a blocked cell of `grid` (within the route's clearance of
    a cube), where every chord starts blocked and so passes, the farthest of those whose chord keeps `radius`
    from the cubes of `world` (segment_clear, exact; elsewhere the grid's chord at the route's clearance stands
    for it): a carrot behind the cube's corner would have the law push the robot into it, where the filter
    holds it off for good.  Short of clear_from (the route leaves a moving cube's sweep there) it goes no
    farther, the way the route was planned; past it, it stops short of a moving cube within `clearance`.
    Every lead is tested at once; the carrot is the last of the leading run that passes (the nearest first)."""
    here = path.at(s)
    escaping = s < clear_from
    leads = CARROT_LEADS[1:]
    if escaping:
        leads = leads[s + leads <= clear_from]
    ends = np.flatnonzero(s + leads >= path.length)
    if len(ends):
        leads = leads[:ends[0] + 1]                    # up to the first at the route's end
    if not len(leads):
        return here
    points = path.at_each(s + leads)
    y = np.repeat(x[None], len(points), axis=0)
    y[:, list(model.position_index)] -= points         # x - x_eq(point): the equilibrium is at rest, level
    # V point by point, as 0.5 y'Py of one state is (a batched product rounds differently); a NaN fails nothing
    V = np.array([0.5 * row @ P @ row for row in y])
    passes = ~(V > level) & segments_free(grid, here, points)
    if moving is not None and not escaping:
        passes &= ~(moving.distance(points) <= clearance)
    run = len(passes) if passes.all() else int(np.argmin(passes))
    if world is not None and grid.blocked[grid.cell_of(here)]:
        while run and not segment_clear(world, here, points[run - 1], radius):
            run -= 1
    return points[run - 1] if run else here
