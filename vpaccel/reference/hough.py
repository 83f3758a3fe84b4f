"""numpy twins of :mod:`vpaccel.hough` (CPU, numpy in and out), vectorized.

Same names, signatures and outputs as the Warp ops; ``device`` is accepted for signature
parity and ignored. They replay the kernels' arithmetic exactly (integer bins, float32
gates and OpenCV's float32 polar tables evaluated un-fused, float64 inlier tests), so the
Warp results equal them exactly, and they are fast enough to be the detector's CPU path
(``np.bincount`` on flat indices; no per-point Python).
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from .._checks import check_image, check_int
from ..hough import (
    DEFAULT_SLOPE_STEPS,
    DualGeometry,
    DualVotes,
    EdgePoints,
    Lines,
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
    lines_from_peaks,
    polar_geometry,
)

__all__ = [
    "compact_edges",
    "dual_geometry",
    "polar_geometry",
    "hough_dual",
    "hough_polar",
    "hough_peaks",
    "lines_from_peaks",
    "refine_lines",
    "hough_lines",
]


def compact_edges(edges: Any, *, gx: Any = None, gy: Any = None, capacity: int | None = None,
                  device: Any = None) -> EdgePoints:
    """``np.nonzero`` of the edge map as (x, y) int32 pairs (row-major), gradients gathered."""
    edges, info = _as_edges(edges)
    if not isinstance(edges, np.ndarray):
        raise TypeError("`edges` must be a numpy array for the numpy twin")
    if (gx is None) != (gy is None):
        raise ValueError("`gx` and `gy` must be given together (both or neither)")
    cap = info.h * info.w if capacity is None else check_int(capacity, "capacity", lo=1)
    ys, xs = np.nonzero(edges)
    n = xs.size
    m = min(n, cap)
    pts = np.stack([xs[:m], ys[:m]], axis=1).astype(np.int32)
    grads = None
    if gx is not None:
        for name, g in (("gx", gx), ("gy", gy)):
            if not isinstance(g, np.ndarray) or g.shape != (info.h, info.w):
                raise ValueError(f"`{name}` must be a numpy array of the shape of `edges` {(info.h, info.w)}")
        sel = (ys[:m], xs[:m])
        grads = np.stack([np.asarray(gx, np.float32)[sel], np.asarray(gy, np.float32)[sel]], axis=1)
    return EdgePoints(pts, grads, n)


def _uv(pts: np.ndarray, grads: np.ndarray | None, space: int):
    if space == 0:
        return pts[:, 0], pts[:, 1], (None if grads is None else grads[:, 0]), (None if grads is None else grads[:, 1])
    return pts[:, 1], pts[:, 0], (None if grads is None else grads[:, 1]), (None if grads is None else grads[:, 0])


def _gate_ok(gu: np.ndarray, gv: np.ndarray, k: np.ndarray, slopes: int, sin2: float) -> np.ndarray:
    """The kernel's float32 gate, operation for operation."""
    kf = k.astype(np.float32)
    big = np.float32(slopes)
    t = gu * big + gv * kf
    return ~(t * t > np.float32(sin2) * ((gu * gu + gv * gv) * (big * big + kf * kf)))


def _gated_pairs(gu: np.ndarray, gv: np.ndarray, slopes: int, sin2: float, gate_deg: float):
    """(point index, k) pairs that pass the gate: candidates from the analytic slope
    interval (padded by 2), then the exact float32 test."""
    n = gu.size
    K = slopes
    zero = (gu == 0) & (gv == 0)
    if gate_deg > 40.0:
        # wide gates can meet the slope range in two pieces: test every slope
        idx = np.repeat(np.arange(n), 2 * K + 1)
        k = np.tile(np.arange(-K, K + 1), n)
    else:
        # direction of the line normal to g, as an angle in (-90, 90]
        phi = np.arctan2(gu.astype(np.float64), -gv.astype(np.float64))
        phi = np.where(phi > np.pi / 2, phi - np.pi, np.where(phi <= -np.pi / 2, phi + np.pi, phi))
        d = math.radians(gate_deg)
        lo = np.clip(phi - d, -np.pi / 4, np.pi / 4)
        hi = np.clip(phi + d, -np.pi / 4, np.pi / 4)
        klo = np.floor(K * np.tan(lo)).astype(np.int64) - 2
        khi = np.ceil(K * np.tan(hi)).astype(np.int64) + 2
        empty = (phi - d > np.pi / 4 + 1e-3) | (phi + d < -np.pi / 4 - 1e-3)
        klo = np.where(zero, -K, np.clip(klo, -K, K))
        khi = np.where(zero, K, np.where(empty & ~zero, klo - 1, np.clip(khi, -K, K)))
        cnt = np.maximum(khi - klo + 1, 0)
        idx = np.repeat(np.arange(n), cnt)
        start = np.repeat(np.cumsum(cnt) - cnt, cnt)
        k = klo[idx] + (np.arange(idx.size) - start)
    ok = _gate_ok(gu[idx], gv[idx], k, K, sin2)
    return idx[ok], k[ok]


def _dual_space(pts, grads, geo: DualGeometry, space: int, sin2, gate_deg) -> np.ndarray:
    u, v, gu, gv = _uv(pts, grads, space)
    K, S = geo.slopes, geo.step
    shape = geo.shape(space)
    if u.size == 0:
        return np.zeros(shape, np.int32)
    # int32 is enough for every bin and flat index unless the accumulator is huge
    it = np.int32 if shape[0] * shape[1] < 2**31 - 1 else np.int64
    base = v.astype(it) * it(K) + it(geo.offset(space))
    du = u.astype(it) - it(geo.centre(space))
    if sin2 is None:
        k = np.arange(-K, K + 1, dtype=it)
        num = base[:, None] - du[:, None] * k[None, :]
        rows = np.arange(2 * K + 1, dtype=it)[None, :]
    else:
        idx, k = _gated_pairs(gu, gv, K, sin2, gate_deg)
        k = k.astype(it)
        num = base[idx] - du[idx] * k
        rows = k + it(K)
    if S & (S - 1) == 0:  # power of two: a shift is floor division for non-negative values
        num >>= it(S.bit_length() - 1)
    else:
        num //= it(S)
    num += rows * it(shape[1])
    return np.bincount(num.ravel(), minlength=shape[0] * shape[1]).astype(np.int32).reshape(shape)


def hough_dual(points: Any, shape: Any, *, count: Any = None, grads: Any = None,
               slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0,
               gate_deg: float | None = None, device: Any = None) -> DualVotes:
    """Dual-space votes by ``np.bincount`` of the integer bins of every (point, slope)."""
    shp = _check_shape(shape)
    pts, cnt, grd, on_warp = _check_points(points, count, grads, shp)
    if on_warp:
        raise TypeError("`points` must be numpy for the numpy twin")
    geo = dual_geometry(shp, slope_steps=slope_steps, intercept_step=intercept_step)
    sin2 = _gate_sin2(gate_deg)
    if sin2 is not None and grd is None:
        raise ValueError("`gate_deg` needs `grads` (the gradient of every point)")
    g = float(gate_deg) if gate_deg is not None else None
    return DualVotes(_dual_space(pts, grd, geo, 0, sin2, g), _dual_space(pts, grd, geo, 1, sin2, g), geo)


def hough_polar(edges: Any, *, rho: float = 1.0, theta: float = np.pi / 180, min_theta: float = 0.0,
                max_theta: float = np.pi, device: Any = None) -> PolarVotes:
    """OpenCV's ``HoughLinesStandard`` accumulator (no border), float32 un-fused as OpenCV."""
    edges, info = _as_edges(edges)
    if not isinstance(edges, np.ndarray):
        raise TypeError("`edges` must be a numpy array for the numpy twin")
    geo = polar_geometry((info.h, info.w), rho=rho, theta=theta, min_theta=min_theta, max_theta=max_theta)
    _, tab_cos, tab_sin = geo.tables()
    ys, xs = np.nonzero(edges)
    shape = (geo.numangle, geo.numrho)
    if xs.size == 0:
        return PolarVotes(np.zeros(shape, np.int32), geo)
    r = np.rint(xs.astype(np.float32)[:, None] * tab_cos[None, :] + ys.astype(np.float32)[:, None] * tab_sin[None, :])
    r = r.astype(np.int64) + geo.rho_offset
    flat = np.arange(geo.numangle, dtype=np.int64)[None, :] * geo.numrho + r
    flat = flat[(r >= 0) & (r < geo.numrho)]
    return PolarVotes(np.bincount(flat, minlength=shape[0] * shape[1]).astype(np.int32).reshape(shape), geo)


def hough_peaks(votes: Any, *, threshold: int = 20, radius: int = 2, max_peaks: int = 64,
                capacity: int = 4096, refine: str = "parabola", device: Any = None):
    """The kernel's window maximum with raster-order tie-breaking, on candidate cells only."""
    t, r, k, cap, how = _check_peak_args(threshold, radius, max_peaks, capacity, refine)
    check_image(votes, "votes", dtypes=(np.int32,))
    if not isinstance(votes, np.ndarray):
        raise TypeError("`votes` must be a numpy array for the numpy twin")
    acc = votes
    rows, cols = acc.shape
    pad = max(r, 1)
    padded = np.full((rows + 2 * pad, cols + 2 * pad), -1, np.int64)
    padded[pad:pad + rows, pad:pad + cols] = acc
    if r > 0 and acc.size and int(acc.max()) < 2**24:
        # window maxima by a float32 dilation (exact below 2^24 votes), then the raster
        # tie-break on the few survivors: no equal cell before them in the window
        f = acc.astype(np.float32)
        big = cv2.dilate(f, np.ones((2 * r + 1, 2 * r + 1), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=-1.0)
        cr, cc = np.nonzero((acc >= t) & (f >= big))
        offsets = [(dr, dc) for dr in range(-r, 1) for dc in range(-r, r + 1) if dr < 0 or dc < 0]
    else:
        cr, cc = np.nonzero(acc >= t)
        offsets = [(dr, dc) for dr in range(-r, r + 1) for dc in range(-r, r + 1) if (dr, dc) != (0, 0)]
    v = acc[cr, cc].astype(np.int64)
    keep = np.ones(cr.size, bool)
    for dr, dc in offsets:
        w = padded[cr + pad + dr, cc + pad + dc]
        keep &= (v > w) if (dr < 0 or (dr == 0 and dc < 0)) else (v >= w)
    cr, cc, v = cr[keep], cc[keep], v[keep]
    n = cr.size
    order = np.lexsort((cc, cr))[:cap]  # the device keeps an arbitrary `cap`; same when n <= cap
    cr, cc, v = cr[order], cc[order], v[order]
    hood = np.stack([padded[cr + pad + i, cc + pad + j] for i in (-1, 0, 1) for j in (-1, 0, 1)], axis=1)
    hood = np.maximum(hood, 0)
    return _finish_peaks(n, np.stack([cr, cc], axis=1), v, hood, k, how, acc.shape)


def _moments(abc: np.ndarray, pts: np.ndarray, grads, tol: float, cos2: float, wscale: float) -> np.ndarray:
    """The kernel's int64 moments, by the same float64 tests on an (L, N) grid."""
    L = abc.shape[0]
    mom = np.zeros((L, 6), np.int64)
    if pts.shape[0] == 0 or L == 0:
        return mom
    x = pts[:, 0].astype(np.float64)
    y = pts[:, 1].astype(np.float64)
    a, b, c = abc[:, 0:1], abc[:, 1:2], abc[:, 2:3]
    li, pi = np.nonzero(np.abs(a * x + b * y + c) <= tol)  # (a x + b y) + c, the kernel's order
    wv = np.ones(li.size, np.int64)
    if grads is not None:  # the gradient tests on the few (line, point) pairs left
        gx = grads[pi, 0].astype(np.float64)
        gy = grads[pi, 1].astype(np.float64)
        gn = gx * abc[li, 0] + gy * abc[li, 1]
        ok = ~(gn * gn < cos2 * (gx * gx + gy * gy))
        if wscale > 0:
            wv = np.rint(np.abs(gn) * wscale).astype(np.int64)
            ok &= wv > 0
        li, pi, wv = li[ok], pi[ok], wv[ok]
    px = pts[pi, 0].astype(np.int64)
    py = pts[pi, 1].astype(np.int64)
    terms = (wv, wv * px, wv * py, wv * px * px, wv * px * py, wv * py * py)
    top = int(wv.sum()) * max(int(pts.max()), 1) ** 2 if li.size else 0
    for j, t in enumerate(terms):
        if top < 2**53:  # float64 sums of these integers are exact
            mom[:, j] = np.rint(np.bincount(li, weights=t.astype(np.float64), minlength=L)).astype(np.int64)
        else:
            np.add.at(mom[:, j], li, t)
    return mom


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
    support = np.zeros(abc.shape[0], np.int64)
    if abc.shape[0] and cnt:
        g = grd if use_grad else None
        for _ in range(it):
            mom = _moments(abc, pts, g, d, cos2 if use_grad else 0.0, wscale)
            abc, support = _fit_moments(mom, abc, ms)
    return Lines(_scale_lines(abc, sc), votes, support)


def hough_lines(points: Any, shape: Any, *, count: Any = None, grads: Any = None,
                slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0, gate_deg: float | None = None,
                threshold: int = 20, radius: int = 2, max_lines: int = 32, refine: bool = True,
                scale: Any = 1.0, device: Any = None) -> Lines:
    """The numpy chain: votes, peaks of both spaces, merged lines, refinement."""
    shp = _check_shape(shape)
    ml = check_int(max_lines, "max_lines", lo=1)
    dual = hough_dual(points, shp, count=count, grads=grads, slope_steps=slope_steps,
                      intercept_step=intercept_step, gate_deg=gate_deg)
    pk = tuple(hough_peaks(acc, threshold=threshold, radius=radius, max_peaks=4 * ml)
               for acc in (dual.shallow, dual.steep))
    lines = lines_from_peaks(pk, dual.geometry, max_lines=ml)
    if refine:
        lines = (refine_lines(lines, points, count=count, grads=grads) if lines.lines.shape[0]
                 else Lines(lines.lines, lines.votes, np.zeros(0, np.int64)))
    return Lines(_scale_lines(lines.lines, _check_scale(scale)), lines.votes, lines.support)
