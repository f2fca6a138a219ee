"""The world-fixed q lattice (integer multiples of dq) inside the CLF ellipsoid V(x - Tq) < b, eq. (12), App. B."""
from dataclasses import dataclass

import numpy as np


@dataclass
class LatticeBox:
    """Integer lattice indices lo..hi (inclusive, (k,)) bounding the ellipsoid, and V over them."""

    lo: np.ndarray
    hi: np.ndarray
    values: np.ndarray   # V(x - T q) for q = index * dq, shape hi - lo + 1

    @property
    def shape(self):
        return tuple(self.hi - self.lo + 1)


class Lattice:
    """Lattice geometry for V(x) = 0.5 x'Px and embedding T (n, k) with step dq.

    App. B: H = T'PT (41), d = T'Px (42), c = x'Px (43); the q with
    V(x - Tq) <= b form the ellipsoid (q - q0)'H(q - q0) <= r^2 (46) with
    q0 = H^-1 d and r^2 = 2b - c + d'H^-1 d (45), whose half-extent along
    axis i is sqrt(r^2 (H^-1)_ii).
    """

    def __init__(self, P, T, b, dq):
        self.P, self.T, self.b, self.dq = P, T, float(b), float(dq)
        self.k = T.shape[1]
        self.H = T.T @ P @ T
        self.H_inv = np.linalg.inv(self.H)
        self.TtP = T.T @ P

    def box(self, x):
        """LatticeBox around the ellipsoid of x (n,), or None when r^2 <= 0 (outside every level set)."""
        d = self.TtP @ x
        c = float(x @ self.P @ x)
        q0 = self.H_inv @ d
        r2 = 2.0 * self.b - c + float(d @ q0)
        if not r2 > 0.0:
            return None
        half = np.sqrt(r2 * np.diag(self.H_inv))
        lo = np.ceil((q0 - half) / self.dq).astype(int)
        hi = np.floor((q0 + half) / self.dq).astype(int)
        if np.any(hi < lo):
            return None
        return LatticeBox(lo, hi, self.values(lo, hi, c, d))

    def values(self, lo, hi, c, d):
        """V(x - Tq) = 0.5 (c - 2 d'q + q'Hq), eq. (40), on the lattice lo..hi, by broadcasting per axis."""
        k = self.k
        axes = [np.arange(lo[i], hi[i] + 1) * self.dq for i in range(k)]

        def along(i, *dims):        # reshape a 1-D or 2-D term onto the k-D lattice axes `dims`
            shape = [1] * k
            for dim in dims:
                shape[dim] = len(axes[dim])
            return i.reshape(shape)

        V = 0.5 * c
        for i in range(k):
            V = V + along((0.5 * self.H[i, i] * axes[i] - d[i]) * axes[i], i)
        for i in range(k):
            for j in range(i + 1, k):
                V = V + along(self.H[i, j] * np.multiply.outer(axes[i], axes[j]), i, j)
        return V

    def V_at(self, x, q):
        """V(x - Tq) for one q (k,), eq. (10)."""
        y = x - self.T @ q
        return 0.5 * float(y @ self.P @ y)
