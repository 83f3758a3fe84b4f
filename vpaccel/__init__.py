"""vpaccel: vanishing-point detection for corridor flight, on NVIDIA Warp (CPU and CUDA).

>>> import vpaccel
>>> vpaccel.to_gray  # doctest: +ELLIPSIS
<function to_gray at ...>
"""

# A source checkout maps its top-level kernels/ folder to vpaccel.kernels as an install does.
from ._layout import install as _install_layout  # noqa: E402

_install_layout(__path__[0])
del _install_layout

from .camera import Camera, Pose
from .detect import Detection, Detector, detect
from .devices import DeviceError, cuda_devices, default_device, resolve_device
from .hough import (
    DualGeometry,
    DualVotes,
    EdgePoints,
    Lines,
    Peaks,
    PolarGeometry,
    PolarVotes,
    compact_edges,
    dual_geometry,
    hough_dual,
    hough_lines,
    hough_peaks,
    hough_polar,
    lines_from_peaks,
    polar_geometry,
    refine_lines,
)
from .segments import SUBPIXEL_STEPS, Segments, line_segments
from .vp import VPEstimate, segments_to_lines, vp_robust, vp_thesis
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
    "DualGeometry",
    "DualVotes",
    "EdgePoints",
    "Lines",
    "Peaks",
    "PolarGeometry",
    "PolarVotes",
    "compact_edges",
    "dual_geometry",
    "hough_dual",
    "hough_lines",
    "hough_peaks",
    "hough_polar",
    "lines_from_peaks",
    "polar_geometry",
    "refine_lines",
    "SUBPIXEL_STEPS",
    "Segments",
    "line_segments",
    "VPEstimate",
    "segments_to_lines",
    "vp_robust",
    "vp_thesis",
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
