"""The compiled ``nms_edges`` of the numpy twins (``vpaccel/reference/_imgproc_loops.py``)
against the numpy code it replaced, kept here as the reference (thresholds on the squares,
replicated border by OpenCV, the magnitudes' square roots where compared), on degenerate
shapes, ties, thresholds at a magnitude and overflowing squares (the Warp kernel itself:
``tests/test_cpu_path.py``)."""

import cv2
import numpy as np
import pytest

import vpaccel.reference.imgproc as ri
from vpaccel.reference import _imgproc_loops as il


def _sqrt_bound(t):
    """The least float32 ``s`` with ``float32 sqrt(s) >= t`` (t > 0)."""
    with np.errstate(over="ignore"):
        s = np.float32(np.float64(t) * np.float64(t))
    lo = np.float32(0.0)
    while np.sqrt(s) < t:
        s = np.nextafter(s, np.float32(np.inf))
    while s > lo and np.sqrt(np.nextafter(s, lo)) >= t:
        s = np.nextafter(s, lo)
    return s


def _numpy_nms(gx, gy, threshold):
    """The twin's former numpy route (finite inputs)."""
    h, w = gx.shape
    with np.errstate(over="ignore", invalid="ignore"):
        sq = gx * gx
        sq += gy * gy
    out = np.zeros((h, w), np.uint8)
    t32 = np.float32(threshold)
    sqf = sq.ravel()
    idx = np.flatnonzero(sqf >= _sqrt_bound(t32)) if t32 > 0 else np.flatnonzero(sqf > 0)
    if idx.size == 0:
        return out
    a, b = gx.ravel().take(idx), gy.ravel().take(idx)
    ax, ay = np.abs(a), np.abs(b)
    horiz = ay <= ax * np.float32(0.41421356237309503)
    vert = ~horiz & (ay >= ax * np.float32(2.414213562373095))
    diag_up = ~horiz & ~vert & ((a > 0) != (b > 0))
    pad = cv2.copyMakeBorder(sq, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    wp = w + 2
    step = np.array([wp + 1, 1, wp, 0, 1 - wp], np.intp).take(horiz + 2 * vert + 4 * diag_up)
    at = idx + (idx // w) * 2 + (wp + 1)
    pf = pad.ravel()
    with np.errstate(invalid="ignore"):
        mv = np.sqrt(sqf.take(idx))
        back, ahead = np.sqrt(pf.take(at - step)), np.sqrt(pf.take(at + step))
    out.ravel()[idx[(mv > back) & (mv >= ahead)]] = 255
    return out


def _grads(rng, shape, kind):
    if kind == "sobel":
        return [rng.integers(-1020, 1021, shape).astype(np.float32) for _ in range(2)]
    if kind == "ties":  # few values: equal magnitudes and sector borders everywhere
        return [(rng.integers(-2, 3, shape) * 30).astype(np.float32) for _ in range(2)]
    if kind == "huge":  # squares overflow to inf on some pixels (finite inputs)
        g = [rng.normal(size=shape).astype(np.float32) * np.float32(1e19) for _ in range(2)]
        g[0][rng.random(shape) < 0.5] = 0
        return g
    return [rng.normal(size=shape).astype(np.float32) * 50 for _ in range(2)]


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1), (2, 2), (3, 40), (37, 53), (324, 576)])
@pytest.mark.parametrize("kind", ["sobel", "ties", "normal", "huge"])
def test_nms_edges_equals_the_numpy_route(rng, shape, kind):
    gx, gy = _grads(rng, shape, kind)
    for thr in (0.0, 30.0, 60.0, float(np.sqrt(np.float32(900 + 900))), 1e6):
        np.testing.assert_array_equal(ri.nms_edges(gx, gy, threshold=thr), _numpy_nms(gx, gy, thr),
                                      err_msg=f"{kind} {shape} thr={thr}")


def test_nms_edges_of_zero_and_plateau_gradients():
    z = np.zeros((5, 7), np.float32)
    assert not ri.nms_edges(z, z, threshold=0.0).any()  # magnitude 0 is never an edge
    flat = np.full((5, 7), 3.0, np.float32)
    # a plateau: every pixel ties the one behind it, none beats it
    assert not ri.nms_edges(flat, z, threshold=1.0).any()
    ridge = z.copy()
    ridge[:, 3] = 5.0  # a one-pixel ridge across a horizontal gradient: kept whole
    np.testing.assert_array_equal(ri.nms_edges(ridge, z, threshold=1.0) > 0, ridge > 0)


def test_magnitudes_border_and_finiteness():
    gx = np.arange(12, dtype=np.float32).reshape(3, 4)
    gy = np.ones((3, 4), np.float32)
    mag = np.empty((5, 6), np.float32)
    assert il.magnitudes(gx, gy, mag)
    want = cv2.copyMakeBorder(np.sqrt(gx * gx + gy * gy), 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    np.testing.assert_array_equal(mag, want)
    gx[1, 2] = np.float32(3e19)  # square overflows: not finite
    assert not il.magnitudes(gx, gy, mag)
    gx[1, 2] = np.nan
    assert not il.magnitudes(gx, gy, mag)
    with pytest.raises(ValueError):
        ri.nms_edges(gx, gy)  # NaN input: the op's own error
