"""Interval arithmetic on boxes (lo, hi) of numpy arrays: the sound enclosures that the models' f_box and g_box
are built of, for the reachable sets of reach.py.  Every function returns a box that contains the image of its
input box (the tests check each against dense sampling); none is tight in general."""
import numpy as np


def linear(A, lo, hi):
    """A x for x in [lo, hi] (A a constant matrix): each row's positive part takes hi, its negative part lo."""
    A = np.asarray(A, float)
    pos, neg = np.maximum(A, 0.0), np.minimum(A, 0.0)
    return pos @ lo + neg @ hi, pos @ hi + neg @ lo


def times(alo, ahi, blo, bhi):
    """a b for a in [alo, ahi], b in [blo, bhi] (elementwise): the least and greatest of the four corners."""
    corners = np.stack([alo * blo, alo * bhi, ahi * blo, ahi * bhi])
    return corners.min(axis=0), corners.max(axis=0)


def matvec(glo, ghi, ulo, uhi):
    """G u for G in [glo, ghi] (n, m) and u in [ulo, uhi] (m,): the sum over columns of each entry's product box."""
    lo, hi = times(glo, ghi, ulo[None, :], uhi[None, :])
    return lo.sum(axis=1), hi.sum(axis=1)


def cos(lo, hi):
    """cos over [lo, hi] (elementwise): the ends, and -1 or 1 where the interval holds a multiple of pi."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    a, b = np.cos(lo), np.cos(hi)
    out_lo, out_hi = np.minimum(a, b), np.maximum(a, b)
    has_max = np.floor(hi / (2 * np.pi)) >= np.ceil(lo / (2 * np.pi))                   # 2 pi k inside
    has_min = np.floor((hi - np.pi) / (2 * np.pi)) >= np.ceil((lo - np.pi) / (2 * np.pi))  # pi + 2 pi k
    return np.where(has_min, -1.0, out_lo), np.where(has_max, 1.0, out_hi)


def sin(lo, hi):
    """sin over [lo, hi]: cos shifted by pi / 2."""
    return cos(np.asarray(lo, float) - np.pi / 2, np.asarray(hi, float) - np.pi / 2)


def tan(lo, hi):
    """tan over [lo, hi]: increasing on (-pi/2, pi/2); unbounded where the interval leaves it."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    inside = (lo > -np.pi / 2) & (hi < np.pi / 2)
    return np.where(inside, np.tan(lo), -np.inf), np.where(inside, np.tan(hi), np.inf)


def contains(outer_lo, outer_hi, lo, hi):
    """Whether the box [lo, hi] lies inside [outer_lo, outer_hi]."""
    return bool(np.all(outer_lo <= lo) and np.all(hi <= outer_hi))
