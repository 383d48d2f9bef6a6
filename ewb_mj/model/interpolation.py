"""Interpolation in compiled code (the controllers' gain and operating-point tables)."""

from __future__ import annotations

import numba

__all__ = ["interp_scalar"]


@numba.njit(cache=True, inline="always")
def interp_scalar(x, xp, fp):  # pragma: no cover
    """:func:`numpy.interp` of one value on increasing breakpoints, without allocating: the
    same interval (binary search), the same formula and the same end values."""
    n = xp.shape[0]
    if x <= xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n - 1  # xp[lo] <= x < xp[hi]
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    if x == xp[lo]:
        return fp[lo]
    slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo])
    return slope * (x - xp[lo]) + fp[lo]
