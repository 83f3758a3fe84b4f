"""Edge maps from gradients: magnitude threshold with non-maximum suppression (Canny's thinning)."""

import warp as wp

# fuse_fp off: no FMA contraction on CUDA, so float results round as on the CPU (and as OpenCV)
wp.set_module_options({"enable_backward": False, "fuse_fp": False})

# tan(22.5 deg) and tan(67.5 deg): the sector borders of the gradient direction
TAN22 = wp.constant(0.41421356237309503)
TAN67 = wp.constant(2.414213562373095)


@wp.func
def mag_at(gx: wp.array2d(dtype=wp.float32), gy: wp.array2d(dtype=wp.float32), y: int, x: int) -> float:
    yy = wp.clamp(y, 0, gx.shape[0] - 1)
    xx = wp.clamp(x, 0, gx.shape[1] - 1)
    a = gx[yy, xx]
    b = gy[yy, xx]
    return wp.sqrt(a * a + b * b)


@wp.kernel
def nms_edges(
    gx_b: wp.array3d(dtype=wp.float32),
    gy_b: wp.array3d(dtype=wp.float32),
    threshold: float,
    dst_b: wp.array3d(dtype=wp.uint8),
):
    """255 where |g| >= threshold and |g| is a maximum across the edge, else 0.

    The gradient direction is quantised to 0, 45, 90 or 135 degrees; the pixel must beat
    the neighbour behind it strictly and match or beat the one ahead (ties kept once).
    Neighbours outside the image are replicated. Batched: (B, H, W) images, launch dim
    (B, H, W).
    """
    f, y, x = wp.tid()
    gx = gx_b[f]
    gy = gy_b[f]
    dst = dst_b[f]
    a = gx[y, x]
    b = gy[y, x]
    m = wp.sqrt(a * a + b * b)
    out = wp.uint8(0)
    if m >= threshold and m > 0.0:
        ax = wp.abs(a)
        ay = wp.abs(b)
        dx = int(0)
        dy = int(0)
        if ay <= ax * TAN22:
            dx = 1
        elif ay >= ax * TAN67:
            dy = 1
        elif (a > 0.0) == (b > 0.0):
            dx = 1
            dy = 1
        else:
            dx = 1
            dy = -1
        m_back = mag_at(gx, gy, y - dy, x - dx)
        m_ahead = mag_at(gx, gy, y + dy, x + dx)
        if m > m_back and m >= m_ahead:
            out = wp.uint8(255)
    dst[y, x] = out
