"""Compiled loops of the numpy twins' image steps (numba, :mod:`vpaccel._jit`).

Imported by :mod:`vpaccel.reference.imgproc` on first use, so that ``import vpaccel`` never
imports numba. The float32 operations are the kernel's (``kernels/edges.py``), in its
order, without fused multiply-adds: the results equal it bit for bit.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit

# tan(22.5 deg) and tan(67.5 deg) in float32: the kernel's sector borders
_TAN22 = np.float32(0.41421356237309503)
_TAN67 = np.float32(2.414213562373095)
_FLT_MAX = np.float32(3.4028234663852886e38)


@njit
def magnitudes(gx, gy, mag):
    """The kernel's ``sqrt(a * a + b * b)`` (float32) of every pixel into ``mag`` (h + 2, w
    + 2) with a border of one replicated pixel (the kernel's clamped neighbours: each axis
    clamped on its own). Returns whether every square is finite."""
    h, w = gx.shape
    bad = False
    for y in range(h):
        row = mag[y + 1]
        for x in range(w):
            a, b = gx[y, x], gy[y, x]
            s = a * a + b * b
            bad |= not (s <= _FLT_MAX)  # NaN too
            row[x + 1] = np.sqrt(s)
        row[0] = row[1]
        row[w + 1] = row[w]
    mag[0] = mag[1]
    mag[h + 1] = mag[h]
    return not bad


@njit
def nms(gx, gy, mag, t, out):
    """The kernel's thinning: 255 in ``out`` (zeroed, h x w) where the magnitude is at
    least ``t`` (float32) and positive, beats the neighbour behind it across the edge
    strictly and matches or beats the one ahead (the gradient direction quantised to 0,
    45, 90 or 135 degrees); ``mag`` from :func:`magnitudes`. Indices unsigned (no
    negative-index wraparound)."""
    h, w = gx.shape
    wp = w + 2
    fm = mag.ravel()
    fx, fy, fo = gx.ravel(), gy.ravel(), out.ravel()
    for y in range(h):
        base = (y + 1) * wp + 1
        for x in range(w):
            c = np.uint64(base + x)
            m = fm[c]
            if not (m >= t and m > 0):
                continue
            p = np.uint64(y * w + x)
            a, b = fx[p], fy[p]
            ax, ay = abs(a), abs(b)
            if ay <= ax * _TAN22:  # (dy, dx) = (0, 1)
                step = np.uint64(1)
            elif ay >= ax * _TAN67:  # (1, 0)
                step = np.uint64(wp)
            elif (a > 0) == (b > 0):  # (1, 1)
                step = np.uint64(wp + 1)
            else:  # (-1, 1): behind is (+1, -1), the flat step wp - 1 ahead of the pixel
                step = np.uint64(wp - 1)
                if m > fm[c + step] and m >= fm[c - step]:
                    fo[p] = 255
                continue
            if m > fm[c - step] and m >= fm[c + step]:
                fo[p] = 255
