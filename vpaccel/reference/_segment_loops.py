"""Compiled loops of the segments' twin (numba, see :mod:`vpaccel._jit`): each candidate
line walks the band of pixels around it once, tests the points found there, finds its
runs and sums their moments, with the kernels' float64 operations in their order.

Imported by :func:`vpaccel.reference.segments.line_segments` on its first call (never by
``import vpaccel``).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

__all__ = ["segment_moments"]


@njit
def index_image(pts, h, w, pad):
    """Image of the point listed at each pixel, with a border of ``pad`` pixels (flat,
    ``(h + 2 pad) x (w + 2 pad)`` int32; -1 for none; a pixel listed twice holds its last
    index), and the indices of the other copies (the kernels count each copy, so those
    are tested against every line)."""
    wp = w + 2 * pad
    idx = np.full((h + 2 * pad) * wp, -1, np.int32)
    n = pts.shape[0]
    for i in range(n):
        idx[(pts[i, 1] + pad) * wp + pts[i, 0] + pad] = i
    extra = np.empty(n, np.int64)
    ne = 0
    for i in range(n):
        if idx[(pts[i, 1] + pad) * wp + pts[i, 0] + pad] != i:
            extra[ne] = i
            ne += 1
    return idx, extra[:ne]


@njit
def band_radius(a, b, c, tol, h, w):
    """(shallow?, r) of a line: its band's half width ``r`` along the minor axis (``tol /
    |cos|`` widened by a hair and by the float32 band starts' rounding; see
    :func:`walk_band`), float64 in the order of the twin's vectorised form."""
    shallow = abs(b) >= abs(a)
    p, q, major = (a, b, w) if shallow else (b, a, h)
    slope, off = -p / q, -c / q
    r = tol / abs(q) + 1e-6
    r += 2e-6 * (abs(slope) * major + abs(off) + r + 1.0)
    return shallow, r


@njit
def walk_band(a, b, c, r, k, pad, idx, h, w, out, lo):
    """Write to ``out`` the points of the band of a line (``idx``: :func:`index_image`
    with a border of ``pad``); returns their number. Each pair once; a superset of the
    points within ``tol``. ``lo``: scratch, ``max(h, w)`` int32.

    The line walks its major axis ``u`` (x for lines within 45 degrees of horizontal, y
    otherwise) and reads the ``k = floor(2 r) + 1`` pixels from ``ceil(minor(u) - r)`` on
    (``k`` that of the widest band of the lines of its axis). The band start is float32
    (``slope u + (off - r)``), its rounding covered by the widening of ``r``; it is clipped
    to ``[-pad, minor + pad - k]`` (``pad`` at least ``k``): only bands wholly off the
    image move, and every pixel read lies in the bordered image.
    """
    shallow = abs(b) >= abs(a)
    p, q, major, minor = (a, b, w, h) if shallow else (b, a, h, w)
    s32 = np.float32(-p / q)
    o32 = np.float32(-c / q - r)
    lo_min, lo_max = np.float32(-pad), np.float32(minor + pad - k)
    for u in range(major):  # the starts first: this loop runs in SIMD lanes
        lo[u] = np.int32(min(max(np.ceil(s32 * np.float32(u) + o32), lo_min), lo_max))  # (np.clip's order)
    wp = w + 2 * pad
    su, sm = (1, wp) if shallow else (wp, 1)  # flat steps along u and the minor axis
    at = pad * wp + pad
    n = 0
    for u in range(major):
        f = at + u * su + lo[u] * sm
        for j in range(k):
            i = idx[f + j * sm]
            if i >= 0:
                out[n] = i
                n += 1
    return n


@njit
def _magnitude(gx, gy):
    """float64 gradient magnitude of float32 components."""
    a, b = np.float64(gx), np.float64(gy)
    return math.sqrt(a * a + b * b)


@njit
def subpixel_offsets(cand, n, pts, grd, fx, fy, h, w, sx, sy):
    """The kernel's sub-pixel offsets ``(sx, sy)[:n]`` of the points ``cand[:n]``: the
    parabola of the gradient magnitude (of the images ``fx``, ``fy``, flat) along x or y,
    whichever the point's gradient leans to; 0 at the border or without a maximum."""
    for j in range(n):
        i = cand[j]
        x, y = pts[i, 0], pts[i, 1]
        sx[j] = sy[j] = 0.0
        horiz = abs(np.float64(grd[i, 0])) >= abs(np.float64(grd[i, 1]))
        if horiz:
            if not 0 < x < w - 1:
                continue
            step = 1
        else:
            if not 0 < y < h - 1:
                continue
            step = w
        at = y * w + x
        mm, m0 = _magnitude(fx[at - step], fy[at - step]), _magnitude(fx[at], fy[at])
        mp = _magnitude(fx[at + step], fy[at + step])
        den = mm - 2.0 * m0 + mp
        if den < 0.0:
            off = min(max(0.5 * (mm - mp) / den, -0.5), 0.5)  # (np.clip's order)
            if horiz:
                sx[j] = off
            else:
                sy[j] = off


@njit
def line_runs(ub, nu, max_gap, min_bins, min_fill, runs, slot):
    """The kernel's ``find_runs`` on the occupied bins ``ub[:nu]`` (ascending, distinct)
    of one line: more than ``max_gap`` empty bins between two end a run; a run is kept
    when it spans ``min_bins`` and ``min_fill`` of its span is occupied; the first
    ``len(runs)`` kept runs get slots (``runs[s] = (first bin, last bin)``). Writes every
    occupied bin's slot (-1 for none) to ``slot``; returns the number of slots used."""
    R = runs.shape[0]
    nk = 0
    j = 0
    while j < nu:
        e = j  # the run: ub[j:e + 1]
        while e + 1 < nu and ub[e + 1] - ub[e] <= max_gap + 1:
            e += 1
        span = ub[e] - ub[j] + 1
        s = -1
        if span >= min_bins and np.float64(e - j + 1) >= min_fill * np.float64(span):
            if nk < R:
                runs[nk, 0], runs[nk, 1] = ub[j], ub[e]
                s = nk
            nk += 1
        for jj in range(j, e + 1):
            slot[ub[jj]] = s
        j = e + 1
    return min(nk, R)


@njit
def sorted_bins(bins, m, ub):
    """The distinct values of ``bins[:m]`` ascending, into ``ub``; returns their number.
    The pairs come in the walk's order, so their bins are nearly monotone: reversed where
    they fall, then an insertion sort (about linear)."""
    ub[:m] = bins[:m]
    if m > 1 and ub[0] > ub[m - 1]:
        ub[:m] = ub[:m][::-1]
    for j in range(1, m):
        v = ub[j]
        i = j - 1
        while i >= 0 and ub[i] > v:
            ub[i + 1] = ub[i]
            i -= 1
        ub[i + 1] = v
    nu = 0
    for j in range(m):
        if nu == 0 or ub[j] != ub[nu - 1]:
            ub[nu] = ub[j]
            nu += 1
    return nu


@njit
def keep_pairs(a, b, c, t0, cand, n, pts, grd, tol, cos2, wscale, bin_px, nbins, bins, gns):
    """The kernel's tests of the pairs of one line and its points ``cand[:n]``, in its
    float64 order: distance, then (with gradients, ``grd`` not empty) the angle and a
    weight over 0 (``wscale > 0``). Compacts the passing points in ``cand`` with their
    bins (``bins``) and ``g . n`` (``gns``); returns their number. Without branches (half
    the pairs fail at random)."""
    use_grad = grd.shape[0] > 0
    m = 0
    for j in range(n):
        i = cand[j]
        x, y = np.float64(pts[i, 0]), np.float64(pts[i, 1])
        ok = abs(a * x + b * y + c) <= tol
        gn = 0.0
        if use_grad:
            gx, gy = np.float64(grd[i, 0]), np.float64(grd[i, 1])
            gn = gx * a + gy * b
            ok &= not gn * gn < cos2 * (gx * gx + gy * gy)
            if wscale > 0:
                ok &= np.rint(abs(gn) * wscale) > 0.0
        t = b * x - a * y
        cand[m] = i
        bins[m] = min(max(int(np.floor((t - t0) / bin_px)), 0), nbins - 1)
        gns[m] = gn
        m += ok
    return m


@njit
def add_moments(mom, cand, rows, gns, sx, sy, n, pts, wscale, q, ox, oy):
    """Add the pairs ``[:n]`` (points ``cand``, run rows ``rows``, ``g . n`` ``gns``,
    sub-pixel offsets ``sx``, ``sy``) to the moments: count and the weights' sums of the
    fixed-point positions (``q`` steps per pixel about ``(ox, oy)``) and their products,
    int64 (the float64 sums of the same integers are exact below 2^53, and int64
    arithmetic wraps the same in any order)."""
    for j in range(n):
        i, row = cand[j], rows[j]
        x, y = np.float64(pts[i, 0]) + sx[j], np.float64(pts[i, 1]) + sy[j]  # (+ 0.0: the same x, y >= 0)
        dx = np.int64(np.rint((x - ox) * q))
        dy = np.int64(np.rint((y - oy) * q))
        wi = np.int64(np.rint(abs(gns[j]) * wscale)) if wscale > 0 else np.int64(1)
        mom[row, 0] += 1
        mom[row, 1] += wi
        mom[row, 2] += wi * dx
        mom[row, 3] += wi * dy
        mom[row, 4] += wi * dx * dx
        mom[row, 5] += wi * dx * dy
        mom[row, 6] += wi * dy * dy


@njit
def segment_moments(abc, t0, pts, grd, gxi, gyi, h, w, tol, cos2, wscale, bin_px, nbins, max_gap, min_bins,
                    min_fill, R, q, ox, oy):
    """The runs of every line and their moments (the kernels' ``run_moments``).

    Empty ``grd``: no gradient tests and unit weights; empty ``gxi``: pixel positions
    (else sub-pixel ones, ``q`` steps per pixel). Returns the ``(L * R, 7)`` int64
    moments, the ``(L, R, 2)`` int32 runs, the ``(L,)`` int32 runs per line and the
    number of pairs that passed the tests.
    """
    L = abc.shape[0]
    pad = int(math.floor(2.0 * (tol * math.sqrt(2.0) + 1e-6))) + 1
    sub = gxi.size > 0
    fx, fy = gxi.ravel(), gyi.ravel()
    shallow = np.empty(L, np.bool_)
    r = np.empty(L)
    kmaj = np.zeros(2, np.int64)  # k of the widest band of each axis (shallow, steep)
    for li in range(L):
        shallow[li], r[li] = band_radius(abc[li, 0], abc[li, 1], abc[li, 2], tol, h, w)
        g = 0 if shallow[li] else 1
        kmaj[g] = max(kmaj[g], int(math.floor(2.0 * r[li])) + 1)
    pad = max(pad, kmaj[0], kmaj[1])  # (the band's widening may cross an integer)
    idx, extra = index_image(pts, h, w, pad)
    cap = max(w * kmaj[0], h * kmaj[1]) + extra.size
    cand, bins, gns = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap)
    ub, slot, rows = np.empty(cap, np.int64), np.empty(nbins, np.int64), np.empty(cap, np.int64)
    sx, sy = np.zeros(cap), np.zeros(cap)  # (zero without sub-pixel positions)
    lo = np.empty(max(h, w), np.int32)
    mom = np.zeros((L * R, 7), np.int64)
    runs = np.zeros((L, R, 2), np.int32)
    nruns = np.zeros(L, np.int32)
    total = 0
    for li in range(L):
        a, b, c = abc[li, 0], abc[li, 1], abc[li, 2]
        n = walk_band(a, b, c, r[li], kmaj[0 if shallow[li] else 1], pad, idx, h, w, cand, lo)
        cand[n:n + extra.size] = extra
        m = keep_pairs(a, b, c, t0[li], cand, n + extra.size, pts, grd, tol, cos2, wscale, bin_px, nbins, bins, gns)
        if m == 0:
            continue
        total += m
        nu = sorted_bins(bins, m, ub)
        nruns[li] = line_runs(ub, nu, max_gap, min_bins, min_fill, runs[li], slot)
        k = 0  # the pairs in runs, with their rows
        for j in range(m):
            s = slot[bins[j]]
            cand[k], rows[k], gns[k] = cand[j], li * R + s, gns[j]
            k += s >= 0
        if sub:
            subpixel_offsets(cand, k, pts, grd, fx, fy, h, w, sx, sy)
        add_moments(mom, cand, rows, gns, sx, sy, k, pts, wscale, q, ox, oy)
    return mom, runs, nruns, total
