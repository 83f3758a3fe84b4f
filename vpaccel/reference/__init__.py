"""OpenCV/numpy twins of vpaccel's Warp ops: the same names, signatures and outputs.

Each family lives in its own module (``imgproc`` here); this package re-exports them so
that ``vpaccel.reference.<op>`` mirrors ``vpaccel.<op>``.
"""

from .hough import *  # noqa: F401,F403
from .hough import __all__ as _hough_all
from .imgproc import *  # noqa: F401,F403  (re-export; each module defines __all__)
from .imgproc import __all__ as _imgproc_all

from .segments import line_segments
from .thesis import ThesisResult, thesis_direction_image, thesis_pipeline

__all__ = list(_imgproc_all) + list(_hough_all) + [
    "line_segments", "ThesisResult", "thesis_direction_image", "thesis_pipeline"]
