"""Compiled loop of the lines' duplicate removal (numba, see :mod:`vpaccel._jit`): the
greedy pass of :func:`vpaccel.core.hough._merge_lines`, strongest line first, each line
tested against the lines kept before it with the float64 operations of the plain loop.

Imported by ``_merge_lines`` on its first call (never by ``import vpaccel``).
"""

from __future__ import annotations

import numpy as np

from .._jit import njit

__all__ = ["merge_keep"]


@njit
def merge_keep(abc, rc, cos_tol, merge_px, max_keep):
    """Indices of the lines ``abc`` (n, 3), strongest first, that the greedy pass keeps, at
    most ``max_keep``: line ``i`` is dropped when a kept earlier line ``j`` has
    ``|a_i a_j + b_i b_j| >= cos_tol`` and ``|rc_j - s rc_i| < merge_px`` (``s`` the sign
    of that dot product, ``rc`` the lines' values at the image centre)."""
    n = abc.shape[0]
    kept = np.empty(min(n, max_keep), np.int64)
    k = 0
    for i in range(n):
        if k == max_keep:
            break
        ai, bi, ri = abc[i, 0], abc[i, 1], rc[i]
        dup = False
        for q in range(k):
            j = kept[q]
            dot = abc[j, 0] * ai + abc[j, 1] * bi
            sign = -1.0 if dot < 0 else 1.0
            if abs(dot) >= cos_tol and abs(rc[j] - sign * ri) < merge_px:
                dup = True
                break
        if not dup:
            kept[k] = i
            k += 1
    return kept[:k]
