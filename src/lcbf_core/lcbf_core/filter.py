"""The Lyapunov-based CBF safety filter, Algorithm 1.

Shifted CBFs h_q(x) = D(q) - V(x - Tq) (10) on the world-fixed lattice; every
switch period the active q_j = argmax h_q(x) (III.B); each step the CBF-QP
(18) keeps u closest to u_nom subject to Lf h_j + Lg h_j u >= -gamma h_j.

Beyond the paper (docs/safety.md): the condition also holds over the period u is held
(enforce_over_hold), and the state is estimated by estimator.StateEstimator (delay, noise).
"""
import math
import time
from dataclasses import dataclass

import numpy as np

from . import clf
from .checks import non_negative, positive
from .dcache import DCache
from .estimator import StateEstimator
from .lattice import Lattice
from .lead import Lead
from .model_error import velocity_rows
from .moving import MovingMargin
from .qp import make_solver, max_constraint_value
from .sim import rk4_step

HOLD_ITERATIONS = 4          # re-solves of (18) with a tightened constraint per step; then infeasible
PREFETCH = 1.0               # m around the state whose D(q) a map update computes off the control path
KEEP = object()              # _search's answer when the active q stays

OK = 'ok'
HOLD_LIMITED = 'hold_limited'
MOVING_INFEASIBLE = 'moving_infeasible'
FALLBACK_INFEASIBLE = 'fallback_infeasible'
FALLBACK_OUTSIDE = 'fallback_outside'
INVALID_INPUT = 'invalid_input'


ROBOTS_SLACK = 1e-9          # of the range of Lg h u over the box: how far below its largest the robots' floor may be


def floored(solve, floor):
    """solve(beta) of (18) that asks for a'u >= floor at least."""
    return lambda beta: solve(max(beta, floor))


@dataclass
class FilterOutput:
    """One step's result.

    u (m,) the safe input; h = h_j(x) of the active CBF; q (k,) the active lattice point;
    status one of 'ok', 'hold_limited' ((18) can be met, the condition over the hold cannot: the LQR law),
    'moving_infeasible' (no input meets the moving cubes' condition: u meets the static cubes' alone; among
    robots it comes as near the moving one as the box allows, docs/swarm.md),
    'fallback_infeasible', 'fallback_outside', 'invalid_input';
    n_candidates: lattice points with V(x - Tq) < b and D(q) > 0 (the static cubes' D) at the last lattice
    search (the switch's, or search_ahead's after the step before);
    switched: whether this step re-selected q; constraint_residual: Lf h + Lg h u + gamma h
    (>= 0 when the CBF condition holds; nan when no input meets it); deferred: lattice points with
    V(x - Tq) < b whose D the step_budget left for later steps at the last search (they were not candidates).
    """

    u: np.ndarray
    h: float
    q: np.ndarray
    status: str
    n_candidates: int
    switched: bool
    constraint_residual: float
    deferred: int = 0


class LyapunovCBFFilter:
    """Safety filter for `model` with CLF V(x) = 0.5 x'Px among the cubes of `world`.

    b: CLF level bound; dq: lattice step (m); robot_radius (m); gamma: CBF rate in
    alpha(h) = gamma h; eps: strictness margin in D(q) (11); switch_period: time
    between re-selections of q (s), never below dt_min; qp_solver: 'closed_form'
    or 'proxsuite'; R: the LQR input weight behind P, for the fallback law
    (default identity, as clf.lqr).  enforce_over_hold: the held input also keeps the integrated
    condition h_j(x(t + dt)) >= (1 - gamma dt) h_j(x(t)) on the model's prediction over one switch
    period dt; compensate_delay, measurement_weight: the StateEstimator's; noise_margin kappa: the
    condition is enforced on h_j - kappa sigma_h, sigma_h the std. dev. of h_j's error from the state
    estimate's (docs/safety.md).  moving_horizon: moving cubes (set_moving) are inflated by how far
    they go in this time (docs/moving.md).  disturbance_bound A (m/s^2): the condition holds under any
    unmodelled acceleration of norm up to A, input-to-state safe: (18) is tightened by A |dV/dv| (v the
    velocity states, Cauchy-Schwarz) and the hold by the drift that acceleration makes over the period
    (docs/safety.md).  disturbance_observer tau (s, 0: off): the unmodelled acceleration is learnt from the
    state measurements with time constant tau (StateEstimator) and added to the model's f in (18), the hold
    and the delay prediction; disturbance_bound then bounds what it has not learnt.  step_budget (ms, 0:
    none): a switch spends about this long at most computing D(q) of points not cached (the lowest V(x - Tq)
    first); the others wait for later steps, and meanwhile cannot be chosen, while the active q_j, whose h_j
    stays a valid CBF, is kept (docs/speed.md).
    """

    def __init__(self, model, P, world, b=1.5, dq=0.2, robot_radius=0.2, gamma=1.0, eps=1e-3,
                 switch_period=0.01, dt_min=1e-3, qp_solver='closed_form', R=None, enforce_over_hold=True,
                 compensate_delay=True, measurement_weight=1.0, noise_margin=0.0, moving_horizon=0.6,
                 step_budget=0.0, disturbance_bound=0.0, disturbance_observer=0.0):
        self.model = model
        self.b = positive('b', b)
        self.dq = positive('dq', dq)
        self.gamma = positive('gamma', gamma)
        self.eps = positive('eps', eps)
        if self.eps >= self.b:
            raise ValueError(f'eps must be below b={self.b}, got {eps!r}')
        if not (isinstance(robot_radius, (int, float)) and math.isfinite(robot_radius) and robot_radius >= 0):
            raise ValueError(f'robot_radius must be a non-negative finite number, got {robot_radius!r}')
        self.dt_min = positive('dt_min', dt_min)
        self.switch_period = positive('switch_period', switch_period)
        if self.switch_period < self.dt_min:
            raise ValueError(f'switch_period must be at least dt_min={self.dt_min}, got {switch_period!r}')
        if enforce_over_hold and self.gamma * self.switch_period >= 1.0:
            raise ValueError(f'enforce_over_hold needs gamma * switch_period < 1, got {gamma} * {switch_period}')
        self.enforce_over_hold = bool(enforce_over_hold)
        self.noise_margin = non_negative('noise_margin', noise_margin)
        self.disturbance_bound = non_negative('disturbance_bound', disturbance_bound)
        self.velocity_rows = velocity_rows(model)                # where an acceleration enters
        self.position_rows = list(model.position_index)
        self.step_budget = non_negative('step_budget', step_budget) * 1e-3          # s
        self.estimator = StateEstimator(model, compensate_delay, measurement_weight, track_error=noise_margin > 0,
                                        disturbance_time=non_negative('disturbance_observer', disturbance_observer))
        P = np.asarray(P, dtype=float)
        if P.shape != (model.n, model.n):
            raise ValueError(f'P must be ({model.n}, {model.n}) for model {model.name}, got shape {P.shape}')
        try:
            self.P = clf.check_spd(P, 'P')
        except ValueError as e:
            raise ValueError(f'P: {e}') from None
        if world.k != model.k:
            raise ValueError(f'world must be {model.k}-dimensional for model {model.name}, got {world.k}')
        self.T = model.T
        self.M = clf.schur_complement(self.P, self.T)
        self.K_lqr = clf.lqr_gain(model, self.P, R)
        self.lattice = Lattice(self.P, self.T, self.b, self.dq)
        self.cache = DCache(world, self.M, self.b, self.eps, self.dq, float(robot_radius))
        self.moving, self._recent_D = None, {}
        self.moving_margin = MovingMargin(self.M, self.b, self.eps, float(robot_radius),
                                          non_negative('moving_horizon', moving_horizon))
        self._prepare_qp = make_solver(qp_solver, model.m)
        self.active = None          # lattice index (k,) of q_j
        self.last_switch = None
        self._last_state = None     # (t, x) of the last step, for search_ahead()
        self._ahead = None          # (t, lattice index) that search_ahead() found
        self._lead = None           # lead.Lead of the last search, for the switches after it
        self.n_candidates = self.deferred = 0
        self.searches_skipped = 0   # switches that kept q_j on the lead alone, without a lattice search

    @property
    def world(self):
        return self.cache.world

    def set_world(self, world, changed=None):
        """Apply a new map online; D(q) is recomputed only near cubes that changed. Returns that count.

        changed: dcache.changed_cubes(self.world, world), if it was worked out elsewhere."""
        return self.adopt_world(self.prepare_world(world, changed))

    def prepare_world(self, world, changed=None, pause=None, x=None):
        """The first half of set_world, which may run on another thread: the new D near the changed
        cubes and, given the state x, on the lattice the switch will look at within PREFETCH of it
        (dcache.DCache.prepare).  adopt_world() applies it."""
        if world.k != self.model.k:
            raise ValueError(f'world must be {self.model.k}-dimensional, got {world.k}')
        box = None if x is None else self.lattice.box(np.asarray(x, float))
        widen = int(np.ceil(PREFETCH / self.dq))
        around = None if box is None else (box.lo - widen, box.hi + widen)
        return self.cache.prepare(world, changed, pause, around)

    def adopt_world(self, update):
        """Apply what prepare_world() worked out (microseconds); returns how many cubes changed."""
        self._lead = None                            # D changed: the lead of the last search no longer holds
        return self.cache.adopt(update)

    def set_moving(self, moving):
        """The moving cubes (moving.MovingCubes, or None) from now on: their D is evaluated at every step."""
        if moving is not None and len(moving) and moving.k != self.model.k:
            raise ValueError(f'moving cubes must be {self.model.k}-dimensional, got {moving.k}')
        self.moving = moving

    def _active_D(self, t):
        """(D(q_j, t), dD/dt) of the active CBF (_D_of)."""
        return self._D_of(self.active, t)

    def _D_of(self, index, t):
        """(D(q, t), dD/dt) at the lattice index (k,): the static cache's, then the moving cubes' (docs/moving.md).
        The answers of the last two switch periods are kept: a step asks for (q_j, t) in the switch and in (18),
        and its hold for (q_j, t + dt), which is the next step's t."""
        D = self.cache.at(index)
        if self.moving is None:
            return D, 0.0
        key = (tuple(index), round(t, 9), self.moving, D)
        if key not in self._recent_D:
            D, rate = self.moving_margin(self.moving, index * self.dq, t, [D])
            self._recent_D = {k: v for k, v in self._recent_D.items() if k[1] > key[1] - 2 * self.switch_period}
            self._recent_D[key] = float(D[0]), float(rate[0])
        return self._recent_D[key]

    def reset(self):
        """Forget the active CBF and the inputs sent (e.g. after the robot was moved); the next step switches."""
        self.active, self.last_switch, self._ahead, self._last_state, self._lead = None, None, None, None, None
        self.estimator.reset()

    def active_h(self, x, t=0.0):
        """h_j(x, t) of the active CBF (10) at any state x (n,) and time t, e.g. the true one between steps;
        nan if none."""
        if self.active is None:
            return math.nan
        return self._h_of(self.active, np.asarray(x, float), t)

    def _h_of(self, index, x, t):
        """h_q(x, t) = D(q, t) - V(x - Tq) (10) at the lattice index (k,)."""
        return self._D_of(index, t)[0] - self.lattice.V_at(x, index * self.dq)

    def step(self, t, x, u_nom, stamp=None) -> FilterOutput:
        """Safe input for state x (n,) and nominal u_nom (m,) at time t (s). Never raises on numbers.

        stamp: the time x was measured (s, default t: then the disturbance observer learns nothing from x); the
        filter acts on self.estimator.state(x, stamp, t)."""
        x = np.asarray(x, dtype=float).reshape(self.model.n)
        u_nom = np.asarray(u_nom, dtype=float).reshape(self.model.m)
        learn, stamp = stamp is not None, t if stamp is None else stamp
        self._last_state = None
        if not (np.isfinite(x).all() and np.isfinite(u_nom).all() and math.isfinite(t) and math.isfinite(stamp)):
            out = self._output(self.model.u_eq.copy(), math.nan, INVALID_INPUT, False, math.nan)
        else:
            with np.errstate(all='ignore'):
                out = self._step(t, self.estimator.state(x, min(stamp, t), t, learn), u_nom)
            if not np.isfinite(out.u).all():
                out = self._output(self.model.u_eq.copy(), math.nan, INVALID_INPUT, out.switched, math.nan)
                self._last_state = None
        self.estimator.record(t, out.u)
        return out

    def _step(self, t, x, u_nom):
        self._last_state = t, x.copy()               # x may be the caller's own array
        switched = False
        if self.active is None or self.last_switch is None or t < self.last_switch \
                or t - self.last_switch >= self.switch_period - 1e-9:
            switched = True
            self.last_switch = t
            if not self._adopt_ahead(x, t) and not self._switch(x, t):
                return self._fallback(x, t, FALLBACK_OUTSIDE, switched)
        q = self.active * self.dq
        D, D_rate = self._active_D(t)
        clf_at_x = self._clf_at(x, q)
        solve = self._prepare_qp(u_nom, clf_at_x[2], self.model.u_min, self.model.u_max)    # (18) for any beta
        found = self._enforce(x, q, D, D_rate, lambda: self._active_D(t + self.switch_period)[0], clf_at_x, solve)
        D_static = self.cache.at(self.active) if found is None and self.moving is not None else None
        if D_static is not None and (D, D_rate) != (D_static, 0.0):
            # No input meets the moving cubes' condition: keep the static cubes' (the paper's guarantee) and let
            # the nominal, which the planner routes out of the cubes' way, flee (docs/moving.md).  A planner routes
            # around only some robots (moving.robots): then (18) asks for the moving condition's Lg h u as far as the
            # box allows (the moving (18) itself when only its hold failed), a hair below the box's largest so that
            # a rounding error's sign in Lg h picks no input; any input meeting that meets the static (18) whenever
            # any input does, as the two differ in beta alone (docs/swarm.md).
            if self.moving.robots:
                a, u_min, u_max = clf_at_x[2], self.model.u_min, self.model.u_max
                top = max_constraint_value(a, u_min, u_max) - ROBOTS_SLACK * float(np.abs(a) @ (u_max - u_min))
                solve = floored(solve, min(self._condition(D, D_rate, clf_at_x)[0], top))
            found = self._enforce(x, q, D_static, 0.0, lambda: D_static, clf_at_x, solve)
            if found is not None:
                found = found[0], math.nan, MOVING_INFEASIBLE
        if found is None:
            return self._fallback(x, t, FALLBACK_INFEASIBLE, switched)
        u, residual, status = found
        return self._output(u, D - clf_at_x[0], status, switched, residual)

    def _clf_at(self, x, q):
        """(V(x - Tq), Lf V, Lg h = -Lg V, kappa sigma_h, (|dV/dv|, |dV/dp|)) at x for the CBF at q: the part of
        (18) that does not depend on D, shared (as is the QP's solve, for the same nominal and Lg h) when (18) is
        solved for the moving cubes' D and then the static one's."""
        Py = self.P @ (x - self.T @ q)
        noise = self.noise_margin * math.sqrt(float(Py ** 2 @ self.estimator.error_variance())) \
            if self.noise_margin else 0.0
        grad = (float(np.linalg.norm(Py[self.velocity_rows])), float(np.linalg.norm(Py[self.position_rows]))) \
            if self.disturbance_bound else (0.0, 0.0)
        drift = self.model.f(x) if self.estimator.disturbance is None else self.model.f(x) + self.estimator.disturbance
        return self.lattice.V_at(x, q), float(Py @ drift), -(Py @ self.model.g(x)), noise, grad

    def _condition(self, D, D_rate, clf_at_x):
        """(beta, h, h_robust, Lf) of (18), a'u >= beta, for h = D - V(x - Tq) (10) with dD/dt = D_rate."""
        V, LfV, _, noise, (dV_dv, _) = clf_at_x
        h = D - V                                                           # (10)
        Lf = D_rate - LfV                                                   # dD/dt: moving cubes (docs/moving.md)
        h_robust = h - noise if self.noise_margin else h
        return -self.gamma * h_robust - Lf + self.disturbance_bound * dV_dv, h, h_robust, Lf    # (18), |d| <= A

    def _enforce(self, x, q, D, D_rate, D_next, clf_at_x, solve):
        """(u, (18)'s residual, status) of (18) for h = D - V(x - Tq) (10) with dD/dt = D_rate, and of the hold with
        D_next() one switch period ahead; None when (18) or the hold leaves no input ('hold_limited' is the LQR
        law).  clf_at_x: _clf_at(x, q); solve(beta): (18) for the step's nominal and Lg h."""
        a, (dV_dv, dV_dp) = clf_at_x[2], clf_at_x[4]
        beta, h, h_robust, Lf = self._condition(D, D_rate, clf_at_x)
        A = self.disturbance_bound
        u, feasible = solve(beta)                                           # (18)
        if not feasible:
            return None
        status = OK
        if self.enforce_over_hold:
            dt = self.switch_period                                         # V's first-order drift under d
            drift = A * (dV_dv * dt + 0.5 * dV_dp * dt * dt)
            u, status = self._hold(x, q, h, h - h_robust, drift, solve, a, beta, u, D_next)
        if status == HOLD_LIMITED:
            if D_rate != 0.0:
                return None
            u = self._lqr_law(x, q)
        return u, float(a @ u + Lf + self.gamma * h), status               # (18)'s own residual

    def _hold(self, x, q, h, margin, drift, solve, a, beta, u, D_next):
        """Keep h_j - margin - drift >= (1 - gamma dt) (h - margin) at the model's state one switch period ahead
        under the held u (drift: what a bounded disturbance can take off h_j meanwhile), the integrated form of
        (18) (docs/safety.md), by tightening (18): along the hold d h_j / d(a'u) is dt to first order, so a
        deficit e asks for a'u larger by e / dt.  Returns (u, 'ok'); when no input in the box meets it, or
        HOLD_ITERATIONS tries do not, (None, 'hold_limited'): the caller then flies the CLF's LQR law toward
        q_j, clipped, the fallback of an infeasible (18), which makes V fall and so h rise (App. A)."""
        dt = self.switch_period
        D = D_next() - margin
        target = (1.0 - self.gamma * dt) * (h - margin)
        for tries in range(HOLD_ITERATIONS + 1):
            held = rk4_step(self.model, x, u, dt, self.estimator.disturbance)
            deficit = target - (D - drift - self.lattice.V_at(held, q))
            if deficit <= 0.0:
                return u, OK
            if tries == HOLD_ITERATIONS:
                break
            beta = max(beta, float(a @ u)) + deficit / dt
            u, feasible = solve(beta)
            if not feasible:
                break
        return None, HOLD_LIMITED

    def search_ahead(self):
        """The switch's search for the next step, run once this step's command is out (the node does so after
        publishing it: the lattice search leaves the odom -> command path).  At the last step's state and time it
        finds the argmax of h_q, as the switch would; the next step due to switch takes it (_adopt_ahead) instead
        of searching, when both it and the active q_j are checked there.  Safety does not rest on it: that step
        keeps whichever of the two has the larger h at its own state, and q_j's h_j is what (18) and the hold
        kept non-negative; only how permissive the filter is lags by one step (docs/speed.md)."""
        self._ahead = None
        if self._last_state is None or self.active is None:
            return
        t, x = self._last_state
        with np.errstate(all='ignore'):
            found = self._search(x, t)
        if found is not None:
            self._ahead = t, (self.active if found is KEEP else found)

    def _adopt_ahead(self, x, t):
        """Switch to search_ahead()'s point if its h at x is above the active's; False (the step then searches
        itself) when there is no active q or no search from the last two switch periods (nor one from a later
        time: the clock went back), or the active's h at x is negative or nan."""
        ahead, self._ahead = self._ahead, None
        if ahead is None or self.active is None or not 0.0 <= t - ahead[0] <= 2 * self.switch_period:
            return False
        h_active = self._h_of(self.active, x, t)
        if not h_active >= 0.0:
            return False
        if self._h_of(ahead[1], x, t) > h_active:
            self.active = ahead[1]
        return True

    def _switch(self, x, t):
        """j = argmax h_q(x) over the lattice points with V(x - Tq) < b and D(q) > 0 (_search); False if none."""
        found = self._search(x, t)
        if found is None:
            return False
        if found is not KEEP:
            self.active = found
        return True

    def _search(self, x, t):
        """The switch's lattice index, KEEP (the active q stays) or None (no point is a candidate).

        The active q stays when its h is still the larger: sampling at the switch period can
        carry V(x - Tq_j) just past b, and dropping q_j then would jump to a far lower h.
        """
        extent = self.lattice.extent(x)
        if extent is None:
            self.n_candidates = self.deferred = 0
            return None
        lo, hi = extent[:2]
        h_active = -np.inf
        if self.active is not None:
            D_active = self._active_D(t)[0]
            if D_active > 0:
                h_active = D_active - self.lattice.V_at(x, self.active * self.dq)
        # Without moving cubes (which lower D after the lookup), D only where a point can beat the active CBF and
        # the best found: bounded from the points computed, the argmax is exact and a cold step computes a fraction
        # of the box.  With them, the whole box, as the moving cubes' D is taken at the points that beat h_active.
        # Moving cubes too far to lower D in the box (other robots across the room) count as none.
        near = self.moving_margin.affects(self.moving, lo * self.dq, hi * self.dq, t)
        moving = self.moving if near else None
        lead = self._lead
        if moving is None and lead is not None and h_active > 0.0 and np.array_equal(lead.index, self.active) \
                and lead.keeps(x, lo, hi):
            self.searches_skipped += 1
            return KEEP
        self._lead = None
        values = self.lattice.values(*extent)
        inside = values < self.b
        deadline = time.perf_counter() + self.step_budget if self.step_budget else None
        D = self.cache.lookup(lo, hi, values, deadline, beat=h_active if moving is None else None)
        self.deferred = self.cache.left
        candidates = inside & (D > 0)                 # not the deferred or unneeded (nan) points
        self.n_candidates = int(np.count_nonzero(candidates))
        if self.n_candidates == 0:
            # No point is a candidate: keep the active only if it beats every point left uncomputed.
            return KEEP if not self.deferred and bool((inside & np.isnan(D)).any()) else None
        h = np.where(candidates, D - values, -np.inf)
        if moving is not None:
            # Moving cubes only lower D: the points whose static h is not above the active one's cannot win.
            D_moving = self.moving_margin.on_lattice(moving, lo, hi, self.dq, t, D, where=h > h_active)
            h = np.where(candidates & (D_moving > 0), D_moving - values, -np.inf)
        best = np.argmax(h)
        if h.flat[best] == -np.inf:                   # the moving cubes leave no candidate
            return None
        if h_active > -np.inf and h_active >= h.flat[best]:
            found = KEEP
        else:
            found = lo + np.array(np.unravel_index(best, h.shape))
        h_found = h_active if found is KEEP else h.flat[best]
        if moving is None and h_found > 0.0:
            self._lead = Lead(self.lattice.TtP, self.dq, x, self.active if found is KEEP else found, h_found,
                              self.cache.upper(lo, hi) - values - h_found, lo, hi)
        return found

    def _lqr_law(self, x, q):
        """clf.lqr_law toward q; with the disturbance observer on, about the hover input that also cancels the
        learnt d^ where the inputs reach the velocity states (least squares: the uav10's thrust, the planar
        rotors' sum).  About the model's own hover input, a robot short of thrust would sink in every fallback."""
        d = self.estimator.disturbance
        if d is None:
            return clf.lqr_law(self.model, self.K_lqr, x, q)
        G = self.model.g(x)[self.velocity_rows]
        return clf.lqr_law(self.model, self.K_lqr, x, q, self.model.u_eq - np.linalg.pinv(G) @ d[self.velocity_rows])

    def _fallback(self, x, t, status, switched):
        """The CLF's own LQR law toward the active q (or the lattice point nearest the state), clipped."""
        if self.active is None:
            self.active = np.rint(self.lattice.H_inv @ (self.lattice.TtP @ x) / self.dq).astype(int)
        q = self.active * self.dq
        u = self._lqr_law(x, q)
        h = self._active_D(t)[0] - self.lattice.V_at(x, q)
        return self._output(u, h, status, switched, math.nan)

    def _output(self, u, h, status, switched, residual):
        q = self.active * self.dq if self.active is not None else np.full(self.model.k, np.nan)
        return FilterOutput(u=u, h=float(h), q=q, status=status, n_candidates=self.n_candidates,
                            switched=switched, constraint_residual=residual, deferred=self.deferred)
