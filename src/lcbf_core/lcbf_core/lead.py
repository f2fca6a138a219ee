"""The switch's argmax carried from one lattice search to the states after it (docs/speed.md).

While D(q) stays the same (no map change, no moving cube near), (10) makes the difference of two shifted CBFs
affine in the state: h_q(x) - h_c(x) = h_q(x_s) - h_c(x_s) + (x - x_s)'PT(q - q_c).  From one search at x_s, whether
its argmax c is still the argmax at a later x is then known exactly for the few points that were ahead at x_s
(h_q(x_s) > 0), and bounded for every other point, without V or D over the box again.
"""
import numpy as np

TOLERANCE = 1e-9      # of h: c is kept only while every other point is certain to be more than this below it


class Lead:
    """How the point c that a search found at x_s ranks against the lattice there.

    TtP (k, n): T'P; dq: the lattice step; x: x_s; index (k,): c's lattice index; h: h_c(x_s) > 0; behind: the
    search's box (lo..hi) of h_q(x_s) - h_c(x_s), an upper bound where D was bounded, not computed.
    Kept: the points of the box with h_q(x_s) > 0 (c aside), their h_q(x_s) - h_c(x_s) and q - q_c (indices).
    Every other point has h_q(x_s) <= 0, those outside the box too (V(x_s - Tq) > b > D(q)).
    """

    def __init__(self, TtP, dq, x, index, h, behind, lo, hi):
        self.TtP, self.dq, self.x, self.index, self.h = TtP, dq, x.copy(), index.copy(), float(h)
        self.lo, self.hi = lo.copy(), hi.copy()
        ahead = behind > -self.h
        ahead[tuple(index - lo)] = False               # c is in the box: h_c(x_s) > 0 puts V(x_s - Tq_c) < b
        self.behind = behind[ahead]
        self.offsets = np.argwhere(ahead) + (lo - index)

    def keeps(self, x, lo, hi):
        """Whether c still has the largest h_q at state x (its lattice box lo..hi), as a search would find: True only
        when every other point is certain to be more than TOLERANCE below it."""
        w = self.dq * (self.TtP @ (x - self.x))
        # Every point not kept: h_q(x) - h_c(x) <= -h_c(x_s) + the most w . (q - q_c) over the box around both boxes
        # (a point outside both has V(x - Tq) > b, so h_q(x) < 0, and the caller's h_c(x) > 0).
        ends = np.where(w > 0, np.maximum(self.hi, hi), np.minimum(self.lo, lo)) - self.index
        if not float(w @ ends) - self.h < -TOLERANCE:
            return False
        return not len(self.behind) or float((self.behind + self.offsets @ w).max()) < -TOLERANCE   # exactly (10)
