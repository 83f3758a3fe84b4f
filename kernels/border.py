"""Border handling shared by the filter kernels (OpenCV's ``borderInterpolate``)."""

import warp as wp

wp.set_module_options({"enable_backward": False})

# OpenCV's numbering (cv2.BORDER_*), so that codes carry over unchanged.
BORDER_CONSTANT = wp.constant(0)
BORDER_REPLICATE = wp.constant(1)
BORDER_REFLECT = wp.constant(2)
BORDER_REFLECT_101 = wp.constant(4)


@wp.func
def border_index(p: int, n: int, border: int) -> int:
    """Map a coordinate outside [0, n) back inside, as OpenCV does; -1 for a constant border.

    Loops like OpenCV for kernels wider than the image (reflections repeat).
    """
    if p >= 0 and p < n:
        return p
    if border == BORDER_CONSTANT:
        return -1
    if border == BORDER_REPLICATE:
        return wp.clamp(p, 0, n - 1)
    if n == 1:
        return 0
    delta = int(0)
    if border == BORDER_REFLECT_101:
        delta = 1
    q = p
    while q < 0 or q >= n:
        if q < 0:
            q = -q - 1 + delta
        else:
            q = n - 1 - (q - n) - delta
    return q
