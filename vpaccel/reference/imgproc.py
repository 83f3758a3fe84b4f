"""OpenCV twins of :mod:`vpaccel.imgproc`: the same names, signatures and outputs (CPU, numpy).

They validate their arguments with the same checks, so bad input fails the same way on
both sides. ``device`` is accepted for signature parity and must be None or "cpu".
"""

from __future__ import annotations

import functools
from typing import Any

import cv2
import numpy as np

from .._checks import FLOAT32_MAX, check_choice, check_number
from .._checks import check_image as _check_image
from ..core import imgproc as _ops

#: numpy only: a Warp array is refused by name (the twins never hand one to OpenCV)
check_image = functools.partial(_check_image, warp=False)

# the same op names as vpaccel.imgproc (its constants aside)
__all__ = list(_ops.OPS)

_BORDERS = {"constant": cv2.BORDER_CONSTANT, "replicate": cv2.BORDER_REPLICATE,
            "reflect": cv2.BORDER_REFLECT, "reflect101": cv2.BORDER_REFLECT_101}
_THRESH = {"binary": cv2.THRESH_BINARY, "binary_inv": cv2.THRESH_BINARY_INV, "trunc": cv2.THRESH_TRUNC,
           "tozero": cv2.THRESH_TOZERO, "tozero_inv": cv2.THRESH_TOZERO_INV}


def _cpu(device: Any) -> None:
    if device not in (None, "cpu"):
        raise ValueError(f"`device` must be None or 'cpu' for the OpenCV reference; got {device!r}")


def _border(border: str) -> int:
    return _BORDERS[check_choice(border, "border", tuple(_BORDERS))]


def to_gray(image: Any, *, order: str = "bgr", device: Any = None) -> np.ndarray:
    """``cv2.cvtColor`` to gray."""
    _cpu(device)
    info = check_image(image, "image", channels=(3, 4))
    rgb = check_choice(order, "order", ("bgr", "rgb")) == "rgb"
    code = {(3, False): cv2.COLOR_BGR2GRAY, (3, True): cv2.COLOR_RGB2GRAY,
            (4, False): cv2.COLOR_BGRA2GRAY, (4, True): cv2.COLOR_RGBA2GRAY}[(info.c, rgb)]
    return cv2.cvtColor(image, code)


def resize(image: Any, dsize=None, *, fx=None, fy=None, interpolation: str = "area", device: Any = None) -> np.ndarray:
    """``cv2.resize`` with INTER_AREA or INTER_LINEAR."""
    _cpu(device)
    info = check_image(image, "image", channels=(1, 3, 4))
    interp = check_choice(interpolation, "interpolation", _ops.INTERPOLATIONS)
    dh, dw = _ops.resize_shape(info.h, info.w, dsize, fx, fy)
    flag = cv2.INTER_AREA if interp == "area" else cv2.INTER_LINEAR
    return cv2.resize(image, (dw, dh), interpolation=flag)


def median_blur(image: Any, ksize: int, *, device: Any = None) -> np.ndarray:
    """``cv2.medianBlur``."""
    _cpu(device)
    info = check_image(image, "image")
    from .._checks import check_ksize

    check_ksize(ksize, "ksize", lo=3, hi=255 if info.dtype == np.uint8 else 5)
    return cv2.medianBlur(image, int(ksize))


def gaussian_blur(image: Any, ksize, sigma: float = 0.0, *, sigma_y: float = 0.0,
                  border: str = "reflect101", device: Any = None) -> np.ndarray:
    """``cv2.GaussianBlur``."""
    _cpu(device)
    info = check_image(image, "image")
    kw, kh, sx, sy = _ops._gaussian_ksizes(ksize, sigma, sigma_y, info.dtype == np.uint8)
    return cv2.GaussianBlur(image, (kw, kh), sx, sigmaY=sy, borderType=_border(border))


def filter2d(image: Any, kernel, *, border: str = "reflect101", border_value: float = 0.0,
             device: Any = None) -> np.ndarray:
    """``cv2.filter2D(image, -1, kernel)``; a constant border pads with ``border_value`` first."""
    _cpu(device)
    check_image(image, "image")
    k = np.asarray(kernel, dtype=np.float32)
    b = _border(border)
    v = check_number(border_value, "border_value")
    if b == cv2.BORDER_CONSTANT and v != 0.0:
        ph, pw = k.shape[0] // 2, k.shape[1] // 2
        padded = cv2.copyMakeBorder(image, ph, k.shape[0] - 1 - ph, pw, k.shape[1] - 1 - pw, b, value=v)
        out = cv2.filter2D(padded, -1, k, borderType=cv2.BORDER_CONSTANT)
        return np.ascontiguousarray(out[ph:ph + image.shape[0], pw:pw + image.shape[1]])
    return cv2.filter2D(image, -1, k, borderType=b)


def sep_filter2d(image: Any, kx, ky, *, border: str = "reflect101", border_value: float = 0.0,
                 device: Any = None) -> np.ndarray:
    """``cv2.sepFilter2D(image, -1, kx, ky)``."""
    _cpu(device)
    check_image(image, "image")
    kx = _ops._kernel_1d(kx, "kx")
    ky = _ops._kernel_1d(ky, "ky")
    b = _border(border)
    v = check_number(border_value, "border_value")
    if b == cv2.BORDER_CONSTANT and v != 0.0:
        ph, pw = ky.size // 2, kx.size // 2
        padded = cv2.copyMakeBorder(image, ph, ky.size - 1 - ph, pw, kx.size - 1 - pw, b, value=v)
        out = cv2.sepFilter2D(padded, -1, kx, ky, borderType=cv2.BORDER_CONSTANT)
        return np.ascontiguousarray(out[ph:ph + image.shape[0], pw:pw + image.shape[1]])
    return cv2.sepFilter2D(image, -1, kx, ky, borderType=b)


def sobel(image: Any, *, dx: int = 1, dy: int = 0, ksize: int = 3, border: str = "reflect101",
          device: Any = None) -> np.ndarray:
    """``cv2.Sobel(image, cv2.CV_32F, dx, dy, ksize=ksize)``."""
    _cpu(device)
    check_image(image, "image")
    dx, dy, ksize = _ops._sobel_args(dx, dy, ksize)
    return cv2.Sobel(image, cv2.CV_32F, dx, dy, ksize=ksize, borderType=_border(border))


def magnitude(gx: Any, gy: Any, *, device: Any = None) -> np.ndarray:
    """``cv2.magnitude``."""
    _cpu(device)
    _ops._gradient_pair(gx, gy, warp=False)
    return cv2.magnitude(gx, gy)


def direction(gx: Any, gy: Any, *, degrees: bool = False, device: Any = None) -> np.ndarray:
    """``np.arctan2(gy, gx)`` in float64, cast to float32 (degrees on request)."""
    _cpu(device)
    _ops._gradient_pair(gx, gy, warp=False)
    a = np.arctan2(gy.astype(np.float64), gx.astype(np.float64))
    return (np.degrees(a) if degrees else a).astype(np.float32)


def threshold(image: Any, thresh: float, maxval: float = 255.0, *, kind: str = "binary",
              device: Any = None) -> np.ndarray:
    """``cv2.threshold(...)[1]`` (``thresh="otsu"`` adds THRESH_OTSU)."""
    _cpu(device)
    check_image(image, "image")
    flag = _THRESH[check_choice(kind, "kind", tuple(_THRESH))]
    if isinstance(thresh, str):
        check_choice(thresh, "thresh", ("otsu",))
        return cv2.threshold(image, 0, maxval, flag | cv2.THRESH_OTSU)[1]
    return cv2.threshold(image, float(thresh), float(maxval), flag)[1]


def otsu_threshold(image: Any, *, device: Any = None) -> float:
    """``cv2.threshold(image, 0, 255, THRESH_BINARY | THRESH_OTSU)[0]``."""
    _cpu(device)
    check_image(image, "image", dtypes=(np.uint8,))
    return float(cv2.threshold(image, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)[0])


def scale_abs_u8(gradient: Any, *, device: Any = None) -> np.ndarray:
    """The thesis's numpy: ``np.uint8(np.absolute(g) / np.max(np.absolute(g)) * 255)``."""
    _cpu(device)
    check_image(gradient, "gradient", dtypes=(np.float32,))
    a = np.absolute(gradient.astype(np.float64))
    m = a.max()
    if m == 0:
        return np.zeros(a.shape, np.uint8)
    return (a / m * 255).astype(np.uint8)


def thesis_edges(gy: Any, *, level: int = 10, device: Any = None) -> np.ndarray:
    """255 where the thesis's |gy|8u >= level; none where ``gy`` is 0 everywhere (the kernel's
    rule: a flat gradient has no edges, whatever the level, ``level=0`` included)."""
    _cpu(device)
    g8 = scale_abs_u8(gy)
    if not np.any(gy):  # (|gy|8u is 0 there; 0 >= 0 would mark every pixel at level 0)
        return np.zeros(g8.shape, np.uint8)
    return np.where(g8 >= level, np.uint8(255), np.uint8(0))


def nms_edges(gx: Any, gy: Any, *, threshold: float = 40.0, device: Any = None) -> np.ndarray:
    """numpy twin of :func:`vpaccel.imgproc.nms_edges` (the same sectors and tie rule).

    Compiled loops (:mod:`._imgproc_loops`): the magnitude is the kernel's ``sqrt(gx * gx
    + gy * gy)`` in float32 (IEEE, equal to the kernel's bit for bit; ``cv2.magnitude`` is
    not: its vector and scalar paths can differ by an ulp, which flips the tie rule), held
    with a border of one replicated pixel (the kernel's clamped neighbours), then the
    kernel's tests pixel by pixel. The finiteness check of the inputs is folded into the
    squares (a NaN or infinity there sends the inputs through the op's own checks, for its
    error).
    """
    _cpu(device)
    try:  # shapes, dtypes, layout; the NaN/inf scan is done by the magnitude below
        ix = check_image(gx, "gx", dtypes=(np.float32,), allow_nan=True)
        iy = check_image(gy, "gy", dtypes=(np.float32,), allow_nan=True)
        light = (ix.h, ix.w) == (iy.h, iy.w)
    except (TypeError, ValueError):
        light = False
    if not light:
        _ops._gradient_pair(gx, gy, warp=False)  # raises the op's own error
    from . import _imgproc_loops

    gx = np.ascontiguousarray(gx, dtype=np.float32)
    gy = np.ascontiguousarray(gy, dtype=np.float32)
    h, w = gx.shape
    mag = np.empty((h + 2, w + 2), np.float32)
    if not _imgproc_loops.magnitudes(gx, gy, mag):
        _ops._gradient_pair(gx, gy, warp=False)  # NaN or infinite input: the op's error (else squares overflowed)
    threshold = check_number(threshold, "threshold", lo=0.0, hi=FLOAT32_MAX)
    out = np.zeros((h, w), np.uint8)
    _imgproc_loops.nms(gx, gy, mag, np.float32(threshold), out)  # the kernel's float32 threshold
    return out
