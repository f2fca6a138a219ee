"""Sound safety margins m(dq), the lower bound on V over a colliding position used by D(q), eq. (11).

m(dq) = min 0.5 z'Mz over the box |z_i - dq_i| <= half_width, with M the
Schur complement (26) and half_width = d_obs / 2 + r, eq. (13).  The paper's
closed form (16) is that minimum only when M is diagonal; for a coupled M it
can exceed the minimum (algorithm-notes.md, "Errata"), which would put the
obstacle inside the safe set.  So the general case is solved exactly as a
box-constrained QP in k <= 3 variables by enumerating its 3^k active sets.
"""
import itertools

import numpy as np

from .clf import check_spd

# Off-diagonal size (relative to sqrt(Mii Mjj)) under which M counts as diagonal.
DIAGONAL_TOLERANCE = 1e-12


class BoxMargin:
    """Exact m(dq) for one M (k, k); precomputes the 3^k active-set solutions.

    Each coordinate of the minimiser z is either free, at its lower bound or at
    its upper bound.  For a pattern with free set F and bound set B,
    z_F = -M_FF^-1 M_FB z_B (stationarity on the face).  The convex minimum is
    the smallest value among the patterns whose z lies in the box, so
    enumerating them all is exact, not a heuristic.
    """

    def __init__(self, M):
        self.M = check_spd(M, 'M')
        self.k = self.M.shape[0]
        d = np.sqrt(np.diag(self.M))
        off = np.abs(self.M - np.diag(np.diag(self.M))) / np.outer(d, d)
        self.coupling = float(off.max()) if self.k > 1 else 0.0
        self.is_diagonal = self.coupling <= DIAGONAL_TOLERANCE
        self.scale = np.diag(self.M) * (1.0 - self.k * self.coupling)      # the closed form's weights
        maps, upper = [], []
        for pattern in itertools.product((0, 1, 2), repeat=self.k):   # 0 free, 1 lower, 2 upper
            free = [i for i, p in enumerate(pattern) if p == 0]
            bound = [i for i, p in enumerate(pattern) if p != 0]
            A = np.zeros((self.k, self.k))
            A[bound, bound] = 1.0
            if free and bound:
                A[np.ix_(free, bound)] = -np.linalg.solve(self.M[np.ix_(free, free)],
                                                          self.M[np.ix_(free, bound)])
            maps.append(A)
            upper.append([p == 2 for p in pattern])
        self._maps = np.array(maps)                  # (S, k, k): z = A_s c_s
        self._upper = np.array(upper)                # (S, k): which bound c_s takes
        # m(dq) >= 0.5 lam |gap|^2: lam = lambda_min(M) for the exact margin, and for the closed form of a
        # diagonal M no more than its scaled least diagonal entry.  It bounds which cubes can matter.
        self.lam = float(np.linalg.eigvalsh(self.M)[0])
        if self.is_diagonal:
            self.lam = min(self.lam, (1.0 - self.k * self.coupling) * float(np.diag(self.M).min()))
        self._wall_weights = np.tile(np.diag(np.linalg.inv(self.M)), 2)         # (M^-1)_ii per face, for walls()

    def __call__(self, delta_q, half_width):
        """m(dq) (K,) for dq (K, k) and half_width float or (K,)."""
        return self.with_gradient(delta_q, half_width)[0]

    def with_gradient(self, delta_q, half_width):
        """(m(dq) (K,), its gradient dm/d(dq) (K, k)).  Moving the box by d moves its minimiser z by d
        (the same face stays active), so the gradient is Mz (envelope theorem); for the closed form it
        is (1 - k c) diag(M) p sign(dq).  It moves a cube's margin: dD/dt = grad . v (docs/moving.md)."""
        dq = np.atleast_2d(np.asarray(delta_q, dtype=float))
        if dq.shape[1] != self.k:
            raise ValueError(f'delta_q must be (K, {self.k}), got shape {dq.shape}')
        hw = np.asarray(half_width, dtype=float)
        hw = (np.full(len(dq), float(hw)) if hw.ndim == 0 else hw)[:, None]
        if self.is_diagonal:
            p = np.maximum(np.abs(dq) - hw, 0.0)
            return 0.5 * (p * p) @ self.scale, self.scale * p * np.sign(dq)              # closed_form, from p
        lo, hi = dq - hw, dq + hw
        c = np.where(self._upper[None], hi[:, None, :], lo[:, None, :])        # (K, S, k)
        z = np.einsum('sij,ksj->ksi', self._maps, c)
        tol = 1e-12 * (1.0 + np.abs(dq).max(axis=1) + hw[:, 0])[:, None, None]
        inside = np.all((z >= lo[:, None] - tol) & (z <= hi[:, None] + tol), axis=2)
        z = np.clip(z, lo[:, None], hi[:, None])    # keeps every candidate a point of the box
        value = np.where(inside, 0.5 * np.einsum('ksi,ij,ksj->ks', z, self.M, z), np.inf)
        best = value.argmin(axis=1)
        rows = np.arange(len(dq))
        return value[rows, best], z[rows, best] @ self.M

    def closed_form(self, dq, hw):
        """Eq. (13) and (16): p_i = max(|dq_i| - d, 0), m = 0.5 p'Mp, exact for diagonal M.

        With off-diagonal terms up to c = self.coupling (relative), z'Mz >= (1 - k c) z'diag(M)z,
        so scaling by (1 - k c) keeps it a lower bound.
        """
        p = np.maximum(np.abs(dq) - hw, 0.0)
        return 0.5 * (p * p) @ self.scale

    def walls(self, q, lo, hi, radius):
        """m over the bounds as walls (K,): the least 0.5 z'Mz that puts a robot of `radius` at q (K, k) + z
        on or past a face of the box lo..hi (docs/safety.md).  For the face x_i >= lo_i + r the distance is
        d = q_i - lo_i - r, and min 0.5 z'Mz over z_i <= -d is 0.5 d^2 / (M^-1)_ii; 0 where d <= 0 (q itself
        is too close to the face)."""
        q = np.atleast_2d(np.asarray(q, float))
        d = np.concatenate([q - (np.asarray(lo) + radius), (np.asarray(hi) - radius) - q], axis=1)     # (K, 2k)
        return np.where(d > 0, 0.5 * d ** 2 / self._wall_weights, 0.0).min(axis=1)


def safety_margin(delta_q, M, half_width):
    """m(dq), eq. (11)/(16) made sound: exact min of 0.5 z'Mz over |z - dq|_inf <= half_width.

    delta_q (K, k), M (k, k) SPD, half_width float or (K,); returns (K,).
    """
    return BoxMargin(M)(delta_q, half_width)
