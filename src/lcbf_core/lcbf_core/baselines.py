"""Comparison filters of Fig. 3, for the planar two-rotor (19).

cbf_qp: the baseline CBF-QP [24] (Ames et al., ECC 2019) on the distance to
    each nearby cube, h_i = |p - c_i|^2 - r^2 with c_i the cube's nearest point.
    Position has relative degree 2 (through the collective thrust along the
    body axis), so the constraint is the exponential CBF [26] (Nguyen and
    Sreenath, ACC 2016): h_i'' + 2 lam h_i' + lam^2 h_i >= 0, one row per cube
    within `sensing_range`, solved by proxsuite.
apf_cbf_qp: the same QP after an artificial potential field reshapes the
    nominal (our reading of [29], which the paper does not spell out; after
    Singletary et al., IROS 2021): a repulsive acceleration from cubes within
    `apf_range`, mapped to a collective-thrust change and a tilting torque.

When the QP is infeasible both return the hover input with status
'fallback_infeasible'.  Neither has the Lyapunov filter's convergence: they
stay safe but can stall behind obstacles, which is what Fig. 3 shows.
"""
import math

import numpy as np

from .filter import FALLBACK_INFEASIBLE, OK, FilterOutput
from .qp import ProxsuiteQP


class DistanceECBF:
    """Baseline exponential CBF-QP on the distances to nearby cubes (planar two-rotor only)."""

    def __init__(self, model, world, robot_radius=0.2, decay=2.0, sensing_range=4.0):
        if model.name != 'planar_two_rotor':
            raise ValueError(f'the baselines are for planar_two_rotor, got {model.name!r}')
        self.model, self.world = model, world
        self.robot_radius, self.decay, self.sensing_range = robot_radius, decay, sensing_range
        self.gravity = model.params['gravity']
        self._qp = ProxsuiteQP(2, eps=1e-9)

    def shape_nominal(self, x, u_nom):
        return u_nom

    def step(self, t, x, u_nom, stamp=None):
        """stamp is accepted for the interface and ignored: the baselines do not compensate delay."""
        u_nom = self.shape_nominal(x, np.asarray(u_nom, float))
        p, v, theta = x[[0, 2]], x[[1, 3]], x[4]
        _, points, dist = self.world.nearest_points(p, self.sensing_range)
        if len(dist) == 0:
            u = np.clip(u_nom, self.model.u_min, self.model.u_max)
            return FilterOutput(u, math.inf, np.full(2, np.nan), OK, 0, False, math.nan)
        d = p - points                                        # (J, 2)
        h = np.einsum('ji,ji->j', d, d) - self.robot_radius ** 2
        h_dot = 2 * d @ v
        body = np.array([math.sin(theta), math.cos(theta)])   # thrust direction
        lam = self.decay
        # h'' = 2 v.v + 2 d.(T body - g e_y), T = f1 + f2: rows a_j (f1 + f2) >= beta_j
        rows = np.outer(2 * d @ body, np.ones(2))
        beta = -2 * (v @ v) + 2 * self.gravity * d[:, 1] - 2 * lam * h_dot - lam ** 2 * h
        u, solved = self._qp.solve(u_nom, rows, beta, self.model.u_min, self.model.u_max)
        residual = float(np.min(rows @ u - beta))
        if not solved or residual < -1e-6:
            return FilterOutput(self.model.u_eq.copy(), float(h.min()), np.full(2, np.nan),
                                FALLBACK_INFEASIBLE, len(h), False, residual)
        return FilterOutput(u, float(h.min()), np.full(2, np.nan), OK, len(h), False, residual)


class ApfECBF(DistanceECBF):
    """The baseline ECBF-QP with the nominal reshaped by an artificial potential field."""

    def __init__(self, model, world, robot_radius=0.2, decay=2.0, sensing_range=4.0,
                 apf_gain=2.0, apf_range=2.0, tilt_gain=1.0):
        super().__init__(model, world, robot_radius, decay, sensing_range)
        self.apf_gain, self.apf_range, self.tilt_gain = apf_gain, apf_range, tilt_gain

    def shape_nominal(self, x, u_nom):
        p, theta = x[[0, 2]], x[4]
        _, points, dist = self.world.nearest_points(p, self.apf_range + self.robot_radius)
        rho = np.maximum(dist - self.robot_radius, 1e-3)
        if len(rho) == 0:
            return u_nom
        n = (p - points) / np.maximum(dist, 1e-9)[:, None]
        # Khatib's repulsion: gain (1/rho - 1/rho0) / rho^2 along the outward normal.
        a_rep = (self.apf_gain * (1 / rho - 1 / self.apf_range) / rho ** 2)[:, None] * n
        a_rep = a_rep.sum(axis=0)
        body = np.array([math.sin(theta), math.cos(theta)])
        thrust = a_rep @ body                                   # along the body axis
        torque = self.tilt_gain * (body[1] * a_rep[0] - body[0] * a_rep[1])   # tilt toward a_rep
        return u_nom + np.array([thrust + torque, thrust - torque]) / 2
