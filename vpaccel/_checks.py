"""Argument validation shared by every public op.

Messages name the argument, what was expected and what came, e.g.
"`image` must be HxW or HxWxC with C in (3, 4), dtype uint8 or float32; got shape
(3, 480, 640, 2) and dtype float64".
"""

from __future__ import annotations

import numbers
from typing import Any, Iterable, Sequence

import numpy as np

from .devices import init, is_warp_array

__all__ = [
    "check_image",
    "check_ksize",
    "check_choice",
    "check_number",
    "check_int",
    "ImageInfo",
]


class ImageInfo:
    """Shape facts of a checked image: ``h``, ``w``, ``c`` (1 for a 2-D array), ``dtype``."""

    __slots__ = ("h", "w", "c", "dtype")

    def __init__(self, h: int, w: int, c: int, dtype: np.dtype):
        self.h, self.w, self.c, self.dtype = h, w, c, dtype

    @property
    def shape(self) -> tuple:
        return (self.h, self.w) if self.c == 1 else (self.h, self.w, self.c)


def _np_dtype_of(x: Any) -> np.dtype:
    if is_warp_array(x):
        wp = init()
        try:
            return np.dtype(wp.dtype_to_numpy(x.dtype))
        except Exception:
            raise TypeError(f"unsupported Warp dtype {x.dtype!r}") from None
    return np.asarray(x).dtype if not hasattr(x, "dtype") else np.dtype(x.dtype)


def _fmt_dtypes(dtypes: Iterable[np.dtype]) -> str:
    names = [np.dtype(d).name for d in dtypes]
    return names[0] if len(names) == 1 else " or ".join([", ".join(names[:-1]), names[-1]])


def check_image(
    x: Any,
    name: str = "image",
    *,
    dtypes: Sequence = (np.uint8, np.float32),
    channels: Sequence[int] = (1,),
    allow_nan: bool = False,
) -> ImageInfo:
    """Check an image argument and return its :class:`ImageInfo`.

    ``x`` must be a numpy or Warp array of shape HxW (one channel) or HxWxC with C in
    ``channels``, one of ``dtypes``, non-empty and C-contiguous; float numpy input must
    not hold NaN unless ``allow_nan``. (Device arrays are not scanned for NaN: that would
    cost a host round trip per call.)
    """
    dtypes = tuple(np.dtype(d) for d in dtypes)
    ch = tuple(channels)
    want_shape = " or ".join(
        (["HxW"] if 1 in ch else []) + ([f"HxWxC with C in {tuple(c for c in ch if c != 1)}"] if any(c != 1 for c in ch) else [])
    )
    want = f"`{name}` must be a {want_shape} array of dtype {_fmt_dtypes(dtypes)}"
    if is_warp_array(x):
        shape = tuple(x.shape)
        contiguous = x.is_contiguous
        dtype = _np_dtype_of(x)
        if x.dtype not in _scalar_warp_types():
            raise TypeError(f"{want}; got a Warp array of dtype {x.dtype.__name__} (use a scalar dtype, shape HxWxC)")
    elif isinstance(x, np.ndarray):
        shape, dtype, contiguous = x.shape, x.dtype, x.flags.c_contiguous
    else:
        raise TypeError(f"{want}; got {type(x).__name__}")

    if len(shape) not in (2, 3) or (len(shape) == 2 and 1 not in ch) or (len(shape) == 3 and shape[2] not in ch):
        raise ValueError(f"{want}; got shape {shape} and dtype {dtype}")
    if dtype not in dtypes:
        raise TypeError(f"{want}; got shape {shape} and dtype {dtype}")
    if shape[0] == 0 or shape[1] == 0:
        raise ValueError(f"`{name}` must not be empty; got shape {shape}")
    if not contiguous:
        raise ValueError(
            f"`{name}` must be C-contiguous; got a strided view of shape {shape} "
            "(pass np.ascontiguousarray(...) or a copy)"
        )
    if not allow_nan and dtype.kind == "f" and isinstance(x, np.ndarray) and not np.isfinite(x).all():
        bad = "NaN" if np.isnan(x).any() else "infinite values"
        raise ValueError(f"`{name}` must hold finite values; got {bad}")
    c = 1 if len(shape) == 2 else int(shape[2])
    return ImageInfo(int(shape[0]), int(shape[1]), c, dtype)


_scalar_cache: tuple = ()


def _scalar_warp_types() -> tuple:
    global _scalar_cache
    if not _scalar_cache:
        wp = init()
        _scalar_cache = (wp.uint8, wp.int8, wp.uint16, wp.int16, wp.int32, wp.uint32, wp.int64, wp.uint64,
                         wp.float16, wp.float32, wp.float64)
    return _scalar_cache


def check_int(value: Any, name: str, *, lo: int | None = None, hi: int | None = None) -> int:
    """An integer (not bool) within [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be an integer; got {type(value).__name__} {value!r}")
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        rng = f"in [{lo}, {hi}]" if lo is not None and hi is not None else (f">= {lo}" if lo is not None else f"<= {hi}")
        raise ValueError(f"`{name}` must be {rng}; got {v}")
    return v


def check_ksize(value: Any, name: str = "ksize", *, lo: int = 1, hi: int = 31, odd: bool = True) -> int:
    """An odd kernel size within [lo, hi]."""
    v = check_int(value, name, lo=lo, hi=hi)
    if odd and v % 2 == 0:
        raise ValueError(f"`{name}` must be odd; got {v}")
    return v


def check_number(value: Any, name: str, *, lo: float | None = None, hi: float | None = None,
                 positive: bool = False, finite: bool = True) -> float:
    """A real number (not bool), finite; > 0 when ``positive``; within [lo, hi] when given."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a real number; got {type(value).__name__} {value!r}")
    v = float(value)
    if finite and not np.isfinite(v):
        raise ValueError(f"`{name}` must be finite; got {v}")
    if positive and not v > 0:
        raise ValueError(f"`{name}` must be > 0; got {v}")
    if lo is not None and hi is not None:
        if not lo <= v <= hi:
            raise ValueError(f"`{name}` must be in [{lo:g}, {hi:g}]; got {v}")
    elif lo is not None and v < lo:
        raise ValueError(f"`{name}` must be >= {lo}; got {v}")
    elif hi is not None and v > hi:
        raise ValueError(f"`{name}` must be <= {hi}; got {v}")
    return v


def check_choice(value: Any, name: str, choices: Sequence[str]) -> str:
    """One of ``choices`` (strings, case-insensitive)."""
    if not isinstance(value, str):
        raise TypeError(f"`{name}` must be one of {', '.join(map(repr, choices))}; got {type(value).__name__} {value!r}")
    v = value.lower()
    if v not in choices:
        raise ValueError(f"`{name}` must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return v
