"""Filter weights computed on the host, as OpenCV computes them (numpy only).

``gaussian_kernel`` equals ``cv2.getGaussianKernel`` and ``sobel_kernels`` equals
``cv2.getDerivKernels``; the tests check both against OpenCV.
"""

from __future__ import annotations

import numpy as np

__all__ = ["gaussian_sigma", "gaussian_kernel", "gaussian_kernel_q8", "sobel_kernels"]

# OpenCV's fixed kernels for small sizes when sigma <= 0 (smooth.dispatch.cpp); OpenCV 5
# added the 9-tap one ([4, 13, 30, 51, 60, 51, 30, 13, 4] / 256), which the thesis's
# GaussianBlur((9, 9), 0) therefore uses there (OpenCV 4 computed sigma = 1.7 instead).
_SMALL_GAUSSIAN = {
    1: [1.0],
    3: [0.25, 0.5, 0.25],
    5: [0.0625, 0.25, 0.375, 0.25, 0.0625],
    7: [0.03125, 0.109375, 0.21875, 0.28125, 0.21875, 0.109375, 0.03125],
    9: [v / 256.0 for v in (4, 13, 30, 51, 60, 51, 30, 13, 4)],
}


def gaussian_sigma(ksize: int) -> float:
    """OpenCV's sigma for ``sigma <= 0``: 0.3 ((ksize - 1) / 2 - 1) + 0.8."""
    return ((ksize - 1) * 0.5 - 1.0) * 0.3 + 0.8


def gaussian_kernel(ksize: int, sigma: float = 0.0) -> np.ndarray:
    """1-D Gaussian weights (float64, sum 1), equal to ``cv2.getGaussianKernel(ksize, sigma)``."""
    if sigma <= 0 and ksize in _SMALL_GAUSSIAN:
        return np.array(_SMALL_GAUSSIAN[ksize], dtype=np.float64)
    s = sigma if sigma > 0 else gaussian_sigma(ksize)
    x = np.arange(ksize, dtype=np.float64) - (ksize - 1) * 0.5
    k = np.exp((-0.5 / (s * s)) * x * x)
    return k / k.sum()


def sobel_kernels(dx: int, dy: int, ksize: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(kx, ky) of ``cv2.getDerivKernels(dx, dy, ksize)`` as float64 1-D arrays."""
    kx_size = 3 if (ksize == 1 and dx > 0) else ksize
    ky_size = 3 if (ksize == 1 and dy > 0) else ksize
    return _deriv(dx, kx_size), _deriv(dy, ky_size)


def gaussian_kernel_q8(ksize: int, sigma: float = 0.0) -> np.ndarray:
    """Q8 integer Gaussian weights (sum 256) by OpenCV's error diffusion
    (``getGaussianKernelFixedPoint_ED``): the outer taps are rounded half to even with the
    rounding error carried inwards, and the centre tap takes what is left.
    """
    k = gaussian_kernel(ksize, sigma)
    half = ksize // 2
    out = np.zeros(ksize, dtype=np.int64)
    err = 0.0
    for i in range(half):
        adj = k[i] * 256.0 + err
        v = int(np.rint(adj))
        err = adj - v
        out[i] = out[ksize - 1 - i] = v
    out[half] = 256 - 2 * int(out[:half].sum())
    return out.astype(np.int32)


def _deriv(order: int, ksize: int) -> np.ndarray:
    # OpenCV's recurrence is the polynomial (1 + z)^(ksize - 1 - order) * (z - 1)^order
    k = np.array([1.0])
    for _ in range(ksize - order - 1):
        k = np.convolve(k, [1.0, 1.0])
    for _ in range(order):
        k = np.convolve(k, [-1.0, 1.0])
    return k
