"""The CBF-QP (18): min ||u - u_nom||^2 s.t. a'u >= beta, u_min <= u <= u_max.

With one constraint the minimiser is the projection of u_nom onto the box
intersected with a half-space, u(lam) = clip(u_nom + lam a, u_min, u_max) for
the smallest lam >= 0 with a'u(lam) >= beta (KKT).  a'u(lam) is piecewise
linear and non-decreasing in lam, so the exact lam lies on one segment between
the breakpoints where a coordinate meets its bound.  proxsuite solves the same
problem (and problems with more constraints) as the reference backend.
"""
import numpy as np


def max_constraint_value(a, u_min, u_max):
    """sup over the box of a'u: the problem is feasible iff this is >= beta."""
    return float(np.where(a > 0, a * u_max, a * u_min).sum())


def _box(v, lo, hi):
    """np.clip(v, lo, hi), the same numbers in a third of the time: (18) is solved several times per step."""
    return np.minimum(np.maximum(v, lo), hi)


class HalfSpaceQP:
    """(18) for one u_nom and a, for any beta (solve): the exact closed form.  The hold solves it again with a
    larger beta, so a'u(lam) at the breakpoints is kept as it is first worked out; the numbers are the same."""

    def __init__(self, u_nom, a, u_min, u_max):
        self.u_nom, self.a, self.u_min, self.u_max = u_nom, a, u_min, u_max
        self.u0 = _box(u_nom, u_min, u_max)
        self.value0 = a @ self.u0
        self.best = self.top = self._lams = None
        self._values = []

    def solve(self, beta):
        """(u, feasible); when infeasible, the box point that maximises a'u (the least violating input)."""
        if self.value0 >= beta:
            return self.u0, True
        if self.best is None:
            self.best = np.where(self.a > 0, self.u_max, np.where(self.a < 0, self.u_min, self.u0))   # max a'u
            self.top = self.a @ self.best
        if self.top < beta:
            return self.best, False
        u_nom, a, u_min, u_max = self.u_nom, self.a, self.u_min, self.u_max
        if self._lams is None:
            # Breakpoints where coordinate i of u_nom + lam a crosses u_min_i or u_max_i (a repeated one changes
            # nothing).
            moving = a != 0
            am = a[moving]
            crossings = np.concatenate([(u_min[moving] - u_nom[moving]) / am, (u_max[moving] - u_nom[moving]) / am])
            self._lams = np.sort(crossings[crossings > 0]).tolist()
        lo_lam, lo_val = 0.0, float(self.value0)
        for i, lam in enumerate(self._lams):
            if i == len(self._values):
                self._values.append(float(a @ _box(u_nom + lam * a, u_min, u_max)))
            val = self._values[i]
            if val >= beta:
                # Linear on [lo_lam, lam]: slope is the sum of a_i^2 over coordinates still free there.
                lam_star = lo_lam + (beta - lo_val) * (lam - lo_lam) / (val - lo_val)
                return _box(u_nom + lam_star * a, u_min, u_max), True
            lo_lam, lo_val = lam, val
        return self.best, True   # past the last breakpoint u(lam) = best, and a'best >= beta


def solve_closed_form(u_nom, a, beta, u_min, u_max):
    """Exact solution of (18) with one constraint; returns (u, feasible).

    u_nom, a, u_min, u_max (m,), beta float.  When infeasible, returns the box
    point that maximises a'u (the least violating input) and False.
    """
    return HalfSpaceQP(u_nom, a, u_min, u_max).solve(beta)


class ProxsuiteQP:
    """(18) with any number of constraints A u >= beta, solved by proxsuite's dense ProxQP.

    The duality-gap check is on, with the same absolute tolerance: without it
    ProxQP can report "solved" for a wrong point on small problems, and with its
    default relative gap tolerance the point is only good to ~1e-7.
    """

    def __init__(self, m, eps=1e-10, max_iter=1000):
        import proxsuite
        self._proxsuite = proxsuite
        self.m, self.eps, self.max_iter = m, eps, max_iter

    def solve(self, u_nom, A, beta, u_min, u_max):
        """Returns (u, feasible). A (J, m) or (m,), beta (J,) or float: any number J of constraints."""
        A = np.atleast_2d(np.asarray(A, float))
        beta = np.atleast_1d(np.asarray(beta, float))
        qp = self._proxsuite.proxqp.dense.QP(self.m, 0, A.shape[0] + self.m)
        qp.settings.eps_abs = self.eps
        qp.settings.eps_rel = 0.0
        qp.settings.check_duality_gap = True
        qp.settings.eps_duality_gap_abs = self.eps
        qp.settings.eps_duality_gap_rel = 0.0
        qp.settings.eps_primal_inf = 1e-14     # feasibility is checked exactly before; do not give up early
        qp.settings.max_iter = self.max_iter
        qp.settings.verbose = False
        C = np.vstack([A, np.eye(self.m)])
        lower = np.concatenate([beta, u_min])
        upper = np.concatenate([np.full(len(beta), np.inf), u_max])
        qp.init(2.0 * np.eye(self.m), -2.0 * np.asarray(u_nom, float), None, None, C, lower, upper)
        qp.solve()
        solved = qp.results.info.status == self._proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        return np.clip(qp.results.x.copy(), u_min, u_max), bool(solved)


def make_solver(name, m):
    """For backend 'closed_form' or 'proxsuite', a function (u_nom, a, u_min, u_max) -> solve, where solve(beta)
    -> (u, feasible) is (18) for that nominal and constraint row."""
    if name == 'closed_form':
        return lambda u_nom, a, u_min, u_max: HalfSpaceQP(u_nom, a, u_min, u_max).solve
    if name == 'proxsuite':
        backend = ProxsuiteQP(m)

        def prepare(u_nom, a, u_min, u_max):
            def solve(beta):
                if max_constraint_value(a, u_min, u_max) < beta:
                    return np.where(a > 0, u_max, u_min), False
                return backend.solve(u_nom, a, beta, u_min, u_max)
            return solve
        return prepare
    raise ValueError(f"qp_solver must be 'closed_form' or 'proxsuite', got {name!r}")
