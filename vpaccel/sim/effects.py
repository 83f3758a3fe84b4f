"""Imaging effects of a rendered frame: exposure and gain, vignetting, sensor noise,
defocus and motion blur, glare of over-exposed lights, JPEG compression.

The renderer (:mod:`vpaccel.sim.render`) applies them in a camera's order:

1. optics on linear radiance (Warp kernels, on the render device): motion blur (a centred
   line, so edges are smeared but not shifted), defocus (Gaussian), then glare (``bloom``:
   the part of each channel above ``bloom_threshold`` blurred and added back, so saturated
   light panels bleed into their surroundings);
2. the sensor, in the same launch as the pixel write: ``exposure`` (a linear factor, the
   thesis's illumination problem: a brighter or darker frame of the same scene), the tone
   curve ``v ** (1 / gamma)``, the digital ``gain``, additive Gaussian ``noise_sigma`` in
   grey levels (seeded, the same on CPU and CUDA), rounding and clipping to uint8;
3. ``jpeg_quality``: a JPEG round trip with OpenCV on the host.

Without motion blur, defocus and bloom the whole frame is one kernel launch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import cv2
import numpy as np

from .._checks import check_int, check_number

__all__ = ["Effects", "gaussian_weights", "jpeg_roundtrip"]


@dataclass(frozen=True)
class Effects:
    """Imaging effects, each off at its default.

    Parameters
    ----------
    exposure : float
        Linear factor on scene radiance before the tone curve (``> 0``); 2 is one stop
        brighter. Values over ~1.5 saturate walls; light panels saturate already at 1.
    gain : float
        Factor on the encoded 0..255 values (``>= 0``), applied after the tone curve: with
        ``gamma=1`` and no saturation, ``gain=2`` doubles every grey level.
    gamma : float
        Tone curve exponent; output ``= 255 * gain * radiance ** (1 / gamma)``.
    vignette : float
        Radial darkening ``1 / (1 + vignette * r^2)``, ``r`` the normalised image radius.
    noise_sigma : float
        Standard deviation of additive Gaussian sensor noise, grey levels, per channel.
    noise_seed : int
        Seed of the noise (a frame index is a good one).
    defocus_sigma : float
        Gaussian defocus blur, pixels (0: off).
    motion_length, motion_angle : float
        Motion blur: the length in pixels of a centred straight smear, and its direction
        in degrees (0 along +x, 90 along +y, image coordinates).
    bloom, bloom_threshold, bloom_sigma : float
        Glare of over-exposed light: ``bloom`` times the Gaussian blur (``bloom_sigma``
        pixels) of the radiance above ``bloom_threshold`` is added back.
    jpeg_quality : int or None
        JPEG round trip at this quality (1..100); None: off.
    """

    exposure: float = 1.0
    gain: float = 1.0
    gamma: float = 2.2
    vignette: float = 0.0
    noise_sigma: float = 0.0
    noise_seed: int = 0
    defocus_sigma: float = 0.0
    motion_length: float = 0.0
    motion_angle: float = 0.0
    bloom: float = 0.0
    bloom_threshold: float = 1.0
    bloom_sigma: float = 8.0
    jpeg_quality: int | None = None

    def __post_init__(self):
        positive = {"exposure": 1e-6, "gamma": 1e-3, "bloom_sigma": 0.1}
        for f in fields(self):
            name = f.name
            v = getattr(self, name)
            if name == "jpeg_quality":
                if v is not None:
                    object.__setattr__(self, name, check_int(v, name, lo=1, hi=100))
                continue
            if name == "noise_seed":
                object.__setattr__(self, name, check_int(v, name, lo=0, hi=2**31 - 1))
                continue
            if name == "motion_angle":
                object.__setattr__(self, name, check_number(v, name))
                continue
            lo = positive.get(name, 0.0)
            x = check_number(v, name, lo=0.0)
            if x < lo:
                raise ValueError(f"`{name}` must be > 0; got {x}")
            object.__setattr__(self, name, x)
        if self.defocus_sigma > 50 or self.bloom_sigma > 100 or self.motion_length > 500:
            raise ValueError(
                "`defocus_sigma` <= 50, `bloom_sigma` <= 100 and `motion_length` <= 500 pixels; got "
                f"{self.defocus_sigma}, {self.bloom_sigma}, {self.motion_length}"
            )

    def replace(self, **changes) -> "Effects":
        return replace(self, **changes)

    @classmethod
    def ardrone2(cls, noise_seed: int = 0) -> "Effects":
        """A plausible look of the AR.Drone 2.0 video stream: slight softness, mild
        vignetting, sensor noise and compression. Chosen by eye, not fitted to real
        footage."""
        return cls(vignette=0.25, noise_sigma=2.5, noise_seed=noise_seed, defocus_sigma=0.6, jpeg_quality=75)

    @property
    def optical(self) -> bool:
        """True when a blur or glare stage runs (the frame then takes several launches)."""
        return self.defocus_sigma > 0 or self.motion_length > 0 or self.bloom > 0

    @property
    def motion_vector(self) -> tuple[float, float]:
        a = math.radians(self.motion_angle)
        return self.motion_length * math.cos(a), self.motion_length * math.sin(a)


def gaussian_weights(sigma: float) -> np.ndarray:
    """Normalised 1-D Gaussian taps, radius ``ceil(3 sigma)``, float32."""
    sigma = check_number(sigma, "sigma", lo=0.0, hi=1000.0)  # px: 6001 taps; more is no blur but a hang
    r = max(1, int(math.ceil(3.0 * sigma)))
    x = np.arange(-r, r + 1, dtype=np.float64)
    w = np.exp(-0.5 * (x / max(sigma, 1e-6)) ** 2)
    return (w / w.sum()).astype(np.float32)


def jpeg_roundtrip(image: np.ndarray, quality: int) -> np.ndarray:
    """Encode a BGR uint8 image as JPEG at ``quality`` with OpenCV and decode it."""
    q = check_int(quality, "quality", lo=1, hi=100)
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise TypeError(f"`image` must be an HxWx3 uint8 numpy array; got {type(image).__name__} "
                        f"{getattr(image, 'shape', None)} {getattr(image, 'dtype', None)}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"`image` must not be empty; got shape {image.shape}")
    ok, buf = cv2.imencode(".jpg", image, [int(cv2.IMWRITE_JPEG_QUALITY), q])
    if not ok:  # pragma: no cover (OpenCV always encodes a valid uint8 image)
        raise RuntimeError("cv2.imencode failed")
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)


def _check_effects(effects: Any, name: str = "effects") -> Effects:
    if effects is None:
        return Effects()
    if not isinstance(effects, Effects):
        raise TypeError(f"`{name}` must be None or a vpaccel.sim.Effects; got {type(effects).__name__}")
    return effects
