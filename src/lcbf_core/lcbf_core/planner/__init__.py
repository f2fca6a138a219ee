"""Grid A* routes and the nominal command along them: the paper's bang-bang, (21) and (25), or ours.

nominal 'bang_bang' (the paper's): a 4/6-connected A* route, and the model's bang-bang input toward
the next cell.  It is deliberately crude, as in the paper: full input along the next move, safety and
convergence left to the filter.  It never brakes, so near the goal it orbits it (once for 66 s in a
demo run) instead of settling: within `approach_radius` of the goal (our addition; 0 turns it off),
once the straight line to the goal keeps the robot radius from the cubes, it switches to the LQR hold at the
goal, which brakes and converges.

nominal 'path_following' (the default of the nodes and lcbf-sim): an 8/26-connected A* route
shortened by line of sight, and the CLF's own LQR law toward a carrot on the route, as far ahead as
keeps V(x - x_eq(carrot)) <= carrot_level and the carrot in line of sight (on the grid, and from within the
route's clearance of a cube exactly clear of the cubes by the robot radius: segment_clear): the carrot's lead, and so
the speed, is what the CLF's level set allows, and the law brakes by itself at the end of the route.

Both: within `goal_tolerance` the goal counts as reached; with no route at plan_clearance the
clearance is halved down to zero beyond the robot radius before "no route"; and with no progress
along the route for stall_time s the planner replans around the place, and after max_stalls
replans reports "stuck" (hover) instead of trying forever, until stuck_retry s later it tries afresh.
Moving cubes (set_moving): routes go around where they will be when the robot gets there, and a
waiting robot holds out of their way.

The package, a module per idea: grid (the occupancy grid), search (A*), route (line of sight, the shortcut,
the route polyline), sweeps (where moving cubes go and the way out of it), progress (the progress monitor),
laws (the two nominal laws) and nominal (NominalPlanner, which ties them together).
"""
from .grid import OccupancyGrid, with_blocked
from .nominal import NominalCommand, NominalPlanner
from .route import Route, segment_free, shortcut
from .search import astar, astar_diagonal, diagonal_moves, walk_back
from .sweeps import arrival, flight_clear, swept_cells, way_out

__all__ = ['NominalCommand', 'NominalPlanner', 'OccupancyGrid', 'Route', 'arrival', 'astar', 'astar_diagonal',
           'diagonal_moves', 'flight_clear', 'segment_free', 'shortcut', 'swept_cells', 'walk_back', 'way_out',
           'with_blocked']
