"""vpaccel: vanishing-point detection for corridor flight, on NVIDIA Warp (CPU and CUDA).

>>> import vpaccel
>>> vpaccel.to_gray  # doctest: +ELLIPSIS
<function to_gray at ...>
"""

from .camera import Camera, Pose
from .detect import Detection, Detector, detect
from .devices import DeviceError, cuda_devices, default_device, resolve_device
from .imgproc import (
    direction,
    filter2d,
    gaussian_blur,
    magnitude,
    median_blur,
    nms_edges,
    otsu_threshold,
    resize,
    scale_abs_u8,
    sep_filter2d,
    sobel,
    thesis_edges,
    threshold,
    to_gray,
)

__version__ = "0.1.0"

__all__ = [
    "Camera",
    "Pose",
    "Detection",
    "Detector",
    "detect",
    "DeviceError",
    "cuda_devices",
    "default_device",
    "resolve_device",
    "direction",
    "filter2d",
    "gaussian_blur",
    "magnitude",
    "median_blur",
    "nms_edges",
    "otsu_threshold",
    "resize",
    "scale_abs_u8",
    "sep_filter2d",
    "sobel",
    "thesis_edges",
    "threshold",
    "to_gray",
]
