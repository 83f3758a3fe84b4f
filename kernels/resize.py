"""Resizing kernels, as ``cv2.resize`` with INTER_LINEAR and INTER_AREA.

Coordinate tables (source offsets and weights per output column and row) are built on
the host once per shape pair (``vpaccel.imgproc``) exactly as OpenCV builds them; the
kernels only gather. uint8 linear uses OpenCV's 11-bit fixed point, so it is bit-exact.
"""

from typing import Any

import warp as wp



# fuse_fp off: no FMA contraction on CUDA, so float results round as on the CPU (and as OpenCV)
wp.set_module_options({"enable_backward": False, "fuse_fp": False})

COEF_BITS = wp.constant(11)  # INTER_RESIZE_COEF_BITS


# Images are HxWxC here (a gray image is viewed as HxWx1), one thread per output pixel
# looping over channels, so colour frames resize before the gray conversion as in the thesis.
@wp.func
def store3(dst: wp.array3d(dtype=wp.uint8), y: int, x: int, c: int, v: float):
    dst[y, x, c] = wp.uint8(wp.clamp(wp.rint(v), 0.0, 255.0))


@wp.func
def store3(dst: wp.array3d(dtype=wp.float32), y: int, x: int, c: int, v: float):
    dst[y, x, c] = v


@wp.func
def linear_taps(xofs: wp.array(dtype=wp.int32), yofs: wp.array(dtype=wp.int32), h: int, w: int, x: int, y: int):
    """The two source columns and two source rows of output pixel (x, y); columns past the
    right edge and rows outside the image are replicated."""
    sx0 = xofs[x]
    return sx0, wp.min(sx0 + 1, w - 1), wp.clamp(yofs[y], 0, h - 1), wp.clamp(yofs[y] + 1, 0, h - 1)


@wp.kernel
def linear_u8(
    src_b: wp.array4d(dtype=wp.uint8),
    xofs: wp.array(dtype=wp.int32),
    xw: wp.array2d(dtype=wp.int32),
    yofs: wp.array(dtype=wp.int32),
    yw: wp.array2d(dtype=wp.int32),
    dst_b: wp.array4d(dtype=wp.uint8),
):
    """Two-tap interpolation with Q11 weights; rows outside the image are replicated."""
    f, y, x = wp.tid()
    src = src_b[f]
    dst = dst_b[f]
    sx0, sx1, sy0, sy1 = linear_taps(xofs, yofs, src.shape[0], src.shape[1], x, y)
    a0 = xw[x, 0]
    a1 = xw[x, 1]
    b0 = yw[y, 0]
    b1 = yw[y, 1]
    for c in range(src.shape[2]):
        r0 = int(src[sy0, sx0, c]) * a0 + int(src[sy0, sx1, c]) * a1
        r1 = int(src[sy1, sx0, c]) * a0 + int(src[sy1, sx1, c]) * a1
        # OpenCV's VResizeLinearVec_32s8u rounding, bit for bit
        v = (((b0 * (r0 >> 4)) >> 16) + ((b1 * (r1 >> 4)) >> 16) + 2) >> 2
        dst[y, x, c] = wp.uint8(wp.clamp(v, 0, 255))


@wp.kernel
def linear_f32(
    src_b: wp.array4d(dtype=wp.float32),
    xofs: wp.array(dtype=wp.int32),
    xw: wp.array2d(dtype=wp.float32),
    yofs: wp.array(dtype=wp.int32),
    yw: wp.array2d(dtype=wp.float32),
    dst_b: wp.array4d(dtype=wp.float32),
):
    f, y, x = wp.tid()
    src = src_b[f]
    dst = dst_b[f]
    sx0, sx1, sy0, sy1 = linear_taps(xofs, yofs, src.shape[0], src.shape[1], x, y)
    for c in range(src.shape[2]):
        r0 = src[sy0, sx0, c] * xw[x, 0] + src[sy0, sx1, c] * xw[x, 1]
        r1 = src[sy1, sx0, c] * xw[x, 0] + src[sy1, sx1, c] * xw[x, 1]
        dst[y, x, c] = r0 * yw[y, 0] + r1 * yw[y, 1]


@wp.kernel
def area_int(src_b: wp.array4d(dtype=Any), sx: int, sy: int, dst_b: wp.array4d(dtype=Any)):
    """Integer-factor decimation: the mean of each sy x sx block (OpenCV's resizeAreaFast)."""
    f, y, x = wp.tid()
    src = src_b[f]
    dst = dst_b[f]
    inv = 1.0 / float(sx * sy)
    for c in range(src.shape[2]):
        acc = float(0.0)
        for i in range(sy):
            for j in range(sx):
                acc += float(src[y * sy + i, x * sx + j, c])
        store3(dst, y, x, c, acc * inv)


@wp.kernel
def area_2x2_u8(src_b: wp.array4d(dtype=wp.uint8), dst_b: wp.array4d(dtype=wp.uint8)):
    """2x2 decimation with OpenCV's SIMD rounding, (a + b + c + d + 2) >> 2."""
    f, y, x = wp.tid()
    src = src_b[f]
    dst = dst_b[f]
    for c in range(src.shape[2]):
        s = int(src[2 * y, 2 * x, c]) + int(src[2 * y, 2 * x + 1, c])
        s += int(src[2 * y + 1, 2 * x, c]) + int(src[2 * y + 1, 2 * x + 1, c])
        dst[y, x, c] = wp.uint8((s + 2) >> 2)


@wp.kernel
def area_general(
    src_b: wp.array4d(dtype=Any),
    xstart: wp.array(dtype=wp.int32),
    xsrc: wp.array(dtype=wp.int32),
    xalpha: wp.array(dtype=wp.float32),
    ystart: wp.array(dtype=wp.int32),
    ysrc: wp.array(dtype=wp.int32),
    yalpha: wp.array(dtype=wp.float32),
    dst_b: wp.array4d(dtype=Any),
):
    """Fractional-factor area averaging with OpenCV's tables (CSR: start[i]..start[i+1]).

    The sums run in OpenCV's order (each source row weighted across, then rows weighted
    down), without FMA contraction, so that float32 rounding matches OpenCV's.
    """
    f, y, x = wp.tid()
    src = src_b[f]
    dst = dst_b[f]
    for c in range(src.shape[2]):
        acc = float(0.0)
        for j in range(ystart[y], ystart[y + 1]):
            row = float(0.0)
            for k in range(xstart[x], xstart[x + 1]):
                row += float(src[ysrc[j], xsrc[k], c]) * xalpha[k]
            acc += yalpha[j] * row
        store3(dst, y, x, c, acc)


_U8 = wp.array4d(dtype=wp.uint8)
_F32 = wp.array4d(dtype=wp.float32)
for _t in (_U8, _F32):
    wp.overload(area_int, {"src_b": _t, "dst_b": _t})
    wp.overload(area_general, {"src_b": _t, "dst_b": _t})
