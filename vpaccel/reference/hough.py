"""numpy twins of :mod:`vpaccel.hough` (CPU, numpy in and out): the detector's CPU path.

Same names, signatures and outputs as the Warp ops; ``device`` is accepted for signature
parity and ignored. They replay the kernels' arithmetic exactly (integer bins, float32
gates and OpenCV's float32 polar tables evaluated un-fused, float64 inlier tests, integer
moments), so the Warp results equal them bit for bit, and they take shortcuts that cannot
change a result (``tests/test_cpu_path.py`` checks each against brute force):

* compaction: ``cv2.findNonZero`` (row-major, as ``np.nonzero``);
* gated dual votes: each point's passing slopes are one interval, found analytically and
  fixed by the kernel's float32 test on a few slopes about each end (:func:`_gate_ranges`);
  for integer gradients (Sobel of 8-bit images) the intervals come from a table of every
  ``(|g_u|, |g_v|) <= 1020`` per gate, filled from that function on first use, the signs by
  the gate's exact symmetry (:func:`_gate_lookup`, a compiled loop);
* :func:`hough_lines` counts the votes of each interval into padded int16 accumulators
  (int32 from 2^15 points) in a compiled loop, and lists the cells over the threshold in
  another (:mod:`._hough_loops`, numba, imported on first use; this module never imports
  Warp); the bins are the kernel's integer formula (``S | K``), both spaces in one pass;
* :func:`hough_peaks` and the chain test the window only on the cells over the threshold,
  in a compiled loop, the accumulator held in a zero border;
* refinement: the float64 inlier tests on candidate pairs only (found in float32 with a
  slack, reused while a line moves less than a margin), exact integer moments;
* polar votes: blocks of angles of cache size.

Matrix products are kept small enough for OpenBLAS to run them on one thread.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import cv2
import numpy as np

from .._checks import check_image as _check_image
from .._checks import check_int, check_number
from ..core import hough as _hough
from ..core.hough import (  # lines_from_peaks is host numpy on both sides: one implementation
    DEFAULT_SLOPE_STEPS,
    MAX_ACCUMULATOR_CELLS,
    check_cells,
    lines_from_peaks,
    DualGeometry,
    DualVotes,
    EdgePoints,
    Lines,
    Peaks,
    PolarGeometry,
    PolarVotes,
    _as_edges,
    _check_peak_args,
    _check_points,
    _check_refine_args,
    _check_scale,
    _check_shape,
    _finish_peaks,
    _fit_moments,
    _gate_sin2,
    _scale_lines,
    dual_geometry,
    polar_geometry,
)

# the same op names as vpaccel.hough (its classes and constants aside)
__all__ = list(_hough.OPS)

#: numpy only: a Warp array is refused by name (the twins never hand one to OpenCV)
check_image = functools.partial(_check_image, warp=False)


def compact_edges(edges: Any, *, gx: Any = None, gy: Any = None, capacity: int | None = None,
                  device: Any = None) -> EdgePoints:
    """The edge pixels as (x, y) int32 pairs in row-major order (``cv2.findNonZero``, the
    order of ``np.nonzero``), gradients gathered."""
    edges, info = _as_edges(edges)
    if not isinstance(edges, np.ndarray):
        raise TypeError("`edges` must be a numpy array for the numpy twin")
    if (gx is None) != (gy is None):
        raise ValueError("`gx` and `gy` must be given together (both or neither)")
    cap = info.h * info.w if capacity is None else check_int(capacity, "capacity", lo=1)
    if gx is not None:
        for name, g in (("gx", gx), ("gy", gy)):
            if not isinstance(g, np.ndarray) or g.shape != (info.h, info.w):
                raise ValueError(f"`{name}` must be a numpy array of the shape of `edges` {(info.h, info.w)}")
    found = cv2.findNonZero(edges)
    pts = np.zeros((0, 2), np.int32) if found is None else found.reshape(-1, 2)
    n = pts.shape[0]
    m = min(n, cap)
    pts = np.ascontiguousarray(pts[:m], dtype=np.int32)
    grads = None
    if gx is not None:
        flat = pts[:, 1] * np.intp(info.w) + pts[:, 0]
        grads = np.empty((m, 2), np.float32)
        grads[:, 0] = np.ravel(gx).take(flat)  # float32 of the gathered value == gathered float32 value
        grads[:, 1] = np.ravel(gy).take(flat)
    return EdgePoints(pts, grads, n)


def _uv(pts: np.ndarray, grads: np.ndarray | None, space: int):
    if space == 0:
        return pts[:, 0], pts[:, 1], (None if grads is None else grads[:, 0]), (None if grads is None else grads[:, 1])
    return pts[:, 1], pts[:, 0], (None if grads is None else grads[:, 1]), (None if grads is None else grads[:, 0])


def _gate_ok(gu: np.ndarray, gv: np.ndarray, k: np.ndarray, slopes: int, sin2: float) -> np.ndarray:
    """The kernel's float32 gate, operation for operation (arrays broadcast)."""
    kf = k.astype(np.float32)
    big = np.float32(slopes)
    t = gu * big + gv * kf
    return ~(t * t > np.float32(sin2) * ((gu * gu + gv * gv) * (big * big + kf * kf)))


def _brute_ranges(gu, gv, K, sin2):
    """(point index, k) pairs of every slope that passes the gate (all 2K + 1 tested)."""
    k = np.arange(-K, K + 1)
    idx, j = np.nonzero(_gate_ok(gu[:, None], gv[:, None], k[None, :], K, sin2))
    return idx, j - K


def _valid_bits(start: np.ndarray, W: int, K: int) -> np.ndarray:
    """Bit i set where ``-K <= start + i <= K`` (0 <= i < W)."""
    lo = np.clip(-K - start, 0, W)
    hi = np.clip(K - start + 1, 0, W)  # bits below `hi`
    return ((np.int64(1) << hi) - 1) & ~((np.int64(1) << lo) - 1)


def _band_bits(gu: np.ndarray, gv: np.ndarray, a: np.ndarray, c: np.ndarray, W: int, K: int, sin2: float):
    """The kernel's gate for ``k = a + i`` (bits i of L) and ``k = c + i`` (of U),
    ``0 <= i < W <= 26`` (2 W bits in an int64); slopes outside ``[-K, K]`` fail. The float32 operations are the
    kernel's, with the point's terms computed once (IEEE products and sums commute)."""
    ar = np.arange(W, dtype=np.float32)[:, None]
    k = np.empty((2 * W, a.size), np.float32)  # (slope, point): long rows
    np.add(a.astype(np.float32), ar, out=k[:W])  # exact: |k| < 2^24
    np.add(c.astype(np.float32), ar, out=k[W:])
    big = np.float32(K)
    t = k * gv  # gv * kf
    t += gu * big  # gu * K + gv * kf
    t *= t
    rhs = k * k
    rhs += big * big  # K^2 + kf^2
    rhs *= gu * gu + gv * gv
    rhs *= np.float32(sin2)
    ok = t <= rhs  # == not (t * t > rhs): every value is finite here
    # bits: an integer product with powers of two (numpy's own loop, no BLAS threads)
    X = (np.int64(1) << np.arange(2 * W, dtype=np.int64)) @ ok.view(np.uint8)
    full = np.int64((1 << W) - 1)
    L, U = X & full, (X >> np.int64(W)) & full
    # slopes outside [-K, K] fail: only bands that reach past an end need the mask
    e = np.flatnonzero((np.minimum(a, c) < -K) | (np.maximum(a, c) > K - W + 1))
    if e.size:
        L[e] &= _valid_bits(a[e], W, K)
        U[e] &= _valid_bits(c[e], W, K)
    return L, U


def _low(x: np.ndarray) -> np.ndarray:
    """Index of the lowest set bit (64 for 0)."""
    return np.bitwise_count((x & -x) - 1).astype(np.int64)


def _run(x: np.ndarray) -> np.ndarray:
    """True where the set bits of x are one run (or none)."""
    return (x & (x + (x & -x))) == 0


def _window_pairs(gu, gv, idx, lo, hi, K, sin2):
    """(point, k) pairs passing the gate among ``lo[i] <= k <= hi[i]`` of points ``idx``."""
    lo = np.maximum(lo, -K)
    cnt = np.maximum(np.minimum(hi, K) - lo + 1, 0)
    k, owner = _ranges(lo, cnt)
    p = idx[owner]
    ok = _gate_ok(gu[p], gv[p], k, K, sin2)
    return p[ok], k[ok]


def _band_intervals(gu, gv, a, c, W: int, K: int, sin2: float):
    """Each point's passing slopes ``lo .. hi`` from the kernel's gate on its two bands
    (slopes ``a + i`` and ``c + i``, ``0 <= i < W``), and whether the tested slopes agree
    with one interval (``good``)."""
    L, U = _band_bits(gu, gv, a, c, W, K, sin2)
    # a gap (untested inner slopes a + W .. c - 1): L's run ends at its top bit, U's starts at bit 0
    top = np.int64(1) << np.int64(W)
    good = ((L == 0) | (L + (L & -L) == top)) & ((U & (U + 1)) == 0)
    lo = np.where(L != 0, a + _low(L), a + W)
    hi = np.where(U != 0, c + np.bitwise_count(U).astype(np.int64) - 1, c - 1)
    ng = np.flatnonzero(c <= a + W)  # no gap (near the ends of the slopes): one window from min(a, c)
    if ng.size:
        an, cn = a[ng], c[ng]
        s0 = np.minimum(an, cn)
        X = (L[ng] << (an - s0)) | (U[ng] << (cn - s0))
        good[ng] = _run(X)
        lo[ng] = s0 + _low(X)
        hi[ng] = np.where(X != 0, lo[ng] + np.bitwise_count(X).astype(np.int64) - 1, lo[ng] - 1)
    return lo, hi, good


def _gate_ranges(gu: np.ndarray, gv: np.ndarray, K: int, sin2: float, gate_deg: float):
    """The slopes that pass the kernel's float32 gate, per point.

    Returns ``(klo, khi, pi, pk)``: point ``i`` passes for ``klo[i] <= k <= khi[i]``
    (empty when ``klo > khi``) and for the extra pairs ``(pi, pk)``. The interval is the
    analytic one (the directions within ``delta`` of the normal of the gradient, float64,
    ``delta`` from the float32 ``sin2``), the float32 test applied to the ``2 m + 2``
    slopes about each end (:func:`vpaccel.core.hough.gate_margin`): the slopes between the bands pass, those
    beyond fail. A point whose tested slopes do not form one interval with the untested
    inner ones (none seen), or a wide band, gets every slope of its padded interval
    tested; gradients whose float32 squares could under- or overflow, and gates over 40
    degrees (whose slopes may form two intervals), get all ``2 K + 1`` slopes tested.
    """
    n = gu.size
    m, d, far = _hough.gate_band(K, sin2)  # far: the closest slope direction (+-45 deg) lies
    klo = np.zeros(n, np.int64)            # m + 1 steps or more outside the arc: no slope passes
    khi = np.full(n, -1, np.int64)
    if m < 0:
        pi, pk = _brute_ranges(gu, gv, K, sin2)
        return klo, khi, pi, pk
    zero = (gu == 0) & (gv == 0)
    klo[zero], khi[zero] = -K, K
    amax = np.maximum(np.abs(gu), np.abs(gv))
    dom = (amax >= np.float32(1e-10)) & (amax <= np.float32(1e15))  # float32 squares stay normal
    phi = np.arctan2(gu.astype(np.float64), -gv.astype(np.float64))  # the line normal to g, (-pi, pi]
    phi = np.where(phi > np.pi / 2, phi - np.pi, np.where(phi <= -np.pi / 2, phi + np.pi, phi))
    sel = np.flatnonzero(dom & (phi - d <= far) & (phi + d >= -far))
    extra = []
    if sel.size:
        q = math.pi / 4
        a = np.floor(K * np.tan(np.clip(phi[sel] - d, -q, q))).astype(np.int64) - m  # lower band start
        b = np.ceil(K * np.tan(np.clip(phi[sel] + d, -q, q))).astype(np.int64) + m  # upper band end
        W = 2 * m + 2
        if W <= 26:
            lo, hi, good = _band_intervals(gu[sel], gv[sel], a, b - W + 1, W, K, sin2)
            klo[sel], khi[sel] = lo, hi
            bad = ~good
            klo[sel[bad]], khi[sel[bad]] = 0, -1
            if bad.any():
                extra.append(_window_pairs(gu, gv, sel[bad], a[bad], b[bad], K, sin2))
        else:
            extra.append(_window_pairs(gu, gv, sel, a, b, K, sin2))
    out = np.flatnonzero(~dom & ~zero)
    if out.size:
        bi, bk = _brute_ranges(gu[out], gv[out], K, sin2)
        extra.append((out[bi], bk))
    if not extra:
        return klo, khi, np.zeros(0, np.int64), np.zeros(0, np.int64)
    return klo, khi, np.concatenate([e[0] for e in extra]), np.concatenate([e[1] for e in extra])


# Gate look-up: the intervals of every integer gradient (|g_u|, |g_v|) <= _GATE_MAX (Sobel
# 3x3 of 8-bit images: 4 * 255), per (K, sin2), filled on first use (4 MB each)
_GATE_MAX = 1020
_GATE_LUTS: dict = {}


def _gate_table(K: int, sin2: float, gate_deg: float):
    """The (codes, rows filled) of one gate's look-up table; a code is ``(klo + K) << 16 |
    (khi + K + 1)`` (-1: not filled, or a gradient whose slopes are not one interval)."""
    key = (K, sin2, gate_deg)
    lut = _GATE_LUTS.get(key)
    if lut is None:
        if len(_GATE_LUTS) >= 4:
            _GATE_LUTS.clear()
        n = _GATE_MAX + 1
        lut = _GATE_LUTS[key] = (np.full(n * n, -1, np.int32), np.zeros(n, bool))
    return lut


def _gate_store(codes: np.ndarray, cells: np.ndarray, K: int, sin2: float, gate_deg: float) -> None:
    """Fill the table's ``cells`` (flat ``|g_u| (_GATE_MAX + 1) + |g_v|``) by :func:`_gate_ranges`."""
    gu, gv = np.divmod(cells, _GATE_MAX + 1)
    klo, khi, pi, _ = _gate_ranges(gu.astype(np.float32), gv.astype(np.float32), K, sin2, gate_deg)
    empty = khi < klo
    klo[empty], khi[empty] = 0, -1
    code = ((klo + K) << 16) | (khi + K + 1)
    code[pi] = -1  # extra pairs: computed directly each time
    codes[cells] = code


# rows of the table filled whole per call at most (the rows most missed first); other
# missing cells are filled alone. A frame needs some 400 rows; all at once cost ~0.1 s.
_GATE_ROWS = 8


def _gate_update(codes: np.ndarray, done: np.ndarray, missing: np.ndarray, K: int, sin2: float, gate_deg: float):
    """Fill the ``missing`` cells of the table: whole rows for up to ``_GATE_ROWS`` of
    their rows not yet done, the cells alone for the others."""
    n = _GATE_MAX + 1
    rows, hits = np.unique(missing // n, return_counts=True)
    new = ~done[rows]
    rows, hits = rows[new], hits[new]
    whole = rows[np.argsort(-hits, kind="stable")[:_GATE_ROWS]]
    if whole.size:
        _gate_store(codes, (whole[:, None] * n + np.arange(n)).ravel(), K, sin2, gate_deg)
        done[whole] = True
    rest = np.unique(missing[~done[missing // n]])
    if rest.size:
        _gate_store(codes, rest, K, sin2, gate_deg)


def _gate_lookup(gu: np.ndarray, gv: np.ndarray, K: int, sin2: float, gate_deg: float):
    """:func:`_gate_ranges` by the gate's look-up table when every gradient is an integer
    of at most ``_GATE_MAX`` (else computed), in a compiled loop. The float32 gate is
    symmetric: ``(-g_u, -g_v)`` passes the slopes of ``(g_u, g_v)``, and ``(g_u, -g_v)``
    their negatives (IEEE negation is exact), so the table holds ``(|g_u|, |g_v|)`` only.
    Empty intervals may come as ``klo = khi + 1`` other than ``(0, -1)``."""
    if K >= 32767:
        return _gate_ranges(gu, gv, K, sin2, gate_deg)
    from . import _hough_loops

    codes, done = _gate_table(K, sin2, gate_deg)
    fits, klo, khi, miss = _hough_loops.gate_intervals(gu, gv, codes, K, _GATE_MAX)
    if not fits:
        return _gate_ranges(gu, gv, K, sin2, gate_deg)
    none = np.zeros(0, np.int64)
    if miss.size:  # cells not filled yet (the first frames)
        gm, vm = gu[miss], gv[miss]
        _gate_update(codes, done, np.abs(gm).astype(np.intp) * (_GATE_MAX + 1) + np.abs(vm).astype(np.intp),
                     K, sin2, gate_deg)
        _, klo[miss], khi[miss], again = _hough_loops.gate_intervals(gm, vm, codes, K, _GATE_MAX)
        if again.size:  # gradients the table cannot hold (none from Sobel)
            miss = miss[again]
            mlo, mhi, pi, pk = _gate_ranges(gu[miss], gv[miss], K, sin2, gate_deg)
            klo[miss], khi[miss] = mlo, mhi
            return klo, khi, miss[pi], pk
    return klo, khi, none, none


def _layout(geo: DualGeometry, pad: int):
    """The sizes of both padded accumulators laid end to end (``Rp Cp`` cells each, ``Rp
    = R + 2 pad``, ``Cp = C + 2 pad``) when their bins are a table's (the step ``S``
    divides ``K``, int32 indices), else None."""
    K, S = geo.slopes, geo.step
    sizes = [(geo.shape(s)[0] + 2 * pad) * (geo.shape(s)[1] + 2 * pad) for s in (0, 1)]
    if K % S or (geo.width + geo.height) * (2 * K + 1) > 1 << 22 or sum(sizes) >= 2**31 - 1:
        return None
    return sizes


def _ranges(starts: np.ndarray, counts: np.ndarray):
    """Concatenation of the integer ranges ``starts[i] + (0 .. counts[i] - 1)`` and the
    index ``i`` of each element's range (counts >= 0)."""
    total = int(counts.sum())
    csum = np.cumsum(counts) - counts
    owner = np.repeat(np.arange(counts.size), counts)
    pos = np.arange(total, dtype=np.int64)
    pos += (starts - csum)[owner]
    return pos, owner


def _both(pts, grads):
    """(u, v, gu, gv) of the shallow space's points followed by the steep space's."""
    x, y = pts[:, 0], pts[:, 1]
    u, v = np.concatenate([x, y]), np.concatenate([y, x])
    if grads is None:
        return u, v, None, None
    gx, gy = grads[:, 0], grads[:, 1]
    return u, v, np.concatenate([gx, gy]), np.concatenate([gy, gx])


def _vote_intervals(pts, grads, geo: DualGeometry, sin2, gate_deg):
    """Each (point, space) entry's row of the bin table, ``v K / S`` (int32) and its
    passing slopes ``klo..khi``; the gate's extra (point, slope) pairs (none from Sobel
    gradients) follow as entries of one slope each."""
    K = geo.slopes
    n = pts.shape[0]
    u, v, gu, gv = _both(pts, grads)
    row = u.astype(np.int64)
    row[n:] += geo.width  # the steep space's rows of the table
    vq = v.astype(np.int32) * np.int32(K // geo.step)
    if sin2 is None:
        full = np.full(2 * n, K, np.int64)
        return row, vq, -full, full
    klo, khi, pi, pk = _gate_lookup(gu, gv, K, sin2, gate_deg)
    if pi.size:
        return np.concatenate([row, row[pi]]), np.concatenate([vq, vq[pi]]), np.concatenate([klo, pk]), \
            np.concatenate([khi, pk])
    return row, vq, klo, khi


def _counted(pts, grads, geo: DualGeometry, pad: int, sin2, gate_deg, t: int):
    """Every vote counted into the padded accumulators of :func:`_layout` (which must
    apply; int16 counts when there are fewer than 2^15 points: a cell has at most one vote
    per point, else int32) and the cells with at least ``t`` votes, ascending (none for
    ``t < 1``): by the compiled loops (:func:`._hough_loops.count_votes`, the bin table's
    formula, then :func:`._hough_loops.cells_over`)."""
    K = geo.slopes
    (R0, C0), (R1, C1) = geo.shape(0), geo.shape(1)
    cp0, cp1 = C0 + 2 * pad, C1 + 2 * pad
    n0 = (R0 + 2 * pad) * cp0
    ncell = n0 + (R1 + 2 * pad) * cp1
    row, vq, klo, khi = _vote_intervals(pts, grads, geo, sin2, gate_deg)
    from . import _hough_loops

    acc = np.zeros(ncell, np.int16 if pts.shape[0] < 2**15 else np.int32)
    total = _hough_loops.count_votes(row, vq, klo, khi, geo.width, K, geo.step, pad, cp0, cp1, n0, geo.offset(0),
                                     geo.offset(1), geo.centre(0), geo.centre(1), acc)
    if t < 1:
        return acc, np.zeros(0, np.int64)
    return acc, _hough_loops.cells_over(acc, t, min(total // t, ncell))  # a listed cell holds >= t votes


def _votes_space(pts, grads, geo: DualGeometry, space: int, sin2, gate_deg) -> np.ndarray:
    """Flat indices of every vote of one space by the kernel's integer formula (any ``S``)."""
    u, v, gu, gv = _uv(pts, grads, space)
    K, S = geo.slopes, geo.step
    shape = geo.shape(space)
    n = u.size
    # int32 is enough for every bin and flat index unless the accumulator is huge
    it = np.int32 if shape[0] * shape[1] < 2**31 - 1 else np.int64
    if sin2 is None:
        parts = [(np.repeat(np.arange(n), 2 * K + 1), np.tile(np.arange(-K, K + 1, dtype=it), n))]
    else:
        klo, khi, pi, pk = _gate_lookup(gu, gv, K, sin2, gate_deg)
        k, owner = _ranges(klo, np.maximum(khi - klo + 1, 0))
        parts = [(owner, k.astype(it))]
        if pi.size:
            parts.append((pi, pk.astype(it)))
    out = []
    for idx, k in parts:
        num = v[idx].astype(it) * it(K) + it(geo.offset(space))
        num -= (u[idx].astype(it) - it(geo.centre(space))) * k
        if S & (S - 1) == 0:  # power of two: a shift is floor division for non-negative values
            num >>= it(S.bit_length() - 1)
        else:
            num //= it(S)
        num += (k + it(K)) * it(shape[1])
        out.append(num)
    return out[0] if len(out) == 1 else np.concatenate(out)


def _dual_counts(pts, grads, geo: DualGeometry, sin2, gate_deg) -> tuple[np.ndarray, np.ndarray]:
    """Both spaces' votes (integer counts): counted by :func:`_counted` when the bins are
    a table's, else ``np.bincount`` of every vote's flat index."""
    s0, s1 = geo.shape(0), geo.shape(1)
    n0, n1 = s0[0] * s0[1], s1[0] * s1[1]
    if _layout(geo, 0) is not None:
        acc, _ = _counted(pts, grads, geo, 0, sin2, gate_deg, 0)
        return acc[:n0].reshape(s0), acc[n0:].reshape(s1)
    return tuple(np.bincount(_votes_space(pts, grads, geo, s, sin2, gate_deg), minlength=n).reshape(shp)
                 for s, n, shp in ((0, n0, s0), (1, n1, s1)))


def _dual_prepare(points, shape, count, grads, slope_steps, intercept_step, gate_deg):
    shp = _check_shape(shape)
    pts, cnt, grd, on_warp = _check_points(points, count, grads, shp)
    if on_warp:
        raise TypeError("`points` must be numpy for the numpy twin")
    geo = dual_geometry(shp, slope_steps=slope_steps, intercept_step=intercept_step)
    check_cells((geo.shape(0), geo.shape(1)), shp)
    sin2 = _gate_sin2(gate_deg)
    if sin2 is not None and grd is None:
        raise ValueError("`gate_deg` needs `grads` (the gradient of every point)")
    g = float(gate_deg) if gate_deg is not None else None
    return pts, grd, geo, sin2, g


def hough_dual(points: Any, shape: Any, *, count: Any = None, grads: Any = None,
               slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0,
               gate_deg: float | None = None, device: Any = None) -> DualVotes:
    """Dual-space votes: the integer bins of every (point, slope), counted.

    With a gate, each point's passing slopes are one interval found analytically, the
    float32 gate applied only at its ends (:func:`_gate_ranges`); with ``S | K`` the votes
    of each interval are counted by a compiled loop (the bin table's formula), else by
    ``np.bincount`` of every vote's flat index.
    """
    pts, grd, geo, sin2, g = _dual_prepare(points, shape, count, grads, slope_steps, intercept_step, gate_deg)
    return DualVotes(*(c.astype(np.int32) for c in _dual_counts(pts, grd, geo, sin2, g)), geo)


def hough_polar(edges: Any, *, rho: float = 1.0, theta: float = np.pi / 180, min_theta: float = 0.0,
                max_theta: float = np.pi, device: Any = None) -> PolarVotes:
    """OpenCV's ``HoughLinesStandard`` accumulator (no border), float32 un-fused as OpenCV."""
    edges, info = _as_edges(edges)
    if not isinstance(edges, np.ndarray):
        raise TypeError("`edges` must be a numpy array for the numpy twin")
    geo = polar_geometry((info.h, info.w), rho=rho, theta=theta, min_theta=min_theta, max_theta=max_theta)
    shape = (geo.numangle, geo.numrho)
    check_cells((shape,), (info.h, info.w))
    _, tab_cos, tab_sin = geo.tables()
    found = cv2.findNonZero(edges)
    if found is None:
        return PolarVotes(np.zeros(shape, np.int32), geo)
    xy = found.reshape(-1, 2).astype(np.float32)  # exact: coordinates < 2^24
    x, y = xy[:, 0].copy(), xy[:, 1].copy()
    out = np.empty(shape, np.int32)
    # blocks of angles in (angle, point) layout (long rows, cache-sized temporaries)
    step = max(1, (1 << 18) // x.size)
    for n0 in range(0, geo.numangle, step):
        n1 = min(n0 + step, geo.numangle)
        t = np.multiply.outer(tab_cos[n0:n1], x)
        t += np.multiply.outer(tab_sin[n0:n1], y)  # x cos_n + y sin_n, each product rounded, as OpenCV
        r = np.rint(t, out=t).astype(np.int32)  # half to even, as cvRound
        r += np.int32(geo.rho_offset)
        if r.min() < 0 or r.max() >= geo.numrho:
            r[(r < 0) | (r >= geo.numrho)] = -1
            r += 1  # votes out of range go to a bin dropped below
            r += (np.arange(n1 - n0, dtype=np.int32) * np.int32(geo.numrho + 1))[:, None]
            out[n0:n1] = np.bincount(r.ravel(), minlength=(n1 - n0) * (geo.numrho + 1)).reshape(
                n1 - n0, geo.numrho + 1)[:, 1:]
        else:
            r += (np.arange(n1 - n0, dtype=np.int32) * np.int32(geo.numrho))[:, None]
            out[n0:n1] = np.bincount(r.ravel(), minlength=(n1 - n0) * geo.numrho).reshape(n1 - n0, geo.numrho)
    return PolarVotes(out, geo)


def _window_peaks(acc: np.ndarray, at: np.ndarray, base: int, shape, pad: int, r: int, k: int, cap: int, how: str):
    """:func:`hough_peaks` of one accumulator laid out in the flat ``acc`` from ``base``
    with ``pad >= max(r, 1)`` cells of zero border (``C + 2 pad`` a row): ``at`` its cells
    with at least the threshold's votes (ascending). The window rule, in a compiled loop
    (:func:`._hough_loops.window_peaks`): no cell of the window before the peak in raster
    order with as many votes, none after it with more; cells under the threshold cannot
    block one over it, nor can the border (the kernel's outside)."""
    from . import _hough_loops

    R, C = shape
    Cp = C + 2 * pad
    n, cells, votes, hood = _hough_loops.window_peaks(acc, at, Cp, r, cap)
    rows, cols = np.divmod(cells - base, Cp)
    return _finish_peaks(n, np.stack([rows - pad, cols - pad], axis=1), votes, hood, k, how, (R, C))


def _peaks(acc: np.ndarray, t: int, r: int, k: int, cap: int, how: str):
    """:func:`hough_peaks` on a checked integer accumulator: copied into a zero border."""
    pad = max(r, 1)
    buf = np.zeros((acc.shape[0] + 2 * pad, acc.shape[1] + 2 * pad), acc.dtype)
    buf[pad:-pad, pad:-pad] = acc
    flat = buf.ravel()
    return _window_peaks(flat, np.flatnonzero(flat >= t), 0, acc.shape, pad, r, k, cap, how)


def _dual_peaks(pts, grads, geo: DualGeometry, sin2, gate_deg, t, r, k, cap, how):
    """Peaks of both spaces: the votes counted into padded accumulators with the cells
    over the threshold listed (:func:`_counted`) when the bins are a table's, else from
    the dense counts."""
    pad = max(r, 1)
    if _layout(geo, pad) is None:
        return tuple(_peaks(c, t, r, k, cap, how) for c in _dual_counts(pts, grads, geo, sin2, gate_deg))
    acc, at = _counted(pts, grads, geo, pad, sin2, gate_deg, t)
    (R0, C0), (R1, C1) = geo.shape(0), geo.shape(1)
    n0 = (R0 + 2 * pad) * (C0 + 2 * pad)
    cut = int(np.searchsorted(at, n0))
    return (_window_peaks(acc, at[:cut], 0, (R0, C0), pad, r, k, cap, how),
            _window_peaks(acc, at[cut:], n0, (R1, C1), pad, r, k, cap, how))


def hough_peaks(votes: Any, *, threshold: int = 20, radius: int = 2, max_peaks: int = 64,
                capacity: int = 4096, refine: str = "parabola", device: Any = None):
    """The kernel's window maximum with raster-order tie-breaking, on candidate cells only."""
    t, r, k, cap, how = _check_peak_args(threshold, radius, max_peaks, capacity, refine)
    check_image(votes, "votes", dtypes=(np.int32,))
    if not isinstance(votes, np.ndarray):
        raise TypeError("`votes` must be a numpy array for the numpy twin")
    return _peaks(votes, t, r, k, cap, how)


# Distance slack (pixels) of the candidate (line, point) pairs kept for the refinement's
# later iterations: a line that moves less than this over the points' bounding box needs
# only its candidates tested again.
_NEAR_MARGIN = 3.0


class _Refiner:
    """The kernel's int64 moments for changing lines over fixed points, exactly.

    The kernel tests every (line, point) pair: ``|(a x + b y) + c| <= tol`` in float64,
    then the gradient angle and weight. Here the same float64 tests run only on candidate
    pairs: those within ``tol + _NEAR_MARGIN`` of a reference line (found in float32,
    whose rounding, under ``4e-7 (|a| |x| + |b| |y| + |c|)``, is far below the slack
    added), kept while the line has not moved more than the margin anywhere on the points'
    bounding box since (a corner bound, exact for a linear function), rebuilt for the lines
    that have. The moments are integer sums, in float64 while every sum stays below 2^53
    (exact in any order), else in int64.
    """

    def __init__(self, pts: np.ndarray, grads, tol: float, cos2: float, wscale: float):
        self.x = pts[:, 0].astype(np.float64)
        self.y = pts[:, 1].astype(np.float64)
        self.grads = grads is not None
        if self.grads:
            self.gx = grads[:, 0].astype(np.float64)
            self.gy = grads[:, 1].astype(np.float64)
            self.gg = cos2 * (self.gx * self.gx + self.gy * self.gy)  # the kernel's cos2 |g|^2
        self.tol, self.wscale = tol, wscale
        self.xyz = np.stack([self.x, self.y, np.ones_like(self.x)]).astype(np.float32)  # exact below 2^24
        x0, x1, y0, y1 = self.x.min(), self.x.max(), self.y.min(), self.y.max()
        self.corners = np.array([[x0, x1, x0, x1], [y0, y0, y1, y1], [1.0, 1.0, 1.0, 1.0]])
        self.big = max(abs(x0), abs(x1), abs(y0), abs(y1), 1.0) ** 2  # bound of x^2, x y, y^2
        self.ref = None

    def _distances32(self, sub: np.ndarray) -> np.ndarray:
        """|a x + b y + c| of ``sub`` lines and every point, float32 (matrix products small
        enough that OpenBLAS runs them on one thread)."""
        n = self.x.size
        a32 = sub.astype(np.float32)
        d = np.empty((sub.shape[0], n), np.float32)
        step = 65536 // n
        if step >= 1:
            for i in range(0, sub.shape[0], step):
                np.matmul(a32[i:i + step], self.xyz, out=d[i:i + step])
        else:
            for i in range(sub.shape[0]):
                np.multiply(self.xyz[0], a32[i, 0], out=d[i])
                d[i] += self.xyz[1] * a32[i, 1]
                d[i] += a32[i, 2]
        return np.abs(d, out=d)

    def _candidates(self, abc: np.ndarray, lines: np.ndarray) -> None:
        """(Re)build the candidate pairs of ``lines`` (indices) about their current values."""
        sub = abc[lines]
        big = np.abs(self.corners).max(axis=1)
        scale = float((np.abs(sub[:, 0]) * big[0] + np.abs(sub[:, 1]) * big[1] + np.abs(sub[:, 2])).max()) + 1.0
        lim = self.tol + _NEAR_MARGIN + 1e-6 * scale + 1e-5
        n = self.x.size
        f = np.flatnonzero(self._distances32(sub) <= lim)  # row-major: line by line
        per = np.diff(np.searchsorted(f, np.arange(lines.size + 1) * n))
        cl = np.repeat(lines, per)
        cp = f - np.repeat(np.arange(lines.size) * n, per)
        if self.ref is None:
            self.ref = abc.copy()
        else:
            self.ref[lines] = sub
            keep = np.ones(abc.shape[0], bool)
            keep[lines] = False
            old = keep[self.cl]
            cl, cp = np.concatenate([self.cl[old], cl]), np.concatenate([self.cp[old], cp])
            order = np.argsort(cl, kind="stable")
            cl, cp = cl[order], cp[order]
        self.cl, self.cp = cl, cp  # sorted by line
        self.cx, self.cy = self.x[cp], self.y[cp]
        if self.grads:
            self.cgx, self.cgy, self.cgg = self.gx[cp], self.gy[cp], self.gg[cp]

    def moments(self, abc: np.ndarray) -> np.ndarray:
        L = abc.shape[0]
        if self.ref is None:
            self._candidates(abc, np.arange(L))
        else:
            moved = np.flatnonzero(np.abs((abc - self.ref) @ self.corners).max(axis=1) > _NEAR_MARGIN - 1e-6)
            if moved.size:
                self._candidates(abc, moved)
        cl = self.cl
        cols = abc.T.copy()
        a, b = cols[0].take(cl), cols[1].take(cl)
        d = a * self.cx
        d += b * self.cy
        d += cols[2].take(cl)  # (a x + b y) + c, the kernel's order
        ok = np.abs(d, out=d) <= self.tol
        w = None
        if self.grads:  # the kernel's gradient tests
            gn = self.cgx * a
            gn += self.cgy * b  # gx a + gy b
            ok &= ~(gn * gn < self.cgg)
            if self.wscale > 0:
                w = np.rint(np.abs(gn, out=gn) * self.wscale, out=gn)  # integers, exact in float64
                ok &= w > 0
        sel = np.flatnonzero(ok)
        line = cl[sel]  # sorted
        x, y = self.cx[sel], self.cy[sel]
        w = np.ones(sel.size) if w is None else w[sel]
        mom = np.zeros((L, 6), np.int64)
        per = np.bincount(line, minlength=L)
        some = np.flatnonzero(per)
        if some.size == 0:
            return mom
        starts = (np.cumsum(per) - per)[some]
        if float(w.sum()) * self.big < 2.0**53:  # every term and sum an exact float64 integer
            wx, wy = w * x, w * y
            terms = (w, wx, wy, wx * x, wx * y, wy * y)
        else:
            wi, xi, yi = w.astype(np.int64), x.astype(np.int64), y.astype(np.int64)
            wx, wy = wi * xi, wi * yi
            terms = (wi, wx, wy, wx * xi, wx * yi, wy * yi)
        for j, t in enumerate(terms):
            mom[some, j] = np.add.reduceat(t, starts)
        return mom


def _refine(abc: np.ndarray, pts: np.ndarray, grads, it: int, tol: float, cos2: float, wscale: float,
            min_support: int):
    """``iterations`` fits of :func:`refine_lines` on checked arguments."""
    support = np.zeros(abc.shape[0], np.int64)
    if abc.shape[0] and pts.shape[0]:
        ref = _Refiner(pts, grads, tol, cos2, wscale)
        for _ in range(it):
            abc, support = _fit_moments(ref.moments(abc), abc, min_support)
    return abc, support


def refine_lines(lines: Any, points: Any, *, count: Any = None, grads: Any = None, distance: float = 2.0,
                 max_angle_deg: float = 20.0, iterations: int = 3, weights: str = "gradient",
                 weight_scale: float = 1.0, min_support: int = 8, scale: Any = 1.0, device: Any = None) -> Lines:
    """Weighted total least squares refinement from exact integer moments (numpy)."""
    abc, votes, d, a, it, wmode, ws, ms, sc = _check_refine_args(
        lines, distance, max_angle_deg, iterations, weights, weight_scale, min_support, scale)
    pts, cnt, grd, on_warp = _check_points(points, count, grads, None)
    if on_warp:
        raise TypeError("`points` must be numpy for the numpy twin")
    use_grad = grd is not None
    cos2 = math.cos(math.radians(a)) ** 2
    wscale = ws if (use_grad and wmode == "gradient") else 0.0
    abc, support = _refine(abc, pts, grd if use_grad else None, it, d, cos2 if use_grad else 0.0, wscale, ms)
    return Lines(_scale_lines(abc, sc), votes, support)


def hough_lines(points: Any, shape: Any, *, count: Any = None, grads: Any = None,
                slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0, gate_deg: float | None = None,
                threshold: int = 20, radius: int = 2, max_lines: int = 32, refine: bool = True,
                scale: Any = 1.0, device: Any = None) -> Lines:
    """The numpy chain: votes, peaks of both spaces, merged lines, refinement (the steps'
    internals, arguments checked once)."""
    shp = _check_shape(shape)
    ml = check_int(max_lines, "max_lines", lo=1)
    pts, grd, geo, sin2, g = _dual_prepare(points, shp, count, grads, slope_steps, intercept_step, gate_deg)
    t, r, k, cap, how = _check_peak_args(threshold, radius, 4 * ml, 4096, "parabola")
    pk = _dual_peaks(pts, grd, geo, sin2, g, t, r, k, cap, how)
    lines = lines_from_peaks(pk, geo, max_lines=ml)
    if refine:
        if lines.lines.shape[0]:
            abc, votes, d, a, it, wmode, ws, ms, _ = _check_refine_args(lines, 2.0, 20.0, 3, "gradient", 1.0, 8, 1.0)
            use_grad = grd is not None
            cos2 = math.cos(math.radians(a)) ** 2 if use_grad else 0.0
            abc, support = _refine(abc, pts, grd, it, d, cos2, ws if use_grad else 0.0, ms)
            lines = Lines(abc, votes, support)
        else:
            lines = Lines(lines.lines, lines.votes, np.zeros(0, np.int64))
    return Lines(_scale_lines(lines.lines, _check_scale(scale)), lines.votes, lines.support)
