"""numpy twin of :mod:`vpaccel.segments` (CPU, numpy in and out), vectorised.

Same name, signature and output as the Warp op; ``device`` is accepted for signature
parity and ignored. It replays the kernels' float64 tests and bins operation for operation
and sums the same integer moments, so the segments equal the Warp ones exactly.

Speed: the kernels test every (point, line) pair; here each line only tests the points of
the pixels in its band, found through an index image (see :func:`_band_pairs`). Measured
on one core at 576x324 (60 renders, up to 128 candidate lines): 1.4-1.7 ms median per
frame, 3 ms for the heaviest.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.hough import _check_points
from ..core.segments import (
    _NMOM,
    SUBPIXEL_STEPS,
    Segments,
    _check_gradient_images,
    _check_segment_args,
    _empty,
    _finish,
    _moment_origin,
    _origins,
)

__all__ = ["line_segments"]

def _band_pairs(abc: np.ndarray, pts: np.ndarray, shape: tuple, tol: float):
    """(line, point) pairs whose point may lie within ``tol`` of the line: a superset,
    each pair once.

    The kernel tests every pair; here each line walks its major axis (x for lines within
    45 degrees of horizontal, y otherwise) and looks up, in an index image of the points,
    the ``k = floor(2 r) + 1`` pixels from ``ceil(centre - r)`` on, ``r = tol / |cos|``
    widened by a hair (the exact test follows), so the cost is the lines' length times the
    band's width, not points times lines. The index image has a border of -1 ``k`` pixels
    wide, so band pixels off the image need no test: a band start is clipped to the border
    only when its whole band is off the image. Points listed more than once (the kernels
    count each copy) are paired with every line.
    """
    h, w = shape
    a, b, c = abc[:, 0], abc[:, 1], abc[:, 2]
    kmax = int(math.floor(2.0 * (tol * math.sqrt(2.0) + 1e-6))) + 1
    pad = kmax
    wpad = w + 2 * pad
    idx = np.full((h + 2 * pad) * wpad, -1, np.int32)
    flat = (pts[:, 1].astype(np.intp) + pad) * wpad + (pts[:, 0] + pad)
    idx[flat] = np.arange(pts.shape[0], dtype=np.int32)
    # a pixel listed twice holds one index: its other copies are tested against every line
    extra = np.flatnonzero(idx.take(flat) != np.arange(pts.shape[0]))
    shallow = np.abs(b) >= np.abs(a)
    out_l, out_p = [], []
    for is_shallow, major, minor in ((True, w, h), (False, h, w)):
        ls = np.flatnonzero(shallow == is_shallow)
        if ls.size == 0:
            continue
        # minor = -(p u + c) / q along the major coordinate u; band start ceil(minor - r)
        p, q = (a[ls], b[ls]) if is_shallow else (b[ls], a[ls])
        slope, off = -p / q, -c[ls] / q
        r = tol / np.abs(q) + 1e-6
        # float32 band starts: their rounding (a few ulps of |slope| major + |off| + r,
        # each under 2^-23 of it) is covered by widening the band by some 16 such ulps
        r += 2e-6 * (np.abs(slope) * major + np.abs(off) + r + 1.0)
        k = int(np.floor(2.0 * r.max())) + 1
        u = np.arange(major, dtype=np.float32)
        lo = slope.astype(np.float32)[:, None] * u[None, :]
        lo += (off - r).astype(np.float32)[:, None]
        np.ceil(lo, out=lo)
        np.clip(lo, -pad, minor + pad - k, out=lo)
        if is_shallow:  # pixels (x = u, y = lo + j): flat (lo + pad) * wpad + u + pad
            lo *= wpad
            lo += u + (pad * wpad + pad)
            step = wpad
        else:  # pixels (x = lo + j, y = u): flat (u + pad) * wpad + lo + pad
            lo += u * wpad + (pad * wpad + pad)
            step = 1
        base = lo.astype(np.intp).ravel()
        for j in range(k):  # the j-th pixel of every band
            hit = idx.take(base + j * step if j else base)
            sel = np.flatnonzero(hit >= 0)
            out_l.append(ls[sel // major])
            out_p.append(hit[sel])
    if extra.size:
        out_l.append(np.repeat(np.arange(abc.shape[0]), extra.size))
        out_p.append(np.tile(extra, abc.shape[0]))
    if not out_l:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(out_l), np.concatenate(out_p).astype(np.int64)


def _subpixel(pts: np.ndarray, grd: np.ndarray, gxi: np.ndarray, gyi: np.ndarray):
    """The kernel's sub-pixel offsets (x, y) of every point (float64, the same order of
    operations): the parabola of the gradient magnitude along x or y (all three read from
    the images, as the kernel's)."""
    h, w = gxi.shape
    X, Y = pts[:, 0].astype(np.intp), pts[:, 1].astype(np.intp)
    gx, gy = grd[:, 0].astype(np.float64), grd[:, 1].astype(np.float64)
    horiz = np.abs(gx) >= np.abs(gy)
    inside = np.where(horiz, (X > 0) & (X < w - 1), (Y > 0) & (Y < h - 1))
    at = Y * w + X
    step = np.where(horiz, 1, w)
    fx, fy = gxi.ravel(), gyi.ravel()

    def mag(flat):  # off-image neighbours read some pixel (clipped index): not used
        a, b = fx.take(flat, mode="clip").astype(np.float64), fy.take(flat, mode="clip").astype(np.float64)
        return np.sqrt(a * a + b * b)

    mm, m0, mp = mag(at - step), mag(at), mag(at + step)
    den = mm - 2.0 * m0 + mp
    ok = inside & (den < 0.0)
    off = np.clip(0.5 * (mm - mp) / np.where(ok, den, -1.0), -0.5, 0.5)
    off = np.where(ok, off, 0.0)
    return np.where(horiz, off, 0.0), np.where(horiz, 0.0, off)


def line_segments(lines: Any, points: Any, shape: Any, *, count: Any = None, grads: Any = None,
                  distance: float = 1.0, max_angle_deg: float = 6.0, bin_px: float = 1.0, max_gap: float = 3.0,
                  min_length: float = 12.0, min_fill: float = 0.3, max_runs: int = 16, weights: str = "gradient",
                  weight_scale: float = 1.0, min_support: int = 8, merge_px: float = 1.5, merge_deg: float = 2.0,
                  merge_overlap: float = 0.5, gx: Any = None, gy: Any = None, scale: Any = 1.0,
                  device: Any = None) -> Segments:
    """Segments of candidate lines from their edge points (numpy); see the Warp op."""
    a = _check_segment_args(lines, shape, distance, max_angle_deg, bin_px, max_gap, min_length, min_fill, max_runs,
                            weights, weight_scale, min_support, merge_px, merge_deg, merge_overlap, scale)
    pts, cnt, grd, on_warp = _check_points(points, count, grads, a.shape)
    if on_warp:
        raise TypeError("`points` must be numpy for the numpy twin")
    gxi, gyi = _check_gradient_images(gx, gy, a.shape, False)
    sub = gxi is not None
    if sub and grd is None:
        raise ValueError("`gx`/`gy` (sub-pixel positions) need `grads`")
    q = SUBPIXEL_STEPS if sub else 1
    L, n = a.abc.shape[0], int(cnt)
    if L == 0 or n == 0:
        return _empty()
    use_grad = grd is not None
    wscale = a.weight_scale if (use_grad and a.wmode == "gradient") else 0.0
    t0 = _origins(a.abc, a.shape, a.bin_px)
    pairs = _occupancy(a.abc, pts, grd, a, a.cos2 if use_grad else 0.0, wscale, t0)
    if pairs is None:
        return _empty()
    pi, x, y, gn, key = pairs
    runs, nruns, bin_run = _find_runs(key, L, a)
    # each pair's bin -> its run
    row = bin_run[key]
    m = np.flatnonzero(row >= 0)
    row = row.take(m)
    # the kernel's fixed-point positions; integers (as float64), like the weights
    px, py = x.take(m), y.take(m)
    if sub:  # the offsets of the pairs' points only (elementwise: those of every point, taken)
        pm = pi.take(m)
        sx, sy = _subpixel(pts.take(pm, axis=0), grd.take(pm, axis=0), gxi, gyi)
        px, py = px + sx, py + sy
    wv = np.rint(np.abs(gn.take(m)) * wscale) if wscale > 0 else np.ones(m.size)
    mom = _run_moments(row, px, py, wv, _moment_origin(a.shape), q, L * a.max_runs)
    return _finish(mom, runs, nruns, a, t0, q)


def _occupancy(abc, pts, grd, a, cos2: float, wscale: float, t0):
    """Every admissible (line, point) pair, the kernel's tests in its order: the pairs'
    lines, points, coordinates, ``g . n`` (None without gradients) and flat histogram
    bins ``line * nbins + bin``; None when no pair passes."""
    B = a.nbins
    li, pi = _band_pairs(abc, pts, a.shape, a.tol)
    la, lb, lc = (np.ascontiguousarray(abc[:, j]) for j in range(3))
    x = pts[:, 0].astype(np.float64).take(pi)
    y = pts[:, 1].astype(np.float64).take(pi)
    pa, pb = la.take(li), lb.take(li)
    s1 = np.flatnonzero(np.abs(pa * x + pb * y + lc.take(li)) <= a.tol)  # distance first: half the pairs go
    li, pi, x, y, pa, pb = (v.take(s1) for v in (li, pi, x, y, pa, pb))
    gn = None
    if grd is not None:
        gx = grd[:, 0].astype(np.float64).take(pi)
        gy = grd[:, 1].astype(np.float64).take(pi)
        gn = gx * pa + gy * pb
        ok = ~(gn * gn < cos2 * (gx * gx + gy * gy))
        if wscale > 0:
            ok &= np.rint(np.abs(gn) * wscale) > 0.0
        s2 = np.flatnonzero(ok)
        li, pi, x, y, pa, pb, gn = (v.take(s2) for v in (li, pi, x, y, pa, pb, gn))
    if li.size == 0:
        return None
    t = pb * x - pa * y
    key = li * B + np.clip(np.floor((t - t0.take(li)) / a.bin_px).astype(np.int64), 0, B - 1)
    return pi, x, y, gn, key


def _find_runs(key: np.ndarray, L: int, a):
    """The kernel's ``find_runs`` on the occupied bins ``key``: more than ``max_gap`` empty
    bins between two end a run; the first ``max_runs`` kept runs of each line get slots.
    Returns the run table, the runs per line and the run row (``line * R + slot``, -1 for
    none) of every flat bin."""
    B, R = a.nbins, a.max_runs
    hist = np.zeros(L * B, bool)  # the runs need occupancy only, not the counts
    hist[key] = True
    occ = np.flatnonzero(hist)
    ol, ob = occ // B, occ % B
    new = np.ones(occ.size, bool)
    new[1:] = (ol[1:] != ol[:-1]) | (ob[1:] - ob[:-1] > a.max_gap + 1)
    rid = np.cumsum(new) - 1
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], occ.size) - 1
    r_line, r_start, r_end = ol[starts], ob[starts], ob[ends]
    span = r_end - r_start + 1
    nocc = ends - starts + 1
    keep = (span >= a.min_bins) & (nocc.astype(np.float64) >= a.min_fill * span.astype(np.float64))
    # the first R kept runs of each line get slots 0..R-1
    kept = np.flatnonzero(keep)
    kl = r_line[kept]
    first_of_line = np.ones(kept.size, bool)
    first_of_line[1:] = kl[1:] != kl[:-1]
    rank = np.arange(kept.size) - np.flatnonzero(first_of_line)[np.cumsum(first_of_line) - 1]
    slot = np.full(r_line.size, -1, np.int64)
    slot[kept] = np.where(rank < R, rank, -1)
    nruns = np.minimum(np.bincount(kl, minlength=L), R).astype(np.int32)
    runs = np.zeros((L, R, 2), np.int32)
    good = slot >= 0
    runs[r_line[good], slot[good], 0] = r_start[good]
    runs[r_line[good], slot[good], 1] = r_end[good]
    # every occupied bin is in one run
    bin_run = np.full(L * B, -1, np.int64)
    bin_run[occ] = np.where(slot[rid] >= 0, r_line[rid] * R + slot[rid], -1)
    return runs, nruns, bin_run


def _run_moments(row: np.ndarray, px: np.ndarray, py: np.ndarray, wv: np.ndarray, origin, q: int, rows: int):
    """The kernel's ``run_moments``: count and the weighted moments of the fixed-point
    positions (``q`` steps per pixel about ``origin``) per run row, int64."""
    ox, oy = origin
    dx = np.rint((px - ox) * q)
    dy = np.rint((py - oy) * q)
    # float64 products and sums of these integers are exact while the largest possible sum
    # stays below 2^53 (else int64 sums)
    top = float(wv.sum()) * max(float(np.abs(dx).max(initial=0.0)), float(np.abs(dy).max(initial=0.0)), 1.0) ** 2
    mom = np.zeros((rows, _NMOM), np.int64)
    mom[:, 0] = np.bincount(row, minlength=rows)
    if top < 2**53:
        wx, wy = wv * dx, wv * dy
        for j, tm in enumerate((wv, wx, wy, wx * dx, wx * dy, wy * dy), start=1):
            mom[:, j] = np.bincount(row, weights=tm, minlength=rows).astype(np.int64)
    else:
        wi, xi, yi = wv.astype(np.int64), dx.astype(np.int64), dy.astype(np.int64)
        for j, tm in enumerate((wi, wi * xi, wi * yi, wi * xi * xi, wi * xi * yi, wi * yi * yi), start=1):
            np.add.at(mom[:, j], row, tm)
    return mom
