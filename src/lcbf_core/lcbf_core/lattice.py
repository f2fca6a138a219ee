"""The world-fixed q lattice (integer multiples of dq) inside the CLF ellipsoid V(x - Tq) < b, eq. (12), App. B."""
from dataclasses import dataclass

import numpy as np


@dataclass
class LatticeBox:
    """Integer lattice indices lo..hi (inclusive, (k,)) bounding the ellipsoid, and V over them."""

    lo: np.ndarray
    hi: np.ndarray
    values: np.ndarray   # V(x - T q) for q = index * dq, shape hi - lo + 1


class Lattice:
    """Lattice geometry for V(x) = 0.5 x'Px and embedding T (n, k) with step dq.

    App. B: H = T'PT (41), d = T'Px (42), c = x'Px (43); the q with
    V(x - Tq) <= b form the ellipsoid (q - q0)'H(q - q0) <= r^2 (46) with
    q0 = H^-1 d and r^2 = 2b - c + d'H^-1 d (45), whose half-extent along
    axis i is sqrt(r^2 (H^-1)_ii).

    Computed as the paper writes it, c - d'H^-1 d cancels two numbers of the size of |x|^2: at a
    position of 1e12 m, r^2 came out near 2^30 and asked for a 437 GiB box.  With y0 = x - T q0 the
    same quantities are c - d'H^-1 d = y0'P y0 (T'P y0 = 0) and, eq. (40) expanded about q0,
    V(x - Tq) = 0.5 y0'P y0 + 0.5 (q - q0)'H(q - q0), which cancel nothing.
    """

    def __init__(self, P, T, b, dq):
        self.P, self.T, self.b, self.dq = P, T, float(b), float(dq)
        self.k = T.shape[1]
        self.H = T.T @ P @ T
        self.H_inv = np.linalg.inv(self.H)
        self.TtP = T.T @ P
        self.H_inv_diag = np.diag(self.H_inv).copy()
        # The pairs of axes that H couples.  The decoupled models' H has off-diagonal terms of ~1e-16 of its
        # diagonal (the Riccati solution's rounding): leaving those out of values changes V by as little.
        scale = np.sqrt(np.outer(np.diag(self.H), np.diag(self.H)))
        self.coupled = [(i, j) for i in range(self.k) for j in range(i + 1, self.k)
                        if abs(self.H[i, j]) > 1e-12 * scale[i, j]]

    def box(self, x):
        """LatticeBox around the ellipsoid of x (n,), or None when r^2 <= 0 (outside every level set) or the
        position is too far out for the lattice."""
        extent = self.extent(x)
        return None if extent is None else LatticeBox(extent[0], extent[1], self.values(*extent))

    def extent(self, x):
        """(lo, hi, q0, v0) of box(x) without V over it: v0 = min over q of 2 V(x - Tq); None as box()."""
        q0 = self.H_inv @ (self.TtP @ x)
        if not np.abs(q0).max() < self.dq * 2.0 ** 50:
            return None                                  # beyond ~1e14 m a double cannot resolve the lattice
        y0 = x - self.T @ q0
        v0 = float(y0 @ self.P @ y0)                     # = c - d'H^-1 d, the min of 2 V(x - Tq) over q
        r2 = 2.0 * self.b - v0                           # (45)
        if not r2 > 0.0:
            return None
        half = np.sqrt(r2 * self.H_inv_diag)
        lo = np.ceil((q0 - half) / self.dq).astype(int)
        hi = np.floor((q0 + half) / self.dq).astype(int)
        if (hi < lo).any():
            return None
        return lo, hi, q0, v0

    def values(self, lo, hi, q0, v0):
        """V(x - Tq) = 0.5 v0 + 0.5 (q - q0)'H(q - q0), eq. (40) about q0, on the lattice lo..hi: one term per
        axis and one per coupled pair of axes, broadcast onto the box."""
        k = self.k
        axes = [np.arange(lo[i], hi[i] + 1) * self.dq - q0[i] for i in range(k)]
        V = 0.5 * v0 + 0.5 * self.H[0, 0] * axes[0] ** 2
        for i in range(1, k):
            V = np.add.outer(V, 0.5 * self.H[i, i] * axes[i] ** 2)
        for i, j in self.coupled:
            shape = [1] * k
            shape[i], shape[j] = len(axes[i]), len(axes[j])
            V = V + (self.H[i, j] * np.multiply.outer(axes[i], axes[j])).reshape(shape)
        return V

    def V_at(self, x, q):
        """V(x - Tq) for one q (k,), eq. (10)."""
        y = x - self.T @ q
        return 0.5 * float(y @ self.P @ y)
