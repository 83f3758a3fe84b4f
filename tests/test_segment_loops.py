"""The segments' compiled loops (:mod:`vpaccel.reference._segment_loops`,
:mod:`vpaccel.core._finish_loops`) against the vectorised numpy route they replaced (commit
b496f6a, kept here as the reference), bit for bit, and against brute force: whole
``line_segments`` calls on random and edge cases (no points, one point, points on the
border, points listed twice, no gradients, unit weights, moments past 2^53, ties of weight
and of position), and each loop alone (band walk, runs, sub-pixel offsets, fits, merge)."""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
import pytest

import vpaccel.reference.hough as rh
import vpaccel.reference.segments as rs
from vpaccel.core import _finish_loops as fl
from vpaccel.core import segments as cs
from vpaccel.core.hough import _canonical, _check_points
from vpaccel.core.segments import (
    _NMOM,
    SUBPIXEL_STEPS,
    Segments,
    _Args,
    _check_gradient_images,
    _check_segment_args,
    _empty,
    _lengths,
    _moment_origin,
    _origins,
    _scale_segments,
)
from vpaccel.reference import _segment_loops as sl

# ============================================================ the numpy reference (b496f6a)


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


def _fit_runs(mom: np.ndarray, runs: np.ndarray, nruns: np.ndarray, a: _Args, t0: np.ndarray, q: int) -> Segments:
    """Segments (point pixels) from the run table and the (L * R, 7) int64 run moments
    (coordinates in ``q`` steps per pixel about the moment origin)."""
    L, R = a.abc.shape[0], a.max_runs
    slot = np.arange(R)[None, :] < np.minimum(nruns, R)[:, None]  # (L, R)
    rows = np.flatnonzero(slot.ravel())
    m = mom.reshape(L * R, _NMOM)[rows]
    ok = (m[:, 1] >= a.min_support) & (m[:, 0] >= 2)
    rows, m = rows[ok], m[ok]
    if rows.size == 0:
        return _empty()
    li = rows // R
    se = runs.reshape(L * R, 2)[rows].astype(np.float64)
    ox, oy = _moment_origin(a.shape)
    f = m.astype(np.float64)
    wt = f[:, 1]
    mx, my = f[:, 2] / wt, f[:, 3] / wt
    sxx = f[:, 4] / wt - mx * mx
    sxy = f[:, 5] / wt - mx * my
    syy = f[:, 6] / wt - my * my
    if q != 1:  # back to pixels (the direction does not depend on the scale)
        mx, my, sxx, sxy, syy = mx / q, my / q, sxx / (q * q), sxy / (q * q), syy / (q * q)
    cs, sn = _fit_direction(sxx, sxy, syy)  # direction of the fitted line
    nx, ny = -sn, cs
    par = a.abc[li]
    flip = nx * par[:, 0] + ny * par[:, 1] < 0
    nx, ny = np.where(flip, -nx, nx), np.where(flip, -ny, ny)
    fc = -(nx * (mx + ox) + ny * (my + oy))
    lam = 0.5 * (sxx + syy - np.sqrt((sxx - syy) ** 2 + 4.0 * sxy * sxy))
    resid = np.sqrt(np.maximum(lam, 0.0))
    # endpoints: the outer edges of the run's first and last bins on the candidate line,
    # projected on the fit
    pa, pb, pc = par[:, 0], par[:, 1], par[:, 2]
    ends = []
    for t in (t0[li] + se[:, 0] * a.bin_px, t0[li] + (se[:, 1] + 1.0) * a.bin_px):
        x, y = -pc * pa + t * pb, -pc * pb - t * pa
        d = nx * x + ny * y + fc
        ends += [x - d * nx, y - d * ny]
    ends = np.stack(ends, axis=1)
    return Segments(_canonical(np.stack([nx, ny, fc], axis=1), hypot=False), ends, _lengths(ends),
                    m[:, 0].astype(np.int64), m[:, 1].astype(np.int64), resid, li.astype(np.int64))


def _fit_direction(sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cos a, sin a) of the covariance's major axis, ``tan 2a = 2 sxy / (sxx - syy)``, up to
    sign, without trigonometry: the half angle of ``(d, e)`` is the angle of ``(r + d, e)``,
    or of ``(e, r - d)`` when ``d < 0`` (no cancellation either way); ``(1, 0)`` for an
    isotropic spread. The operations of ``kernels/segments.py``'s ``fit_direction``, so
    that device fits equal these bit for bit."""
    d = sxx - syy
    e = 2.0 * sxy
    r = np.sqrt(d * d + e * e)
    pos = d >= 0.0
    u = np.where(pos, r + d, e)
    v = np.where(pos, e, r - d)
    n = np.sqrt(u * u + v * v)
    ok = n > 0.0
    n = np.where(ok, n, 1.0)
    return np.where(ok, u / n, 1.0), np.where(ok, v / n, 0.0)


def _cover_pairs(seg: Segments, cos_min: float, px: float, centre: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(k, i)``, ``k != i``, that may pass the cover test of :func:`_dedupe`:
    lines within ``acos(cos_min)`` of each other (tested exactly) and a superset of those
    with i's midpoint within ``px`` of k's line.

    Found through the lines sorted by (direction bucket, value ``rho`` of the line at the
    image centre): the line of k at i's midpoint ``m`` is ``rho_k - rho_i + (n_k - n_i) .
    (m - centre)``, so it can be within ``px`` only when ``|rho_k - rho_i| <= px + angle *
    |m - centre|``. The cost follows the number of close pairs, not ``n^2`` (hundreds of
    vertical segments in a photo share one direction bucket but not one offset). Up to
    160 lines a dense direction test is cheaper and gives the same pairs' outcome.
    """
    Ln = seg.lines
    n = Ln.shape[0]
    half = math.acos(min(1.0, cos_min))
    if n <= 160 or half >= math.pi / 8:  # few lines or wide windows: all pairs by direction
        cosang = np.abs(Ln[:, 0:1] * Ln[None, :, 0] + Ln[:, 1:2] * Ln[None, :, 1])
        np.fill_diagonal(cosang, -1.0)
        return np.nonzero(cosang >= cos_min)
    else:
        wnd = half + 1e-6  # a hair wider: the exact tests follow
        # direction in [0, pi) and rho for the normal (cos th, sin th): flip both together
        th = np.arctan2(Ln[:, 1], Ln[:, 0])
        rho = Ln[:, 0] * centre[0] + Ln[:, 1] * centre[1] + Ln[:, 2]
        for flip, turn in ((th < 0, np.pi), (None, -np.pi)):  # th + pi may round to pi
            flip = th >= np.pi if flip is None else flip
            th = np.where(flip, th + turn, th)
            rho = np.where(flip, -rho, rho)
        mid = seg.midpoints
        reach = px + 1e-6 + 2.0 * math.sin(0.5 * wnd) * np.hypot(mid[:, 0] - centre[0], mid[:, 1] - centre[1])
        # near 0 and pi the same line is (theta +- pi, -rho): add those copies
        lo_w, hi_w = np.flatnonzero(th < wnd), np.flatnonzero(th > np.pi - wnd)
        src = np.concatenate([np.arange(n), lo_w, hi_w])
        eth = np.concatenate([th, th[lo_w] + np.pi, th[hi_w] - np.pi])
        erho = np.concatenate([rho, -rho[lo_w], -rho[hi_w]])
        q = np.floor((eth + np.pi) / wnd)  # buckets of the window's width
        big = 4.0 * (np.abs(erho).max() + reach.max() + 1.0)
        key = q * big + erho
        order = np.argsort(key, kind="stable")
        skey = key[order]
        qi = np.floor((th + np.pi) / wnd)
        los, cnts = [], []
        for dq in (-1.0, 0.0, 1.0):
            base = (qi + dq) * big + rho
            lo = np.searchsorted(skey, base - reach, side="left")
            los.append(lo)
            cnts.append(np.searchsorted(skey, base + reach, side="right") - lo)
        lo, cnt = np.concatenate(los), np.concatenate(cnts)
        i = np.repeat(np.tile(np.arange(n), 3), cnt)
        k = src[order[np.arange(int(cnt.sum())) + np.repeat(lo - (np.cumsum(cnt) - cnt), cnt)]]
        keep = k != i
        k, i = k[keep], i[keep]
    cosang = np.abs(Ln[k, 0] * Ln[i, 0] + Ln[k, 1] * Ln[i, 1])
    ok = cosang >= cos_min
    return k[ok], i[ok]


def _dedupe(seg: Segments, a: _Args) -> Segments:
    """Drop the segments that a stronger one covers: within ``merge_deg`` of its direction,
    both endpoints within ``merge_px`` of its line, and more than ``merge_overlap`` of the
    length inside its extent. Stronger: more weight, ties to the lower index. One pass over
    all pairs (a segment covered by a dropped one is dropped too: they are one edge)."""
    n = seg.lines.shape[0]
    if n < 2 or a.merge_px <= 0:
        return seg
    Ln, E, w = seg.lines, seg.endpoints, seg.weights
    h, w_ = a.shape
    k, i = _cover_pairs(seg, a.merge_cos, a.merge_px, ((w_ - 1) / 2.0, (h - 1) / 2.0))
    lk = Ln[k]
    d1 = np.abs(lk[:, 0] * E[i, 0] + lk[:, 1] * E[i, 1] + lk[:, 2])
    d2 = np.abs(lk[:, 0] * E[i, 2] + lk[:, 1] * E[i, 3] + lk[:, 2])
    # extents along k's direction (b, -a)
    k0 = lk[:, 1] * E[k, 0] - lk[:, 0] * E[k, 1]
    k1 = lk[:, 1] * E[k, 2] - lk[:, 0] * E[k, 3]
    i0 = lk[:, 1] * E[i, 0] - lk[:, 0] * E[i, 1]
    i1 = lk[:, 1] * E[i, 2] - lk[:, 0] * E[i, 3]
    inter = np.minimum(np.maximum(k0, k1), np.maximum(i0, i1)) - np.maximum(np.minimum(k0, k1), np.minimum(i0, i1))
    stronger = (w[k] > w[i]) | ((w[k] == w[i]) & (k < i))
    cover = stronger & (d1 <= a.merge_px) & (d2 <= a.merge_px) & (inter > a.merge_overlap * np.abs(i1 - i0))
    keep = np.ones(n, bool)
    keep[i[cover]] = False
    return Segments(*(x[keep] for x in seg))


def numpy_line_segments(lines: Any, points: Any, shape: Any, *, count: Any = None, grads: Any = None,
                        distance: float = 1.0, max_angle_deg: float = 6.0, bin_px: float = 1.0, max_gap: float = 3.0,
                        min_length: float = 12.0, min_fill: float = 0.3, max_runs: int = 16, weights: str = "gradient",
                        weight_scale: float = 1.0, min_support: int = 8, merge_px: float = 1.5, merge_deg: float = 2.0,
                        merge_overlap: float = 0.5, gx: Any = None, gy: Any = None, scale: Any = 1.0,
                        device: Any = None) -> Segments:
    """The twin's vectorised numpy route before its loops (b496f6a), fits and merge included."""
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
    return _scale_segments(_dedupe(_fit_runs(mom, runs, nruns, a, t0, q), a), a.scale)



# ======================================================================== data and helpers


def _assert_same(got: Segments, want: Segments):
    for name in Segments._fields:
        x, y = getattr(got, name), getattr(want, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        np.testing.assert_array_equal(x, y, err_msg=name)
        assert np.array_equal(np.signbit(x), np.signbit(y)), name  # no stray -0.0 either


@pytest.fixture(scope="module")
def photo_like():
    """Edge points, gradients and the Hough lines of a noisy, blurred, JPEG-compressed
    render at 576x324 (many points, like a photo)."""
    from vpaccel.camera import Camera, Pose
    from vpaccel.sim import Corridor, render_frame
    from vpaccel.sim.effects import Effects

    import vpaccel.reference.imgproc as ri

    cam = Camera.ardrone2(576, 324)
    fx = Effects(noise_sigma=8.0, noise_seed=2, motion_length=3.0, motion_angle=30.0, jpeg_quality=50)
    img = render_frame(Corridor(seed=5), cam, Pose(x=2.5, y=0.2, z=1.2, yaw=0.1, pitch=0.05), effects=fx,
                       device="cpu").image
    gray = cv2.GaussianBlur(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), (5, 5), 0)
    gx, gy = cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1)
    ep = rh.compact_edges(ri.nms_edges(gx, gy, threshold=20.0), gx=gx, gy=gy)
    lines = rh.hough_lines(ep, gray.shape, gate_deg=4.0, threshold=15, max_lines=128, refine=False)
    return ep, lines, gray.shape, gx, gy


def _scene(rng, shape):
    """Random filled polygons on a mid-gray image (step edges), its Sobel gradients, edge
    points and Hough lines."""
    img = np.full(shape, 110, np.uint8)
    for _ in range(6):
        c = rng.uniform([10, 10], [shape[1] - 10, shape[0] - 10])
        ang = np.sort(rng.uniform(0, 2 * np.pi, int(rng.integers(3, 6))))
        rad = rng.uniform(10, 60, ang.size)
        poly = np.stack([c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang)], 1).round().astype(np.int32)
        cv2.fillPoly(img, [poly], int(rng.integers(0, 256)))
    img = cv2.GaussianBlur(img, (5, 5), 0)
    gx, gy = cv2.Sobel(img, cv2.CV_32F, 1, 0), cv2.Sobel(img, cv2.CV_32F, 0, 1)
    ep = rh.compact_edges((np.hypot(gx, gy) > 60).astype(np.uint8), gx=gx, gy=gy)
    lines = rh.hough_lines(ep, shape, gate_deg=4.0, threshold=15, max_lines=40, refine=False)
    return ep, lines, gx, gy


def _both(lines, pts, shape, **kw):
    """(loops, numpy reference) of one call."""
    return rs.line_segments(lines, pts, shape, **kw), numpy_line_segments(lines, pts, shape, **kw)


# ================================================================= whole calls, bit for bit


OPTIONS = [
    {},
    {"subpixel": False},
    {"grads": False},
    {"weights": "unit"},
    {"weight_scale": 1000.0},  # moments past 2^53: the reference's int64 sums
    {"distance": 0.5, "bin_px": 0.5, "max_gap": 1.0, "min_fill": 0.1},
    {"distance": 2.0, "bin_px": 2.0, "max_angle_deg": 90.0, "min_fill": 0.9},
    {"distance": 0.70710678, "max_runs": 1, "min_length": 0.0, "min_support": 1},  # a band of 45 degrees k - 1
    {"merge_px": 0.0},
    {"merge_px": 4.0, "merge_deg": 10.0, "merge_overlap": 0.0},
    {"scale": (1.25, 1.5)},
]


def _call_kw(opt, ep, gx, gy):
    opt = dict(opt)
    kw = {"count": ep.count}
    if opt.pop("grads", True):
        kw["grads"] = ep.grads
        if opt.pop("subpixel", True):
            kw.update(gx=gx, gy=gy)
    opt.pop("subpixel", None)
    return {**kw, **opt}


@pytest.mark.parametrize("opt", OPTIONS, ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items()) or "defaults")
def test_photo_like_frame_equals_the_numpy_route(photo_like, opt):
    ep, lines, shape, gx, gy = photo_like
    got, want = _both(lines, ep.points, shape, **_call_kw(opt, ep, gx, gy))
    assert want.lines.shape[0] > 5
    _assert_same(got, want)


@pytest.mark.parametrize("shape", [(180, 320), (320, 180), (61, 97)])
def test_random_scenes_equal_the_numpy_route(rng, shape):
    for _ in range(4):
        ep, lines, gx, gy = _scene(rng, shape)
        for opt in OPTIONS[:5]:
            _assert_same(*_both(lines, ep.points, shape, **_call_kw(opt, ep, gx, gy)))


def test_random_lines_and_points_equal_the_numpy_route(rng):
    """Lines of every direction (axis-aligned, 45 degrees, off the image), points anywhere
    (the border included, some listed twice) and random gradients."""
    for h, w in ((40, 70), (90, 30), (7, 5), (1, 1), (2, 9), (9, 2)):
        n = int(rng.integers(1, 3 * h * w + 2))
        pts = np.stack([rng.integers(0, w, n), rng.integers(0, h, n)], axis=1).astype(np.int32)
        pts = np.concatenate([pts, pts[:5], [[0, 0], [w - 1, h - 1], [0, h - 1], [w - 1, 0]]]).astype(np.int32)
        grads = rng.normal(0, 50, (pts.shape[0], 2)).astype(np.float32)
        gx, gy = rng.normal(0, 50, (2, h, w)).astype(np.float32)
        ang = np.concatenate([rng.uniform(0, np.pi, 20), [0.0, np.pi / 2, np.pi / 4, 3 * np.pi / 4]])
        abc = np.stack([np.cos(ang), np.sin(ang), np.zeros(ang.size)], axis=1)
        abc[:, 2] = -(abc[:, 0] * rng.uniform(-5, w + 5, ang.size) + abc[:, 1] * rng.uniform(-5, h + 5, ang.size))
        abc[-1, 2] = -(abc[-1, 0] * (w + 50) + abc[-1, 1] * (h + 50))  # off the image
        for kw in ({}, {"grads": grads}, {"grads": grads, "gx": gx, "gy": gy}, {"grads": grads, "weights": "unit"}):
            for opt in ({"max_angle_deg": 90.0, "min_length": 1.0, "min_support": 1},
                        {"max_angle_deg": 45.0, "distance": 1.5, "max_gap": 0.0, "min_length": 2.0}):
                _assert_same(*_both(abc, pts, (h, w), **kw, **opt))


def test_edge_cases_equal_the_numpy_route():
    line = np.array([[0.0, 1.0, -5.0]])
    row = np.stack([np.arange(3, 40), np.full(37, 5)], axis=1).astype(np.int32)  # 37 points on the line
    grads = np.tile(np.float32([[0.0, 30.0]]), (37, 1))
    for lines, pts, kw in (
            (line, row[:0], {}),  # no points
            (line, row[:1], {"min_length": 0.0, "min_support": 1}),  # one point: no fit (two needed)
            (line, row[:2], {"min_length": 0.0, "min_support": 1}),  # two
            (np.zeros((0, 3)), row, {}),  # no lines
            (line, row, {"count": 0}),
            (line, row, {"grads": -grads}),  # the gradient's sign does not matter
            (line, row, {"grads": np.tile(np.float32([[30.0, 0.0]]), (37, 1))}),  # across the line: none pass
            (line, row, {"grads": grads * 1e-3}),  # weights round to 0: none pass
            (np.array([[0.0, 1.0, -5.0], [0.0, 1.0, -5.0], [0.0, -2.0, 10.0]]), row, {}),  # ties: one kept
            (np.array([[1.0, 0.0, -0.0], [0.0, 1.0, -0.0]]), np.int32([[0, y] for y in range(20)]
                                                                      + [[x, 0] for x in range(20)]), {}),  # border
    ):
        got, want = _both(lines, pts, (30, 50), **kw)
        _assert_same(got, want)
    assert rs.line_segments(line, row, (30, 50)).lines.shape[0] == 1


# ======================================================================== the loops alone


def test_band_walk_holds_every_pair_within_the_distance(rng):
    """The band walk (float32 band starts, widened by their rounding) against every (line,
    point) pair: a superset, each pair once, on two shapes and tolerances."""
    for h, w in ((40, 70), (90, 30)):
        flat = rng.choice(h * w, 400, replace=False)  # one point a pixel (copies: see the index image's test)
        pts = np.stack([flat % w, flat // w], axis=1).astype(np.int32)
        ang = rng.uniform(0, np.pi, 25)
        abc = np.stack([np.cos(ang), np.sin(ang), np.zeros(25)], axis=1)
        abc[:, 2] = -(abc[:, 0] * rng.uniform(-5, w + 5, 25) + abc[:, 1] * rng.uniform(-5, h + 5, 25))
        for tol in (0.5, 1.0, 2.0):
            rad = [sl.band_radius(*abc[li], tol, h, w) for li in range(25)]
            k = {s: max([int(math.floor(2 * r)) + 1 for s2, r in rad if s2 == s], default=1) for s in (True, False)}
            pad = max(k.values())
            idx, extra = sl.index_image(pts, h, w, pad)
            assert extra.size == 0
            out, lo = np.empty(max(h, w) * pad, np.int64), np.empty(max(h, w), np.int32)
            d = np.abs(abc[:, 0:1] * pts[:, 0] + abc[:, 1:2] * pts[:, 1] + abc[:, 2:3])
            for li, (s, r) in enumerate(rad):
                got = out[:sl.walk_band(*abc[li], r, k[s], pad, idx, h, w, out, lo)]
                assert np.unique(got).size == got.size  # each pair once
                assert set(np.flatnonzero(d[li] <= tol)) <= set(got.tolist())
                if tol == 1.0:  # and not much more: the band is floor(2 r) + 1 pixels wide
                    assert got.size <= 3 * np.count_nonzero(d[li] <= 1.5) + 3


def test_index_image_keeps_the_last_copy_and_lists_the_others():
    pts = np.int32([[1, 1], [2, 0], [1, 1], [0, 2], [1, 1]])
    idx, extra = sl.index_image(pts, 3, 3, 1)
    img = idx.reshape(5, 5)[1:-1, 1:-1]
    assert img[1, 1] == 4 and img[0, 2] == 1 and img[2, 0] == 3 and (idx.reshape(5, 5)[0] == -1).all()
    assert extra.tolist() == [0, 2]


@pytest.mark.parametrize("nbins", [1, 2, 7, 64, 701])
def test_line_runs_equal_the_numpy_runs(rng, nbins):
    L = 12
    for max_gap, min_bins, min_fill, R in ((0, 1, 0.0, 16), (2, 3, 0.5, 4), (5, 1, 0.9, 1), (1, 2, 1.0, 3)):
        dens = rng.uniform(0.0, 1.0, size=(L, 1))
        occ = rng.random((L, nbins)) < dens
        occ[0], occ[1] = False, True
        a = type("A", (), dict(nbins=nbins, max_runs=R, max_gap=max_gap, min_bins=min_bins, min_fill=min_fill))
        want_runs, want_n, want_row = _find_runs(np.flatnonzero(occ.ravel()), L, a)
        for li in range(L):
            runs, slot = np.full((R, 2), -7, np.int32), np.full(nbins, -9, np.int64)
            on = np.flatnonzero(occ[li])
            n = sl.line_runs(on, on.size, max_gap, min_bins, min_fill, runs, slot)
            assert n == want_n[li]
            np.testing.assert_array_equal(runs[:n], want_runs[li, :n])
            row = want_row.reshape(L, nbins)[li, on]
            np.testing.assert_array_equal(slot[on], np.where(row >= 0, row - li * R, -1))


def test_sorted_bins_are_the_distinct_bins_ascending(rng):
    ub = np.empty(300, np.int64)
    for bins in (np.arange(100) // 3, np.arange(100)[::-1] // 2, rng.integers(0, 50, 300), np.zeros(1, np.int64),
                 np.zeros(0, np.int64), np.r_[np.arange(40) // 2, 3, 90, 0][::-1]):
        bins = np.ascontiguousarray(bins, dtype=np.int64)
        nu = sl.sorted_bins(bins, bins.size, ub)
        np.testing.assert_array_equal(ub[:nu], np.unique(bins))


def test_subpixel_offsets_equal_the_numpy_ones(photo_like, rng):
    ep, _, shape, gx, gy = photo_like
    h, w = shape
    border = np.int32([[0, 5], [w - 1, 5], [5, 0], [5, h - 1], [0, 0], [w - 1, h - 1]])
    pts = np.concatenate([ep.points[:3000], border])
    grd = np.concatenate([ep.grads[:3000], np.float32([[1, 0], [1, 0], [0, 1], [0, 1], [1, 1], [0, -1]])])
    sx, sy = _subpixel(pts, grd, gx, gy)
    n = pts.shape[0]
    got = np.full((2, n), np.nan)
    sl.subpixel_offsets(np.arange(n), n, pts, grd, gx.ravel(), gy.ravel(), h, w, got[0], got[1])
    assert np.count_nonzero(sx) > 100 and np.count_nonzero(sy) > 100
    np.testing.assert_array_equal(got[0], sx)
    np.testing.assert_array_equal(got[1], sy)


def _args(abc, shape=(324, 576), **kw) -> _Args:
    opts = dict(distance=1.0, max_angle_deg=6.0, bin_px=1.0, max_gap=3.0, min_length=12.0, min_fill=0.3,
                max_runs=16, weights="gradient", weight_scale=1.0, min_support=8, merge_px=1.5, merge_deg=2.0,
                merge_overlap=0.5, scale=1.0)
    opts.update(kw)
    return _check_segment_args(abc, shape, *opts.values())


@pytest.mark.parametrize("q", [1, SUBPIXEL_STEPS])
def test_fits_equal_the_numpy_fits(rng, q):
    """Random moments of point sets (spread along a line, isotropic, one pixel, collinear
    on an axis), some runs under the support: the loop's fits against the numpy ones."""
    L, R = 20, 4
    ang = rng.uniform(0, np.pi, L)
    a = _args(np.stack([np.cos(ang), np.sin(ang), rng.uniform(-300, 0, L)], axis=1), max_runs=R, min_support=5)
    mom = np.zeros((L * R, _NMOM), np.int64)
    for row in range(L * R):
        n = int(rng.integers(1, 60))
        kind = row % 4
        t = rng.uniform(-200, 200, n)
        x, y = {0: (t * 0.8 + rng.normal(0, 1, n), t * 0.6), 1: (rng.normal(0, 3, n), rng.normal(0, 3, n)),
                2: (np.full(n, 3.0), np.full(n, -2.0)), 3: (t, np.zeros(n))}[kind]
        dx, dy, wv = np.rint(x * q).astype(np.int64), np.rint(y * q).astype(np.int64), rng.integers(1, 9, n)
        mom[row] = [n, wv.sum(), (wv * dx).sum(), (wv * dy).sum(), (wv * dx * dx).sum(), (wv * dx * dy).sum(),
                    (wv * dy * dy).sum()]
    runs = np.sort(rng.integers(0, a.nbins, (L, R, 2)), axis=2).astype(np.int32)
    nruns = rng.integers(0, R + 1, L).astype(np.int32)
    t0 = _origins(a.abc, a.shape, a.bin_px)
    want = _fit_runs(mom, runs, nruns, a, t0, q)
    assert want.lines.shape[0] > 10
    _assert_same(cs._fit_runs(mom, runs, nruns, a, t0, q), want)


@pytest.mark.parametrize("n", [2, 150, 400])  # 400: the reference's sorted pair search
def test_merge_equals_the_numpy_merge(rng, n):
    """Near-duplicate segments (tight groups of directions and offsets, equal weights)
    and others: the loop's merge against the numpy one's."""
    base = rng.uniform(0, np.pi, max(1, n // 8))
    ang = base[rng.integers(0, base.size, n)] + rng.normal(0, 0.02, n)
    off = rng.integers(0, 4, n) * 200.0 + rng.normal(0, 1.0, n)
    Ln = _canonical(np.stack([np.cos(ang), np.sin(ang), -off], axis=1), hypot=False)
    t = np.sort(rng.uniform(-300, 300, (n, 2)), axis=1)
    foot = -Ln[:, 2:3] * Ln[:, :2]
    E = np.concatenate([foot + t[:, :1] * np.stack([Ln[:, 1], -Ln[:, 0]], 1),
                        foot + t[:, 1:] * np.stack([Ln[:, 1], -Ln[:, 0]], 1)], axis=1)
    w = rng.integers(1, 6, n).astype(np.int64)  # many ties
    seg = Segments(Ln, E, _lengths(E), w.copy(), w, np.zeros(n), np.arange(n, dtype=np.int64))
    for kw in ({}, {"merge_px": 3.0, "merge_deg": 5.0, "merge_overlap": 0.1}, {"merge_deg": 90.0, "merge_overlap": 0.0}):
        a = _args(Ln, (600, 600), **kw)
        want = _dedupe(seg, a)
        assert n < 150 or 0 < want.lines.shape[0] < n
        _assert_same(cs._dedupe(seg, a), want)


def test_merge_ties():
    """Exact ties: end to end (no overlap is not more than none), equal weights (the lower
    index covers), inside: analytic outcome, the loop and the numpy merge."""
    Ln = np.tile([[0.0, 1.0, -5.0]], (5, 1))
    E = np.array([[0, 5, 10, 5], [10, 5, 20, 5], [2, 5, 8, 5], [0, 5, 10, 5], [0, 6.5, 10, 6.5]], np.float64)
    w = np.array([5, 3, 3, 5, 1], np.int64)
    seg = Segments(Ln, E, _lengths(E), w, w, np.zeros(5), np.arange(5, dtype=np.int64))
    a = _args(Ln, (40, 40), merge_overlap=0.0)
    for got in (cs._dedupe(seg, a), _dedupe(seg, a)):
        assert got.parents.tolist() == [0, 1]  # 4: 1.5 px off, within merge_px
    a = _args(Ln, (40, 40), merge_overlap=0.0, merge_px=1.49)
    for got in (cs._dedupe(seg, a), _dedupe(seg, a)):
        assert got.parents.tolist() == [0, 1, 4]
