"""Moving cubes: obstacles with a velocity, and their part of D(q, t) with its time derivative
(docs/moving.md).

The filter assumes each cube keeps its velocity until the next update (a tracker's constant-velocity
model); the simulated truth bounces them off the bounds.  Static cubes keep the D(q) cache; the moving
ones, few, are evaluated at every step.
"""
import functools
import itertools
import math

import numpy as np

from .margin import BoxMargin
from .world import CubeWorld, cube_gaps

# m/s: a body slower than this (hovering, waiting, arrived) is still: every planner routes around such a robot,
# whatever the names (swarm.Bodies), and a still cube already within a robot's evasion reach is not evaded for its
# drift unless the two close in faster than this (NominalPlanner._threatened).
STILL_SPEED = 0.1


class MovingCubes:
    """N cubes: centres (N, k) at time `stamp` (s), edge lengths (N,), velocities (N, k) in m/s.  robots: some are
    other robots' bodies (swarm.Bodies), which a planner routes around only in part, so the nominal need not flee
    them: where no input meets the moving condition the filter then flies the input nearest to meeting it."""

    def __init__(self, centers, sizes, velocities, stamp=0.0, robots=False):
        self.robots = bool(robots)
        self.centers = np.atleast_2d(np.asarray(centers, float))
        self.sizes = np.asarray(sizes, float).reshape(-1)
        self.velocities = np.asarray(velocities, float).reshape(self.centers.shape)
        self.stamp = float(stamp)
        if self.sizes.shape != (len(self.centers),):
            raise ValueError(f'moving cubes: {len(self.centers)} centres but {self.sizes.size} sizes')
        if not (np.all(np.isfinite(self.centers)) and np.all(np.isfinite(self.velocities))
                and np.all(np.isfinite(self.sizes))):
            raise ValueError('moving cubes: centres, sizes and velocities must be finite')
        if np.any(self.sizes <= 0):
            raise ValueError('moving cubes: sizes must be positive')
        self.k = self.centers.shape[1]

    def __len__(self):
        return len(self.sizes)

    def at(self, t):
        """Centres (N, k) at time t under constant velocity."""
        return self.centers + self.velocities * (t - self.stamp)

    def advanced(self, dt, bounds):
        """The cubes dt later, bouncing off the faces of bounds = (lo, hi) (the simulated truth)."""
        c, v = self.centers + self.velocities * dt, self.velocities.copy()
        lo, hi = bounds[0] + self.sizes[:, None] / 2, bounds[1] - self.sizes[:, None] / 2
        below, above = c < lo, c > hi
        c = np.where(below, 2 * lo - c, np.where(above, 2 * hi - c, c))
        v[below | above] *= -1
        out = object.__new__(MovingCubes)          # checked once, in __init__: this runs every millisecond
        out.__dict__.update(self.__dict__, centers=c, velocities=v, stamp=self.stamp + dt)
        return out

    def bounced(self, bounds, duration):
        """These cubes and, for each that reaches faces of bounds = (lo, hi) within `duration` s, its mirror images
        across them (every combination of the faces it reaches): under constant velocity an image flies the path
        the cube flies once it bounced (advanced), one bounce per axis, so their sweeps (swept) cover the truth's."""
        lo, hi = bounds[0] + self.sizes[:, None] / 2, bounds[1] - self.sizes[:, None] / 2
        ahead = self.centers + self.velocities * duration
        face = np.where(ahead > hi, hi, np.where(ahead < lo, lo, np.nan))            # (N, k): the face reached
        centers, velocities, sizes = [self.centers], [self.velocities], [self.sizes]
        for i in np.flatnonzero(np.isfinite(face).any(axis=1)):
            axes = np.flatnonzero(np.isfinite(face[i]))
            for flip in itertools.product((False, True), repeat=len(axes)):
                if any(flip):
                    c, v = self.centers[i].copy(), self.velocities[i].copy()
                    mirrored = axes[list(flip)]
                    c[mirrored], v[mirrored] = 2 * face[i, mirrored] - c[mirrored], -v[mirrored]
                    centers.append(c[None]), velocities.append(v[None]), sizes.append(self.sizes[i:i + 1])
        return MovingCubes(np.vstack(centers), np.concatenate(sizes), np.vstack(velocities), self.stamp, self.robots)

    def swept(self, points, start, end, inflation=0.0):
        """Whether each point (P, k) lies within a cube grown by `inflation` on every side at some time in
        [stamp + start, stamp + end] (scalars, or one window (P,) per point) under constant velocity: per axis,
        the times |p - c - v tau| <= r form an interval; the point is swept when they and the window meet."""
        p = np.atleast_2d(points)[:, None, :] - self.centers[None]                  # (P, N, k)
        r = np.broadcast_to((self.sizes / 2 + inflation)[None, :, None], p.shape)
        v = np.broadcast_to(self.velocities[None], p.shape)
        inside = np.abs(p) <= r
        still = v == 0
        with np.errstate(divide='ignore', invalid='ignore'):
            a, b = (p - r) / np.where(still, 1.0, v), (p + r) / np.where(still, 1.0, v)
        enter = np.where(still, np.where(inside, -np.inf, np.inf), np.minimum(a, b)).max(axis=2)
        leave = np.where(still, np.where(inside, np.inf, -np.inf), np.maximum(a, b)).min(axis=2)
        start, end = (np.reshape(np.asarray(w, float), (-1, 1)) for w in (start, end))
        return (np.maximum(enter, start) <= np.minimum(leave, end)).any(axis=1)

    def subset(self, index):
        """The cubes picked by `index` (a mask or indices)."""
        return MovingCubes(self.centers[index], self.sizes[index], self.velocities[index], self.stamp, self.robots)

    def still(self):
        """The cubes where they are now, with no velocity: what the static filter's planner is told."""
        return MovingCubes(self.centers, self.sizes, np.zeros_like(self.velocities), self.stamp, self.robots)

    def distance(self, points, t=None):
        """Euclidean distance (P,) from each point (P, k) to the nearest cube at time t (default stamp)."""
        if not len(self):
            return np.full(len(np.atleast_2d(points)), np.inf)
        centers = self.centers if t is None else self.at(t)
        gap = cube_gaps(np.atleast_2d(points)[:, None, :] - centers[None], self.sizes[None, :, None] / 2)
        return np.linalg.norm(gap, axis=2).min(axis=1)


# s(m) follows b (1 - exp(-m/b)) up to RAMP_FROM b, then rises linearly (same slope there) to b at
# RAMP_TO b: continuous, below min(m, b), and a cube farther than that has s = b and costs nothing.
RAMP_FROM, RAMP_TO = 3.0, 4.0


class MovingMargin:
    """The moving cubes' part of D(q, t) and dD/dt (docs/moving.md): per cube s(m(c_i(t) - q)) - eps with
    s(m) ~ b (1 - exp(-m / b)) (saturate), which is below both m and b and, unlike min(b, m), has no jump in
    its slope where m reaches b: the rate a cube asks of the robot grows as it comes nearer.  Each cube is
    inflated by |v| horizon: where no input meets the condition, the robot eats into that buffer first."""

    def __init__(self, M, b, eps, robot_radius, horizon=0.0):
        self.margin = BoxMargin(M)
        self.b, self.eps, self.robot_radius, self.horizon = float(b), float(eps), float(robot_radius), float(horizon)
        self.lam = self.margin.lam
        self._grown = None                                     # (cubes, their grown half-edges)

    def _grown_half(self, moving):
        """The half-edges grown by the robot radius and |v| horizon (N,), worked out once per set of cubes (kept
        as one tuple: a pair of attributes could be read half updated)."""
        grown = self._grown
        if grown is None or grown[0] is not moving:
            grown = self._grown = moving, moving.sizes / 2 + self.robot_radius + self.horizon * np.linalg.norm(
                moving.velocities, axis=1)
        return grown[1]

    def _near(self, centres, half, lo, hi, below):
        """Which cubes (centres (N, k), grown half-edges (N,)) can bring D under `below` anywhere in the box lo..hi
        of positions: 0.5 lam |gap|^2 bounds m from below, box to box."""
        gap = np.maximum(np.maximum(lo - centres, centres - hi) - half[:, None], 0.0)
        return 0.5 * self.lam * np.einsum('nd,nd->n', gap, gap) < self.reach(below + self.eps)

    def affects(self, moving, lo, hi, t):
        """Whether any of the moving cubes can lower D anywhere in the box lo..hi of positions at time t: D <= b - eps
        (11), and s(m) - eps < b - eps needs m < reach(b) = RAMP_TO b, so a cube farther from the box than that
        changes nothing there (the switch then searches as without moving cubes)."""
        return moving is not None and len(moving) > 0 and bool(
            self._near(moving.at(t), self._grown_half(moving), lo, hi, self.b - self.eps).any())

    def saturate(self, m, with_slope=True):
        """(s(m), ds/dm): b (1 - exp(-m/b)) up to RAMP_FROM b, a line of slope exp(-RAMP_FROM) on to b at
        RAMP_TO b, b beyond.  with_slope False: ds/dm may come back None (the switch's box needs s alone)."""
        u = np.asarray(m, float) / self.b
        if (u <= RAMP_FROM).all():                              # the curve alone: the usual case, in fewer steps
            e = np.exp(-u)
            return self.b * (1.0 - e), e
        slope = math.exp(-RAMP_FROM)
        curve = u <= RAMP_FROM
        e = np.exp(-np.minimum(u, RAMP_FROM))
        s = np.where(curve, 1.0 - e, np.minimum(1.0 - slope + slope * (u - RAMP_FROM), 1.0))
        return self.b * s, (np.where(curve, e, slope * (u < RAMP_TO)) if with_slope else None)

    def reach(self, c):
        """The margin below which s(m) < c, for each c: s increases to b at RAMP_TO b and stays there, so a cube
        whose margin is at least this cannot bring D under c (no s evaluated for it)."""
        knee = 1.0 - math.exp(-RAMP_FROM)                          # s(RAMP_FROM b) / b
        if np.ndim(c) == 0:                                        # the same, in floats: once per call below
            u = float(c) / self.b
            if u > 1.0:
                return math.inf
            return self.b * (-math.log1p(-max(u, 0.0)) if u <= knee else RAMP_FROM + (u - knee) / math.exp(-RAMP_FROM))
        u = np.asarray(c, float) / self.b
        curve = -np.log1p(-np.minimum(np.maximum(u, 0.0), knee))
        ramp = RAMP_FROM + (u - knee) / math.exp(-RAMP_FROM)
        return self.b * np.where(u <= knee, curve, np.where(u <= 1.0, ramp, np.inf))

    def __call__(self, moving, q, t, below, with_rate=True):
        """(D (K,), dD/dt (K,)) at lattice positions q (K, k) and time t, where the moving cubes bring D under
        `below` (K,), the static D; elsewhere (below, 0).  with_rate False: D alone (rate stays 0).
        A cube counts only where 0.5 lam |gap|^2 < reach(below + eps): m is at least that bound (dcache), so the
        others cannot give the min."""
        q = np.atleast_2d(q)
        D, rate = np.array(below, float), np.zeros(len(q))
        if moving is None or not len(moving):
            return D, rate
        centres, velocities = moving.at(t), moving.velocities
        half = self._grown_half(moving)
        if len(q) == 1 and self.margin.is_diagonal:
            return self._at_one_point(centres, velocities, half, q[0], D, with_rate)
        if len(q) > 1:
            # First the cubes near the points' bounding box at all (the same bound, box to box; for one point
            # it is the bound below).
            near = self._near(centres, half, q.min(axis=0), q.max(axis=0), float(D.max()))
            if not near.any():
                return D, rate
            centres, half, velocities = centres[near], half[near], velocities[near]
        delta = centres[None] - q[:, None]                                          # (K, N, k)
        gap = cube_gaps(delta, half[None, :, None])
        reach = self.reach(float(D[0]) + self.eps) if len(q) == 1 else self.reach(D + self.eps)[:, None]
        rows, cols = np.nonzero(0.5 * self.lam * np.einsum('knd,knd->kn', gap, gap) < reach)
        if not len(rows):
            return D, rate
        value = np.full(gap.shape[:2], np.inf)                 # per point and cube: s(m) - eps where it may count
        if with_rate:
            m, grad = self.margin.with_gradient(delta[rows, cols], half[cols])
        else:
            m = self.margin(delta[rows, cols], half[cols])
        s, slope = self.saturate(m)
        value[rows, cols] = s - self.eps
        nearest = value.argmin(axis=1)                          # per point, its least value (the first cube on ties)
        least = value[np.arange(len(q)), nearest]
        lower = least < D
        D[lower] = least[lower]
        if with_rate:
            d_dt = np.zeros(gap.shape[:2])                      # dD/dt = s'(m) grad m . v of that cube
            d_dt[rows, cols] = slope * np.einsum('pd,pd->p', grad, velocities[cols])
            rate[lower] = d_dt[lower, nearest[lower]]
        return D, rate

    def _at_one_point(self, centres, velocities, half, q, D, with_rate):
        """__call__ at one point q (k,) for a diagonal M, the active q's every step: (16) for every cube at once
        (as cheap as the bound that prunes them), then s of the least m alone, s being non-decreasing."""
        delta = centres - q
        p = np.maximum(np.abs(delta) - half[:, None], 0.0)                              # (13)
        m = 0.5 * (p * p) @ self.margin.scale                                           # (16)
        i = int(np.argmin(m))
        s, slope = self.saturate(m[i])
        rate = np.zeros(1)
        if s - self.eps < D[0]:
            D[0] = s - self.eps
            if with_rate:                               # s'(m) grad m . v, grad m as BoxMargin.with_gradient
                rate[0] = slope * float((self.margin.scale * p[i] * np.sign(delta[i])) @ velocities[i])
        return D, rate

    def on_lattice(self, moving, lo, hi, dq, t, below, where=None):
        """D on the lattice box lo..hi (indices (k,), step dq) at time t, at the points `where` (a mask of the box;
        default all): `below` (the static D, of the box's shape) elsewhere and where the moving cubes do not
        bring it under.  D alone, for the switch.  s is non-decreasing, so the least s(m_i) - eps is s of the
        least m_i: one saturate for the points.  For a diagonal M, m (16) is a sum of one term per axis, so it is
        worked out on the axes and summed at the points (by broadcasting for the whole box); otherwise point by
        point (__call__)."""
        D = np.array(below, float)
        known = D[~np.isnan(D)]                        # nan: not computed (not a candidate), stays nan
        if moving is None or not len(moving) or not known.size or (where is not None and not where.any()):
            return D
        if not self.margin.is_diagonal:
            mask = np.ones(D.shape, bool) if where is None else where
            q = (np.argwhere(mask) + lo) * dq
            D[mask] = self(moving, q, t, D[mask], with_rate=False)[0]
            return D
        centres, half = moving.at(t), self._grown_half(moving)
        near = self._near(centres, half, np.asarray(lo) * dq, np.asarray(hi) * dq, float(known.max()))
        if not near.any():
            return D
        centres, half, k = centres[near], half[near], len(lo)
        lo, size = np.asarray(lo), D.shape
        axes = (lo[:, None] + np.arange(max(size))) * dq                            # (k, longest): each axis
        p = np.maximum(np.abs(centres[:, :, None] - axes) - half[:, None, None], 0.0)                   # (13)
        terms = 0.5 * self.margin.scale[:, None] * p * p                            # (N, k, longest): (16) per axis
        if where is not None:                          # (N, points): m of each near cube at each point asked
            at = np.nonzero(where)
            least = terms[:, 0, at[0]]
            for d in range(1, k):
                least = least + terms[:, d, at[d]]
            D[at] = np.minimum(D[at], self.saturate(least.min(axis=0), with_slope=False)[0] - self.eps)
            return D
        least = terms[:, 0, :size[0]].reshape((len(half), size[0]) + (1,) * (k - 1))
        for d in range(1, k):                          # (N, box): m of each near cube at each point
            least = least + terms[:, d, :size[d]].reshape((len(half),) + (1,) * d + (size[d],) + (1,) * (k - 1 - d))
        least = least.min(axis=0)
        return np.minimum(D, self.saturate(least, with_slope=False)[0] - self.eps)


def joined(*parts):
    """One MovingCubes of the parts that are not None, stamped at the latest of their stamps (each part's centres
    carried there at its velocity); None if there are none.  The same parts give the same object (the last few
    are kept): the filter keeps D of the moving cubes per object, and the nodes join theirs at every step."""
    parts = tuple(p for p in parts if p is not None and len(p))
    if len(parts) <= 1:
        return parts[0] if parts else None
    return _joined(parts)


@functools.lru_cache(maxsize=4)
def _joined(parts):
    stamp = max(p.stamp for p in parts)
    return MovingCubes(np.vstack([p.at(stamp) for p in parts]), np.concatenate([p.sizes for p in parts]),
                       np.vstack([p.velocities for p in parts]), stamp, any(p.robots for p in parts))


def frozen(world, moving):
    """`world` with the moving cubes added as static ones where they are now: what a filter that ignores
    their velocity (the static filter) knows."""
    if moving is None or not len(moving):
        return world
    return CubeWorld(np.vstack([world.centers, moving.centers]), np.r_[world.sizes, moving.sizes], world.bounds,
                     world.frame_id, walls=world.walls)


class MovingTruth:
    """The moving cubes of a simulation: the truth (bouncing inside the map's bounds), told to the filter and the
    planner every update_period s, as velocities (the moving-aware filter) or frozen in place (frozen)."""

    def __init__(self, cubes, update_period=0.1, frozen=False):
        self.cubes, self.update_period, self.frozen = cubes, float(update_period), bool(frozen)
