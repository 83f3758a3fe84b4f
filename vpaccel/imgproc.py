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

from ._checks import check_choice, check_image
from .devices import Io, init

__all__ = [
    "BORDERS",
    "to_gray",
]

wp = init()

from .kernels import border as _kb  # noqa: E402  (Warp must be initialised quietly first)
from .kernels import color as _kc  # noqa: E402

#: Border names and their OpenCV codes.
BORDERS = {
    "constant": 0,
    "replicate": 1,
    "reflect": 2,
    "reflect101": 4,
}


def _border_code(border: str) -> int:
    return BORDERS[check_choice(border, "border", tuple(BORDERS))]


# ----------------------------------------------------------------------------- colour


def _launch_gray(src, dst, blue: int) -> None:
    kernel = _kc.gray_u8 if src.dtype == wp.uint8 else _kc.gray_f32
    wp.launch(kernel, dim=dst.shape, inputs=[src, blue], outputs=[dst], device=dst.device)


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
