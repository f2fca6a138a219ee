"""The progress monitor: no advance along the route for stall_time makes the planner replan around the place
ahead, and after max_stalls replans it is stuck (it holds until a new goal or map, or for stuck_retry s)."""
import numpy as np

from .grid import with_blocked


class ProgressMonitor:
    """stall_time (s, 0: off), stall_distance (m), max_stalls, stuck_retry (s, 0: never); the places avoided as
    (centre, radius)."""

    AVOID_AHEAD = (0.5, 2.0)       # a stall blocks the route from this far ahead of the robot to this far (m)

    def __init__(self, stall_time, stall_distance, max_stalls, stuck_retry=0.0):
        self.stall_time, self.stall_distance, self.max_stalls = float(stall_time), float(stall_distance), max_stalls
        self.stuck_retry = float(stuck_retry)
        self.reset()

    def reset(self):
        """A new goal or map: no stall counted, no place avoided."""
        self.stalls, self.avoid, self.stuck = 0, [], False
        self.best_s = self.best_t = self.stuck_since = None

    def give_up(self, t):
        """Stuck from time t on."""
        self.stuck, self.stuck_since = True, t

    def retry(self, t):
        """True (and everything forgotten, as for a new goal) once stuck for stuck_retry s."""
        if not self.stuck or self.stuck_retry <= 0 or t is None or self.stuck_since is None \
                or t - self.stuck_since < self.stuck_retry:
            return False
        self.reset()
        return True

    def restart(self, t):
        """A new route, at time t: progress counts from here."""
        self.best_s, self.best_t = None, t

    def wait(self, t):
        """No progress is expected now (the robot holds out of a cube's way): the stall timer waits."""
        self.best_t = t

    def stalled(self, path, s, t):
        """True (once per stall) when the robot's place s along the route `path` (arc length) has not
        advanced by stall_distance for stall_time; it then avoids the route just ahead."""
        if t is None or self.stall_time <= 0:
            return False
        if self.best_s is None or s >= self.best_s + self.stall_distance or self.best_t is None:
            self.best_s, self.best_t = s, t
            return False
        if t - self.best_t < self.stall_time:
            return False
        self.stalls += 1
        if self.stalls > self.max_stalls:
            self.give_up(t)
            return True
        lo, hi = self.AVOID_AHEAD
        ahead = path.at(s + 0.5 * (lo + hi))
        self.avoid.append((ahead, 0.5 * (hi - lo)))
        return True

    def avoided(self, grid):
        """A copy of `grid` with the places the robot stalled at blocked."""
        centres = grid.origin + (np.indices(grid.shape).reshape(len(grid.shape), -1).T + 0.5) * grid.cell
        blocked = np.zeros(grid.shape, bool)
        for point, radius in self.avoid:
            blocked.reshape(-1)[np.linalg.norm(centres - point, axis=1) <= radius] = True
        return with_blocked(grid, blocked)
