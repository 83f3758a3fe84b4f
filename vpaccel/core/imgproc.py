"""Argument rules of the image ops, shared by :mod:`vpaccel.imgproc` (Warp) and
:mod:`vpaccel.reference.imgproc` (OpenCV); no Warp here."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from .._checks import check_choice, check_image, check_int, check_ksize, check_number, describe, real_array

#: The image ops, by name: the same names in vpaccel (Warp) and vpaccel.reference (OpenCV).
OPS = ("to_gray", "resize", "median_blur", "gaussian_blur", "filter2d", "sep_filter2d", "sobel", "magnitude",
       "direction", "threshold", "otsu_threshold", "scale_abs_u8", "thesis_edges", "nms_edges")


#: Border names and their OpenCV codes.
BORDERS = {
    "constant": 0,
    "replicate": 1,
    "reflect": 2,
    "reflect101": 4,
}


def _border_code(border: str) -> int:
    return BORDERS[check_choice(border, "border", tuple(BORDERS))]


INTERPOLATIONS = ("area", "linear")


def resize_shape(h: int, w: int, dsize=None, fx=None, fy=None) -> tuple[int, int]:
    """Output (height, width) by OpenCV's rule: ``dsize`` (width, height), else round(w fx), round(h fy)."""
    if dsize is not None:
        if not (isinstance(dsize, (tuple, list)) and len(dsize) == 2):
            raise TypeError(f"`dsize` must be a (width, height) pair; got {dsize!r}")
        dw = check_int(dsize[0], "dsize[0] (width)", lo=1)
        dh = check_int(dsize[1], "dsize[1] (height)", lo=1)
        return dh, dw
    if fx is None:
        raise ValueError("`dsize` or `fx` (and optionally `fy`) must be given")
    fx = check_number(fx, "fx")
    fy = fx if fy is None else check_number(fy, "fy")
    if fx <= 0 or fy <= 0:
        raise ValueError(f"`fx` and `fy` must be > 0; got fx={fx}, fy={fy}")
    dw, dh = int(round(w * fx)), int(round(h * fy))
    if dw < 1 or dh < 1:
        raise ValueError(f"`fx`/`fy` give an empty output ({dh}x{dw}) for a {h}x{w} image")
    return dh, dw


def _kernel_1d(k: Any, name: str) -> np.ndarray:
    arr = real_array(k, name, finite=False, what="a non-empty 1-D kernel (or a 1xN / Nx1 array)")
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.ravel()
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"`{name}` must be a non-empty 1-D kernel (or a 1xN / Nx1 array); got shape {np.shape(k)}")
    if arr.size > 31:
        raise ValueError(f"`{name}` may have at most 31 taps; got {arr.size}")
    if not np.isfinite(arr).all():
        raise ValueError(f"`{name}` must hold finite values")
    return arr.astype(np.float32)


def _gaussian_ksizes(ksize, sigma: float, sigma_y: float, u8: bool) -> tuple[int, int, float, float]:
    if isinstance(ksize, (tuple, list)):
        if len(ksize) != 2:
            raise ValueError(f"`ksize` must be an int or a (width, height) pair; got {describe(ksize)}")
        kw, kh = ksize
    else:
        kw = kh = ksize
    for v in (kw, kh):  # (before `== 0` below: an array there would be ambiguous)
        if isinstance(v, bool) or not isinstance(v, numbers.Integral):
            raise TypeError(f"`ksize` must be an int or a (width, height) pair of ints; got {describe(ksize)}")
    sx = check_number(sigma, "sigma", lo=0.0)
    sy = check_number(sigma_y, "sigma_y", lo=0.0) or sx
    # ksize 0 means "from sigma", OpenCV's rule: round(sigma * (3 for uint8 else 4) * 2 + 1) | 1
    kw = check_ksize(kw, "ksize", lo=0, hi=31, odd=False) if kw == 0 else check_ksize(kw, "ksize", lo=1, hi=31)
    kh = check_ksize(kh, "ksize", lo=0, hi=31, odd=False) if kh == 0 else check_ksize(kh, "ksize", lo=1, hi=31)
    mult = 3 if u8 else 4
    if kw == 0:
        if sx <= 0:
            raise ValueError("`ksize` 0 needs `sigma` > 0")
        kw = int(np.rint(sx * mult * 2 + 1)) | 1
    if kh == 0:
        if sy <= 0:
            raise ValueError("`ksize` 0 needs `sigma` > 0")
        kh = int(np.rint(sy * mult * 2 + 1)) | 1
    if kw > 31 or kh > 31:
        raise ValueError(f"`sigma` gives a kernel over 31 taps ({kw}x{kh}); pass a smaller sigma or ksize")
    return kw, kh, sx, sy


def _gradient_pair(gx: Any, gy: Any, warp: bool = True):
    ix = check_image(gx, "gx", dtypes=(np.float32,), warp=warp)
    iy = check_image(gy, "gy", dtypes=(np.float32,), warp=warp)
    if (ix.h, ix.w) != (iy.h, iy.w):
        raise ValueError(f"`gx` and `gy` must have one shape; got {ix.shape} and {iy.shape}")
    return ix


THRESHOLD_KINDS = ("binary", "binary_inv", "trunc", "tozero", "tozero_inv")


def _sobel_args(dx: Any, dy: Any, ksize: Any) -> tuple[int, int, int]:
    """``sobel``'s derivative orders and aperture, as OpenCV accepts them."""
    dx = check_int(dx, "dx", lo=0, hi=2)
    dy = check_int(dy, "dy", lo=0, hi=2)
    if dx + dy == 0:
        raise ValueError("`dx` + `dy` must be >= 1; got dx=0, dy=0")
    ksize = check_int(ksize, "ksize")
    if ksize not in (1, 3, 5, 7):
        raise ValueError(f"`ksize` must be 1, 3, 5 or 7; got {ksize}")
    if ksize > 1 and max(dx, dy) >= ksize:
        raise ValueError(f"derivative order must be < `ksize`; got dx={dx}, dy={dy}, ksize={ksize}")
    if ksize == 1 and max(dx, dy) > 1:
        raise ValueError(f"`ksize` 1 supports first derivatives only; got dx={dx}, dy={dy}")
    return dx, dy, ksize
