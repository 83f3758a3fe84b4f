"""The default preset's denoise + gradients launch (kernels/filters.py ``blur_q8`` then
``sobel3``, the captured frame's and the batch's way) equals the separate Q8 Gaussian and
Sobel passes bit for bit, on every device present, every border rule and Gaussian size, and
odd shapes down to 1x1; and a captured frame's products equal the stage-by-stage ones."""

from __future__ import annotations

import numpy as np
import pytest

from vpaccel import _weights
from vpaccel import imgproc as ops
from vpaccel.devices import init


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (7, 1), (2, 3), (5, 5), (37, 53), (64, 96)])
@pytest.mark.parametrize("border", [0, 1, 2, 4])
@pytest.mark.parametrize("ksize", [3, 5, 9])
def test_blur_sobel_equals_the_separate_passes(device, shape, border, ksize):
    wp = init()
    rng = np.random.default_rng(hash((shape, border, ksize)) % 2**32)
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    img[: shape[0] // 2] //= 7  # flat areas and steps, not only noise
    src = wp.array(img, dtype=wp.uint8, device=device)
    q8 = wp.array(_weights.gaussian_kernel_q8(ksize), dtype=wp.int32, device=device)
    kd, ks = (wp.array(k.astype(np.float32), dtype=wp.float32, device=device) for k in _weights.sobel_kernels(1, 0, 3))

    def empty(dtype):
        return wp.zeros(shape, dtype=dtype, device=device)

    blurred, gx, gy, tmp_i, tmp_f = empty(wp.uint8), empty(wp.float32), empty(wp.float32), empty(wp.int32), \
        empty(wp.float32)
    ops._launch_gaussian_u8(src, tmp_i, blurred, q8, q8, border)
    ops._launch_sep(blurred, tmp_f, gx, kd, ks, border, 0.0, 0.0)
    ops._launch_sep(blurred, tmp_f, gy, ks, kd, border, 0.0, 0.0)
    f_blurred, f_gx, f_gy = empty(wp.uint8), empty(wp.float32), empty(wp.float32)
    ops._launch_blur_sobel(src, q8, border, kd, ks, f_blurred, f_gx, f_gy)
    np.testing.assert_array_equal(f_blurred.numpy(), blurred.numpy())
    np.testing.assert_array_equal(f_gx.numpy(), gx.numpy())
    np.testing.assert_array_equal(f_gy.numpy(), gy.numpy())
    if border == 4 and ksize == 5 and min(shape) >= 5:  # and OpenCV's own Sobel of its own blur
        import cv2

        ref = cv2.GaussianBlur(img, (5, 5), 0)
        np.testing.assert_array_equal(f_blurred.numpy(), ref)
        np.testing.assert_array_equal(f_gx.numpy(), cv2.Sobel(ref, cv2.CV_32F, 1, 0))
        np.testing.assert_array_equal(f_gy.numpy(), cv2.Sobel(ref, cv2.CV_32F, 0, 1))


def test_captured_frame_products_equal_stage_by_stage(device):
    """The graph's device part runs the fused kernel; the stages run the separate ones: the
    same denoised image, gradients and edges."""
    from vpaccel._warp_stages import FrameGraph
    from vpaccel.detector import Detector
    from test_device_lines import _corridor

    frame = _corridor(3)
    a = Detector(frame.shape, backend="warp", device=device, graph=False)
    b = Detector(frame.shape, backend="warp", device=device, graph=True)
    b.detect(frame)  # captures
    st = a.run(frame)
    sb = b.run(_corridor(3))  # (a replay: run() with graph=True replays the device part)
    assert isinstance(b._graph, FrameGraph)
    for key in ("denoised", "gx", "gy", "edges"):
        x, y = st.data[key], sb.data[key]
        np.testing.assert_array_equal(x.numpy() if hasattr(x, "numpy") else x, y.numpy() if hasattr(y, "numpy") else y)


@pytest.mark.parametrize("shape", [(1, 9), (2, 7), (3, 8), (4, 6), (5, 7), (6, 3), (15, 11), (16, 12), (17, 13),
                                   (18, 7), (31, 40), (33, 9), (48, 64)])
@pytest.mark.parametrize("border", [0, 1, 2, 4])
@pytest.mark.parametrize("ksize", [3, 5])
@pytest.mark.parametrize("rows", [1, 4, 16, 32])
def test_the_strip_kernel_equals_blur_q8_then_sobel3(device, shape, border, ksize, rows, monkeypatch):
    """``blur_sobel_strip`` (each column's row sums slid down a strip of ``rows`` rows) and
    ``blur_sobel_edges`` give blur_q8 + sobel3's images bit for bit: strips that end inside
    the image and at its last row, heights of one strip and less, the columns where the
    border rule applies (images of up to six columns have only those), a batch of three
    images in one launch."""
    wp = init()
    kind = "cuda" if wp.get_device(device).is_cuda else "cpu"
    monkeypatch.setitem(ops.STRIP_ROWS, kind, rows)
    monkeypatch.setitem(ops.EDGE_STRIP_ROWS, kind, {1: 4, 4: 1, 16: 32, 32: 16}[rows])  # (the edge columns' own)
    rng = np.random.default_rng(hash((shape, border, ksize, 1)) % 2**32)
    img = rng.integers(0, 256, (3, *shape), dtype=np.uint8)
    img[:, : shape[0] // 3] //= 9
    src = wp.array(img, dtype=wp.uint8, device=device)
    q8 = wp.array(_weights.gaussian_kernel_q8(ksize), dtype=wp.int32, device=device)
    kd, ks = (wp.array(k.astype(np.float32), dtype=wp.float32, device=device) for k in _weights.sobel_kernels(1, 0, 3))
    outs = {}
    for strip in (False, True):
        o = (wp.zeros(img.shape, dtype=wp.uint8, device=device), wp.full(img.shape, 7.0, dtype=wp.float32, device=device),
             wp.full(img.shape, 7.0, dtype=wp.float32, device=device))
        ops._launch_blur_sobel(src, q8, border, kd, ks, *o, batched=True, strip=strip)
        outs[strip] = [a.numpy() for a in o]
    for a, b in zip(outs[False], outs[True]):
        np.testing.assert_array_equal(b, a)
