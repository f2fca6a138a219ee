"""Certificate of the level bound b, eq. (9): F(b) < 0, by branch and bound as section II.B of the paper asks.

With V(x) = 0.5 x'Px (x the deviation from hover), b is certified when every state of the shell
eps b <= V(x) <= b has an input u in the box with

    dV/dx (f(x) + g(x) u) <= -beta V(x)                       (8), with beta(V) = beta V.

Boxes cover the ellipsoid V <= b; boxes wholly outside it or inside the core V < eps b are dropped (V is
convex: its tangent plane at a point near its least value on the box bounds it below there, least_on_box;
the centre's tangent plane plus the quadratic term's largest value bounds it above).  If a box's centre has
no input meeting (8), b is refuted with the centre as the counter-example.  Else the box is proven by either
of two bounds, or split in two across its widest side (relative to the ellipsoid's extent):
- two inputs held over the whole box, the one that decreases V most at its centre (a corner of the input
  box, the decrease being linear in u) and the LQR law's there, u_eq - R^-1 g' P x clipped to the box, and
  for each a sound upper bound of the decrease over the box (interval arithmetic on the model's own f_box
  and g_box, interval.py), at or below -beta V;
- for a model whose closed loop under a linear law splits into an exact linear part and a remainder
  (Model.linear_split), where the LQR law u_eq - K x stays inside the input box over the whole box, the
  closed loop itself: dV/dt + beta V = -0.5 x'Wx + (P x)'r(x) with W = -(P (A - G K) + (A - G K)'P) - beta P
  (G = g(0)) positive semi-definite, the concave quadratic bounded by least_on_box and the remainder r,
  second order in x, by interval arithmetic.  Where the law is unsaturated this costs a few boxes, not the
  (1/size)^n that bounds first order in the box's size need near the surface where the best corner flips.

The core: for a model whose f is linear in x and g constant (velocity_setpoint, tello_translational, the
uav10's vertical axis), the shell implies the core (at s x, 0 < s < 1, the input u_eq + s (u - u_eq) is in the
box and every term scales by s^2), so the certificate covers all of 0 < V <= b; for the others (uav10's tilt
axes, planar_two_rotor) the core, a ball of sqrt(eps) of the ellipsoid's size, is left to the
linearisation, where the LQR law decreases V.

A model's independent blocks (its axes, Model.blocks) are certified one at a time when P does not couple
them: V and its decrease are sums over the blocks, so (9) on every block's own ellipsoid V_B <= b holds if
and only if it holds on the whole (a state with one block alone non-zero is in both).
"""
import heapq
import itertools
import time
from typing import NamedTuple, Optional

import numpy as np

from . import interval

BETA = 0.01         # (1/s) the decrease asked for: dV/dt <= -BETA V
CORE = 1e-4         # eps: the core V < eps b is left out of the boxes (see the module's docstring)
MAX_BOXES = 200_000
DESCENT_STEPS = 20  # projected-gradient steps of least_on_box toward the minimiser


def least_on_box(M, lo, hi, lam_min, lam_max):
    """A sound lower bound of 0.5 x'Mx (M symmetric positive semi-definite, eigenvalues lam_min..lam_max) over the
    box [lo, hi]: the tangent plane at a point x* of the box is below the convex form everywhere, and its least
    value on the box is exact; x* is DESCENT_STEPS projected-gradient steps from the box's point nearest the
    origin, so the bound nears the least value itself (the tangent plane at the centre alone, first order in the
    box's size below it, left most boxes at the ellipsoid's surface undecided).  Never below that plane's bound,
    nor below 0.5 lam_min |nearest|^2, nor below 0; each bound less a rounding slack, as they are tight to the
    last bits (0 is exact)."""
    nearest = np.clip(0.0, lo, hi)
    x = nearest
    if lam_max > 0:
        for _ in range(DESCENT_STEPS):
            x = np.clip(x - (M @ x) / lam_max, lo, hi)
    best = 0.5 * max(lam_min, 0.0) * nearest @ nearest
    for point in (x, 0.5 * (lo + hi)):
        grad = M @ point
        best = max(best, 0.5 * point @ M @ point + np.sum(np.minimum(grad * (lo - point), grad * (hi - point))))
    reach = np.maximum(np.abs(lo), np.abs(hi))
    return max(0.0, best - 16 * len(reach) * np.finfo(float).eps * max(lam_max, 0.0) * (reach @ reach))


class Certificate(NamedTuple):
    verdict: str                    # 'certified', 'refuted' or 'undecided'
    b: float
    beta: float
    boxes: int                      # boxes examined, over all blocks
    seconds: float
    counterexample: Optional[np.ndarray] = None   # (n,) a state with V <= b and no input meeting (8)
    decrease: Optional[float] = None              # min over u of dV/dt + beta V there (> 0)


def blocks(model, P):
    """The model's blocks as (state indices, input indices), or the whole model as one when P couples them."""
    if not model.blocks:
        return [(tuple(range(model.n)), tuple(range(model.m)))]
    inside = np.zeros_like(P, dtype=bool)
    for states, _ in model.blocks:
        inside[np.ix_(states, states)] = True
    if np.max(np.abs(P[~inside]), initial=0.0) > 1e-12 * np.max(np.abs(P)):
        return [(tuple(range(model.n)), tuple(range(model.m)))]
    return [(tuple(s), tuple(i)) for s, i in model.blocks]


class _Block:
    """One block's V_B, its point decrease and its box bound."""

    def __init__(self, model, P, states, inputs, R_inv, beta=BETA):
        self.model, self.S, self.I = model, list(states), list(inputs)
        self.P = P[np.ix_(self.S, self.S)]
        self.R_inv = R_inv[np.ix_(self.I, self.I)]
        self.absP = np.abs(self.P)
        self.P_eig = np.linalg.eigvalsh(self.P)[[0, -1]]
        self.u_min, self.u_max = model.u_min[self.I], model.u_max[self.I]
        self.law = None
        if model.linear_split is not None:
            A, self.remainder_box = model.linear_split
            G = model.g(np.zeros(model.n))[np.ix_(self.S, self.I)]
            K = self.R_inv @ G.T @ self.P                     # the law's gain, u = u_eq - K x
            self.K_full = np.zeros((model.m, model.n))
            self.K_full[np.ix_(self.I, self.S)] = K
            closed = A[np.ix_(self.S, self.S)] - G @ K
            W = -(self.P @ closed + closed.T @ self.P) - beta * self.P
            lam = np.linalg.eigvalsh(W)[[0, -1]]
            if lam[0] >= 0:               # else -0.5 x'Wx is not concave: no bound from the law
                self.law = K, W, lam

    def law_bound(self, c, half):
        """A sound upper bound of dV_B/dt + beta V_B under the LQR law over the box c +- half, or None where
        the law leaves the input box somewhere in it (or the model gives no linear split, or W is indefinite)."""
        if self.law is None:
            return None
        K, W, lam = self.law
        ulo, uhi = interval.linear(-K, c - half, c + half)
        u_eq = self.model.u_eq[self.I]
        if np.any(u_eq + ulo < self.u_min) or np.any(u_eq + uhi > self.u_max):
            return None
        quadratic = -least_on_box(W, c - half, c + half, *lam)
        rlo, rhi = self.remainder_box(self.full(c - half), self.full(c + half), self.K_full)
        gradlo, gradhi = interval.linear(self.P, c - half, c + half)
        with np.errstate(invalid='ignore'):
            rest = float(interval.times(gradlo, gradhi, rlo[self.S], rhi[self.S])[1].sum())
        return quadratic + (rest if rest == rest else np.inf)

    def full(self, x_block):
        x = np.zeros(self.model.n)
        x[self.S] = x_block
        return x

    def V(self, x):
        return 0.5 * x @ self.P @ x

    def inputs_at(self, x):
        """At x: the input of the box that decreases V_B most, that decrease (dV_B/dt), and the LQR law's input."""
        full = self.full(x)
        grad = self.P @ x
        G = self.model.g(full)[np.ix_(self.S, self.I)]
        lg = grad @ G
        u = np.where(lg > 0, self.u_min, self.u_max)
        law = np.clip(self.model.u_eq[self.I] - self.R_inv @ lg, self.u_min, self.u_max)
        return u, float(grad @ (self.model.f(full)[self.S] + G @ u)), law

    def V_range(self, c, half):
        """Bounds of V_B over the box c +- half (V convex: least_on_box below, the centre's tangent plane plus the
        quadratic term above)."""
        Vc, slope = self.V(c), np.abs(self.P @ c) @ half
        return least_on_box(self.P, c - half, c + half, *self.P_eig), Vc + slope + 0.5 * half @ self.absP @ half

    def decrease_bound(self, lo, hi, u):
        """A sound upper bound of dV_B/dt = (P x)'(f(x) + g(x) u) over x in [lo, hi], u fixed."""
        flo, fhi = self.model.f_box(self.full(lo), self.full(hi))
        glo, ghi = self.model.g_box(self.full(lo), self.full(hi))
        dlo, dhi = interval.matvec(glo[np.ix_(self.S, self.I)], ghi[np.ix_(self.S, self.I)], u, u)
        Flo, Fhi = flo[self.S] + dlo, fhi[self.S] + dhi
        gradlo, gradhi = interval.linear(self.P, lo, hi)
        with np.errstate(invalid='ignore'):                  # inf * 0 (tan near pi/2): nan, never proven
            bound = float(interval.times(gradlo, gradhi, Flo, Fhi)[1].sum())
        return bound if bound == bound else np.inf


def _certify_block(block, b, beta, core, budget):
    """('certified' | 'refuted' | 'undecided', boxes, counter-example of the block or None, its decrease)."""
    extent = np.sqrt(2 * b * np.diag(np.linalg.inv(block.P)))     # the ellipsoid's bounding box
    order = itertools.count()
    heap = [(0.0, next(order), np.zeros_like(extent), extent)]
    boxes = 0
    while heap:
        if boxes >= budget:
            return 'undecided', boxes, None, None
        _, _, c, half = heapq.heappop(heap)
        boxes += 1
        V_lo, V_hi = block.V_range(c, half)
        if V_lo > b or V_hi < core * b:
            continue
        u, at_centre, law = block.inputs_at(c)
        Vc = block.V(c)
        if core * b <= Vc <= b and at_centre + beta * Vc > 0:
            return 'refuted', boxes, c, at_centre + beta * Vc
        proven = block.law_bound(c, half)
        if proven is not None and proven <= 0:
            continue
        bound = min(block.decrease_bound(c - half, c + half, u),
                    block.decrease_bound(c - half, c + half, law)) + beta * min(V_hi, b)
        if bound <= 0:
            continue
        axis = int(np.argmax(half / extent))
        half = half.copy()
        half[axis] /= 2
        for sign in (-1, 1):
            child = c.copy()
            child[axis] += sign * half[axis]
            heapq.heappush(heap, (-bound, next(order), child, half))
    return 'certified', boxes, None, None


def certify(model, P, b, R=None, beta=BETA, core=CORE, budget=MAX_BOXES) -> Certificate:
    """The verdict of (9) at b for V = 0.5 x'Px, block by block (R: the LQR's input weight, for its law's
    input; identity if None); budget: boxes per block before 'undecided'."""
    if model.f_box is None or model.g_box is None:
        raise ValueError(f'{model.name} has no f_box/g_box: b cannot be certified')
    P = np.asarray(P, float)
    R_inv = np.linalg.inv(np.eye(model.m) if R is None else np.asarray(R, float))
    t0 = time.perf_counter()
    total, verdict = 0, 'certified'
    for states, inputs in blocks(model, P):
        block = _Block(model, P, states, inputs, R_inv, beta)
        result, boxes, x, decrease = _certify_block(block, float(b), beta, core, budget)
        total += boxes
        if result == 'refuted':
            return Certificate('refuted', b, beta, total, time.perf_counter() - t0, block.full(x), decrease)
        if result == 'undecided':
            verdict = 'undecided'
    return Certificate(verdict, b, beta, total, time.perf_counter() - t0)


def largest_b(model, P, b_max, R=None, beta=BETA, core=CORE, budget=MAX_BOXES, steps=8):
    """The largest b in (0, b_max] certified, by bisection (steps halvings), and its Certificate; (0.0, None)
    if none of the b tried was."""
    lo, best = 0.0, None
    hi = float(b_max)
    cert = certify(model, P, hi, R, beta, core, budget)
    if cert.verdict == 'certified':
        return hi, cert
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        cert = certify(model, P, mid, R, beta, core, budget)
        if cert.verdict == 'certified':
            lo, best = mid, cert
        else:
            hi = mid
    return lo, best


def state_text(names, values):
    """A state by name, 'px 0.1, vx -2.5, ...'."""
    return ', '.join(f'{name} {v:.4g}' for name, v in zip(names, values))


def describe(model, cert):
    """The verdict in a line, and for a refuted b the counter-example state by name."""
    line = (f'{model.name}: b = {cert.b:g}: {cert.verdict} (dV/dt <= -{cert.beta:g} V on {CORE:g} b <= V <= b; '
            f'{cert.boxes} boxes, {cert.seconds:.1f} s)')
    if cert.verdict == 'refuted':
        state = state_text(model.state_names, cert.counterexample)
        line += (f'\n  at x = [{state}] no input in the box gives dV/dt <= -beta V '
                 f'(min over the box of dV/dt + beta V = {cert.decrease:.4g})')
    return line
