"""Fixed thresholds and Otsu's threshold, as ``cv2.threshold``."""

import warp as wp

wp.set_module_options({"enable_backward": False})

BINARY = wp.constant(0)
BINARY_INV = wp.constant(1)
TRUNC = wp.constant(2)
TOZERO = wp.constant(3)
TOZERO_INV = wp.constant(4)


@wp.func
def apply_u8(v: int, t: int, maxval: int, kind: int) -> int:
    above = v > t
    if kind == BINARY:
        return wp.where(above, maxval, 0)
    if kind == BINARY_INV:
        return wp.where(above, 0, maxval)
    if kind == TRUNC:
        return wp.where(above, wp.clamp(t, 0, 255), v)
    if kind == TOZERO:
        return wp.where(above, v, 0)
    return wp.where(above, 0, v)


@wp.kernel
def threshold_u8(
    src: wp.array2d(dtype=wp.uint8),
    thresh: wp.array(dtype=wp.float64),
    maxval: int,
    kind: int,
    dst: wp.array2d(dtype=wp.uint8),
):
    """``thresh[0]`` lives on the device so that Otsu's value feeds it without a host trip.

    OpenCV's 8-bit rules: the threshold is floored, ``maxval`` is saturated (the caller
    rounds it), the comparison is strict.
    """
    y, x = wp.tid()
    t = int(wp.floor(thresh[0]))
    dst[y, x] = wp.uint8(apply_u8(int(src[y, x]), t, maxval, kind))


@wp.kernel
def threshold_f32(
    src: wp.array2d(dtype=wp.float32),
    thresh: wp.array(dtype=wp.float64),
    maxval: float,
    kind: int,
    dst: wp.array2d(dtype=wp.float32),
):
    y, x = wp.tid()
    v = src[y, x]
    t = wp.float32(thresh[0])
    above = v > t
    r = float(0.0)
    if kind == BINARY:
        r = wp.where(above, maxval, 0.0)
    elif kind == BINARY_INV:
        r = wp.where(above, 0.0, maxval)
    elif kind == TRUNC:
        r = wp.where(above, t, v)
    elif kind == TOZERO:
        r = wp.where(above, v, 0.0)
    else:
        r = wp.where(above, 0.0, v)
    dst[y, x] = r


@wp.kernel
def histogram_u8(src: wp.array2d(dtype=wp.uint8), hist: wp.array(dtype=wp.int32)):
    """256-bin histogram with integer atomics (``hist`` must start at zero)."""
    y, x = wp.tid()
    wp.atomic_add(hist, int(src[y, x]), 1)


@wp.kernel
def otsu_from_histogram(hist: wp.array(dtype=wp.int32), total: int, out: wp.array(dtype=wp.float64)):
    """Otsu's threshold from a 256-bin histogram; one thread, OpenCV's double-precision scan.

    Operation for operation as ``getThreshVal_Otsu_8u`` (its ``mu1 *= q1`` ordering, its
    FLT_EPSILON guards, its strict ``>``), so the value equals ``cv2.threshold``'s.
    """
    scale = wp.float64(1.0) / wp.float64(total)
    mu = wp.float64(0.0)
    for i in range(256):
        mu += wp.float64(i) * wp.float64(hist[i])
    mu *= scale
    eps = wp.float64(1.1920928955078125e-07)  # FLT_EPSILON
    one = wp.float64(1.0)
    mu1 = wp.float64(0.0)
    q1 = wp.float64(0.0)
    max_sigma = wp.float64(0.0)
    max_val = wp.float64(0.0)
    for i in range(256):
        p_i = wp.float64(hist[i]) * scale
        mu1 *= q1
        q1 += p_i
        q2 = one - q1
        if wp.min(q1, q2) < eps or wp.max(q1, q2) > one - eps:
            continue
        mu1 = (mu1 + wp.float64(i) * p_i) / q1
        mu2 = (mu - q1 * mu1) / q2
        sigma = q1 * q2 * (mu1 - mu2) * (mu1 - mu2)
        if sigma > max_sigma:
            max_sigma = sigma
            max_val = wp.float64(i)
    out[0] = max_val
