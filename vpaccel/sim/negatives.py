"""Frames with no corridor in them: the negatives of the calibrated confidence.

A drone that steers by :attr:`vpaccel.Detection.confidence` also looks at blank and
textured walls, the floor, the sky, foliage, a person close up. On such a frame the right
answer is no vanishing point, or one with a confidence near 0. :func:`negative_frame` draws
one such frame, deterministically from a seed, in one of :data:`NEGATIVE_KINDS`:

``gaussian-noise``
    A grey level plus Gaussian noise, sigma 3 to 80 (a dark frame at high gain, a snowy
    screen).
``uniform-noise``
    Uniform noise over a random range of grey levels.
``blurred-noise``
    Gaussian noise low-passed at 1 to 12 px: band-limited texture (carpet, gravel, plaster).
``fractal``
    1/f^beta noise, beta 1 to 2.5, from the FFT of white noise: clouds, foliage, terrain.
``wall``
    A flat, linearly or radially shaded wall with sensor noise (sigma 0.5 to 6).
``line-clutter``
    3 to 60 straight segments of random position, length, direction and grey level on a
    noisy background: lines that converge nowhere except by chance.
``grid``
    A checkerboard, a grid of lines or stripes seen frontally (tiles, a fence, a shelf), at
    any rotation: parallel lines, whose vanishing points lie at infinity.
``shapes``
    Filled ellipses and polygons of random grey (a person, furniture, a hand close up).

Each frame is also, with probability 0.4, JPEG'd at quality 25 to 90 (``jpeg`` in its
tags). The same ``(seed, index)`` always gives the same frame (NumPy's ``default_rng``;
OpenCV's drawing and JPEG codec are deterministic).

>>> from vpaccel.sim.negatives import negative_frame
>>> f = negative_frame(7, 3, shape=(36, 64))
>>> f.kind, f.image.shape, f.image.dtype
('fractal', (36, 64, 3), dtype('uint8'))
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._checks import check_int

__all__ = ["NEGATIVE_KINDS", "NegativeFrame", "negative_frame", "negative_frames"]

#: The kinds of negative frame, in the order ``negative_frames`` cycles through them.
NEGATIVE_KINDS = ("gaussian-noise", "uniform-noise", "blurred-noise", "fractal", "wall", "line-clutter", "grid",
                  "shapes")


class NegativeFrame(NamedTuple):
    """A frame without a corridor: ``image`` (H, W, 3) uint8 BGR; ``kind`` one of
    :data:`NEGATIVE_KINDS`; ``tags`` what was drawn (``"jpeg"`` when it was JPEG'd);
    ``id`` ``"neg-<seed>-<index>-<kind>"``."""

    id: str
    kind: str
    image: np.ndarray
    tags: tuple


def _u8(img: np.ndarray) -> np.ndarray:
    g = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.repeat(g[..., None], 3, axis=2) if g.ndim == 2 else g


def _gaussian_noise(rng, h, w):
    return rng.uniform(40, 215) + rng.choice([3.0, 8.0, 20.0, 40.0, 80.0]) * rng.standard_normal((h, w))


def _uniform_noise(rng, h, w):
    lo = rng.uniform(0, 200)
    return rng.uniform(lo, rng.uniform(lo + 20, 255), (h, w))


def _blurred_noise(rng, h, w):
    import cv2

    n = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), float(rng.uniform(1.0, 12.0)))
    return rng.uniform(60, 190) + n * (rng.uniform(8, 60) / (n.std() + 1e-9))


def _fractal(rng, h, w):
    beta = rng.uniform(1.0, 2.5)
    fy, fx = np.fft.fftfreq(h)[:, None], np.fft.rfftfreq(w)[None, :]
    f = np.hypot(fx, fy)
    f[0, 0] = 1.0
    spec = np.fft.rfft2(rng.standard_normal((h, w))) / f ** (beta / 2)  # power ~ 1/f^beta
    spec[0, 0] = 0.0
    n = np.fft.irfft2(spec, s=(h, w))
    return rng.uniform(60, 190) + n * (rng.uniform(15, 60) / (n.std() + 1e-12))


def _wall(rng, h, w):
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    base = rng.uniform(30, 225)
    form = rng.integers(0, 3)
    if form == 1:  # a linear gradient (light from one side)
        a = rng.uniform(0, 2 * math.pi)
        base = base + rng.uniform(-80, 80) * ((x * math.cos(a) + y * math.sin(a)) / math.hypot(h, w))
    elif form == 2:  # a lamp's pool of light
        cx, cy, r = rng.uniform(0, w), rng.uniform(0, h), rng.uniform(0.2, 1.0) * math.hypot(h, w)
        base = base + rng.uniform(-60, 60) * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (r * r))
    return base + rng.uniform(0.5, 6.0) * rng.standard_normal((h, w))


def _line_clutter(rng, h, w):
    import cv2

    img = _u8(rng.uniform(30, 225) + rng.uniform(0.5, 5.0) * rng.standard_normal((h, w)))
    for _ in range(int(rng.integers(3, 61))):
        x, y, n, a = rng.uniform(0, w), rng.uniform(0, h), rng.uniform(10, 0.6 * w), rng.uniform(0, math.pi)
        g = int(rng.integers(0, 256))
        cv2.line(img, (int(x), int(y)), (int(x + n * math.cos(a)), int(y + n * math.sin(a))), (g, g, g),
                 int(rng.integers(1, 4)), cv2.LINE_AA)
    return img


def _grid(rng, h, w):
    import cv2

    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    a = rng.choice([0.0, rng.uniform(-math.pi / 4, math.pi / 4)])
    u, v = x * math.cos(a) + y * math.sin(a), -x * math.sin(a) + y * math.cos(a)
    p = rng.uniform(8, 0.3 * w)
    lo, hi = sorted(rng.uniform(20, 235, 2))
    form = rng.integers(0, 3)
    if form == 0:  # a checkerboard
        on = (np.floor(u / p) + np.floor(v / p)) % 2 == 1
    elif form == 1:  # a grid of thin lines
        t = rng.uniform(1, 4)
        on = ((u % p) < t) | ((v % p) < t)
    else:  # stripes
        on = (u % p) < rng.uniform(0.2, 0.8) * p
    img = np.where(on, hi, lo) + rng.uniform(0.5, 4.0) * rng.standard_normal((h, w))
    return cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.3, 1.5)))


def _shapes(rng, h, w):
    import cv2

    img = _u8(rng.uniform(30, 225) + rng.uniform(0.5, 5.0) * rng.standard_normal((h, w)))
    for _ in range(int(rng.integers(1, 7))):
        g = int(rng.integers(0, 256))
        c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        if rng.random() < 0.5:
            axes = (int(rng.uniform(0.05, 0.4) * w), int(rng.uniform(0.05, 0.6) * h))
            cv2.ellipse(img, c, axes, float(rng.uniform(0, 180)), 0, 360, (g, g, g), -1, cv2.LINE_AA)
        else:
            k = int(rng.integers(3, 8))
            ang = np.sort(rng.uniform(0, 2 * math.pi, k))
            r = rng.uniform(0.05, 0.4, k) * w
            pts = np.column_stack([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)]).astype(np.int32)
            cv2.fillPoly(img, [pts], (g, g, g), cv2.LINE_AA)
    return img


_DRAW = {"gaussian-noise": _gaussian_noise, "uniform-noise": _uniform_noise, "blurred-noise": _blurred_noise,
         "fractal": _fractal, "wall": _wall, "line-clutter": _line_clutter, "grid": _grid, "shapes": _shapes}


def negative_frame(seed: int, index: int, *, shape: tuple = (324, 576), kind: str | None = None) -> NegativeFrame:
    """Negative frame ``index`` of ``seed``: of kind ``NEGATIVE_KINDS[index % 8]`` (or
    ``kind``), ``shape`` (height, width), drawn from ``numpy.random.default_rng((seed,
    index))`` and JPEG'd with probability 0.4."""
    from .._checks import check_choice
    from .effects import jpeg_roundtrip

    seed, index = check_int(seed, "seed", lo=0), check_int(index, "index", lo=0)
    if not (isinstance(shape, tuple) and len(shape) == 2):
        raise ValueError(f"`shape` must be (height, width); got {shape!r}")
    h, w = check_int(shape[0], "shape[0]", lo=8), check_int(shape[1], "shape[1]", lo=8)
    kind = NEGATIVE_KINDS[index % len(NEGATIVE_KINDS)] if kind is None else check_choice(kind, "kind", NEGATIVE_KINDS)
    rng = np.random.default_rng((seed, index))
    img = _u8(_DRAW[kind](rng, h, w))
    tags = (kind,)
    if rng.random() < 0.4:
        img = jpeg_roundtrip(np.ascontiguousarray(img), int(rng.integers(25, 91)))
        tags += ("jpeg",)
    return NegativeFrame(f"neg-{seed}-{index}-{kind}", kind, img, tags)


def negative_frames(n: int, seed: int, *, shape: tuple = (324, 576)) -> list[NegativeFrame]:
    """``n`` negative frames of ``seed`` (indices 0 to n - 1: every kind in turn)."""
    return [negative_frame(seed, i, shape=shape) for i in range(check_int(n, "n", lo=0, hi=100_000))]
