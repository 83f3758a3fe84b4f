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

Batches: every per-frame array has a leading frame axis (``(B, ...)``; one frame is a
batch of one) and the frame is the first launch index (``f, i = wp.tid()``, launch dims
``(B, n)``); each kernel takes frame ``f``'s views at the top, so the bodies are the
per-frame ones. The frame's counters are the columns of ``info`` (B, 4) (:data:`INFO_LINES`
... :data:`INFO_SEGMENTS`); the two scans of the fits run once over the flattened
``(B * n,)`` tables, each consumer subtracting its frame's first offset.

Compiled without FMA contraction, so the float64 tests and bins equal numpy's evaluated
operation for operation (``(a x + b y) + c``, ``b x - a y``, ``floor((t - t0) / bin)``).
"""

import warp as wp

from .compact import point_and_gradient
from .peaklines import canonical

wp.set_module_options({"enable_backward": False, "fuse_fp": False})

#: The columns of ``info`` (B, 4) int32, a frame's read-back record: the device lines'
#: kept count, the edge total, the valid run slots and the segments written.
INFO_LINES, INFO_EDGES, INFO_VALID, INFO_SEGMENTS = 0, 1, 2, 3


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
def start_info(count: wp.array2d(dtype=wp.int32), counts: wp.array2d(dtype=wp.int32),
               info: wp.array2d(dtype=wp.int32)):
    # frame f's read-back record: the device lines' kept count (count[f, 0]), the edge total
    # (counts[f, 0]), and the valid runs and segments written (zero until the fits write them)
    f = wp.tid()
    info[f, INFO_LINES] = count[f, 0]
    info[f, INFO_EDGES] = counts[f, 0]
    info[f, INFO_VALID] = 0
    info[f, INFO_SEGMENTS] = 0


@wp.kernel
def occupancy(
    points_b: wp.array2d(dtype=wp.vec2i),
    grads_b: wp.array2d(dtype=wp.vec2f),
    use_grad: int,
    count_b: wp.array2d(dtype=wp.int32),
    lines_b: wp.array2d(dtype=wp.vec3d),
    t0_b: wp.array2d(dtype=wp.float64),
    tol: wp.float64,
    cos2: wp.float64,
    weight_scale: wp.float64,
    bin_px: wp.float64,
    hist_b: wp.array3d(dtype=wp.int32),
):
    # one thread per point, looping over the lines (a few hundred at most): the launch may
    # be sized for the list's capacity on CUDA, threads past the count (count[f, 0]) return
    f, i = wp.tid()
    points = points_b[f]
    if i >= wp.min(count_b[f, 0], points.shape[0]):
        return
    grads = grads_b[f]
    lines = lines_b[f]
    t0 = t0_b[f]
    hist = hist_b[f]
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


@wp.func
def _run_step(
    runs: wp.array2d(dtype=wp.vec2i),
    l: int,
    b: int,
    h: int,
    n: int,
    start: int,
    last: int,
    occ: int,
    max_gap: int,
    min_bins: int,
    min_fill: wp.float64,
    max_runs: int,
):
    # bin b of line l into the open run (start .. last, occ occupied bins): more than
    # max_gap empty bins since the last occupied one close it
    if h > 0:
        if start >= 0 and b - last > max_gap + 1:
            n = _close_run(runs, l, n, start, last, occ, min_bins, min_fill, max_runs)
            start = int(-1)
        if start < 0:
            start = b
            occ = int(0)
        last = b
        occ += 1
    return n, start, last, occ


@wp.kernel
def find_runs(
    hist_b: wp.array3d(dtype=wp.int32),
    max_gap: int,
    min_bins: int,
    min_fill: wp.float64,
    max_runs: int,
    runs_b: wp.array3d(dtype=wp.vec2i),
    nruns_b: wp.array2d(dtype=wp.int32),
):
    # one thread per line: a row is a few hundred bins, and only L threads run, so a
    # sequential walk beats a segmented scan over lines x bins at these sizes. The walk
    # loads 8 bins before it uses them: 8 loads in flight instead of one dependent load a
    # bin (the walk was latency-bound: ~0.12 ms for ~700 bins on the H100)
    f, l = wp.tid()
    hist = hist_b[f]
    runs = runs_b[f]
    nruns = nruns_b[f]
    n = int(0)
    start = int(-1)
    last = int(-1)
    occ = int(0)
    nb = hist.shape[1]
    for g in range(nb // 8):
        b = g * 8
        h0 = hist[l, b]
        h1 = hist[l, b + 1]
        h2 = hist[l, b + 2]
        h3 = hist[l, b + 3]
        h4 = hist[l, b + 4]
        h5 = hist[l, b + 5]
        h6 = hist[l, b + 6]
        h7 = hist[l, b + 7]
        n, start, last, occ = _run_step(runs, l, b, h0, n, start, last, occ, max_gap, min_bins, min_fill, max_runs)
        n, start, last, occ = _run_step(runs, l, b + 1, h1, n, start, last, occ, max_gap, min_bins, min_fill, max_runs)
        n, start, last, occ = _run_step(runs, l, b + 2, h2, n, start, last, occ, max_gap, min_bins, min_fill, max_runs)
        n, start, last, occ = _run_step(runs, l, b + 3, h3, n, start, last, occ, max_gap, min_bins, min_fill, max_runs)
        n, start, last, occ = _run_step(runs, l, b + 4, h4, n, start, last, occ, max_gap, min_bins, min_fill, max_runs)
        n, start, last, occ = _run_step(runs, l, b + 5, h5, n, start, last, occ, max_gap, min_bins, min_fill, max_runs)
        n, start, last, occ = _run_step(runs, l, b + 6, h6, n, start, last, occ, max_gap, min_bins, min_fill, max_runs)
        n, start, last, occ = _run_step(runs, l, b + 7, h7, n, start, last, occ, max_gap, min_bins, min_fill, max_runs)
    for b in range(nb - nb % 8, nb):
        n, start, last, occ = _run_step(runs, l, b, hist[l, b], n, start, last, occ, max_gap, min_bins, min_fill,
                                        max_runs)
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
    points_b: wp.array2d(dtype=wp.vec2i),
    grads_b: wp.array2d(dtype=wp.vec2f),
    use_grad: int,
    count_b: wp.array2d(dtype=wp.int32),
    lines_b: wp.array2d(dtype=wp.vec3d),
    t0_b: wp.array2d(dtype=wp.float64),
    tol: wp.float64,
    cos2: wp.float64,
    weight_scale: wp.float64,
    bin_px: wp.float64,
    nbins: int,
    runs_b: wp.array3d(dtype=wp.vec2i),
    nruns_b: wp.array2d(dtype=wp.int32),
    ox: int,
    oy: int,
    gxi_b: wp.array3d(dtype=wp.float32),
    gyi_b: wp.array3d(dtype=wp.float32),
    subpixel: int,
    q: wp.float64,
    moments_b: wp.array3d(dtype=wp.int64),
):
    f, i = wp.tid()
    points = points_b[f]
    if i >= wp.min(count_b[f, 0], points.shape[0]):
        return
    grads = grads_b[f]
    lines = lines_b[f]
    t0 = t0_b[f]
    runs = runs_b[f]
    nruns = nruns_b[f]
    gxi = gxi_b[f]
    gyi = gyi_b[f]
    moments = moments_b[f]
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
    src_b: wp.array2d(dtype=wp.vec3d),
    w1: wp.float64,
    h1: wp.float64,
    bin_px: wp.float64,
    lines_b: wp.array2d(dtype=wp.vec3d),
    t0_b: wp.array2d(dtype=wp.float64),
):
    # candidate lines from the device (vpaccel.hough.device_lines): canonical as the host's
    # _check_segment_args makes them, and the position t0 of bin 0 as core.segments._origins
    # computes it (half a bin before the least b x - a y over the image corners)
    f, i = wp.tid()
    lines = lines_b[f]
    t0 = t0_b[f]
    s = src_b[f, i]
    ln = canonical(s[0], s[1], s[2])
    lines[i] = ln
    zero = wp.float64(0.0)
    t = wp.min(wp.min(ln[1] * zero - ln[0] * zero, ln[1] * w1 - ln[0] * zero),
               wp.min(ln[1] * zero - ln[0] * h1, ln[1] * w1 - ln[0] * h1))
    t0[i] = t - wp.float64(0.5) * bin_px


# ----------------------------------------------------------------------------- fits on the device
# The host's finishing step (vpaccel.core.segments._finish: fit, de-duplicate, scale) as four
# launches and two scans, operation for operation in float64 (no FMA contraction), so the
# segments equal the host's bit for bit: fit_runs (one thread per run slot), a scan of the
# valid slots, cover (one thread per valid segment against all others), a scan of the kept
# ones, write_segments (scaled into the output). Launch dims (B, n), n the run slots of a
# frame; the scans run over the flattened (B * n,) tables, so a frame's own offsets are
# ``offsets[f, s] - offsets[f, 0]``.


@wp.func
def fit_direction(sxx: wp.float64, sxy: wp.float64, syy: wp.float64) -> wp.vec2d:
    """(cos a, sin a) of the direction a of the covariance's major axis (tan 2a = 2 sxy /
    (sxx - syy)), up to sign, without trigonometry: the half angle of (d, e) is the angle of
    (r + d, e), or of (e, r - d) when d < 0 (no cancellation either way)."""
    d = sxx - syy
    e = wp.float64(2.0) * sxy
    r = wp.sqrt(d * d + e * e)
    u = e
    v = r - d
    if d >= wp.float64(0.0):
        u = r + d
        v = e
    n = wp.sqrt(u * u + v * v)
    if not (n > wp.float64(0.0)):
        return wp.vec2d(wp.float64(1.0), wp.float64(0.0))
    return wp.vec2d(u / n, v / n)


@wp.kernel
def fit_runs(
    moments_b: wp.array3d(dtype=wp.int64),
    runs_b: wp.array3d(dtype=wp.vec2i),
    nruns_b: wp.array2d(dtype=wp.int32),
    lines_b: wp.array2d(dtype=wp.vec3d),
    t0_b: wp.array2d(dtype=wp.float64),
    info: wp.array2d(dtype=wp.int32),
    min_support: wp.int64,
    q: wp.float64,
    ox: wp.float64,
    oy: wp.float64,
    bin_px: wp.float64,
    valid_b: wp.array2d(dtype=wp.int32),
    seg_lines_b: wp.array2d(dtype=wp.vec3d),
    seg_ends_b: wp.array2d(dtype=wp.vec4d),
    seg_res_b: wp.array2d(dtype=wp.float64),
):
    # the frame's count of lines: info[f, INFO_LINES]
    f, s = wp.tid()
    moments = moments_b[f]
    runs = runs_b[f]
    nruns = nruns_b[f]
    lines = lines_b[f]
    t0 = t0_b[f]
    valid = valid_b[f]
    seg_lines = seg_lines_b[f]
    seg_ends = seg_ends_b[f]
    seg_res = seg_res_b[f]
    R = runs.shape[1]
    li = s // R
    r = s - li * R
    valid[s] = 0
    if li >= wp.min(info[f, INFO_LINES], lines.shape[0]) or r >= wp.min(nruns[li], R):
        return
    if not (moments[s, 1] >= min_support and moments[s, 0] >= wp.int64(2)):
        return
    wt = wp.float64(moments[s, 1])
    mx = wp.float64(moments[s, 2]) / wt
    my = wp.float64(moments[s, 3]) / wt
    sxx = wp.float64(moments[s, 4]) / wt - mx * mx
    sxy = wp.float64(moments[s, 5]) / wt - mx * my
    syy = wp.float64(moments[s, 6]) / wt - my * my
    if q != wp.float64(1.0):  # back to pixels
        q2 = q * q
        mx = mx / q
        my = my / q
        sxx = sxx / q2
        sxy = sxy / q2
        syy = syy / q2
    cs = fit_direction(sxx, sxy, syy)
    nx = -cs[1]
    ny = cs[0]
    par = lines[li]
    if nx * par[0] + ny * par[1] < wp.float64(0.0):
        nx = -nx
        ny = -ny
    fc = -(nx * (mx + ox) + ny * (my + oy))
    dd = sxx - syy
    lam = wp.float64(0.5) * (sxx + syy - wp.sqrt(dd * dd + wp.float64(4.0) * sxy * sxy))
    seg_res[s] = wp.sqrt(wp.max(lam, wp.float64(0.0)))
    # endpoints: the outer edges of the run's first and last bins on the candidate line,
    # projected on the fit
    se = runs[li, r]
    ta = t0[li] + wp.float64(se[0]) * bin_px
    tb = t0[li] + (wp.float64(se[1]) + wp.float64(1.0)) * bin_px
    xa = -par[2] * par[0] + ta * par[1]
    ya = -par[2] * par[1] - ta * par[0]
    da = nx * xa + ny * ya + fc
    xb = -par[2] * par[0] + tb * par[1]
    yb = -par[2] * par[1] - tb * par[0]
    db = nx * xb + ny * yb + fc
    seg_ends[s] = wp.vec4d(xa - da * nx, ya - da * ny, xb - db * nx, yb - db * ny)
    seg_lines[s] = canonical(nx, ny, fc)
    valid[s] = 1


@wp.kernel
def gather_valid(valid: wp.array2d(dtype=wp.int32), offsets: wp.array2d(dtype=wp.int32),
                 dense: wp.array2d(dtype=wp.int32), info: wp.array2d(dtype=wp.int32)):
    # frame f's valid slots, in order, into its dense list; their count into info[f, INFO_VALID]
    f, s = wp.tid()
    if valid[f, s] != 0:
        dense[f, offsets[f, s] - offsets[f, 0]] = s
        wp.atomic_add(info, f, INFO_VALID, 1)


@wp.func
def _covers(k: int, i: int, lines: wp.array(dtype=wp.vec3d), ends: wp.array(dtype=wp.vec4d),
            wi: wp.int64, wk: wp.int64, jk: int, ji: int, merge_cos: wp.float64, merge_px: wp.float64,
            merge_overlap: wp.float64) -> bool:
    # segment k (weight wk, dense index jk) covers segment i (wi, ji): vpaccel.core.segments._dedupe
    lk = lines[k]
    li = lines[i]
    if not (wp.abs(lk[0] * li[0] + lk[1] * li[1]) >= merge_cos):
        return False
    if not (wk > wi or (wk == wi and jk < ji)):
        return False
    ek = ends[k]
    ei = ends[i]
    d1 = wp.abs(lk[0] * ei[0] + lk[1] * ei[1] + lk[2])
    d2 = wp.abs(lk[0] * ei[2] + lk[1] * ei[3] + lk[2])
    if not (d1 <= merge_px and d2 <= merge_px):
        return False
    k0 = lk[1] * ek[0] - lk[0] * ek[1]
    k1 = lk[1] * ek[2] - lk[0] * ek[3]
    i0 = lk[1] * ei[0] - lk[0] * ei[1]
    i1 = lk[1] * ei[2] - lk[0] * ei[3]
    inter = wp.min(wp.max(k0, k1), wp.max(i0, i1)) - wp.max(wp.min(k0, k1), wp.min(i0, i1))
    return inter > merge_overlap * wp.abs(i1 - i0)


@wp.kernel
def cover(dense_b: wp.array2d(dtype=wp.int32), info: wp.array2d(dtype=wp.int32), lines_b: wp.array2d(dtype=wp.vec3d),
          ends_b: wp.array2d(dtype=wp.vec4d), moments_b: wp.array3d(dtype=wp.int64), merge_cos: wp.float64,
          merge_px: wp.float64, merge_overlap: wp.float64, dedupe: int, kept_b: wp.array2d(dtype=wp.int32)):
    f, j = wp.tid()
    dense = dense_b[f]
    lines = lines_b[f]
    ends = ends_b[f]
    moments = moments_b[f]
    kept = kept_b[f]
    n = info[f, INFO_VALID]
    if j >= n:
        kept[j] = 0
        return
    kept[j] = 1
    if dedupe == 0 or n < 2:
        return
    i = dense[j]
    wi = moments[i, 1]
    for jj in range(n):
        if jj != j:
            k = dense[jj]
            if _covers(k, i, lines, ends, wi, moments[k, 1], jj, j, merge_cos, merge_px, merge_overlap):
                kept[j] = 0
                return


@wp.func
def _segment_row(lines_b: wp.array2d(dtype=wp.vec3d), ends_b: wp.array2d(dtype=wp.vec4d),
                 len_b: wp.array2d(dtype=wp.float64), cw_b: wp.array2d(dtype=wp.vec2l),
                 res_b: wp.array2d(dtype=wp.float64), parent_b: wp.array2d(dtype=wp.int32), f: int, o: int,
                 ln: wp.vec3d, e: wp.vec4d, length: wp.float64, cw: wp.vec2l, res: wp.float64, parent: int):
    # row o of frame f's output tables
    lines_b[f, o] = ln
    ends_b[f, o] = e
    len_b[f, o] = length
    cw_b[f, o] = cw
    res_b[f, o] = res
    parent_b[f, o] = parent


@wp.kernel
def write_segments(dense: wp.array2d(dtype=wp.int32), kept: wp.array2d(dtype=wp.int32),
                   offsets: wp.array2d(dtype=wp.int32), R: int, lines_b: wp.array2d(dtype=wp.vec3d),
                   ends_b: wp.array2d(dtype=wp.vec4d), res_b: wp.array2d(dtype=wp.float64),
                   moments_b: wp.array3d(dtype=wp.int64), sx: wp.float64, sy: wp.float64,
                   info: wp.array2d(dtype=wp.int32), out_lines_b: wp.array2d(dtype=wp.vec3d),
                   out_ends_b: wp.array2d(dtype=wp.vec4d), out_len_b: wp.array2d(dtype=wp.float64),
                   out_cw_b: wp.array2d(dtype=wp.vec2l), out_res_b: wp.array2d(dtype=wp.float64),
                   out_parent_b: wp.array2d(dtype=wp.int32), head_rows: int, head_lines_b: wp.array2d(dtype=wp.vec3d),
                   head_ends_b: wp.array2d(dtype=wp.vec4d), head_len_b: wp.array2d(dtype=wp.float64),
                   head_cw_b: wp.array2d(dtype=wp.vec2l), head_res_b: wp.array2d(dtype=wp.float64),
                   head_parent_b: wp.array2d(dtype=wp.int32)):
    # frame f's kept segments in order, in output pixels (core.segments._scale_segments);
    # their count into info[f, INFO_SEGMENTS]; the first head_rows of them also into the
    # head tables (the read-back of a batch: a few hundred rows a frame, not every slot)
    f, j = wp.tid()
    if kept[f, j] == 0:
        return
    wp.atomic_add(info, f, INFO_SEGMENTS, 1)
    o = offsets[f, j] - offsets[f, 0]
    s = dense[f, j]
    e = ends_b[f, s]
    ln = lines_b[f, s]
    half = wp.float64(0.5)
    if not (sx == wp.float64(1.0) and sy == wp.float64(1.0)):
        e = wp.vec4d((e[0] + half) * sx - half, (e[1] + half) * sy - half, (e[2] + half) * sx - half,
                     (e[3] + half) * sy - half)
        ln = canonical(ln[0] / sx, ln[1] / sy, ln[2] + ln[0] * (half / sx - half) + ln[1] * (half / sy - half))
    dx = e[2] - e[0]
    dy = e[3] - e[1]
    length = wp.sqrt(dx * dx + dy * dy)
    cw = wp.vec2l(moments_b[f, s, 0], moments_b[f, s, 1])
    res = res_b[f, s]
    parent = s // R
    _segment_row(out_lines_b, out_ends_b, out_len_b, out_cw_b, out_res_b, out_parent_b, f, o, ln, e, length, cw, res,
                 parent)
    if o < head_rows:
        _segment_row(head_lines_b, head_ends_b, head_len_b, head_cw_b, head_res_b, head_parent_b, f, o, ln, e, length,
                     cw, res, parent)
