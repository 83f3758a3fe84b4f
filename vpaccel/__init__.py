"""vpaccel: vanishing-point detection for corridor flight, on NVIDIA Warp (CPU and CUDA).

>>> import vpaccel
>>> vpaccel.to_gray  # doctest: +ELLIPSIS
<function to_gray at ...>
"""

# A source checkout maps its top-level kernels/ folder to vpaccel.kernels as an install does.
from ._layout import install as _install_layout  # noqa: E402

_install_layout(__path__[0])
del _install_layout

import importlib
from typing import TYPE_CHECKING

#: Where each public name lives. Nothing is imported until it is first used, so that
#: ``import vpaccel`` imports neither Warp nor OpenCV (a command line answers at once, and
#: a machine without a GPU prints nothing); the Warp kernels load with the first op that
#: needs them.
_EXPORTS = {
    "camera": ("Camera", "Pose"),
    "detector": ("Detection", "Detector", "detect"),
    "devices": ("DeviceError", "cuda_devices", "default_device", "resolve_device"),
    "hough": ("DualGeometry", "DualVotes", "EdgePoints", "Lines", "Peaks", "PolarGeometry", "PolarVotes",
              "compact_edges", "dual_geometry", "hough_dual", "hough_lines", "hough_peaks", "hough_polar",
              "lines_from_peaks", "polar_geometry", "refine_lines"),
    "segments": ("SUBPIXEL_STEPS", "Segments", "line_segments"),
    "vp": ("VPEstimate", "segments_to_lines", "vp_robust", "vp_thesis"),
    "track": ("VPTracker", "TrackUpdate"),
    "geometry": ("CorridorPose", "corridor_pose", "calibrate_vp_offset", "VPOffsetCalibration"),
    "control": ("Command", "ARDRONE2_LIMITS", "ThesisController", "PositionController", "LinearModel", "identify"),
    "imgproc": ("direction", "filter2d", "gaussian_blur", "magnitude", "median_blur", "nms_edges",
                "otsu_threshold", "resize", "scale_abs_u8", "sep_filter2d", "sobel", "thesis_edges",
                "threshold", "to_gray"),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

if TYPE_CHECKING:  # for type checkers and IDEs: the eager form of the table above
    from .camera import Camera, Pose  # noqa: F401
    from .detector import Detection, Detector, detect  # noqa: F401
    from .devices import DeviceError, cuda_devices, default_device, resolve_device  # noqa: F401


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'vpaccel' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


__version__ = "0.1.0"

__all__ = [name for names in _EXPORTS.values() for name in names]
