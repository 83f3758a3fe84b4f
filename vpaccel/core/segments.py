"""Line segments: the result type, argument checks and the host finishing steps (no Warp).

Shared by :mod:`vpaccel.segments` (Warp) and :mod:`vpaccel.reference.segments` (numpy);
see :mod:`vpaccel.segments` for the method.
"""

from __future__ import annotations

import math
import sys
from typing import Any, NamedTuple

import numpy as np

from .._checks import check_choice, check_int, check_number, real_array
from ..devices import DeviceError, is_warp_array
from .hough import Lines, _canonical, _check_scale, _check_shape, _scale_lines, check_line_rows


def n_bins(shape: tuple, bin_px: float) -> int:
    """Bins per candidate line of an image ``shape``: ``ceil(hypot(W - 1, H - 1) / bin_px) + 2``."""
    h, w = shape
    return int(math.ceil(math.hypot(w - 1, h - 1) / bin_px)) + 2


class SegmentOptions(NamedTuple):
    """Defaults of :func:`vpaccel.segments.line_segments` that a preset does not set (the
    preset's ``seg_*`` fields set the others)."""

    bin_px: float = 1.0
    max_runs: int = 16
    weights: str = "gradient"
    weight_scale: float = 1.0
    min_support: int = 8
    merge_px: float = 1.5
    merge_deg: float = 2.0
    merge_overlap: float = 0.5


_WEIGHTS = ("gradient", "unit")


#: Fixed-point steps per pixel of the moments of sub-pixel positions (1/64 px: integer sums
#: stay below 2^53 for runs of thousands of points in a 640-pixel image).
SUBPIXEL_STEPS = 64


#: Columns of the run moments: count, w, w dx, w dy, w dx^2, w dx dy, w dy^2 (int64).
_NMOM = 7


class Segments(NamedTuple):
    """Line segments, host numpy, ordered by candidate line, then position along it.

    ``lines`` (n, 3) float64 ``(a, b, c)`` (canonical, fitted to the segment's points);
    ``endpoints`` (n, 4) float64 ``(x1, y1, x2, y2)`` on the fitted line, in the order of
    ``t = b x - a y`` along the candidate line; ``lengths`` (n,) float64 pixels; ``counts``
    (n,) int64 points; ``weights`` (n,) int64 total weight of the fit; ``residuals`` (n,)
    float64 weighted RMS distance of the points from the fitted line (pixels of the fit);
    ``parents`` (n,) int64 index of the candidate line each segment came from.
    """

    lines: np.ndarray
    endpoints: np.ndarray
    lengths: np.ndarray
    counts: np.ndarray
    weights: np.ndarray
    residuals: np.ndarray
    parents: np.ndarray

    @property
    def midpoints(self) -> np.ndarray:
        """(n, 2) float64 centres of the segments."""
        return 0.5 * (self.endpoints[:, :2] + self.endpoints[:, 2:])

    def as_lines(self) -> Lines:
        """The segments as :class:`vpaccel.hough.Lines`: ``votes`` the point counts,
        ``support`` the fit weights (int64; the same arrays where they are int64 already)."""
        return Lines(self.lines, self.counts.astype(np.int64, copy=False), self.weights.astype(np.int64, copy=False))


class _Args(NamedTuple):
    abc: np.ndarray
    shape: tuple
    tol: float
    cos2: float
    bin_px: float
    nbins: int
    max_gap: int
    min_bins: int
    min_fill: float
    max_runs: int
    wmode: str
    weight_scale: float
    min_support: int
    merge_px: float
    merge_cos: float
    merge_overlap: float
    scale: tuple


def _empty(n: int = 0) -> Segments:
    return Segments(np.zeros((n, 3)), np.zeros((n, 4)), np.zeros(n), np.zeros(n, np.int64), np.zeros(n, np.int64),
                    np.zeros(n), np.zeros(n, np.int64))


#: Largest inlier distance of a segment's points (pixels): the host's band index pads the
#: image by ~3 distances, and a band wider than a frame is no band.
MAX_DISTANCE = 100.0


def _check_segment_args(lines, shape, distance, max_angle_deg, bin_px, max_gap, min_length, min_fill, max_runs,
                        weights, weight_scale, min_support, merge_px, merge_deg, merge_overlap, scale) -> _Args:
    if isinstance(lines, Lines):
        lines = lines.lines
    if is_warp_array(lines):
        raise TypeError("`lines` must be a host (n, 3) array of (a, b, c) or Lines (lines are small); "
                        "got a Warp array")
    arr = real_array(lines, "lines", finite=False, what="an (n, 3) array of (a, b, c) or Lines") \
        if isinstance(lines, (np.ndarray, list, tuple)) else None
    if arr is None or arr.ndim != 2 or arr.shape[1] != 3:
        got = getattr(arr if arr is not None else lines, "shape", type(lines).__name__)
        raise ValueError(f"`lines` must be an (n, 3) array of (a, b, c) or Lines; got {got}")
    check_line_rows(arr)
    shp = _check_shape(shape)
    tol = check_number(distance, "distance", positive=True, hi=MAX_DISTANCE)
    ang = check_number(max_angle_deg, "max_angle_deg", lo=0.0, hi=90.0)
    bpx = check_number(bin_px, "bin_px", lo=0.25, hi=16.0)  # pixels
    gap = check_number(max_gap, "max_gap", lo=0.0)
    mlen = check_number(min_length, "min_length", lo=0.0)
    fill = check_number(min_fill, "min_fill", lo=0.0, hi=1.0)
    mr = check_int(max_runs, "max_runs", lo=1, hi=256)
    wmode = check_choice(weights, "weights", _WEIGHTS)
    ws = check_number(weight_scale, "weight_scale", positive=True)
    ms = check_int(min_support, "min_support", lo=1)
    mpx = check_number(merge_px, "merge_px", lo=0.0)
    mdeg = check_number(merge_deg, "merge_deg", lo=0.0, hi=90.0)
    mov = check_number(merge_overlap, "merge_overlap", lo=0.0, hi=1.0)
    sc = _check_scale(scale)
    h, w = shp
    nbins = n_bins((h, w), bpx)
    if arr.shape[0] * nbins >= 2**31 - 1:
        raise ValueError(f"`lines` ({arr.shape[0]}) x bins ({nbins}) is too large for one histogram")
    # in bins, at most what a line holds: a longer gap is no limit, a longer segment none
    gap_bins = int(min(math.floor(gap / bpx + 1e-9), nbins))
    min_bins = int(min(max(1, math.ceil(mlen / bpx - 1e-9)), nbins + 1))
    return _Args(_canonical(arr, hypot=False), shp, tol, math.cos(math.radians(ang)) ** 2, bpx, nbins, gap_bins,
                 min_bins, fill, mr, wmode, ws, ms, mpx, math.cos(math.radians(mdeg)), mov, sc)


def _origins(abc: np.ndarray, shape: tuple, bin_px: float) -> np.ndarray:
    """Position ``t0`` of bin 0 of each line: half a bin before the least ``t = b x - a y``
    over the image corners, so that every pixel of the image falls in a bin and a pixel
    centre on an axis-aligned line sits in the middle of one (float64, shared by both
    implementations)."""
    h, w = shape
    cx = np.array([0.0, w - 1.0, 0.0, w - 1.0])
    cy = np.array([0.0, 0.0, h - 1.0, h - 1.0])
    t = abc[:, 1:2] * cx - abc[:, 0:1] * cy
    return np.ascontiguousarray(t.min(axis=1) - 0.5 * bin_px)


def _moment_origin(shape: tuple) -> tuple[int, int]:
    h, w = shape
    return (w - 1) // 2, (h - 1) // 2


def _fit_runs(mom: np.ndarray, runs: np.ndarray, nruns: np.ndarray, a: _Args, t0: np.ndarray, q: int) -> Segments:
    """Segments (point pixels) from the run table and the (L * R, 7) int64 run moments
    (coordinates in ``q`` steps per pixel about the moment origin): a compiled loop over
    the runs (:func:`vpaccel.core._finish_loops.fit_runs`)."""
    from . import _finish_loops

    L, R = a.abc.shape[0], a.max_runs
    ox, oy = _moment_origin(a.shape)
    seg = Segments(*_finish_loops.fit_runs(np.ascontiguousarray(mom.reshape(L * R, _NMOM), dtype=np.int64),
                                           np.ascontiguousarray(runs.reshape(L, R, 2), dtype=np.int32),
                                           np.ascontiguousarray(nruns, dtype=np.int32), np.ascontiguousarray(a.abc),
                                           np.ascontiguousarray(t0, dtype=np.float64), a.bin_px, a.min_support, q,
                                           ox, oy))
    return seg if seg.lines.shape[0] else _empty()


def _lengths(ends: np.ndarray) -> np.ndarray:
    """Lengths of (n, 4) endpoint rows (``sqrt``, as the device evaluates them)."""
    dx, dy = ends[:, 2] - ends[:, 0], ends[:, 3] - ends[:, 1]
    return np.sqrt(dx * dx + dy * dy)


def _dedupe(seg: Segments, a: _Args) -> Segments:
    """Drop the segments that a stronger one covers: within ``merge_deg`` of its direction,
    both endpoints within ``merge_px`` of its line, and more than ``merge_overlap`` of the
    length inside its extent. Stronger: more weight, ties to the lower index. One pass over
    all pairs (a segment covered by a dropped one is dropped too: they are one edge), in a
    compiled loop (:func:`vpaccel.core._finish_loops.dedupe_keep`)."""
    n = seg.lines.shape[0]
    if n < 2 or a.merge_px <= 0:
        return seg
    from . import _finish_loops

    keep = _finish_loops.dedupe_keep(seg.lines, seg.endpoints, seg.weights, a.merge_cos, a.merge_px,
                                     a.merge_overlap)
    return Segments(*(x[keep] for x in seg))


def _scale_segments(seg: Segments, scale: tuple) -> Segments:
    """Segments of an image resized by ``scale`` (original / resized) in the original's pixels."""
    sx, sy = scale
    if (sx, sy) == (1.0, 1.0) or seg.lines.shape[0] == 0:
        return seg
    e = seg.endpoints
    ends = np.stack([(e[:, 0] + 0.5) * sx - 0.5, (e[:, 1] + 0.5) * sy - 0.5, (e[:, 2] + 0.5) * sx - 0.5,
                     (e[:, 3] + 0.5) * sy - 0.5], axis=1)
    return seg._replace(lines=_scale_lines(seg.lines, scale), endpoints=ends, lengths=_lengths(ends))


def _finish(mom: np.ndarray, runs: np.ndarray, nruns: np.ndarray, a: _Args, t0: np.ndarray, q: int) -> Segments:
    """The host step shared by both implementations: fit, de-duplicate, scale."""
    return _scale_segments(_dedupe(_fit_runs(mom, runs, nruns, a, t0, q), a), a.scale)


def _check_gradient_images(gx: Any, gy: Any, shape: tuple, warp_ok: bool, device=None):
    """``gx``/``gy`` both or neither, float32 images of ``shape`` (numpy, or Warp on the
    points' device when ``warp_ok``); returns them (or None, None)."""
    if gx is None and gy is None:
        return None, None
    if (gx is None) != (gy is None):
        raise ValueError("`gx` and `gy` must be given together (both or neither)")
    out = []
    for name, g in (("gx", gx), ("gy", gy)):
        if is_warp_array(g):
            if not warp_ok:
                raise TypeError(f"`{name}` must be a numpy array with numpy `points`; got a Warp array")
            if g.dtype != sys.modules["warp"].float32 or g.ndim != 2:
                raise TypeError(f"`{name}` as a Warp array must be a 2-D float32 array; got {g.ndim}-D {g.dtype.__name__}")
            if device is not None and g.device != device:
                raise DeviceError(f"`{name}` lives on {g.device.alias} but `points` on {device.alias}")
            shp = tuple(g.shape)
        elif isinstance(g, np.ndarray):
            if g.dtype != np.float32:
                raise TypeError(f"`{name}` must be a float32 image; got dtype {g.dtype}")
            if not (np.isfinite(g.min()) and np.isfinite(g.max())):  # (NaN carries through min and max)
                raise ValueError(f"`{name}` must hold finite values")
            g = np.ascontiguousarray(g)
            shp = g.shape
        else:
            raise TypeError(f"`{name}` must be an (H, W) float32 array; got {type(g).__name__}")
        if shp != tuple(shape):
            raise ValueError(f"`{name}` must have the points' image shape {tuple(shape)}; got {shp}")
        out.append(g)
    return out[0], out[1]
