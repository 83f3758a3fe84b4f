"""Pre-processing ops on Warp: gray, resize, median and Gaussian blur, filter2D, Sobel, thresholds.

Each op checks its arguments, puts the input on the device (see :mod:`vpaccel.devices`),
launches the kernels of :mod:`vpaccel.kernels` and returns numpy for numpy input, a Warp
array for Warp input. Each has an OpenCV twin of the same name and signature in
:mod:`vpaccel.reference`. The ``_launch_*`` functions beneath them take ready Warp arrays
and only launch (no checks, no allocation, no host sync), so that a ``Detector`` can reuse
buffers and capture them into a CUDA graph.

Conventions: images are HxW (gray) or HxWxC, row-major, origin top-left, x right, y down,
pixel centres at integer coordinates. Borders follow OpenCV: ``"reflect101"`` (the
default, ``cv2.BORDER_DEFAULT``), ``"replicate"``, ``"reflect"`` and ``"constant"``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import functools

from . import _weights
from ._checks import FLOAT32_MAX, check_choice, check_image, check_int, check_ksize, check_number, real_array
from .core.imgproc import (  # noqa: F401  (the Warp-free argument rules, shared with the twins; re-exported)
    BORDERS,
    INTERPOLATIONS,
    OPS,
    THRESHOLD_KINDS,
    _border_code,
    _gaussian_ksizes,
    _gradient_pair,
    _kernel_1d,
    _sobel_args,
    resize_shape,
)
from .devices import DeviceError, Io, as_batch, init

__all__ = ["BORDERS", "THRESHOLD_KINDS", *OPS]

wp = init()

from .kernels import border as _kb  # noqa: E402  (Warp must be initialised quietly first)
from .kernels import color as _kc  # noqa: E402
from .kernels import edges as _ke  # noqa: E402
from .kernels import filters as _kf  # noqa: E402
from .kernels import gradients as _kg  # noqa: E402
from .kernels import median as _km  # noqa: E402
from .kernels import resize as _kr  # noqa: E402
from .kernels import threshold as _kt  # noqa: E402


# ----------------------------------------------------------------------------- colour


def _launch_gray(src, dst, blue: int, batched: bool = False) -> None:
    """``src`` HxWxC into ``dst`` HxW; ``batched``: (B, H, W, C) into (B, H, W), one launch."""
    kernel = _kc.gray_u8 if src.dtype == wp.uint8 else _kc.gray_f32
    s, d = (src, dst) if batched else (as_batch(src, 3), as_batch(dst, 2))
    wp.launch(kernel, dim=d.shape, inputs=[s, blue], outputs=[d], device=dst.device)


def to_gray(image: Any, *, order: str = "bgr", device: Any = None):
    """Colour to gray, BT.601 luma, equal to ``cv2.cvtColor(image, COLOR_BGR2GRAY)``.

    Parameters
    ----------
    image : (H, W, 3) or (H, W, 4) uint8 or float32 array, numpy or Warp
        Colour image; a fourth (alpha) channel is ignored.
    order : {"bgr", "rgb"}
        Channel order (OpenCV's default is BGR; BGRA/RGBA for four channels).
    device : None, "cpu", "cuda" or "cuda:N"

    Returns
    -------
    (H, W) array of the input's dtype, on the same side (numpy or Warp) as the input.

    Notes
    -----
    uint8 uses OpenCV's fixed-point weights (9798, 19235, 3735) / 2^15 with rounding half
    up, which is bit-exact with OpenCV for all 2^24 colours; float32 uses 0.299, 0.587 and
    0.114.

    Examples
    --------
    >>> import numpy as np, vpaccel
    >>> vpaccel.to_gray(np.full((2, 2, 3), (255, 0, 0), np.uint8), device="cpu")[0, 0]
    np.uint8(29)
    """
    info = check_image(image, "image", channels=(3, 4))
    blue = 0 if check_choice(order, "order", ("bgr", "rgb")) == "bgr" else 2
    io = Io.of(image, device)
    src = io.put(image)
    dst = io.empty((info.h, info.w), info.dtype)
    _launch_gray(src, dst, blue)
    return io.out(dst)


def _same_device(io: Io, arr, name: str) -> None:
    if arr.device != io.device:
        raise DeviceError(f"`{name}` lives on {arr.device.alias} but the image is on {io.device.alias}")


# ----------------------------------------------------------------------------- resize


def _cv_scale(ssize: int, dsize: int) -> float:
    """OpenCV's ``scale_x`` of ``cv::resize``: ``1. / (dsize / ssize)``, not ``ssize / dsize``
    (they differ in the last bit, which moves ``floor(d * scale)`` where it is an integer)."""
    return 1.0 / (dsize / ssize)


@functools.lru_cache(maxsize=64)
def _linear_table(ssize: int, dsize: int, area_mode: bool, clamp_edges: bool, fixed: bool):
    """Source offset and two weights per output index, as OpenCV's resize builds them.

    ``area_mode`` is INTER_AREA's upscaling rule; ``clamp_edges`` applies OpenCV's x-axis
    rule (offsets and weights pinned at the borders; the y axis only clamps rows).
    ``fixed`` gives Q11 integer weights (uint8 path), else float32.
    """
    scale = _cv_scale(ssize, dsize)
    inv = dsize / ssize
    d = np.arange(dsize, dtype=np.float64)
    if area_mode:
        s = np.floor(d * scale).astype(np.int64)
        f = ((d + 1) - (s + 1) * inv).astype(np.float32)
        f = np.where(f <= 0, np.float32(0), f - np.floor(f)).astype(np.float32)
    else:
        f = ((d + 0.5) * scale - 0.5).astype(np.float32)
        s = np.floor(f).astype(np.int64)
        f = (f - s).astype(np.float32)
    if clamp_edges:
        low = s < 0
        f[low], s[low] = 0, 0
        high = s >= ssize - 1
        f[high], s[high] = 0, ssize - 1
    w = np.stack([np.float32(1) - f, f], axis=1).astype(np.float32)
    if fixed:
        w = np.rint(w * np.float32(2048)).astype(np.int32)
    return s.astype(np.int32), w


@functools.lru_cache(maxsize=64)
def _area_table(ssize: int, dsize: int):
    """OpenCV's computeResizeAreaTab as CSR arrays (start, source index, weight)."""
    scale = _cv_scale(ssize, dsize)
    start, src, alpha = [0], [], []
    for dx in range(dsize):
        fsx1 = dx * scale
        fsx2 = fsx1 + scale
        cell = min(scale, ssize - fsx1)
        sx1 = int(np.ceil(fsx1))
        sx2 = min(int(np.floor(fsx2)), ssize - 1)
        sx1 = min(sx1, sx2)
        if sx1 - fsx1 > 1e-3:
            src.append(sx1 - 1)
            alpha.append((sx1 - fsx1) / cell)
        for sx in range(sx1, sx2):
            src.append(sx)
            alpha.append(1.0 / cell)
        if fsx2 - sx2 > 1e-3:
            src.append(sx2)
            alpha.append(min(min(fsx2 - sx2, 1.0), cell) / cell)
        start.append(len(src))
    return np.array(start, np.int32), np.array(src, np.int32), np.array(alpha, np.float32)


_table_cache: dict = {}


def _device_tables(key: tuple, make, device):
    """Upload host tables once per (key, device)."""
    full = (key, device.alias)
    hit = _table_cache.get(full)
    if hit is None:
        hit = tuple(wp.array(a, device=device) for a in make())
        if len(_table_cache) > 256:
            _table_cache.clear()
        _table_cache[full] = hit
    return hit


def _as4d(arr, batched: bool):
    """An HxW or HxWxC Warp array as (1, H, W, C), a batch (B, H, W) or (B, H, W, C) as
    (B, H, W, C) (views, no copy): the resize kernels' layout."""
    if not batched:
        arr = as_batch(arr, arr.ndim)
    return arr if arr.ndim == 4 else arr.reshape((*arr.shape, 1))


def _launch_resize(src, dst, interpolation: str, batched: bool = False) -> None:
    """``src``/``dst``: HxW or HxWxC Warp arrays of one dtype; sizes from their shapes
    (``batched``: (B, ...) arrays of such frames, one launch for all)."""
    s3, d3 = _as4d(src, batched), _as4d(dst, batched)
    (sh, sw), (dh, dw) = s3.shape[1:3], d3.shape[1:3]
    dim = (d3.shape[0], dh, dw)
    dev, u8 = dst.device, src.dtype == wp.uint8
    scale_x, scale_y = _cv_scale(sw, dw), _cv_scale(sh, dh)
    if interpolation == "area" and scale_x >= 1 and scale_y >= 1:
        ix, iy = int(round(scale_x)), int(round(scale_y))
        if abs(scale_x - ix) < np.finfo(float).eps and abs(scale_y - iy) < np.finfo(float).eps:
            if u8 and ix == 2 and iy == 2:
                wp.launch(_kr.area_2x2_u8, dim=dim, inputs=[s3], outputs=[d3], device=dev)
            else:
                wp.launch(_kr.area_int, dim=dim, inputs=[s3, ix, iy], outputs=[d3], device=dev)
            return
        xt = _device_tables(("area", sw, dw), lambda: _area_table(sw, dw), dev)
        yt = _device_tables(("area", sh, dh), lambda: _area_table(sh, dh), dev)
        wp.launch(_kr.area_general, dim=dim, inputs=[s3, *xt, *yt], outputs=[d3], device=dev)
        return
    area_mode = interpolation == "area"  # INTER_AREA when enlarging: OpenCV's own weights
    xt = _device_tables(("lin", sw, dw, area_mode, True, u8), lambda: _linear_table(sw, dw, area_mode, True, u8), dev)
    yt = _device_tables(("lin", sh, dh, area_mode, False, u8), lambda: _linear_table(sh, dh, area_mode, False, u8), dev)
    kernel = _kr.linear_u8 if u8 else _kr.linear_f32
    wp.launch(kernel, dim=dim, inputs=[s3, *xt, *yt], outputs=[d3], device=dev)


def resize(image: Any, dsize=None, *, fx=None, fy=None, interpolation: str = "area", device: Any = None):
    """Resize like ``cv2.resize`` with INTER_AREA (default, as the thesis) or INTER_LINEAR.

    Parameters
    ----------
    image : (H, W) or (H, W, C) uint8 or float32 array, C in (3, 4), numpy or Warp
    dsize : (width, height), optional
        Output size, OpenCV's order. Else ``fx`` (and ``fy``, default ``fx``) scale it:
        width = round(W fx), height = round(H fy).
    interpolation : {"area", "linear"}
    device : None, "cpu", "cuda" or "cuda:N"

    Returns
    -------
    (height, width[, C]) array of the input's dtype.

    Notes
    -----
    Coordinates and weights are OpenCV's (pixel centres at integers, so a source pixel
    centre maps to ``(x + 0.5) * scale - 0.5``). uint8 INTER_LINEAR and enlarging
    INTER_AREA use OpenCV's Q11 fixed point and are bit-exact. Shrinking INTER_AREA sums
    float32 products in OpenCV's order with each product rounded on its own (no FMA on
    CUDA), so uint8 results are within 1 grey level and in practice equal (the tests
    measure how often they differ at all).
    """
    info = check_image(image, "image", channels=(1, 3, 4))
    interpolation = check_choice(interpolation, "interpolation", INTERPOLATIONS)
    dh, dw = resize_shape(info.h, info.w, dsize, fx, fy)
    io = Io.of(image, device)
    src = io.put(image)
    dst = io.empty((dh, dw) if info.c == 1 else (dh, dw, info.c), info.dtype)
    _launch_resize(src, dst, interpolation)
    return io.out(dst)


# ----------------------------------------------------------------------------- median


def _launch_median(src, dst, ksize: int) -> None:
    kernel = _km.median_u8 if src.dtype == wp.uint8 else _km.median_f32
    wp.launch(kernel, dim=dst.shape, inputs=[src, ksize], outputs=[dst], device=dst.device)


def median_blur(image: Any, ksize: int, *, device: Any = None):
    """Median filter over a ksize x ksize window, equal to ``cv2.medianBlur`` bit for bit.

    Parameters
    ----------
    image : (H, W) uint8 or float32 array, numpy or Warp
    ksize : odd int; 3..255 for uint8, 3 or 5 for float32 (OpenCV's limits)
    device : None, "cpu", "cuda" or "cuda:N"

    Notes
    -----
    The border is replicated, as in OpenCV. uint8 selects the median by radix selection
    over the eight value bits (eight counting passes, exact), float32 by rank counting.
    """
    info = check_image(image, "image")
    hi = 255 if info.dtype == np.uint8 else 5
    ksize = check_ksize(ksize, "ksize", lo=3, hi=hi)
    io = Io.of(image, device)
    src = io.put(image)
    dst = io.empty((info.h, info.w), info.dtype)
    _launch_median(src, dst, ksize)
    return io.out(dst)


# ----------------------------------------------------------------------------- linear filters


def _launch_sep(src, tmp, dst, kx, ky, border: int, value: float, col_value: float) -> None:
    """Separable filter: rows into float32 ``tmp``, then columns into ``dst``.

    ``col_value`` is a constant border row after the row pass (``value * sum(kx)``).
    """
    dev = dst.device
    wp.launch(_kf.sep_rows, dim=tmp.shape, inputs=[src, kx, border, value], outputs=[tmp], device=dev)
    wp.launch(_kf.sep_cols, dim=dst.shape, inputs=[tmp, ky, border, col_value], outputs=[dst], device=dev)


def _separable(image, kx: np.ndarray, ky: np.ndarray, border: str, value: float, device, out_dtype=None):
    info = check_image(image, "image")
    code = _border_code(border)
    io = Io.of(image, device)
    src = io.put(image)
    tmp = io.empty((info.h, info.w), np.float32)
    dst = io.empty((info.h, info.w), info.dtype if out_dtype is None else out_dtype)
    wkx = wp.array(kx, dtype=wp.float32, device=io.device)
    wky = wp.array(ky, dtype=wp.float32, device=io.device)
    _launch_sep(src, tmp, dst, wkx, wky, code, float(value), float(value) * float(kx.astype(np.float64).sum()))
    return io.out(dst)


def gaussian_blur(image: Any, ksize, sigma: float = 0.0, *, sigma_y: float = 0.0,
                  border: str = "reflect101", device: Any = None):
    """Gaussian blur, separable, as ``cv2.GaussianBlur(image, (kw, kh), sigma, sigma_y)``.

    Parameters
    ----------
    image : (H, W) uint8 or float32 array, numpy or Warp
    ksize : odd int or (width, height) of odd ints, 1..31; 0 means "from sigma"
    sigma, sigma_y : float
        Standard deviations in x and y; 0 means OpenCV's rule from ksize,
        0.3 ((ksize - 1) / 2 - 1) + 0.8 (1.7 for the thesis's 9x9); ``sigma_y`` 0 means
        ``sigma``.
    border : {"reflect101", "replicate", "reflect", "constant"}

    Notes
    -----
    Weights are OpenCV's (``vpaccel._weights.gaussian_kernel``, including its fixed small
    kernels for sigma 0). uint8 runs OpenCV's fixed-point algorithm (Q8 weights by error
    diffusion, integer row and column passes), bit-exact with OpenCV; float32 sums in
    float32 (within 1e-4 relative).
    Like OpenCV, a 1-row (1-column) image is not filtered vertically (horizontally)
    unless the border is constant.
    """
    info = check_image(image, "image")
    kw, kh, sx, sy = _gaussian_ksizes(ksize, sigma, sigma_y, info.dtype == np.uint8)
    code = _border_code(border)  # (checked before it is compared)
    if border != "constant":
        kh = 1 if info.h == 1 else kh
        kw = 1 if info.w == 1 else kw
    if info.dtype == np.uint8:
        io = Io.of(image, device)
        src = io.put(image)
        tmp = io.empty((info.h, info.w), np.int32)
        dst = io.empty((info.h, info.w), np.uint8)
        kx = wp.array(_weights.gaussian_kernel_q8(kw, sx), dtype=wp.int32, device=io.device)
        ky = wp.array(_weights.gaussian_kernel_q8(kh, sy), dtype=wp.int32, device=io.device)
        _launch_gaussian_u8(src, tmp, dst, kx, ky, code)
        return io.out(dst)
    kx = _weights.gaussian_kernel(kw, sx).astype(np.float32)
    ky = _weights.gaussian_kernel(kh, sy).astype(np.float32)
    return _separable(image, kx, ky, border, 0.0, device)


def _launch_gaussian_u8(src, tmp, dst, kx, ky, border: int) -> None:
    """OpenCV's fixed-point Gaussian: Q8 int32 weights ``kx``/``ky``, int32 ``tmp``."""
    dev = dst.device
    wp.launch(_kf.sep_rows_q8, dim=tmp.shape, inputs=[src, kx, border], outputs=[tmp], device=dev)
    wp.launch(_kf.sep_cols_q8, dim=dst.shape, inputs=[tmp, ky, border], outputs=[dst], device=dev)


# Rows that a thread of kernels/filters.py ``blur_sobel_strip`` walks, by device kind (0: the
# two kernels blur_q8 + sobel3), and of ``blur_sobel_strip_edges`` (its six columns: on the
# H100 strips of 1 / 4 / 16 rows took 0.22 / 0.14 / 0.18 ms a batch of 64); measured with
# bench/kernel_times.py --strip-rows / --edge-rows (bench/NOTES.md, session 11).
STRIP_ROWS = {"cpu": 32, "cuda": 16}
EDGE_STRIP_ROWS = {"cpu": 32, "cuda": 4}


def _launch_blur_sobel(src, q8, border: int, deriv, smooth, blurred, gx, gy, batched: bool = False,
                       strip: bool = True) -> None:
    """``_launch_gaussian_u8`` then the two ``_launch_sep`` Sobel passes (3 taps) without
    temporaries: the same images, bit for bit. Gaussians of up to 5 taps (``strip``) slide
    each column's row sums down a strip of ``STRIP_ROWS`` rows (kernels/filters.py
    ``blur_sobel_strip``, then ``blur_sobel_strip_edges`` for the six edge columns), wider
    ones take two kernels (``blur_q8``, ``sobel3``); ``batched``: (B, H, W) images, one
    launch (or two) for all."""
    imgs = (src, blurred, gx, gy) if batched else tuple(as_batch(a, 2) for a in (src, blurred, gx, gy))
    dev = src.device
    kind = "cuda" if dev.is_cuda else "cpu"
    rows, edge_rows = STRIP_ROWS[kind], max(1, EDGE_STRIP_ROWS[kind])
    if strip and rows > 0 and q8.shape[0] <= 5:
        b, h, w = imgs[0].shape
        args = [imgs[0], q8, border, deriv, smooth]
        if w > 6:  # the interior columns, then the six edge columns (every column of a narrower image)
            wp.launch(_kf.blur_sobel_strip, dim=(b, -(-h // rows), w - 6), inputs=[*args, rows], outputs=list(imgs[1:]),
                      device=dev)
        wp.launch(_kf.blur_sobel_strip_edges, dim=(b, -(-h // edge_rows), min(w, 6)), inputs=[*args, edge_rows],
                  outputs=list(imgs[1:]), device=dev)
        return
    wp.launch(_kf.blur_q8, dim=imgs[0].shape, inputs=[imgs[0], q8, border], outputs=[imgs[1]], device=dev)
    wp.launch(_kf.sobel3, dim=imgs[0].shape, inputs=[imgs[1], border, deriv, smooth], outputs=list(imgs[2:]),
              device=dev)


def sep_filter2d(image: Any, kx, ky, *, border: str = "reflect101", border_value: float = 0.0, device: Any = None):
    """Separable correlation, ``cv2.sepFilter2D(image, -1, kx, ky)``: rows by kx, then columns by ky.

    ``kx`` and ``ky``: 1-D kernels of up to 31 taps, anchored at their centre (len // 2).
    uint8 in gives uint8 out (rounded, saturated), float32 gives float32.
    """
    kx = _kernel_1d(kx, "kx")
    ky = _kernel_1d(ky, "ky")
    border_value = check_number(border_value, "border_value")
    return _separable(image, kx, ky, border, border_value, device)


def _launch_filter2d(src, weights, dst, border: int, value: float) -> None:
    wp.launch(_kf.filter2d, dim=dst.shape, inputs=[src, weights, border, value], outputs=[dst], device=dst.device)


def filter2d(image: Any, kernel, *, border: str = "reflect101", border_value: float = 0.0, device: Any = None):
    """2-D correlation with any kernel up to 31x31, as ``cv2.filter2D(image, -1, kernel)``.

    Parameters
    ----------
    image : (H, W) uint8 or float32 array, numpy or Warp
    kernel : (kh, kw) array-like of floats, 1 <= kh, kw <= 31, anchored at (kw // 2, kh // 2)
    border : {"reflect101", "replicate", "reflect", "constant"}
    border_value : float, the value outside a constant border

    Notes
    -----
    The thesis's convolution kernel (ch. 7.4): one thread per output pixel, float32 sums.
    OpenCV switches to a DFT for large kernels (from about 11x11), so the two agree to
    float32 rounding, not bit for bit. For a rank-1 kernel use :func:`sep_filter2d`.
    """
    info = check_image(image, "image")
    k = real_array(kernel, "kernel", finite=False, what="a 2-D array of 1..31 x 1..31 taps")
    if k.ndim != 2 or k.shape[0] < 1 or k.shape[1] < 1 or k.shape[0] > 31 or k.shape[1] > 31:
        raise ValueError(f"`kernel` must be a 2-D array of 1..31 x 1..31 taps; got shape {np.shape(kernel)}")
    if not np.isfinite(k).all():
        raise ValueError("`kernel` must hold finite values")
    code = _border_code(border)
    border_value = check_number(border_value, "border_value")
    io = Io.of(image, device)
    src = io.put(image)
    dst = io.empty((info.h, info.w), info.dtype)
    weights = wp.array(np.ascontiguousarray(k, dtype=np.float32), dtype=wp.float32, device=io.device)
    _launch_filter2d(src, weights, dst, code, border_value)
    return io.out(dst)


# ----------------------------------------------------------------------------- gradients


def sobel(image: Any, *, dx: int = 1, dy: int = 0, ksize: int = 3, border: str = "reflect101", device: Any = None):
    """Sobel derivative, float32, equal to ``cv2.Sobel(image, cv2.CV_32F, dx, dy, ksize=ksize)``.

    Parameters
    ----------
    image : (H, W) uint8 or float32 array, numpy or Warp
    dx, dy : derivative orders, 0..2 each, dx + dy >= 1 (and < ksize)
    ksize : 1, 3, 5 or 7 (1 means the 3-tap [-1, 0, 1] without smoothing, as OpenCV)
    border : {"reflect101", "replicate", "reflect", "constant"}

    Returns
    -------
    (H, W) float32. With uint8 input every value is an exact integer, so it equals OpenCV
    bit for bit; float32 input agrees to float32 rounding.

    Notes
    -----
    Thesis eqs. 3.1-3.2. x grows to the right and y downwards, so ``dy=1`` is positive
    where the image gets brighter downwards.
    """
    info = check_image(image, "image")
    dx, dy, ksize = _sobel_args(dx, dy, ksize)
    kx, ky = _weights.sobel_kernels(dx, dy, ksize)
    return _separable(image, kx.astype(np.float32), ky.astype(np.float32), border, 0.0, device, np.float32)


def magnitude(gx: Any, gy: Any, *, device: Any = None):
    """sqrt(gx^2 + gy^2), float32, as ``cv2.magnitude``."""
    info = _gradient_pair(gx, gy)
    io = Io.of(gx, device, "gx")
    a, b = io.put(gx), io.put(gy)
    _same_device(io, b, "gy")
    dst = io.empty((info.h, info.w), np.float32)
    wp.launch(_kg.magnitude, dim=dst.shape, inputs=[a, b], outputs=[dst], device=io.device)
    return io.out(dst)


def direction(gx: Any, gy: Any, *, degrees: bool = False, device: Any = None):
    """Gradient direction atan2(gy, gx) in (-pi, pi] (or degrees), float32, as ``np.arctan2``.

    Note that ``cv2.phase`` maps to [0, 2 pi) instead; this follows the thesis's arctan2.
    """
    info = _gradient_pair(gx, gy)
    if not isinstance(degrees, bool):
        raise TypeError(f"`degrees` must be a bool; got {type(degrees).__name__}")
    io = Io.of(gx, device, "gx")
    a, b = io.put(gx), io.put(gy)
    _same_device(io, b, "gy")
    dst = io.empty((info.h, info.w), np.float32)
    scale = float(180.0 / np.pi) if degrees else 1.0
    wp.launch(_kg.direction, dim=dst.shape, inputs=[a, b, scale], outputs=[dst], device=io.device)
    return io.out(dst)


# ----------------------------------------------------------------------------- thresholds


def _launch_threshold(src, thresh_dev, dst, maxval: float, kind: int) -> None:
    if src.dtype == wp.uint8:
        # OpenCV: maxval rounded half to even, then saturated to 0..255
        im = int(np.clip(np.rint(maxval), 0, 255))
        wp.launch(_kt.threshold_u8, dim=dst.shape, inputs=[src, thresh_dev, im, kind], outputs=[dst], device=dst.device)
    else:
        wp.launch(_kt.threshold_f32, dim=dst.shape, inputs=[src, thresh_dev, float(maxval), kind], outputs=[dst],
                  device=dst.device)


def threshold(image: Any, thresh: float, maxval: float = 255.0, *, kind: str = "binary", device: Any = None):
    """Fixed threshold, equal to ``cv2.threshold(image, thresh, maxval, THRESH_<KIND>)[1]``.

    Parameters
    ----------
    image : (H, W) uint8 or float32 array, numpy or Warp
    thresh : float, or the string "otsu" (uint8 only: Otsu's value, as THRESH_OTSU)
    maxval : float, the value given to pixels above (binary) / not above (binary_inv)
    kind : {"binary", "binary_inv", "trunc", "tozero", "tozero_inv"}

    Notes
    -----
    For uint8 OpenCV floors ``thresh`` and rounds ``maxval``; the comparison is strict
    (``src > thresh``). With ``thresh="otsu"`` the value is computed on the device and
    feeds the threshold without a host round trip.
    """
    info = check_image(image, "image")
    kind_code = THRESHOLD_KINDS.index(check_choice(kind, "kind", THRESHOLD_KINDS))
    maxval = check_number(maxval, "maxval")
    otsu = isinstance(thresh, str)
    if otsu:
        check_choice(thresh, "thresh", ("otsu",))
        if info.dtype != np.uint8:
            raise TypeError(f"`thresh`='otsu' needs a uint8 `image`; got dtype {info.dtype}")
    else:
        thresh = check_number(thresh, "thresh")
    io = Io.of(image, device)
    src = io.put(image)
    dst = io.empty((info.h, info.w), info.dtype)
    if otsu:
        t = _otsu_device(src, io)
    else:
        t = wp.array([thresh], dtype=wp.float64, device=io.device)
    _launch_threshold(src, t, dst, maxval, kind_code)
    return io.out(dst)


def _launch_otsu(src, hist, out) -> None:
    """Histogram, then Otsu's value into ``out[0]`` (float64); ``hist`` (256 int32) is zeroed here."""
    dev = src.device
    hist.zero_()
    wp.launch(_kt.histogram_u8, dim=src.shape, inputs=[src], outputs=[hist], device=dev)
    wp.launch(_kt.otsu_from_histogram, dim=1, inputs=[hist, int(src.shape[0] * src.shape[1])], outputs=[out], device=dev)


def _otsu_device(src, io: Io):
    hist = wp.zeros(256, dtype=wp.int32, device=io.device)
    out = wp.zeros(1, dtype=wp.float64, device=io.device)
    _launch_otsu(src, hist, out)
    return out


def otsu_threshold(image: Any, *, device: Any = None) -> float:
    """Otsu's threshold of a uint8 image, equal to ``cv2.threshold(image, 0, 255, THRESH_OTSU)[0]``.

    Returns a Python float (one host read of one number).
    """
    check_image(image, "image", dtypes=(np.uint8,))
    io = Io.of(image, device)
    return float(_otsu_device(io.put(image), io).numpy()[0])


def _launch_abs_max(src, amax) -> None:
    amax.zero_()
    wp.launch(_kg.abs_max, dim=src.shape, inputs=[src], outputs=[amax], device=src.device)


def scale_abs_u8(gradient: Any, *, device: Any = None):
    """The thesis's scaling: uint8(|g| / max|g| * 255), truncating (all zero if max is 0).

    Computed in float64 like the thesis's numpy code (``np.uint8(np.absolute(g) /
    np.max(np.absolute(g)) * 255)``), so it equals it bit for bit for float32 input.
    """
    info = check_image(gradient, "gradient", dtypes=(np.float32,))
    io = Io.of(gradient, device, "gradient")
    src = io.put(gradient)
    amax = wp.zeros(1, dtype=wp.float32, device=io.device)
    dst = io.empty((info.h, info.w), np.uint8)
    _launch_abs_max(src, amax)
    wp.launch(_kg.abs_scale_u8, dim=dst.shape, inputs=[src, amax], outputs=[dst], device=io.device)
    return io.out(dst)


def _launch_thesis_edges(gy, amax, dst, level: int) -> None:
    _launch_abs_max(gy, amax)
    wp.launch(_kg.thesis_edges, dim=dst.shape, inputs=[gy, amax, level], outputs=[dst], device=dst.device)


def thesis_edges(gy: Any, *, level: int = 10, device: Any = None):
    """The thesis's edge rule: 255 where ``scale_abs_u8(gy) >= level`` (10), else 0; no edges
    where ``gy`` is 0 everywhere (at any level, 0 included).

    Parameters
    ----------
    gy : (H, W) float32, the vertical Sobel derivative of the blurred gray frame

    Notes
    -----
    Thesis ch. 3 and Appendix B: the gradient direction image is kept only where
    |gy|8u >= 10, and its non-zero pixels are the Hough input; this is that mask.
    """
    info = check_image(gy, "gy", dtypes=(np.float32,))
    level = check_int(level, "level", lo=0, hi=256)
    io = Io.of(gy, device, "gy")
    src = io.put(gy)
    amax = wp.zeros(1, dtype=wp.float32, device=io.device)
    dst = io.empty((info.h, info.w), np.uint8)
    _launch_thesis_edges(src, amax, dst, level)
    return io.out(dst)


def _launch_nms_edges(gx, gy, dst, threshold: float, batched: bool = False) -> None:
    """``batched``: (B, H, W) images, one launch."""
    a, b, d = (gx, gy, dst) if batched else (as_batch(gx, 2), as_batch(gy, 2), as_batch(dst, 2))
    wp.launch(_ke.nms_edges, dim=d.shape, inputs=[a, b, float(threshold)], outputs=[d], device=dst.device)


def nms_edges(gx: Any, gy: Any, *, threshold: float = 40.0, device: Any = None):
    """Thin edges: 255 where |g| >= ``threshold`` and is a local maximum across the edge.

    Parameters
    ----------
    gx, gy : (H, W) float32 gradients (e.g. :func:`sobel`)
    threshold : float, on sqrt(gx^2 + gy^2) in the gradients' units (a 3x3 Sobel of
        uint8 reaches 1020)

    Notes
    -----
    Canny's non-maximum suppression without its hysteresis: the direction is quantised
    to four sectors; a pixel must exceed its neighbour behind strictly and at least equal
    the one ahead, so a two-pixel plateau gives one edge pixel. One edge pixel per edge
    crossing gives sharp Hough peaks and unbiased line fits.
    """
    info = _gradient_pair(gx, gy)
    threshold = check_number(threshold, "threshold", lo=0.0, hi=FLOAT32_MAX)
    io = Io.of(gx, device, "gx")
    a, b = io.put(gx), io.put(gy)
    _same_device(io, b, "gy")
    dst = io.empty((info.h, info.w), np.uint8)
    _launch_nms_edges(a, b, dst, threshold)
    return io.out(dst)
