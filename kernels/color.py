"""Colour conversion kernels: BGR/RGB/BGRA/RGBA -> gray, as ``cv2.cvtColor``."""

import warp as wp

wp.set_module_options({"enable_backward": False})

# BT.601 luma in OpenCV's 8-bit fixed point (Q15, round half up): bit-exact with
# cv2.cvtColor(..., COLOR_BGR2GRAY) for every one of the 2^24 colours.
GRAY_SHIFT = wp.constant(15)
GRAY_R_Q15 = wp.constant(9798)
GRAY_G_Q15 = wp.constant(19235)
GRAY_B_Q15 = wp.constant(3735)
# The float path uses OpenCV's float weights.
GRAY_R = wp.constant(0.299)
GRAY_G = wp.constant(0.587)
GRAY_B = wp.constant(0.114)


@wp.kernel
def gray_u8(src_b: wp.array4d(dtype=wp.uint8), blue: int, dst_b: wp.array3d(dtype=wp.uint8)):
    """``blue`` is the channel index of blue: 0 for BGR(A), 2 for RGB(A). Batched: frame
    ``b`` of ``src_b`` (B, H, W, C) into ``dst_b`` (B, H, W), launch dim (B, H, W)."""
    f, y, x = wp.tid()
    src = src_b[f]
    dst = dst_b[f]
    b = int(src[y, x, blue])
    g = int(src[y, x, 1])
    r = int(src[y, x, 2 - blue])
    v = (b * GRAY_B_Q15 + g * GRAY_G_Q15 + r * GRAY_R_Q15 + (1 << (GRAY_SHIFT - 1))) >> GRAY_SHIFT
    dst[y, x] = wp.uint8(v)


@wp.kernel
def gray_f32(src_b: wp.array4d(dtype=wp.float32), blue: int, dst_b: wp.array3d(dtype=wp.float32)):
    f, y, x = wp.tid()
    src = src_b[f]
    dst = dst_b[f]
    dst[y, x] = src[y, x, blue] * GRAY_B + src[y, x, 1] * GRAY_G + src[y, x, 2 - blue] * GRAY_R
