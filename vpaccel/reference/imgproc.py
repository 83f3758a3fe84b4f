"""OpenCV twins of :mod:`vpaccel.imgproc` (CPU, numpy in and out)."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from .._checks import check_choice, check_image

__all__ = ["to_gray"]


def to_gray(image: Any, *, order: str = "bgr", device: Any = None) -> np.ndarray:
    """``cv2.cvtColor`` to gray; ``device`` is accepted for signature parity and ignored."""
    info = check_image(image, "image", channels=(3, 4))
    rgb = check_choice(order, "order", ("bgr", "rgb")) == "rgb"
    code = {(3, False): cv2.COLOR_BGR2GRAY, (3, True): cv2.COLOR_RGB2GRAY,
            (4, False): cv2.COLOR_BGRA2GRAY, (4, True): cv2.COLOR_RGBA2GRAY}[(info.c, rgb)]
    return cv2.cvtColor(image, code)
