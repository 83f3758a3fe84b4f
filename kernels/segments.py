"""Line-segment kernels: edge points split into contiguous runs along candidate lines.

Three launches between the Hough lines and the VP (see :mod:`vpaccel.segments`):

1. ``occupancy``: one thread per edge point tests the (up to a few hundred) candidate
   lines; on every line where the point is *admissible* -- within ``tol`` pixels, its
   gradient within the angle of the line's normal (either sign), a non-zero weight -- it
   adds one to the cell (line, bin) of the occupancy histogram, ``bin`` its position along
   the line, quantised (int32 atomics: order-free, so exact on every device). A point may
   count on several lines: near-duplicate candidates each get the whole edge, and the
   host keeps the best of the duplicate segments;
2. ``find_runs``: one thread per line scans its histogram row; occupied bins separated by
   at most ``max_gap`` empty bins form one run; a run of at least ``min_bins`` bins whose
   occupied share is at least ``min_fill`` is kept, the first ``max_runs`` of a line (by
   position) get a slot;
3. ``run_moments``: one thread per point repeats the test of 1. (the same ``wp.func``),
   looks each bin up in that line's runs and adds its integer weighted moments (count, w,
   w dx, w dy, w dx^2, w dx dy, w dy^2 about an integer origin) to the run's row with int64
   atomics: integer sums, so CPU and CUDA agree bit for bit and the host fit (tiny) is the
   same everywhere. With the gradient images, a point's position is refined to sub-pixel
   precision first (Devernay's parabola of the gradient magnitude across the edge, along x
   or y) and the moments are taken in fixed point, ``q`` steps per pixel.

Compiled without FMA contraction, so the float64 tests and bins equal numpy's evaluated
operation for operation (``(a x + b y) + c``, ``b x - a y``, ``floor((t - t0) / bin)``).
"""

import warp as wp

from .compact import point_and_gradient
from .peaklines import canonical

wp.set_module_options({"enable_backward": False, "fuse_fp": False})


@wp.func
def _bin_of(
    x: wp.float64,
    y: wp.float64,
    gx: wp.float64,
    gy: wp.float64,
    use_grad: int,
    ln: wp.vec3d,
    t0: wp.float64,
    tol: wp.float64,
    cos2: wp.float64,
    weight_scale: wp.float64,
    bin_px: wp.float64,
    nbins: int,
) -> int:
    # the bin of the point on the line, or -1 when the point is not admissible
    if wp.abs(ln[0] * x + ln[1] * y + ln[2]) > tol:
        return -1
    if use_grad != 0:
        gn = gx * ln[0] + gy * ln[1]
        if gn * gn < cos2 * (gx * gx + gy * gy):
            return -1
        if weight_scale > wp.float64(0.0):
            if wp.rint(wp.abs(gn) * weight_scale) <= wp.float64(0.0):
                return -1
    t = ln[1] * x - ln[0] * y
    b = int(wp.floor((t - t0) / bin_px))
    return wp.clamp(b, 0, nbins - 1)


@wp.kernel
def occupancy(
    points: wp.array(dtype=wp.vec2i),
    grads: wp.array(dtype=wp.vec2f),
    use_grad: int,
    count: wp.array(dtype=wp.int32),
    lines: wp.array(dtype=wp.vec3d),
    t0: wp.array(dtype=wp.float64),
    tol: wp.float64,
    cos2: wp.float64,
    weight_scale: wp.float64,
    bin_px: wp.float64,
    hist: wp.array2d(dtype=wp.int32),
):
    # one thread per point, looping over the lines (a few hundred at most): the launch may
    # be sized for the list's capacity on CUDA, threads past the count return
    i = wp.tid()
    if i >= wp.min(count[0], points.shape[0]):
        return
    x, y, gx, gy = point_and_gradient(points, grads, use_grad, i)
    nbins = hist.shape[1]
    for l in range(lines.shape[0]):
        b = _bin_of(x, y, gx, gy, use_grad, lines[l], t0[l], tol, cos2, weight_scale, bin_px, nbins)
        if b >= 0:
            wp.atomic_add(hist, l, b, 1)


@wp.func
def _close_run(
    runs: wp.array2d(dtype=wp.vec2i),
    l: int,
    n: int,
    start: int,
    last: int,
    occ: int,
    min_bins: int,
    min_fill: wp.float64,
    max_runs: int,
) -> int:
    span = last - start + 1
    if span >= min_bins and wp.float64(occ) >= min_fill * wp.float64(span) and n < max_runs:
        runs[l, n] = wp.vec2i(start, last)
        return n + 1
    return n


@wp.kernel
def find_runs(
    hist: wp.array2d(dtype=wp.int32),
    max_gap: int,
    min_bins: int,
    min_fill: wp.float64,
    max_runs: int,
    runs: wp.array2d(dtype=wp.vec2i),
    nruns: wp.array(dtype=wp.int32),
):
    # one thread per line: a row is a few hundred bins, and only L threads run, so a
    # sequential scan beats a segmented scan over lines x bins at these sizes
    l = wp.tid()
    n = int(0)
    start = int(-1)
    last = int(-1)
    occ = int(0)
    for b in range(hist.shape[1]):
        if hist[l, b] > 0:
            if start >= 0 and b - last > max_gap + 1:
                n = _close_run(runs, l, n, start, last, occ, min_bins, min_fill, max_runs)
                start = int(-1)
            if start < 0:
                start = b
                occ = int(0)
            last = b
            occ += 1
    if start >= 0:
        n = _close_run(runs, l, n, start, last, occ, min_bins, min_fill, max_runs)
    nruns[l] = n


@wp.func
def _magnitude(gxi: wp.array2d(dtype=wp.float32), gyi: wp.array2d(dtype=wp.float32), x: int, y: int) -> wp.float64:
    gx = wp.float64(gxi[y, x])
    gy = wp.float64(gyi[y, x])
    return wp.sqrt(gx * gx + gy * gy)


@wp.func
def _peak_offset(mm: wp.float64, m0: wp.float64, mp: wp.float64) -> wp.float64:
    # vertex of the parabola through (-1, mm), (0, m0), (1, mp), within half a pixel
    den = mm - wp.float64(2.0) * m0 + mp
    if den >= wp.float64(0.0):
        return wp.float64(0.0)
    return wp.clamp(wp.float64(0.5) * (mm - mp) / den, wp.float64(-0.5), wp.float64(0.5))


@wp.kernel
def run_moments(
    points: wp.array(dtype=wp.vec2i),
    grads: wp.array(dtype=wp.vec2f),
    use_grad: int,
    count: wp.array(dtype=wp.int32),
    lines: wp.array(dtype=wp.vec3d),
    t0: wp.array(dtype=wp.float64),
    tol: wp.float64,
    cos2: wp.float64,
    weight_scale: wp.float64,
    bin_px: wp.float64,
    nbins: int,
    runs: wp.array2d(dtype=wp.vec2i),
    nruns: wp.array(dtype=wp.int32),
    ox: int,
    oy: int,
    gxi: wp.array2d(dtype=wp.float32),
    gyi: wp.array2d(dtype=wp.float32),
    subpixel: int,
    q: wp.float64,
    moments: wp.array2d(dtype=wp.int64),
):
    i = wp.tid()
    if i >= wp.min(count[0], points.shape[0]):
        return
    p = points[i]
    x, y, gx, gy = point_and_gradient(points, grads, use_grad, i)
    # sub-pixel position (Devernay): the gradient magnitude's parabola across the edge,
    # along x where the gradient is mostly horizontal, else along y
    sx = wp.float64(0.0)
    sy = wp.float64(0.0)
    if subpixel != 0:
        if wp.abs(gx) >= wp.abs(gy):
            if p[0] > 0 and p[0] < gxi.shape[1] - 1:
                sx = _peak_offset(_magnitude(gxi, gyi, p[0] - 1, p[1]), _magnitude(gxi, gyi, p[0], p[1]),
                                  _magnitude(gxi, gyi, p[0] + 1, p[1]))
        else:
            if p[1] > 0 and p[1] < gxi.shape[0] - 1:
                sy = _peak_offset(_magnitude(gxi, gyi, p[0], p[1] - 1), _magnitude(gxi, gyi, p[0], p[1]),
                                  _magnitude(gxi, gyi, p[0], p[1] + 1))
    # fixed point (q steps per pixel) about the origin: integer moments stay exact
    dx = wp.int64(wp.rint((x + sx - wp.float64(ox)) * q))
    dy = wp.int64(wp.rint((y + sy - wp.float64(oy)) * q))
    for l in range(lines.shape[0]):
        ln = lines[l]
        b = _bin_of(x, y, gx, gy, use_grad, ln, t0[l], tol, cos2, weight_scale, bin_px, nbins)
        if b < 0:
            continue
        slot = int(-1)
        for r in range(nruns[l]):
            se = runs[l, r]
            if b >= se[0] and b <= se[1]:
                slot = r
        if slot < 0:
            continue
        row = l * runs.shape[1] + slot
        w = wp.int64(1)
        if use_grad != 0 and weight_scale > wp.float64(0.0):
            w = wp.int64(wp.rint(wp.abs(gx * ln[0] + gy * ln[1]) * weight_scale))
        wp.atomic_add(moments, row, 0, wp.int64(1))
        wp.atomic_add(moments, row, 1, w)
        wp.atomic_add(moments, row, 2, w * dx)
        wp.atomic_add(moments, row, 3, w * dy)
        wp.atomic_add(moments, row, 4, w * dx * dx)
        wp.atomic_add(moments, row, 5, w * dx * dy)
        wp.atomic_add(moments, row, 6, w * dy * dy)


@wp.kernel
def line_origins(
    src: wp.array(dtype=wp.vec3d),
    w1: wp.float64,
    h1: wp.float64,
    bin_px: wp.float64,
    lines: wp.array(dtype=wp.vec3d),
    t0: wp.array(dtype=wp.float64),
):
    # candidate lines from the device (vpaccel.hough.device_lines): canonical as the host's
    # _check_segment_args makes them, and the position t0 of bin 0 as core.segments._origins
    # computes it (half a bin before the least b x - a y over the image corners)
    i = wp.tid()
    s = src[i]
    ln = canonical(s[0], s[1], s[2])
    lines[i] = ln
    zero = wp.float64(0.0)
    t = wp.min(wp.min(ln[1] * zero - ln[0] * zero, ln[1] * w1 - ln[0] * zero),
               wp.min(ln[1] * zero - ln[0] * h1, ln[1] * w1 - ln[0] * h1))
    t0[i] = t - wp.float64(0.5) * bin_px
