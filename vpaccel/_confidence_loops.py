"""Compiled loop of the confidence's ``directions`` feature (numba, see :mod:`vpaccel._jit`):
the lines through the VP and how many distinct directions they have, in one pass over the
frame's lines (numpy's dozen calls on ~200 lines cost ~70 us a frame; this ~2 us).

Imported by :mod:`vpaccel.confidence` on first use (never by ``import vpaccel``).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = ["support_directions", "support_directions_batch"]


@njit
def support_directions(lines, vx, vy, work_scale, support_px, tol):
    """How many distinct directions the lines ``a x + b y + c = 0`` (``lines`` (n, 3), any
    scale; those with ``a = b = 0`` skipped) that pass within ``support_px`` working pixels
    of ``(vx, vy)`` have: their normals' angles modulo pi, sorted, split at every circular
    gap wider than ``tol`` (radians); 0 for no such line."""
    n = lines.shape[0]
    ang = np.empty(n, np.float64)
    k = 0
    for i in range(n):
        a, b, c = lines[i, 0], lines[i, 1], lines[i, 2]
        h = math.hypot(a, b)
        if h == math.inf and abs(a) < math.inf and abs(b) < math.inf:  # (finite normals beyond ~1.3e308: scaled first)
            s = max(abs(a), abs(b))
            a, b, c = a / s, b / s, c / s
            h = math.hypot(a, b)
        if not h > 0:
            continue
        a, b, c = a / h, b / h, c / h
        if abs((a * vx + b * vy + c) * work_scale) < support_px:
            ang[k] = math.atan2(b, a) % math.pi
            k += 1
    if k == 0:
        return 0
    s = np.sort(ang[:k])
    count = 0
    for i in range(1, k):
        if s[i] - s[i - 1] > tol:
            count += 1
    if s[0] + math.pi - s[k - 1] > tol:  # the gap from the last direction round to the first
        count += 1
    return max(1, count)


@njit
def support_directions_batch(lines, starts, vps, work_scale, support_px, tol, out):
    """:func:`support_directions` of several frames in one call: frame f's lines are rows
    ``starts[f]:starts[f + 1]`` of ``lines``, its VP row f of ``vps`` (n, 2); into ``out[f]``."""
    for f in range(out.shape[0]):
        out[f] = support_directions(lines[starts[f]:starts[f + 1]], vps[f, 0], vps[f, 1], work_scale, support_px, tol)
