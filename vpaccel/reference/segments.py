"""numpy twin of :mod:`vpaccel.segments` (CPU, numpy in and out), a compiled loop.

Same name, signature and output as the Warp op; ``device`` is accepted for signature
parity and ignored. It replays the kernels' float64 tests and bins operation for operation
and sums the same integer moments, so the segments equal the Warp ones exactly.

Speed: the kernels test every (point, line) pair; here each line only tests the points of
the pixels in its band, found through an index image, and finds its runs and sums their
moments in the same pass (:mod:`vpaccel.reference._segment_loops`, numba, compiled on the
first call). Measured on one core at 576x324 (YUD photos cut to 16:9, 128 candidate
lines, ~25k band pixels with a point, ~10k pairs passing): see ``bench/NOTES-cpu-nbseg.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.hough import _check_points
from ..core.segments import (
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
    from . import _segment_loops

    f32 = np.zeros((0, 2), np.float32)  # the absent gradients and images
    ox, oy = _moment_origin(a.shape)
    t0 = _origins(a.abc, a.shape, a.bin_px)
    use_grad = grd is not None
    mom, runs, nruns, npairs = _segment_loops.segment_moments(
        np.ascontiguousarray(a.abc), t0, pts, grd if use_grad else f32, gxi if sub else f32[:0, :0],
        gyi if sub else f32[:0, :0], a.shape[0], a.shape[1], a.tol, a.cos2 if use_grad else 0.0,
        a.weight_scale if (use_grad and a.wmode == "gradient") else 0.0, a.bin_px, a.nbins, a.max_gap, a.min_bins,
        a.min_fill, a.max_runs, q, ox, oy)
    if npairs == 0:
        return _empty()
    return _finish(mom, runs, nruns, a, t0, q)
