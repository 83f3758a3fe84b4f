"""Pre-processing kernels on Warp against their OpenCV twins (vpaccel.reference).

Integer stages (gray, median, uint8 Gaussian, Sobel of uint8, thresholds, Otsu, resize
but fractional area shrinking) must match exactly; float stages use one tolerance table
keyed by dtype.
"""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import vpaccel
from vpaccel import imgproc as ops
from vpaccel import reference as ref
from vpaccel._weights import gaussian_kernel, sobel_kernels

BORDERS = ("reflect101", "replicate", "reflect", "constant")
SHAPES = [(1, 1), (1, 17), (17, 1), (2, 3), (31, 40), (323, 577)]
# |ours - OpenCV| allowed, per output dtype, for the float-summing linear filters
TOL = {np.dtype(np.uint8): 1, np.dtype(np.float32): 1e-4}  # uint8: grey levels; float32: relative


def _image(rng, shape, dtype, channels=1):
    full = shape if channels == 1 else shape + (channels,)
    if np.dtype(dtype) == np.uint8:
        return rng.integers(0, 256, full, dtype=np.uint8)
    return (rng.random(full, dtype=np.float32) * 255).astype(np.float32)


def _close(ours, theirs, dtype, scale=None):
    """Within TOL; float32 relative to ``scale`` (default: the largest |value| of theirs)."""
    ours, theirs = np.asarray(ours), np.asarray(theirs)
    assert ours.shape == theirs.shape and ours.dtype == theirs.dtype
    diff = np.abs(ours.astype(np.float64) - theirs.astype(np.float64))
    if np.dtype(dtype) == np.uint8:
        assert diff.max(initial=0) <= TOL[np.dtype(np.uint8)]
    else:
        if scale is None:
            scale = float(np.abs(theirs).max(initial=0))
        assert diff.max(initial=0) <= TOL[np.dtype(np.float32)] * max(1.0, scale)


# ----------------------------------------------------------------------------- gray


def test_gray_is_bit_exact_for_all_colours(device):
    b, g, r = np.meshgrid(np.arange(256), np.arange(256), np.arange(256), indexing="ij")
    img = np.stack([b, g, r], -1).reshape(4096, 4096, 3).astype(np.uint8)
    assert np.array_equal(vpaccel.to_gray(img, device=device), cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
@pytest.mark.parametrize("channels,order", [(3, "bgr"), (3, "rgb"), (4, "bgr"), (4, "rgb")])
def test_gray(device, rng, shape, dtype, channels, order):
    img = _image(rng, shape, dtype, channels)
    ours = ops.to_gray(img, order=order, device=device)
    theirs = ref.to_gray(img, order=order)
    if np.dtype(dtype) == np.uint8:
        assert np.array_equal(ours, theirs)
    else:
        np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-4)


# ----------------------------------------------------------------------------- resize


RESIZES = [
    ((324, 577), (300, 200)),  # fractional shrink
    ((1080, 1920), (576, 324)),  # the thesis's working size from 1080p (factor 3.33)
    ((324, 576), (288, 162)),  # exact 2x2 (OpenCV's fast path)
    ((300, 300), (100, 100)),  # exact 3x3
    ((100, 100), (173, 250)),  # enlarge
    ((37, 53), (106, 20)),  # enlarge x, shrink y
    ((5, 7), (2, 3)),
    ((1, 9), (20, 1)),
    ((1, 1), (3, 2)),
]


@pytest.mark.parametrize("src_shape,dsize", RESIZES)
@pytest.mark.parametrize("interpolation", ["area", "linear"])
@pytest.mark.parametrize("channels", [1, 3])
def test_resize_u8(device, rng, src_shape, dsize, interpolation, channels):
    img = _image(rng, src_shape, np.uint8, channels)
    ours = ops.resize(img, dsize, interpolation=interpolation, device=device)
    theirs = ref.resize(img, dsize, interpolation=interpolation)
    assert ours.shape == theirs.shape
    diff = np.abs(ours.astype(int) - theirs.astype(int))
    assert diff.max() <= 1
    # Only a float32 area sum landing on .5 may round the other way: rare, never for linear.
    if interpolation == "linear" or dsize[0] > src_shape[1] or dsize[1] > src_shape[0]:
        assert diff.max() == 0
    assert (diff > 0).mean() < 1e-3


@pytest.mark.parametrize("src_shape,dsize", RESIZES[:5])
@pytest.mark.parametrize("interpolation", ["area", "linear"])
def test_resize_f32(device, rng, src_shape, dsize, interpolation):
    img = _image(rng, src_shape, np.float32)
    ours = ops.resize(img, dsize, interpolation=interpolation, device=device)
    # OpenCV's float32 linear weights differ from (1 - f, f) by up to ~3e-5 of full scale
    _close(ours, ref.resize(img, dsize, interpolation=interpolation), np.float32)


def test_resize_by_factor_matches_opencv_rounding(device, rng):
    img = _image(rng, (360, 640), np.uint8, 3)
    ours = ops.resize(img, fx=0.9, device=device)  # the thesis's r factor
    theirs = cv2.resize(img, None, fx=0.9, fy=0.9, interpolation=cv2.INTER_AREA)
    assert ours.shape == theirs.shape
    assert np.abs(ours.astype(int) - theirs.astype(int)).max() <= 1


# ----------------------------------------------------------------------------- median


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("ksize", [3, 5, 7, 9])
def test_median_u8(device, rng, shape, ksize):
    img = _image(rng, shape, np.uint8)
    assert np.array_equal(ops.median_blur(img, ksize, device=device), cv2.medianBlur(img, ksize))


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("ksize", [3, 5])
def test_median_f32(device, rng, shape, ksize):
    img = _image(rng, shape, np.float32)
    assert np.array_equal(ops.median_blur(img, ksize, device=device), cv2.medianBlur(img, ksize))


def test_median_on_few_levels_is_exact(device, rng):
    """Many ties (few grey levels) are the hard case for rank selection."""
    img = rng.integers(0, 3, (64, 80), dtype=np.uint8) * 100
    for k in (3, 5, 7):
        assert np.array_equal(ops.median_blur(img, k, device=device), cv2.medianBlur(img, k))


# ----------------------------------------------------------------------------- Gaussian


def test_gaussian_weights_equal_opencv():
    for ksize in (1, 3, 5, 7, 9, 11, 15, 31):
        for sigma in (0.0, 0.8, 1.7, 3.0):
            np.testing.assert_allclose(gaussian_kernel(ksize, sigma), cv2.getGaussianKernel(ksize, sigma).ravel(),
                                       rtol=0, atol=1e-15)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
@pytest.mark.parametrize("border", BORDERS)
@pytest.mark.parametrize("ksize,sigma", [(9, 0.0), (3, 0.0), (5, 1.2), (15, 0.0), ((7, 3), 2.0)])
def test_gaussian(device, rng, shape, dtype, border, ksize, sigma):
    img = _image(rng, shape, dtype)
    ours = ops.gaussian_blur(img, ksize, sigma, border=border, device=device)
    theirs = ref.gaussian_blur(img, ksize, sigma, border=border)
    if np.dtype(dtype) == np.uint8:  # OpenCV's fixed-point algorithm, reproduced
        assert np.array_equal(ours, theirs)
    else:
        _close(ours, theirs, dtype)


def test_gaussian_ksize_from_sigma(device, rng):
    img = _image(rng, (40, 50), np.uint8)
    assert np.array_equal(ops.gaussian_blur(img, 0, 1.5, device=device), cv2.GaussianBlur(img, (0, 0), 1.5))


# ----------------------------------------------------------------------------- filter2D


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
@pytest.mark.parametrize("border", BORDERS)
@pytest.mark.parametrize("kshape", [(1, 1), (3, 3), (5, 7), (4, 6)])
def test_filter2d(device, rng, shape, dtype, border, kshape):
    img = _image(rng, shape, dtype)
    kernel = rng.standard_normal(kshape).astype(np.float32) / np.prod(kshape)
    ours = ops.filter2d(img, kernel, border=border, device=device)
    _close(ours, ref.filter2d(img, kernel, border=border), dtype)


@pytest.mark.parametrize("ksize", [11, 31])
def test_filter2d_large_kernels(device, rng, ksize):
    """OpenCV convolves these through a DFT; agreement is to float32 rounding."""
    img = _image(rng, (120, 161), np.float32)
    kernel = rng.random((ksize, ksize)).astype(np.float32)
    kernel /= kernel.sum()
    _close(ops.filter2d(img, kernel, device=device), ref.filter2d(img, kernel), np.float32)


def test_filter2d_constant_border_value(device, rng):
    img = _image(rng, (20, 30), np.float32)
    kernel = np.ones((3, 5), np.float32) / 15
    _close(ops.filter2d(img, kernel, border="constant", border_value=7.5, device=device),
           ref.filter2d(img, kernel, border="constant", border_value=7.5), np.float32)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
@pytest.mark.parametrize("border", BORDERS)
def test_sep_filter2d(device, rng, shape, dtype, border):
    img = _image(rng, shape, dtype)
    kx = rng.random(7).astype(np.float32) / 7
    ky = rng.random(3).astype(np.float32) / 3
    _close(ops.sep_filter2d(img, kx, ky, border=border, device=device),
           ref.sep_filter2d(img, kx, ky, border=border), dtype)


def test_rank1_filter2d_equals_separable(device, rng):
    img = _image(rng, (50, 60), np.float32)
    kx, ky = rng.random(5).astype(np.float32), rng.random(7).astype(np.float32)
    full = np.outer(ky, kx).astype(np.float32)
    np.testing.assert_allclose(ops.filter2d(img, full, device=device), ops.sep_filter2d(img, kx, ky, device=device),
                               rtol=1e-5, atol=1e-3)


# ----------------------------------------------------------------------------- Sobel


def test_sobel_weights_equal_opencv():
    for ksize in (1, 3, 5, 7):
        for dx, dy in ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2)):
            if ksize == 1 and max(dx, dy) > 1:
                continue
            kx, ky = cv2.getDerivKernels(dx, dy, ksize)
            ox, oy = sobel_kernels(dx, dy, ksize)
            assert np.array_equal(ox, kx.ravel()) and np.array_equal(oy, ky.ravel())


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("border", BORDERS)
@pytest.mark.parametrize("dx,dy,ksize", [(1, 0, 3), (0, 1, 3), (1, 0, 5), (0, 1, 5), (1, 1, 3), (2, 0, 5), (1, 0, 1)])
def test_sobel_u8_exact(device, rng, shape, border, dx, dy, ksize):
    img = _image(rng, shape, np.uint8)
    ours = ops.sobel(img, dx=dx, dy=dy, ksize=ksize, border=border, device=device)
    assert ours.dtype == np.float32
    assert np.array_equal(ours, ref.sobel(img, dx=dx, dy=dy, ksize=ksize, border=border))


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("dx,dy,ksize", [(1, 0, 3), (0, 1, 5)])
def test_sobel_f32(device, rng, shape, dx, dy, ksize):
    img = _image(rng, shape, np.float32)
    # derivatives cancel: rounding is relative to the input's scale times the taps' weight
    kx, ky = sobel_kernels(dx, dy, ksize)
    scale = float(np.abs(img).max()) * np.abs(kx).sum() * np.abs(ky).sum()
    _close(ops.sobel(img, dx=dx, dy=dy, ksize=ksize, device=device), ref.sobel(img, dx=dx, dy=dy, ksize=ksize),
           np.float32, scale)


def test_magnitude_and_direction(device, rng):
    img = _image(rng, (61, 83), np.uint8)
    gx, gy = ref.sobel(img, dx=1, dy=0), ref.sobel(img, dx=0, dy=1)
    np.testing.assert_allclose(ops.magnitude(gx, gy, device=device), cv2.magnitude(gx, gy), rtol=1e-6)
    truth = np.arctan2(gy.astype(np.float64), gx.astype(np.float64))
    np.testing.assert_allclose(ops.direction(gx, gy, device=device), truth, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ops.direction(gx, gy, degrees=True, device=device), np.degrees(truth), atol=1e-4)


# ----------------------------------------------------------------------------- thresholds


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("kind", ops.THRESHOLD_KINDS)
@pytest.mark.parametrize("thresh,maxval", [(100.7, 200.0), (-3.0, 255.0), (255.0, 17.5), (0.0, 300.0)])
def test_threshold_u8(device, rng, shape, kind, thresh, maxval):
    img = _image(rng, shape, np.uint8)
    ours = ops.threshold(img, thresh, maxval, kind=kind, device=device)
    assert np.array_equal(ours, ref.threshold(img, thresh, maxval, kind=kind))


@pytest.mark.parametrize("kind", ops.THRESHOLD_KINDS)
def test_threshold_f32(device, rng, kind):
    img = _image(rng, (33, 47), np.float32)
    assert np.array_equal(ops.threshold(img, 99.5, 2.0, kind=kind, device=device),
                          ref.threshold(img, 99.5, 2.0, kind=kind))


@pytest.mark.parametrize("shape", SHAPES + [(480, 640)])
def test_otsu(device, rng, shape):
    # bimodal images make Otsu's choice meaningful; uniform noise tests the flat case
    for img in (_image(rng, shape, np.uint8),
                np.clip(np.where(rng.random(shape) < 0.3, 60, 180) + rng.normal(0, 20, shape), 0, 255).astype(np.uint8)):
        assert ops.otsu_threshold(img, device=device) == ref.otsu_threshold(img)
        assert np.array_equal(ops.threshold(img, "otsu", 255, device=device), ref.threshold(img, "otsu", 255))


def test_otsu_constant_image(device):
    img = np.full((10, 10), 77, np.uint8)
    assert ops.otsu_threshold(img, device=device) == ref.otsu_threshold(img)


@pytest.mark.parametrize("shape", SHAPES)
def test_thesis_rule(device, rng, shape):
    img = cv2.GaussianBlur(_image(rng, shape, np.uint8), (9, 9), 0)
    gy = ref.sobel(img, dx=0, dy=1)
    assert np.array_equal(ops.scale_abs_u8(gy, device=device), ref.scale_abs_u8(gy))
    edges = ops.thesis_edges(gy, device=device)
    assert np.array_equal(edges, ref.thesis_edges(gy))
    # the thesis's numpy, written out independently: Sobel in float64, then |g|/max*255
    g64 = cv2.Sobel(img, cv2.CV_64F, 0, 1, ksize=3)
    if np.abs(g64).max() > 0:
        u8 = np.uint8(np.absolute(g64) / np.max(np.absolute(g64)) * 255)
        assert np.array_equal(edges > 0, u8 >= 10)


def test_thesis_rule_no_gradient(device):
    flat = np.zeros((12, 16), np.float32)
    assert not ops.thesis_edges(flat, device=device).any()


@pytest.mark.parametrize("level", [0, 1, 10, 255, 256])
def test_regression_thesis_rule_level_0_on_a_flat_gradient(device, rng, level):
    """Regression (hostile s7 #5): with ``level=0`` the kernel marked no pixel of an all-zero
    gradient and the twin every pixel (``0 >= 0``). A flat gradient has no edges on both;
    a non-flat one at level 0 is every pixel on both."""
    flat = np.zeros((4, 8), np.float32)
    assert not ops.thesis_edges(flat, level=level, device=device).any()
    assert not ref.thesis_edges(flat, level=level).any()
    gy = rng.normal(0, 10, (9, 13)).astype(np.float32)
    gy[0, 0] = 0.0
    got = ops.thesis_edges(gy, level=level, device=device)
    assert np.array_equal(got, ref.thesis_edges(gy, level=level))
    if level == 0:
        assert got.all()


# ----------------------------------------------------------------------------- 1080p


@pytest.mark.slow
def test_thesis_preprocessing_1080p(device, rng):
    """The thesis's chain on a full-HD frame, each stage against OpenCV."""
    frame = _image(rng, (1080, 1920), np.uint8, 3)
    gray = ops.to_gray(frame, device=device)
    assert np.array_equal(gray, cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))
    med = ops.median_blur(gray, 7, device=device)
    assert np.array_equal(med, cv2.medianBlur(gray, 7))
    blur = ops.gaussian_blur(med, 9, device=device)
    assert np.array_equal(blur, cv2.GaussianBlur(med, (9, 9), 0))
    gy = ops.sobel(blur, dx=0, dy=1, device=device)
    assert np.array_equal(gy, cv2.Sobel(blur, cv2.CV_32F, 0, 1))
    assert np.array_equal(ops.thesis_edges(gy, device=device), ref.thesis_edges(gy))
    small = ops.resize(frame, (576, 324), device=device)
    assert np.abs(small.astype(int) - cv2.resize(frame, (576, 324), interpolation=cv2.INTER_AREA)).max() <= 1


@pytest.mark.slow
def test_other_kernels_1080p(device, rng):
    gray = _image(rng, (1080, 1920), np.uint8)
    assert ops.otsu_threshold(gray, device=device) == ref.otsu_threshold(gray)
    assert np.array_equal(ops.threshold(gray, 127.5, 255, device=device), ref.threshold(gray, 127.5, 255))
    k = rng.standard_normal((3, 5)).astype(np.float32) / 15
    _close(ops.filter2d(gray, k, device=device), ref.filter2d(gray, k), np.uint8)
    f = _image(rng, (1080, 1920), np.float32)
    _close(ops.sep_filter2d(f, k[0], k[:, 0], device=device), ref.sep_filter2d(f, k[0], k[:, 0]), np.float32)
    assert np.array_equal(ops.sobel(gray, dx=1, dy=0, ksize=5, device=device), ref.sobel(gray, dx=1, dy=0, ksize=5))


# ----------------------------------------------------------------------------- properties


@settings(max_examples=40, deadline=None, derandomize=True)
@given(h=st.integers(1, 40), w=st.integers(1, 40), ksize=st.sampled_from([3, 5, 7]), seed=st.integers(0, 2**16),
       levels=st.sampled_from([2, 7, 256]))
def test_median_property(h, w, ksize, seed, levels):
    """Any shape, any number of grey levels: the median equals OpenCV's (CPU backend)."""
    img = (np.random.default_rng(seed).integers(0, levels, (h, w)) * (255 // max(levels - 1, 1))).astype(np.uint8)
    assert np.array_equal(ops.median_blur(img, ksize, device="cpu"), cv2.medianBlur(img, ksize))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(h=st.integers(1, 40), w=st.integers(1, 40), ksize=st.sampled_from([1, 3, 5, 9, 13]),
       sigma=st.sampled_from([0.0, 0.7, 2.5]), seed=st.integers(0, 2**16),
       border=st.sampled_from(BORDERS))
def test_gaussian_property(h, w, ksize, sigma, seed, border):
    img = np.random.default_rng(seed).integers(0, 256, (h, w)).astype(np.uint8)
    assert np.array_equal(ops.gaussian_blur(img, ksize, sigma, border=border, device="cpu"),
                          ref.gaussian_blur(img, ksize, sigma, border=border))


# ----------------------------------------------------------------------------- arrays and devices


def test_warp_in_warp_out(device, rng):
    import warp as wp

    img = _image(rng, (20, 30), np.uint8)
    arr = wp.array(img, device=device)
    out = ops.gaussian_blur(arr, 5)
    assert isinstance(out, wp.array) and out.device == arr.device
    assert np.array_equal(out.numpy(), cv2.GaussianBlur(img, (5, 5), 0))
    col = wp.array(_image(rng, (20, 30), np.uint8, 3), device=device)
    g = ops.to_gray(col)
    assert isinstance(g, wp.array) and g.device == col.device and g.shape == (20, 30)


def test_numpy_in_numpy_out(device, rng):
    out = ops.sobel(_image(rng, (8, 9), np.uint8), device=device)
    assert isinstance(out, np.ndarray) and out.dtype == np.float32


def test_mixed_devices_raise(cuda_device, rng):
    import warp as wp

    arr = wp.array(_image(rng, (8, 9), np.uint8), device="cpu")
    with pytest.raises(vpaccel.DeviceError, match="image"):
        ops.median_blur(arr, 3, device=cuda_device)


def test_cuda_request_without_cuda_raises():
    if vpaccel.cuda_devices():
        pytest.skip("CUDA is present")
    with pytest.raises(vpaccel.DeviceError, match="CUDA"):
        ops.median_blur(np.zeros((4, 4), np.uint8), 3, device="cuda")


@pytest.mark.parametrize("bad", ["gpu", "cuda:x", 3])
def test_bad_device(bad):
    with pytest.raises((ValueError, TypeError), match="device"):
        ops.median_blur(np.zeros((4, 4), np.uint8), 3, device=bad)


# ----------------------------------------------------------------------------- bad input


U8 = np.zeros((8, 8), np.uint8)
CALLS = {
    "median": lambda x: ops.median_blur(x, 3, device="cpu"),
    "gaussian": lambda x: ops.gaussian_blur(x, 3, device="cpu"),
    "filter2d": lambda x: ops.filter2d(x, np.ones((3, 3)), device="cpu"),
    "sobel": lambda x: ops.sobel(x, device="cpu"),
    "threshold": lambda x: ops.threshold(x, 10, device="cpu"),
    "resize": lambda x: ops.resize(x, (4, 4), device="cpu"),
}


@pytest.mark.parametrize("op", CALLS)
def test_wrong_dtype(op):
    with pytest.raises(TypeError, match=r"`image`.*float64"):
        CALLS[op](np.zeros((8, 8), np.float64))


@pytest.mark.parametrize("op", ["median", "gaussian", "filter2d", "sobel", "threshold"])
def test_wrong_channels(op):
    with pytest.raises(ValueError, match=r"`image`.*\(8, 8, 3\)"):
        CALLS[op](np.zeros((8, 8, 3), np.uint8))


def test_gray_needs_colour():
    with pytest.raises(ValueError, match=r"`image`.*HxWxC"):
        ops.to_gray(U8, device="cpu")
    with pytest.raises(ValueError, match=r"`image`"):
        ops.to_gray(np.zeros((8, 8, 2), np.uint8), device="cpu")


@pytest.mark.parametrize("op", CALLS)
def test_empty(op):
    with pytest.raises(ValueError, match=r"`image` must not be empty"):
        CALLS[op](np.zeros((0, 8), np.uint8))


@pytest.mark.parametrize("op", CALLS)
def test_non_contiguous(op):
    view = np.zeros((8, 16), np.uint8)[:, ::2]
    with pytest.raises(ValueError, match=r"`image` must be C-contiguous"):
        CALLS[op](view)


@pytest.mark.parametrize("op", CALLS)
def test_nan(op):
    img = np.zeros((8, 8), np.float32)
    img[3, 4] = np.nan
    with pytest.raises(ValueError, match=r"`image` must hold finite values; got NaN"):
        CALLS[op](img)


def test_not_an_array():
    with pytest.raises(TypeError, match=r"`image`.*list"):
        ops.median_blur([[1, 2], [3, 4]], 3, device="cpu")


@pytest.mark.parametrize("ksize,err", [(4, ValueError), (1, ValueError), (257, ValueError), (3.0, TypeError),
                                       (True, TypeError)])
def test_median_bad_ksize(ksize, err):
    with pytest.raises(err, match="ksize"):
        ops.median_blur(U8, ksize, device="cpu")


def test_median_float_ksize_limit():
    with pytest.raises(ValueError, match=r"`ksize` must be in \[3, 5\]"):
        ops.median_blur(np.zeros((8, 8), np.float32), 7, device="cpu")


@pytest.mark.parametrize("ksize", [4, 33, -1, (3, 4)])
def test_gaussian_bad_ksize(ksize):
    with pytest.raises(ValueError, match="ksize"):
        ops.gaussian_blur(U8, ksize, device="cpu")


def test_gaussian_bad_sigma():
    with pytest.raises(ValueError, match="sigma"):
        ops.gaussian_blur(U8, 3, -1.0, device="cpu")
    with pytest.raises(ValueError, match="sigma"):
        ops.gaussian_blur(U8, 0, 0.0, device="cpu")


def test_filter2d_bad_kernel():
    with pytest.raises(ValueError, match="kernel"):
        ops.filter2d(U8, np.ones((32, 3)), device="cpu")
    with pytest.raises(ValueError, match="kernel"):
        ops.filter2d(U8, np.ones(3), device="cpu")
    with pytest.raises(ValueError, match="kernel"):
        ops.filter2d(U8, np.full((3, 3), np.nan), device="cpu")


@pytest.mark.parametrize("kwargs", [dict(ksize=4), dict(ksize=9), dict(dx=0, dy=0), dict(dx=3), dict(ksize=1, dx=2)])
def test_sobel_bad_args(kwargs):
    with pytest.raises(ValueError, match=r"ksize|dx|dy|derivative"):
        ops.sobel(U8, device="cpu", **kwargs)


def test_bad_border():
    with pytest.raises(ValueError, match=r"`border` must be one of"):
        ops.gaussian_blur(U8, 3, border="wrap", device="cpu")


def test_bad_threshold_args():
    with pytest.raises(ValueError, match="`kind`"):
        ops.threshold(U8, 10, kind="otsu", device="cpu")
    with pytest.raises(TypeError, match="`thresh`='otsu' needs a uint8"):
        ops.threshold(np.zeros((4, 4), np.float32), "otsu", device="cpu")
    with pytest.raises(ValueError, match="`thresh`"):
        ops.threshold(U8, float("nan"), device="cpu")


def test_bad_resize_args():
    with pytest.raises(ValueError, match="`dsize` or `fx`"):
        ops.resize(U8, device="cpu")
    with pytest.raises(ValueError, match=r"dsize\[0\]"):
        ops.resize(U8, (0, 4), device="cpu")
    with pytest.raises(ValueError, match="`interpolation`"):
        ops.resize(U8, (4, 4), interpolation="cubic", device="cpu")
    with pytest.raises(ValueError, match="fx"):
        ops.resize(U8, fx=-1.0, device="cpu")


def test_gradient_pair_shapes():
    with pytest.raises(ValueError, match="`gx` and `gy`"):
        ops.magnitude(np.zeros((4, 4), np.float32), np.zeros((4, 5), np.float32), device="cpu")
    with pytest.raises(TypeError, match="`gy`"):
        ops.direction(np.zeros((4, 4), np.float32), np.zeros((4, 4), np.uint8), device="cpu")
