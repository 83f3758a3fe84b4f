"""Linear filters: generic 2-D correlation (thesis 7.4) and its separable form.

The kernels are generic over the pixel type (uint8 or float32 in, uint8 or float32 out);
the sums are float32, as in OpenCV's filter engine, and uint8 results are rounded half to
even and saturated as ``cv::saturate_cast`` does.
"""

from typing import Any

import warp as wp

from .border import BORDER_CONSTANT, border_index

# fuse_fp off: no FMA contraction on CUDA, so float results round as on the CPU (and as OpenCV)
wp.set_module_options({"enable_backward": False, "fuse_fp": False})


@wp.func
def store(dst: wp.array2d(dtype=wp.uint8), y: int, x: int, v: float):
    dst[y, x] = wp.uint8(wp.clamp(wp.rint(v), 0.0, 255.0))


@wp.func
def store(dst: wp.array2d(dtype=wp.float32), y: int, x: int, v: float):
    dst[y, x] = v


@wp.func
def fetch(src: wp.array2d(dtype=Any), y: int, x: int, border: int, value: float) -> float:
    """``src[y, x]`` as float with OpenCV's border rule; ``value`` outside a constant border."""
    yy = border_index(y, src.shape[0], border)
    xx = border_index(x, src.shape[1], border)
    if yy < 0 or xx < 0:
        return value
    return float(src[yy, xx])


@wp.kernel
def filter2d(
    src: wp.array2d(dtype=Any),
    weights: wp.array2d(dtype=wp.float32),
    border: int,
    value: float,
    dst: wp.array2d(dtype=Any),
):
    """Correlation (not convolution) with anchor at (kw // 2, kh // 2), as cv2.filter2D."""
    y, x = wp.tid()
    h = src.shape[0]
    w = src.shape[1]
    kh = weights.shape[0]
    kw = weights.shape[1]
    y0 = y - kh // 2
    x0 = x - kw // 2
    acc = float(0.0)
    if y0 >= 0 and y0 + kh <= h and x0 >= 0 and x0 + kw <= w:
        # interior: no border arithmetic per tap
        for i in range(kh):
            for j in range(kw):
                acc += weights[i, j] * float(src[y0 + i, x0 + j])
    else:
        for i in range(kh):
            for j in range(kw):
                acc += weights[i, j] * fetch(src, y0 + i, x0 + j, border, value)
    store(dst, y, x, acc)


@wp.kernel
def sep_rows(
    src: wp.array2d(dtype=Any),
    kx: wp.array(dtype=wp.float32),
    border: int,
    value: float,
    tmp: wp.array2d(dtype=wp.float32),
):
    """Horizontal pass of a separable filter into a float32 buffer."""
    y, x = wp.tid()
    w = src.shape[1]
    k = kx.shape[0]
    x0 = x - k // 2
    acc = float(0.0)
    if x0 >= 0 and x0 + k <= w:
        for j in range(k):
            acc += kx[j] * float(src[y, x0 + j])
    else:
        for j in range(k):
            xx = border_index(x0 + j, w, border)
            v = value
            if xx >= 0:
                v = float(src[y, xx])
            acc += kx[j] * v
    tmp[y, x] = acc


@wp.kernel
def sep_cols(
    tmp: wp.array2d(dtype=wp.float32),
    ky: wp.array(dtype=wp.float32),
    border: int,
    value: float,
    dst: wp.array2d(dtype=Any),
):
    """Vertical pass; ``value`` is the constant border already filtered by the row kernel."""
    y, x = wp.tid()
    h = tmp.shape[0]
    k = ky.shape[0]
    y0 = y - k // 2
    acc = float(0.0)
    if y0 >= 0 and y0 + k <= h:
        for i in range(k):
            acc += ky[i] * tmp[y0 + i, x]
    else:
        for i in range(k):
            yy = border_index(y0 + i, h, border)
            v = value
            if yy >= 0:
                v = tmp[yy, x]
            acc += ky[i] * v
    store(dst, y, x, acc)


_U8 = wp.array2d(dtype=wp.uint8)
_F32 = wp.array2d(dtype=wp.float32)
for _s, _d in ((_U8, _U8), (_F32, _F32), (_U8, _F32)):
    wp.overload(filter2d, {"src": _s, "dst": _d})
    wp.overload(sep_cols, {"dst": _d})
for _s in (_U8, _F32):
    wp.overload(sep_rows, {"src": _s})


# OpenCV blurs uint8 with a Gaussian in fixed point (GaussianBlurFixedPoint): Q8 weights,
# a 16-bit row pass, a 32-bit column pass and a final (v + 2^15) >> 16. Reproducing the
# integer arithmetic makes gaussian_blur bit-exact for uint8.
@wp.kernel
def sep_rows_q8(src: wp.array2d(dtype=wp.uint8), kx: wp.array(dtype=wp.int32), border: int,
                tmp: wp.array2d(dtype=wp.int32)):
    y, x = wp.tid()
    w = src.shape[1]
    k = kx.shape[0]
    x0 = x - k // 2
    acc = int(0)
    for j in range(k):
        xx = border_index(x0 + j, w, border)
        if xx >= 0:
            acc += kx[j] * int(src[y, xx])
    tmp[y, x] = acc


@wp.kernel
def sep_cols_q8(tmp: wp.array2d(dtype=wp.int32), ky: wp.array(dtype=wp.int32), border: int,
                dst: wp.array2d(dtype=wp.uint8)):
    y, x = wp.tid()
    h = tmp.shape[0]
    k = ky.shape[0]
    y0 = y - k // 2
    acc = int(0)
    for i in range(k):
        yy = border_index(y0 + i, h, border)
        if yy >= 0:
            acc += ky[i] * tmp[yy, x]
    dst[y, x] = wp.uint8(wp.min((acc + 32768) >> 16, 255))


# The default preset's denoise and gradients in two launches: OpenCV's fixed-point Gaussian
# of each pixel in one pass (the row sums of its k x k window, then their column sum), then
# the 3x3 Sobel pair of the result. Every sum is exact (integers, in float32 below 2^24), so
# the results equal sep_rows_q8 / sep_cols_q8 then sep_rows / sep_cols bit for bit. (Until
# 2026-12-22 one kernel did both, each thread recomputing the blurred 3x3 neighbourhood it
# needed: nine Gaussians a pixel, 5.9 ms of a 9.1 ms batch of 64 frames on the H200.)
@wp.func
def _blurred(src: wp.array2d(dtype=wp.uint8), q8: wp.array(dtype=wp.int32), border: int, y: int, x: int) -> float:
    # sep_cols_q8 of sep_rows_q8 at (y, x): the column pass reads row sums of border rows
    h = src.shape[0]
    w = src.shape[1]
    k = q8.shape[0]
    acc = int(0)
    y0 = y - k // 2
    x0 = x - k // 2
    if y0 >= 0 and x0 >= 0 and y0 + k <= h and x0 + k <= w:  # inside: no border rule to apply
        for i in range(k):
            row = int(0)
            for j in range(k):
                row += q8[j] * int(src[y0 + i, x0 + j])
            acc += q8[i] * row
        return float(wp.min((acc + 32768) >> 16, 255))
    for i in range(k):
        yy = border_index(y - k // 2 + i, h, border)
        if yy >= 0:
            row = int(0)
            for j in range(k):
                xx = border_index(x - k // 2 + j, w, border)
                if xx >= 0:
                    row += q8[j] * int(src[yy, xx])
            acc += q8[i] * row
    return float(wp.min((acc + 32768) >> 16, 255))


@wp.kernel
def blur_q8(src_b: wp.array3d(dtype=wp.uint8), q8: wp.array(dtype=wp.int32), border: int,
            blurred_b: wp.array3d(dtype=wp.uint8)):
    """``blurred`` = the Q8 Gaussian of ``src`` (weights ``q8`` in both directions).
    Batched: every image (B, H, W), launch dim (B, H, W)."""
    f, y, x = wp.tid()
    blurred_b[f][y, x] = wp.uint8(_blurred(src_b[f], q8, border, y, x))


# The same two passes in one launch for Gaussians of up to 5 taps (the default preset's):
# each thread walks a strip of rows of one column, keeps the Q8 row sums of the five source
# rows under its window for columns x-1, x, x+1 (seven loads a row, each row summed once as
# the strip slides down) and the blurred rows above, at and below the pixel, so the Sobel
# pair needs no second pass over the blurred image. Every sum is the same integer sum as
# blur_q8's and sobel3's (zero weights pad a 3-tap kernel to 5), so the images are equal bit
# for bit (tests/test_fused.py). At the six edge columns (x < 3, x > W - 4) the border rule
# applies across columns: there the row sums read their columns through it (15 loads a row,
# not 7), in a launch of their own (blur_sobel_strip_edges): in one launch, the warps that
# hold an edge column wait for it, and a block for its slowest warp (an H100 measured one
# launch at 1.17 ms a batch of 64 frames against 0.34 + 0.17 for two; bench/NOTES.md).
vec5i = wp.types.vector(length=5, dtype=wp.int32)


@wp.func
def _q5(q8: wp.array(dtype=wp.int32)) -> vec5i:
    # the 3- or 5-tap Q8 weights as 5 taps (zeros either side of a 3-tap kernel), in registers
    if q8.shape[0] == 5:
        return vec5i(q8[0], q8[1], q8[2], q8[3], q8[4])
    return vec5i(0, q8[0], q8[1], q8[2], 0)


@wp.func
def _row_sums3(src: wp.array2d(dtype=wp.uint8), q: vec5i, s: int, x: int) -> wp.vec3i:
    # row s's 5-tap sums at columns x - 1, x, x + 1 (3 <= x < width - 3: no border rule)
    p0 = int(src[s, x - 3])
    p1 = int(src[s, x - 2])
    p2 = int(src[s, x - 1])
    p3 = int(src[s, x])
    p4 = int(src[s, x + 1])
    p5 = int(src[s, x + 2])
    p6 = int(src[s, x + 3])
    return wp.vec3i(q[0] * p0 + q[1] * p1 + q[2] * p2 + q[3] * p3 + q[4] * p4,
                    q[0] * p1 + q[1] * p2 + q[2] * p3 + q[3] * p4 + q[4] * p5,
                    q[0] * p2 + q[1] * p3 + q[2] * p4 + q[3] * p5 + q[4] * p6)


@wp.func
def _row_sum_at(src: wp.array2d(dtype=wp.uint8), q: vec5i, s: int, c: int, border: int) -> int:
    # row s's 5-tap sum at column c through the border rule (c = -1, a constant border's column: 0)
    acc = int(0)
    if c >= 0:
        w = src.shape[1]
        for k in range(5):
            xx = border_index(c - 2 + k, w, border)
            if xx >= 0:
                acc += q[k] * int(src[s, xx])
    return acc


@wp.func
def _strip_sums(src: wp.array2d(dtype=wp.uint8), q: vec5i, s: int, x: int, border: int, edge: bool) -> wp.vec3i:
    # row s's 5-tap sums at the columns that the Sobel pair reads around x: x - 1, x, x + 1,
    # mapped by the border rule at the edge columns
    if not edge:
        return _row_sums3(src, q, s, x)
    w = src.shape[1]
    return wp.vec3i(_row_sum_at(src, q, s, border_index(x - 1, w, border), border), _row_sum_at(src, q, s, x, border),
                    _row_sum_at(src, q, s, border_index(x + 1, w, border), border))


@wp.func
def _round_q16(a: wp.vec3i) -> wp.vec3f:
    return wp.vec3f(float(wp.min((a[0] + 32768) >> 16, 255)), float(wp.min((a[1] + 32768) >> 16, 255)),
                    float(wp.min((a[2] + 32768) >> 16, 255)))


@wp.func
def _sobel_rows(top: wp.vec3f, mid: wp.vec3f, bot: wp.vec3f, deriv: wp.array(dtype=wp.float32),
                smooth: wp.array(dtype=wp.float32)) -> wp.vec2f:
    # sobel3's sums of the 3x3 blurred neighbourhood (rows top, mid, bot; columns x-1, x, x+1)
    ax = float(0.0)
    ay = float(0.0)
    for i in range(3):
        b = top
        if i == 1:
            b = mid
        if i == 2:
            b = bot
        rx = float(0.0)
        ry = float(0.0)
        for j in range(3):
            rx += deriv[j] * b[j]
            ry += smooth[j] * b[j]
        ax += smooth[i] * rx
        ay += deriv[i] * ry
    return wp.vec2f(ax, ay)


@wp.func
def _strip_neighbour(k: int, y: int, below: wp.vec3f, at: wp.vec3f, above: wp.vec3f) -> wp.vec3f:
    # the blurred row that the Sobel border rule puts at row k (k = border_index(y +- 1)): 0 for -1
    if k == y - 1:
        return below
    if k == y:
        return at
    if k == y + 1:
        return above
    return wp.vec3f()


@wp.func
def _strip_store(y: int, h: int, border: int, below: wp.vec3f, at: wp.vec3f, above: wp.vec3f,
                 deriv: wp.array(dtype=wp.float32), smooth: wp.array(dtype=wp.float32), x: int,
                 blurred: wp.array2d(dtype=wp.uint8), gx: wp.array2d(dtype=wp.float32),
                 gy: wp.array2d(dtype=wp.float32)):
    # row y's outputs from its blurred rows y - 1, y, y + 1 (the Sobel border rule picks among them)
    top = _strip_neighbour(border_index(y - 1, h, border), y, below, at, above)
    bot = _strip_neighbour(border_index(y + 1, h, border), y, below, at, above)
    g = _sobel_rows(top, at, bot, deriv, smooth)
    blurred[y, x] = wp.uint8(at[1])
    gx[y, x] = g[0]
    gy[y, x] = g[1]


@wp.func
def _strip_column(src: wp.array2d(dtype=wp.uint8), q: vec5i, border: int, deriv: wp.array(dtype=wp.float32),
                  smooth: wp.array(dtype=wp.float32), y0: int, strip: int, x: int, edge: bool,
                  blurred: wp.array2d(dtype=wp.uint8), gx: wp.array2d(dtype=wp.float32),
                  gy: wp.array2d(dtype=wp.float32)):
    # rows [y0, y0 + strip) of column x (``edge``: one of the six where the border rule applies across columns)
    h = src.shape[0]
    y1 = wp.min(y0 + strip, h)
    r0 = wp.vec3i()  # row sums of rows r - 2 .. r + 2 of the last interior blurred row r
    r1 = wp.vec3i()
    r2 = wp.vec3i()
    r3 = wp.vec3i()
    r4 = wp.vec3i()
    last = int(-9)  # the row that r0..r4 are for (-9: none)
    below = wp.vec3f()  # blurred rows y - 1, y, y + 1 at columns x - 1, x, x + 1
    at = wp.vec3f()
    above = wp.vec3f()
    for r in range(wp.max(y0 - 1, 0), wp.min(y1 + 1, h)):  # every blurred row the strip's Sobel reads
        acc = wp.vec3i()
        if r >= 2 and r + 2 < h:  # inside: slide the row sums down by one row, or fill them
            if last == r - 1:
                r0 = r1
                r1 = r2
                r2 = r3
                r3 = r4
                r4 = _strip_sums(src, q, r + 2, x, border, edge)
            else:
                r0 = _strip_sums(src, q, r - 2, x, border, edge)
                r1 = _strip_sums(src, q, r - 1, x, border, edge)
                r2 = _strip_sums(src, q, r, x, border, edge)
                r3 = _strip_sums(src, q, r + 1, x, border, edge)
                r4 = _strip_sums(src, q, r + 2, x, border, edge)
            last = r
            acc = q[0] * r0 + q[1] * r1 + q[2] * r2 + q[3] * r3 + q[4] * r4
        else:  # the top and bottom rows: the border rule across rows
            for k in range(5):
                yy = border_index(r - 2 + k, h, border)
                if yy >= 0:
                    acc += q[k] * _strip_sums(src, q, yy, x, border, edge)
        below = at
        at = above
        above = _round_q16(acc)
        if r - 1 >= y0:  # row r - 1 has its rows below and above: r - 2, r
            _strip_store(r - 1, h, border, below, at, above, deriv, smooth, x, blurred, gx, gy)
        if r == h - 1 and r >= y0 and r < y1:  # the image's last row: the border rule gives its row above
            _strip_store(r, h, border, at, above, wp.vec3f(), deriv, smooth, x, blurred, gx, gy)


@wp.kernel
def blur_sobel_strip(src_b: wp.array3d(dtype=wp.uint8), q8: wp.array(dtype=wp.int32), border: int,
                     deriv: wp.array(dtype=wp.float32), smooth: wp.array(dtype=wp.float32), strip: int,
                     blurred_b: wp.array3d(dtype=wp.uint8), gx_b: wp.array3d(dtype=wp.float32),
                     gy_b: wp.array3d(dtype=wp.float32)):
    """``blur_q8`` then ``sobel3`` for a Gaussian of 3 or 5 taps at the interior columns
    3 <= x < W - 3, launch dim (B, ceil(H / strip), W - 6): thread (f, s, i) makes rows
    [s * strip, (s + 1) * strip) of column i + 3 of image f."""
    f, sy, i = wp.tid()
    _strip_column(src_b[f], _q5(q8), border, deriv, smooth, sy * strip, strip, i + 3, False, blurred_b[f], gx_b[f],
                  gy_b[f])


@wp.kernel
def blur_sobel_strip_edges(src_b: wp.array3d(dtype=wp.uint8), q8: wp.array(dtype=wp.int32), border: int,
                           deriv: wp.array(dtype=wp.float32), smooth: wp.array(dtype=wp.float32), strip: int,
                           blurred_b: wp.array3d(dtype=wp.uint8), gx_b: wp.array3d(dtype=wp.float32),
                           gy_b: wp.array3d(dtype=wp.float32)):
    """``blur_sobel_strip`` at the edge columns (the first three and the last three; every
    column of an image of up to six), launch dim (B, ceil(H / strip), min(W, 6))."""
    f, sy, j = wp.tid()
    w = src_b.shape[2]
    x = j
    if j >= 3:
        x = w - wp.min(w, 6) + j
    _strip_column(src_b[f], _q5(q8), border, deriv, smooth, sy * strip, strip, x, True, blurred_b[f], gx_b[f],
                  gy_b[f])


@wp.kernel
def sobel3(blurred_b: wp.array3d(dtype=wp.uint8), border: int, deriv: wp.array(dtype=wp.float32),
           smooth: wp.array(dtype=wp.float32), gx_b: wp.array3d(dtype=wp.float32),
           gy_b: wp.array3d(dtype=wp.float32)):
    """``gx`` = rows ``deriv`` then columns ``smooth`` of ``blurred``, ``gy`` = rows
    ``smooth`` then columns ``deriv`` (3 taps), with the border rule of the blur. Batched:
    every image (B, H, W), launch dim (B, H, W)."""
    f, y, x = wp.tid()
    blurred = blurred_b[f]
    h = blurred.shape[0]
    w = blurred.shape[1]
    b = wp.mat33f()
    for i in range(3):
        yy = border_index(y - 1 + i, h, border)
        for j in range(3):
            xx = border_index(x - 1 + j, w, border)
            v = float(0.0)  # (a constant border of the blurred image is 0 for the Sobel pass)
            if yy >= 0 and xx >= 0:
                v = float(blurred[yy, xx])
            b[i, j] = v
    ax = float(0.0)
    ay = float(0.0)
    for i in range(3):
        rx = float(0.0)
        ry = float(0.0)
        for j in range(3):
            rx += deriv[j] * b[i, j]
            ry += smooth[j] * b[i, j]
        ax += smooth[i] * rx
        ay += deriv[i] * ry
    gx_b[f][y, x] = ax
    gy_b[f][y, x] = ay
