"""Gradient post-processing: magnitude, direction, the thesis's |g| -> uint8 scaling.

The Sobel derivatives themselves are separable filters (``filters.sep_rows/sep_cols``)
with OpenCV's Sobel weights.
"""

import warp as wp

# fuse_fp off: no FMA contraction on CUDA, so float results round as on the CPU (and as OpenCV)
wp.set_module_options({"enable_backward": False, "fuse_fp": False})


@wp.kernel
def magnitude(gx: wp.array2d(dtype=wp.float32), gy: wp.array2d(dtype=wp.float32), dst: wp.array2d(dtype=wp.float32)):
    y, x = wp.tid()
    a = gx[y, x]
    b = gy[y, x]
    dst[y, x] = wp.sqrt(a * a + b * b)


@wp.kernel
def direction(
    gx: wp.array2d(dtype=wp.float32),
    gy: wp.array2d(dtype=wp.float32),
    scale: float,
    dst: wp.array2d(dtype=wp.float32),
):
    """atan2(gy, gx) in (-pi, pi] times ``scale`` (1 for radians, 180/pi for degrees)."""
    y, x = wp.tid()
    dst[y, x] = wp.atan2(gy[y, x], gx[y, x]) * scale


@wp.kernel
def abs_max(src: wp.array2d(dtype=wp.float32), out: wp.array(dtype=wp.float32)):
    """out[0] = max |src| (out[0] must start at 0)."""
    y, x = wp.tid()
    wp.atomic_max(out, 0, wp.abs(src[y, x]))


@wp.kernel
def abs_scale_u8(src: wp.array2d(dtype=wp.float32), amax: wp.array(dtype=wp.float32), dst: wp.array2d(dtype=wp.uint8)):
    """uint8(|g| / max|g| * 255), truncating, in float64 as the thesis's numpy code does."""
    y, x = wp.tid()
    m = wp.float64(amax[0])
    v = wp.float64(0.0)
    if m > wp.float64(0.0):
        v = wp.float64(wp.abs(src[y, x])) / m * wp.float64(255.0)
    dst[y, x] = wp.uint8(int(v))


@wp.kernel
def thesis_edges(
    src: wp.array2d(dtype=wp.float32),
    amax: wp.array(dtype=wp.float32),
    level: int,
    dst: wp.array2d(dtype=wp.uint8),
):
    """255 where uint8(|g| / max|g| * 255) >= level, else 0 (thesis ch. 3, Appendix B); all 0
    where max|g| is 0 (a flat gradient has no edges, at any level)."""
    y, x = wp.tid()
    m = wp.float64(amax[0])
    out = wp.uint8(0)
    if m > wp.float64(0.0):
        v = int(wp.float64(wp.abs(src[y, x])) / m * wp.float64(255.0))
        if v >= level:
            out = wp.uint8(255)
    dst[y, x] = out
