"""Median filter, as ``cv2.medianBlur`` (replicated border)."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def median_u8(src: wp.array2d(dtype=wp.uint8), ksize: int, dst: wp.array2d(dtype=wp.uint8)):
    """Exact median of the ksize x ksize window by radix selection on the 8 value bits.

    Eight counting passes over the window, no sorting and no local arrays: the result is
    the largest v with #(window < v) <= k, k = ksize^2 // 2, i.e. the k-th smallest value.
    """
    y, x = wp.tid()
    h = src.shape[0]
    w = src.shape[1]
    r = ksize // 2
    k = (ksize * ksize) // 2
    res = int(0)
    for b in range(8):
        cand = res | (128 >> b)
        cnt = int(0)
        for i in range(-r, r + 1):
            yy = wp.clamp(y + i, 0, h - 1)
            for j in range(-r, r + 1):
                xx = wp.clamp(x + j, 0, w - 1)
                if int(src[yy, xx]) < cand:
                    cnt += 1
        if cnt <= k:
            res = cand
    dst[y, x] = wp.uint8(res)


@wp.kernel
def median_f32(src: wp.array2d(dtype=wp.float32), ksize: int, dst: wp.array2d(dtype=wp.float32)):
    """Exact median by rank counting: the window value whose rank range holds k (ksize <= 5)."""
    y, x = wp.tid()
    h = src.shape[0]
    w = src.shape[1]
    r = ksize // 2
    k = (ksize * ksize) // 2
    res = float(0.0)
    for i in range(-r, r + 1):
        for j in range(-r, r + 1):
            v = src[wp.clamp(y + i, 0, h - 1), wp.clamp(x + j, 0, w - 1)]
            lt = int(0)
            le = int(0)
            for p in range(-r, r + 1):
                yy = wp.clamp(y + p, 0, h - 1)
                for q in range(-r, r + 1):
                    u = src[yy, wp.clamp(x + q, 0, w - 1)]
                    if u < v:
                        lt += 1
                    if u <= v:
                        le += 1
            if lt <= k and k < le:
                res = v
    dst[y, x] = res
