"""Argument validation shared by every public op.

Messages name the argument, what was expected and what came, e.g.
"`image` must be HxW or HxWxC with C in (3, 4), dtype uint8 or float32; got shape
(3, 480, 640, 2) and dtype float64".
"""

from __future__ import annotations

import math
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
    "check_flag",
    "check_text",
    "check_point",
    "real_array",
    "describe",
    "ImageInfo",
    "prepare_frame",
    "FRAME_DTYPES",
    "CHANNEL_ORDERS",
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
    warp: bool = True,
) -> ImageInfo:
    """Check an image argument and return its :class:`ImageInfo`.

    ``x`` must be a numpy or Warp array of shape HxW (one channel) or HxWxC with C in
    ``channels``, one of ``dtypes``, non-empty and C-contiguous; float numpy input must
    not hold NaN unless ``allow_nan``. (Device arrays are not scanned for NaN: that would
    cost a host round trip per call.) ``warp=False`` refuses Warp arrays with a
    ``TypeError`` (the OpenCV twins take numpy only).
    """
    ch = tuple(channels)

    def want() -> str:  # (the message's start, made only for a message: it costs more than the checks)
        multi = tuple(c for c in ch if c != 1)
        want_shape = " or ".join((["HxW"] if 1 in ch else []) + ([f"HxWxC with C in {multi}"] if multi else []))
        return f"`{name}` must be a {want_shape} array of dtype {_fmt_dtypes(dtypes)}"

    if is_warp_array(x):
        if not warp:
            raise TypeError(f"{want()} in numpy (the OpenCV twins run on the host); got a Warp array on "
                            f"{x.device.alias} (pass `{name}`.numpy())")
        shape = tuple(x.shape)
        contiguous = x.is_contiguous
        dtype = _np_dtype_of(x)
        if x.dtype not in _scalar_warp_types():
            raise TypeError(f"{want()}; got a Warp array of dtype {x.dtype.__name__} (use a scalar dtype, shape HxWxC)")
    elif isinstance(x, np.ndarray):
        shape, dtype, contiguous = x.shape, x.dtype, x.flags.c_contiguous
    else:
        raise TypeError(f"{want()}; got {type(x).__name__}")

    if len(shape) not in (2, 3) or (len(shape) == 2 and 1 not in ch) or (len(shape) == 3 and shape[2] not in ch):
        raise ValueError(f"{want()}; got shape {shape} and dtype {dtype}")
    if len(shape) == 3 and shape[2] == 1:  # one channel is HxW here: the kernels index two axes
        raise ValueError(f"{want()}; got shape {shape} (pass `{name}`[..., 0] for one channel)")
    if dtype not in dtypes:  # (np.dtype == a scalar type or a dtype: the same test as over dtype objects)
        raise TypeError(f"{want()}; got shape {shape} and dtype {dtype}")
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


def describe(value: Any, limit: int = 60) -> str:
    """A short, one-line account of ``value`` for an error message: an array by its type,
    shape and dtype (never its values), anything else by its type and a cut ``repr``."""
    if isinstance(value, np.ndarray) or is_warp_array(value):
        kind = "a Warp array" if is_warp_array(value) else "an array"
        return f"{kind} of shape {tuple(value.shape)} and dtype {getattr(value.dtype, '__name__', value.dtype)}"
    try:
        text = " ".join(repr(value).split())
    except Exception:  # noqa: BLE001 - a repr that raises still gets a message
        text = "?"
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return f"{type(value).__name__} {text}"


def check_int(value: Any, name: str, *, lo: int | None = None, hi: int | None = None) -> int:
    """An integer (not bool) within [lo, hi]."""
    if type(value) is int:  # (the common case, without the abstract classes' checks)
        v = value
    elif isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be an integer; got {describe(value)}")
    else:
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
    if type(value) is not float and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
        raise TypeError(f"`{name}` must be a real number; got {describe(value)}")
    try:
        v = float(value)
    except OverflowError:  # (an int beyond every float: 10**400)
        raise ValueError(f"`{name}` must be a finite number; got an integer too large for a float") from None
    if finite and not math.isfinite(v):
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


#: A standard deviation in pixels beyond this carries no information (read as unknown).
MAX_SIGMA_PX = 1e8


def check_sigma(value: Any, name: str) -> float | None:
    """A Detection's ``sigma_px`` as the front end reads it: None (unknown) for None, NaN,
    inf, an integer beyond every float and anything over :data:`MAX_SIGMA_PX` (no
    information); else a number >= 0. Another type is a TypeError, a negative value a
    ValueError, both naming ``name``."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be None or a real number; got {describe(value)}")
    try:
        v = float(value)
    except OverflowError:
        return None
    if v < 0:
        raise ValueError(f"`{name}` must be >= 0; got {v}")
    return v if v <= MAX_SIGMA_PX else None


def check_member(value: Any, name: str, choices: Sequence) -> Any:
    """One of ``choices`` (strings or None, compared exactly): a value of another type is a
    TypeError before any comparison (an array compared with a string has no truth value)."""
    listed = ", ".join(map(repr, choices))
    if not (value is None or isinstance(value, str)):
        raise TypeError(f"`{name}` must be one of {listed}; got {describe(value)}")
    if value not in choices:
        raise ValueError(f"`{name}` must be one of {listed}; got {value!r}")
    return value


def check_choice(value: Any, name: str, choices: Sequence[str]) -> str:
    """One of ``choices`` (strings, case-insensitive)."""
    if not isinstance(value, str):
        raise TypeError(f"`{name}` must be one of {', '.join(map(repr, choices))}; got {describe(value)}")
    v = value.lower()
    if v not in choices:
        raise ValueError(f"`{name}` must be one of {', '.join(map(repr, choices))}; got {describe(value)[4:]}")
    return v


def check_flag(value: Any, name: str) -> bool:
    """A bool (or numpy bool): ``if array:`` would raise numpy's ambiguity error instead."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"`{name}` must be True or False; got {describe(value)}")
    return bool(value)


def check_text(value: Any, name: str, *, optional: bool = False) -> str | None:
    """A str (or None when ``optional``)."""
    if value is None and optional:
        return None
    if not isinstance(value, str):
        raise TypeError(f"`{name}` must be a str{' or None' if optional else ''}; got {describe(value)}")
    return value


#: The largest value of the int32 arguments of the kernels.
INT32_MAX = 2**31 - 1
#: The largest float32 (thresholds and steps that the kernels take as float32).
FLOAT32_MAX = float(np.finfo(np.float32).max)

#: Deepest nesting of sequences that :func:`as_sequence_array` hands to numpy.
MAX_NESTING = 32


def nesting_depth(value: Any, limit: int = MAX_NESTING) -> int:
    """How deep ``value`` nests sequences, following first items (an ndarray, a string or
    a scalar ends it; an empty sequence counts one level), counted up to ``limit + 1``: a
    sequence that contains itself would otherwise send numpy's shape discovery after all
    the memory there is."""
    depth, x = 0, value
    while depth <= limit:
        if isinstance(x, (str, bytes, np.ndarray)) or not (hasattr(x, "__len__") and hasattr(x, "__getitem__")):
            return depth
        try:
            if len(x) == 0:
                return depth + 1
            x = x[0]
        except Exception:  # noqa: BLE001 - numpy then names what it cannot read
            return depth
        depth += 1
    return depth


def as_sequence_array(value: Any, want: str, limit: int = MAX_NESTING) -> np.ndarray:
    """``np.asarray(value)`` for a user's array-like, refusing (``TypeError``, ``want`` the
    message's start) sequences nested deeper than ``limit`` before numpy walks them, and
    ragged ones."""
    if not isinstance(value, np.ndarray) and nesting_depth(value, limit) > limit:
        raise TypeError(f"{want}; got a sequence nested more than {limit} deep ({describe(value)})")
    try:
        return np.asarray(value)
    except (ValueError, TypeError):
        raise TypeError(f"{want}; got a ragged sequence ({describe(value)})") from None


def real_array(value: Any, name: str, *, shape: Sequence = (), finite: bool = True, what: str | None = None) -> np.ndarray:
    """``value`` (array-like of real numbers) as a float64 numpy array, checked.

    ``shape``: the allowed shapes, each a tuple with ``None`` for any length (``((None, 3),)``
    for (N, 3) rows; ``((2,), (3,))`` for a point or a homogeneous point); empty: any shape.
    Strings, bytes, None, dicts, ragged sequences, complex, bool and object values that are
    not numbers raise ``TypeError``; a wrong shape or (with ``finite``) NaN/inf raise
    ``ValueError``. ``what``: the expectation in words for the message (default from ``shape``).
    """
    shapes = [tuple(sh) for sh in shape]

    def want() -> str:  # (the message's start, made only for a message)
        text = what or (" or ".join("(" + ", ".join("N" if n is None else str(n) for n in sh)
                                    + ("," if len(sh) == 1 else "") + ")" for sh in shapes) + " array"
                        if shapes else "an array")
        return f"`{name}` must be {'a ' if shapes and not what else ''}{text} of real numbers"

    if is_warp_array(value):
        value = value.numpy()
    if value is None or isinstance(value, (str, bytes, dict, set)):
        raise TypeError(f"{want()}; got {describe(value)}")
    a = value if isinstance(value, np.ndarray) else as_sequence_array(value, want())
    if a.dtype.kind == "O":
        try:
            a = a.astype(np.float64)
        except OverflowError:  # (an int beyond every float)
            raise ValueError(f"{want()}; got an integer too large for a float") from None
        except (ValueError, TypeError):
            raise TypeError(f"{want()}; got {describe(value)}") from None
    if a.dtype.kind not in "iuf":
        raise TypeError(f"{want()}; got {describe(a)}")
    if shapes and not any(len(sh) == a.ndim and all(n is None or n == m for n, m in zip(sh, a.shape)) for sh in shapes):
        raise ValueError(f"{want()}; got shape {a.shape}")
    a = a.astype(np.float64, copy=False)
    if finite and not np.isfinite(a).all():
        raise ValueError(f"`{name}` must hold finite values; got {'NaN' if np.isnan(a).any() else 'infinite values'}")
    return a


#: The largest coordinate of an image point that the checks take (pixels): their squares
#: and products stay finite.
MAX_POINT_PX = 1e12


def check_point(value: Any, name: str, *, optional: bool = False) -> tuple | None:
    """A finite image point ``(x, y)`` as a tuple of floats (None passes when ``optional``)."""
    if value is None and optional:
        return None
    p = real_array(value, name, shape=((2,),), what="a finite point (x, y)")
    if np.abs(p).max() > MAX_POINT_PX:  # (a VP beyond vpaccel.vp.MAX_COORD is at infinity anyway)
        raise ValueError(f"`{name}` must be within {MAX_POINT_PX:g} px; got {p.tolist()}")
    return float(p[0]), float(p[1])


#: dtypes that :func:`prepare_frame` takes (all but uint8 are converted on the host).
FRAME_DTYPES = (np.uint8, np.uint16, np.float16, np.float32, np.float64)
CHANNEL_ORDERS = ("bgr", "rgb")


def prepare_frame(x: Any, name: str = "image", *, channel_order: str = "bgr", host: bool = False) -> Any:
    """A frame as the detector reads it: uint8, C-contiguous, (H, W) gray or (H, W, 3|4) BGR(A).

    Parameters
    ----------
    x : numpy or Warp array, (H, W), (H, W, 1), (H, W, 3) or (H, W, 4)
        uint8 as it is; uint16 keeps its high byte (``x >> 8``, the full 16-bit range onto
        0..255, as OpenCV's ``convertScaleAbs(x, alpha=1/256)`` up to rounding); float16/32/64
        must lie in [0, 1] (scikit-image's convention) and becomes ``rint(x * 255)``; NaN,
        infinite or out-of-range floats raise ``ValueError``. (H, W, 1) is gray. Strided
        views (crops, ``x[..., ::-1]``) and big-endian arrays (``>u2``) are copied.
    name : str
        The argument's name in error messages.
    channel_order : {"bgr", "rgb"}
        Of colour input (OpenCV's order is BGR; scikit-image and PIL give RGB). RGB and RGBA
        are reordered to BGR and BGRA.
    host : bool
        Always return numpy (a Warp array is copied to the host), for the OpenCV backend.

    Returns
    -------
    numpy array, or the Warp array itself when it is already a uint8 C-contiguous frame in BGR
    order and ``host`` is False. Warp arrays that need a conversion are converted on the host.
    """
    order = check_choice(channel_order, "channel_order", CHANNEL_ORDERS)
    if is_warp_array(x):
        shape = tuple(x.shape)
        if x.dtype not in _scalar_warp_types():
            raise TypeError(f"`{name}` must be a Warp array of a scalar dtype (uint8, shape HxWxC); "
                            f"got dtype {getattr(x.dtype, '__name__', x.dtype)}")
        _check_frame_layout(shape, _np_dtype_of(x), name)
        c = shape[2] if len(shape) == 3 else 1
        if not host and x.is_contiguous and _np_dtype_of(x) == np.uint8 and (order == "bgr" or c == 1):
            return x.reshape(shape[:2]) if c == 1 and len(shape) == 3 else x
        x = x.numpy()
    elif not isinstance(x, np.ndarray):
        raise TypeError(f"`{name}` must be a numpy or Warp array (H, W), (H, W, 1), (H, W, 3) or (H, W, 4); "
                        f"got {type(x).__name__}")
    elif not x.dtype.isnative and x.dtype.newbyteorder("=") in FRAME_DTYPES:
        x = x.astype(x.dtype.newbyteorder("="))  # the same values (np.stack of such frames does this too)
    _check_frame_layout(x.shape, x.dtype, name)
    if x.ndim == 3 and x.shape[2] == 1:
        x = x[:, :, 0]
    x = _to_u8(x, name)
    if order == "rgb" and x.ndim == 3:
        x = x[:, :, [2, 1, 0, 3][: x.shape[2]]]  # fancy indexing: a new contiguous array
    return np.ascontiguousarray(x)


def _check_frame_layout(shape: tuple, dtype: np.dtype, name: str) -> None:
    def want():  # (formatted only for an error: this check runs on every frame)
        return (f"`{name}` must be an (H, W), (H, W, 1), (H, W, 3) or (H, W, 4) array of dtype "
                f"{_fmt_dtypes(FRAME_DTYPES)}; got shape {tuple(shape)} and dtype {dtype}")

    if len(shape) not in (2, 3) or (len(shape) == 3 and shape[2] not in (1, 3, 4)):
        raise ValueError(want())
    if np.dtype(dtype) not in FRAME_DTYPES:
        raise TypeError(want())
    if shape[0] == 0 or shape[1] == 0:
        raise ValueError(f"`{name}` must not be empty; got shape {tuple(shape)}")


def _to_u8(x: np.ndarray, name: str) -> np.ndarray:
    if x.dtype == np.uint8:
        return x
    if x.dtype == np.uint16:
        return (x >> 8).astype(np.uint8)
    # float: one pass for the range check (NaN fails both comparisons)
    lo, hi = (float(x.min()), float(x.max())) if x.size else (0.0, 0.0)
    if not (0.0 <= lo and hi <= 1.0):
        if not np.isfinite(x).all():
            bad = "NaN" if np.isnan(x).any() else "infinite values"
            raise ValueError(f"`{name}` of dtype {x.dtype} must hold values in [0, 1]; got {bad}")
        raise ValueError(f"`{name}` of dtype {x.dtype} must hold values in [0, 1] (scale it, e.g. "
                         f"image / 255); got values in [{lo:g}, {hi:g}]")
    return np.rint(x.astype(np.float32) * np.float32(255.0)).astype(np.uint8)
