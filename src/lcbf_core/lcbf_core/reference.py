"""A straightforward implementation of Algorithm 1, the slow and obvious reference.

Every call: enumerate the lattice candidates (12) by brute force over the
App. B box, compute D(q) (11) for each from all obstacles, take the argmax of
h_q(x) (10), and solve the QP (18).  No cache, no spatial index.  The tests
compare the fast filter against it; `make bench` times it as the baseline.
"""
import itertools

import numpy as np

from . import clf
from .margin import BoxMargin
from .qp import solve_closed_form


def candidates(x, P, T, b, dq, world, robot_radius, eps, margin=None):
    """(q (C, k), D (C,), V (C,)) for every lattice q with V(x - Tq) < b and D(q) > 0."""
    margin = margin or BoxMargin(clf.schur_complement(P, T))
    H = T.T @ P @ T
    q0 = np.linalg.solve(H, T.T @ P @ x)
    r2 = 2 * b - x @ P @ x + (T.T @ P @ x) @ q0
    if r2 <= 0:
        return np.zeros((0, T.shape[1])), np.zeros(0), np.zeros(0)
    half = np.sqrt(r2 * np.diag(np.linalg.inv(H)))
    ranges = [range(int(np.floor((c - h) / dq)) - 1, int(np.ceil((c + h) / dq)) + 2) for c, h in zip(q0, half)]
    qs, Ds, Vs = [], [], []
    for index in itertools.product(*ranges):
        q = np.array(index) * dq
        y = x - T @ q
        V = 0.5 * y @ P @ y
        if not V < b:
            continue
        if len(world):
            m = margin(world.centers - q, world.sizes / 2 + robot_radius).min()
        else:
            m = np.inf
        D = min(b, m) - eps
        if D > 0:
            qs.append(q)
            Ds.append(D)
            Vs.append(V)
    return np.array(qs).reshape(-1, T.shape[1]), np.array(Ds), np.array(Vs)


class ReferenceFilter:
    """Algorithm 1 recomputed from scratch at every step (switching every call)."""

    def __init__(self, model, P, world, b=1.5, dq=0.2, robot_radius=0.2, gamma=1.0, eps=1e-3):
        self.model, self.P, self.world = model, np.asarray(P, float), world
        self.b, self.dq, self.robot_radius, self.gamma, self.eps = b, dq, robot_radius, gamma, eps
        self.T = model.T
        self.margin = BoxMargin(clf.schur_complement(self.P, self.T))

    def step(self, x, u_nom):
        """(u, q, h, n_candidates, feasible); u is None when there is no candidate."""
        qs, Ds, Vs = candidates(x, self.P, self.T, self.b, self.dq, self.world, self.robot_radius,
                                self.eps, self.margin)
        if len(qs) == 0:
            return None, None, None, 0, False
        j = int(np.argmax(Ds - Vs))
        q, h = qs[j], Ds[j] - Vs[j]
        Py = self.P @ (x - self.T @ q)
        a = -(Py @ self.model.g(x))
        beta = -self.gamma * h + float(Py @ self.model.f(x))
        u, feasible = solve_closed_form(np.asarray(u_nom, float), a, beta, self.model.u_min, self.model.u_max)
        return u, q, h, len(qs), feasible
