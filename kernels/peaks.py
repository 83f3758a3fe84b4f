"""Hough-space post-processing kernels: peak extraction and line-refinement moments.

``find_peaks``: one thread per accumulator cell; a cell is a peak when it has at least
``threshold`` votes and is the maximum of its ``(2 radius + 1)^2`` window, ties broken by
raster order (a peak must beat the cells before it and equal-or-beat the cells after it,
OpenCV's rule in ``HoughLinesStandard`` extended to a window), so a plateau gives one peak.
Peaks are appended to a small list through one atomic counter, each with its 3x3
neighbourhood of votes (zeros outside the accumulator) for sub-bin refinement on the host.
The list's order depends on the device; its set does not (the host sorts it). Batched: the
accumulators are (B, R, C), the lists (B, capacity, ...) and the counters (B, spaces), one
launch of (B, R, C) threads for the batch (a single frame is a batch of one).
``find_listed_peaks`` applies the same test to the cells that the dual votes listed as they
reached the threshold (``kernels/hough.py``), the same set of candidates without a pass
over the accumulators, and scans the spaces of a frame whose list overflowed.

``line_moments``: for every (point, line) pair whose point lies within ``tol`` pixels of
the line and, with gradients, whose gradient is within the angle of the line's normal,
accumulates integer weighted moments (sum w, w x, w y, w x^2, w x y, w y^2) with int64
atomics: integer sums are exact and order-free, so CPU and CUDA give the same fit.
Compiled without FMA contraction, so the float64 inlier tests equal numpy's.
"""

import warp as wp

from .compact import point_and_gradient

wp.set_module_options({"enable_backward": False, "fuse_fp": False})


@wp.func
def _peak_at(acc: wp.array2d(dtype=wp.int32), r: int, c: int, threshold: int, radius: int, space: int,
             capacity: int, count: wp.array(dtype=wp.int32), cells: wp.array(dtype=wp.vec2i),
             votes: wp.array(dtype=wp.int32), hood: wp.array2d(dtype=wp.int32)):
    # cell (r, c) appended to the candidates when it is a peak (see the module's docstring)
    v = acc[r, c]
    if v < threshold:
        return
    rows = acc.shape[0]
    cols = acc.shape[1]
    for dr in range(-radius, radius + 1):
        rr = r + dr
        if rr < 0 or rr >= rows:
            continue
        for dc in range(-radius, radius + 1):
            cc = c + dc
            if cc < 0 or cc >= cols:
                continue
            w = acc[rr, cc]
            if dr < 0 or (dr == 0 and dc < 0):
                if w >= v:
                    return
            elif w > v:
                return
    slot = wp.atomic_add(count, space, 1)
    if slot >= capacity:
        return
    cells[slot] = wp.vec2i(r, c)
    votes[slot] = v
    for dr in range(-1, 2):
        for dc in range(-1, 2):
            rr = r + dr
            cc = c + dc
            w = int(0)
            if rr >= 0 and rr < rows and cc >= 0 and cc < cols:
                w = acc[rr, cc]
            hood[slot, (dr + 1) * 3 + dc + 1] = w


@wp.kernel
def find_peaks(
    acc_b: wp.array3d(dtype=wp.int32),
    threshold: int,
    radius: int,
    space: int,
    capacity: int,
    count_b: wp.array2d(dtype=wp.int32),
    cells_b: wp.array2d(dtype=wp.vec2i),
    votes_b: wp.array2d(dtype=wp.int32),
    hood_b: wp.array3d(dtype=wp.int32),
):
    # frame b of the batch (launch dim (B, R, C)); its candidates counted in count_b[b, space]
    b, r, c = wp.tid()
    _peak_at(acc_b[b], r, c, threshold, radius, space, capacity, count_b[b], cells_b[b], votes_b[b], hood_b[b])


@wp.kernel
def find_listed_peaks(
    acc_b: wp.array3d(dtype=wp.int32),
    listed_b: wp.array2d(dtype=wp.vec2i),
    listed_count_b: wp.array2d(dtype=wp.int32),
    threshold: int,
    radius: int,
    space: int,
    capacity: int,
    count_b: wp.array2d(dtype=wp.int32),
    cells_b: wp.array2d(dtype=wp.vec2i),
    votes_b: wp.array2d(dtype=wp.int32),
    hood_b: wp.array3d(dtype=wp.int32),
):
    # find_peaks on the cells that the votes listed (every cell with ``threshold`` votes or
    # more, ``listed_b`` (B, L)); launch dim (B, L). In a frame whose list overflowed
    # (more than L cells reached the threshold) thread i tests the cells i, i + L, ...
    b, i = wp.tid()
    n = listed_count_b[b, space]
    stride = listed_b.shape[1]
    acc = acc_b[b]
    if n <= stride:
        if i < n:
            rc = listed_b[b, i]
            _peak_at(acc, rc[0], rc[1], threshold, radius, space, capacity, count_b[b], cells_b[b], votes_b[b],
                     hood_b[b])
        return
    cols = acc.shape[1]
    j = i
    while j < acc.shape[0] * cols:
        _peak_at(acc, j // cols, j % cols, threshold, radius, space, capacity, count_b[b], cells_b[b], votes_b[b],
                 hood_b[b])
        j += stride


@wp.kernel
def line_moments(
    points: wp.array(dtype=wp.vec2i),
    grads: wp.array(dtype=wp.vec2f),
    use_grad: int,
    count: wp.array(dtype=wp.int32),
    lines: wp.array(dtype=wp.vec3d),
    tol: wp.float64,
    cos2: wp.float64,
    weight_scale: wp.float64,
    moments: wp.array2d(dtype=wp.int64),
):
    # one thread per point, looping over the (few dozen) lines: the launch is sized for the
    # list's capacity and idle threads stay one per slot
    i = wp.tid()
    if i >= wp.min(count[0], points.shape[0]):
        return
    p = points[i]
    x, y, gx, gy = point_and_gradient(points, grads, use_grad, i)
    xi = wp.int64(p[0])
    yi = wp.int64(p[1])
    gg = cos2 * (gx * gx + gy * gy)
    for l in range(lines.shape[0]):
        ln = lines[l]
        d = ln[0] * x + ln[1] * y + ln[2]
        if wp.abs(d) <= tol:
            w = wp.int64(1)
            ok = True
            if use_grad != 0:
                gn = gx * ln[0] + gy * ln[1]
                if gn * gn < gg:
                    ok = False
                elif weight_scale > wp.float64(0.0):
                    w = wp.int64(wp.rint(wp.abs(gn) * weight_scale))
                    if w <= wp.int64(0):
                        ok = False
            if ok:
                wp.atomic_add(moments, l, 0, w)
                wp.atomic_add(moments, l, 1, w * xi)
                wp.atomic_add(moments, l, 2, w * yi)
                wp.atomic_add(moments, l, 3, w * xi * xi)
                wp.atomic_add(moments, l, 4, w * xi * yi)
                wp.atomic_add(moments, l, 5, w * yi * yi)
