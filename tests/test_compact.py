"""Edge compaction against ``np.nonzero``: same set (and, by design, same row-major order)."""

import cv2
import numpy as np
import pytest

import vpaccel.hough as vh
import vpaccel.reference.hough as rh


def _edges(rng, shape, density):
    return ((rng.random(shape) < density) * rng.integers(1, 256, shape)).astype(np.uint8)


def _nonzero_xy(edges):
    ys, xs = np.nonzero(edges)
    return np.stack([xs, ys], axis=1).astype(np.int32)


SHAPES = [(1, 1), (1, 37), (29, 1), (31, 33), (64, 32), (323, 577)]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("density", [0.0, 0.02, 0.3, 1.0])
def test_compact_equals_nonzero(device, rng, shape, density):
    edges = _edges(rng, shape, density)
    got = vh.compact_edges(edges, device=device)
    want = _nonzero_xy(edges)
    assert got.count == want.shape[0]
    assert got.points.dtype == np.int32 and got.points.shape == want.shape
    # as a set (the contract) ...
    assert set(map(tuple, got.points.tolist())) == set(map(tuple, want.tolist()))
    # ... and, from the scan-based reservation, in np.nonzero's order on every device
    np.testing.assert_array_equal(got.points, want)
    assert got.grads is None and not got.overflow


def test_compact_gradients_gathered(device, rng):
    img = rng.integers(0, 256, (45, 70)).astype(np.uint8)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1)
    edges = (np.hypot(gx, gy) > 300).astype(np.uint8)
    got = vh.compact_edges(edges, gx=gx, gy=gy, device=device)
    ys, xs = np.nonzero(edges)
    np.testing.assert_array_equal(got.points, _nonzero_xy(edges))
    np.testing.assert_array_equal(got.grads, np.stack([gx[ys, xs], gy[ys, xs]], axis=1))


def test_compact_int16_gradient_converted(device):
    edges = np.zeros((5, 6), np.uint8)
    edges[2, 3] = 1
    gx = np.full((5, 6), -7, np.int16)
    gy = np.full((5, 6), 9, np.int16)
    got = vh.compact_edges(edges, gx=gx, gy=gy, device=device)
    np.testing.assert_array_equal(got.grads, [[-7.0, 9.0]])


def test_compact_no_edges_is_normal(device):
    got = vh.compact_edges(np.zeros((40, 50), np.uint8), gx=np.zeros((40, 50), np.float32),
                           gy=np.zeros((40, 50), np.float32), device=device)
    assert got.count == 0
    assert got.points.shape == (0, 2) and got.grads.shape == (0, 2)
    assert not got.overflow


def test_compact_bool_input(device, rng):
    edges = rng.random((20, 41)) < 0.2
    np.testing.assert_array_equal(vh.compact_edges(edges, device=device).points, _nonzero_xy(edges))


def test_compact_overflow_is_reported_not_written(device, rng):
    edges = _edges(rng, (50, 60), 0.5)
    n = int(np.count_nonzero(edges))
    got = vh.compact_edges(edges, capacity=100, device=device)
    assert got.count == n > 100
    assert got.points.shape == (100, 2)
    assert got.overflow
    np.testing.assert_array_equal(got.points, _nonzero_xy(edges)[:100])


def test_compact_warp_in_warp_out(device, rng):
    import warp as wp

    edges = _edges(rng, (37, 81), 0.1)
    g = rng.standard_normal((37, 81)).astype(np.float32)
    wedges = wp.array(edges, dtype=wp.uint8, device=device)
    wg = wp.array(g, dtype=wp.float32, device=device)
    got = vh.compact_edges(wedges, gx=wg, gy=wg, capacity=1000, device=device)
    assert isinstance(got.points, wp.array) and isinstance(got.count, wp.array)
    assert got.points.device == wedges.device
    n = int(got.count.numpy()[0])
    assert n == np.count_nonzero(edges)
    np.testing.assert_array_equal(got.points.numpy()[:n], _nonzero_xy(edges))
    ys, xs = np.nonzero(edges)
    np.testing.assert_array_equal(got.grads.numpy()[:n], np.stack([g[ys, xs], g[ys, xs]], axis=1))


def test_compact_matches_numpy_twin(device, rng):
    img = rng.integers(0, 256, (64, 96)).astype(np.uint8)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1)
    edges = (np.abs(gy) > 200).astype(np.uint8)
    a = vh.compact_edges(edges, gx=gx, gy=gy, capacity=500, device=device)
    b = rh.compact_edges(edges, gx=gx, gy=gy, capacity=500)
    assert a.count == b.count
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.grads, b.grads)


def test_compact_cpu_equals_cuda(cuda_device, rng):
    edges = _edges(rng, (324, 576), 0.1)
    g = rng.standard_normal((324, 576)).astype(np.float32)
    a = vh.compact_edges(edges, gx=g, gy=-g, device="cpu")
    b = vh.compact_edges(edges, gx=g, gy=-g, device=cuda_device)
    assert a.count == b.count
    np.testing.assert_array_equal(np.sort(a.points.view(np.int64).ravel()), np.sort(b.points.view(np.int64).ravel()))
    np.testing.assert_array_equal(a.points, b.points)  # same order too (scan, not atomics)
    np.testing.assert_array_equal(a.grads, b.grads)


# ---------------------------------------------------------------------------- bad input


def test_bad_edges_dtype():
    with pytest.raises(TypeError, match="`edges`"):
        vh.compact_edges(np.zeros((4, 4), np.float64), device="cpu")


def test_bad_edges_ndim():
    with pytest.raises(ValueError, match="`edges`"):
        vh.compact_edges(np.zeros((4, 4, 3), np.uint8), device="cpu")


def test_bad_edges_type():
    with pytest.raises(TypeError, match="`edges`"):
        vh.compact_edges([[0, 1], [1, 0]], device="cpu")


def test_bad_edges_empty():
    with pytest.raises(ValueError, match="`edges`"):
        vh.compact_edges(np.zeros((0, 4), np.uint8), device="cpu")


def test_bad_gradient_pair():
    with pytest.raises(ValueError, match="`gx` and `gy`"):
        vh.compact_edges(np.zeros((4, 4), np.uint8), gx=np.zeros((4, 4), np.float32), device="cpu")


def test_bad_gradient_shape():
    with pytest.raises(ValueError, match="`gy`"):
        vh.compact_edges(np.zeros((4, 4), np.uint8), gx=np.zeros((4, 4), np.float32),
                         gy=np.zeros((4, 5), np.float32), device="cpu")


def test_bad_capacity_value():
    with pytest.raises(ValueError, match="`capacity`"):
        vh.compact_edges(np.zeros((4, 4), np.uint8), capacity=0, device="cpu")


def test_bad_capacity_type():
    with pytest.raises(TypeError, match="`capacity`"):
        vh.compact_edges(np.zeros((4, 4), np.uint8), capacity=2.5, device="cpu")


def test_bad_device():
    with pytest.raises(ValueError, match="`device`"):
        vh.compact_edges(np.zeros((4, 4), np.uint8), device="tpu")
