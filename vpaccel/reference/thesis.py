"""The thesis's vision pipeline exactly as written, on OpenCV: the baseline to beat.

``thesis_pipeline`` follows Appendix B ``HoughDetect`` (and ``intersection_library``) of
the thesis step by step, with the same OpenCV calls and the same numpy arithmetic, but
written anew for Python 3 (the listing is Python 2; where Python 2 semantics matter, they are
kept on purpose and said so):

1. resize to ``width = int(W * r)`` with ``cv2.INTER_AREA`` (``imutils.resize``: the height
   is ``int(H * width / W)``);
2. ``cv2.cvtColor(BGR2GRAY)``, ``cv2.medianBlur(7)``, ``cv2.GaussianBlur((9, 9), 0)``;
3. ``cv2.Sobel`` float64, dy and dx, each ``|g| / max|g| * 255`` cast to uint8;
4. the direction image ``arctan2(|gy|8u, |gx|8u)``, set to ``-pi`` where ``|gy|8u < 10``,
   mapped to uint8 ``((deg + 180) / 360) * 255``: its non-zero pixels are the edges
   (``|gy|8u >= 10``);
5. ``cv2.HoughLinesP(rho=1, theta=pi/180, threshold=250, minLineLength=int(100 r),
   maxLineGap=2)``;
6. the thesis's VP rule, :func:`vpaccel.vp.vp_thesis` with ``arithmetic="python2"``:
   keep ``0.2 < |atan2(y2 - y1, x2 - x1)| < 1.3`` and length > 20, extend to
   ``x1 +- 1000``, intersect consecutive lines, keep ``x >= 0, y >= 0``, medians.

The VP comes out in the resized image's integer pixels (as in the thesis) and is mapped
back to the input image's pixels (pixel centres at integers: ``x_in = (x_r + 0.5) W /
w_r - 0.5``).

On ``hough_call``: the listing calls ``cv2.HoughLinesP(img, 1, pi/180, 250, minLineLength,
maxLineGap)`` *positionally*, and the fifth positional parameter of ``HoughLinesP`` is the
output array ``lines``, not ``minLineLength``: what OpenCV actually ran was
``minLineLength=2, maxLineGap=0``. ``hough_call="keywords"`` (the default) runs what the
thesis meant and describes (minimum length ``100 r``, gap 2); ``hough_call="positional"``
runs what its code did.

References
----------
Thesis (``shared/seed/thesis.txt``), chapter 3 and Appendix B (``HoughDetect_May13``,
``intersection_library``); ``shared/seed/THESIS-NOTES.md`` section 1.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from .._checks import check_choice, check_number
from .._checks import check_image as _check_image
from ..vp import VPEstimate, vp_thesis

#: numpy only: a Warp array is refused by name
check_image = functools.partial(_check_image, warp=False)

__all__ = ["ThesisResult", "thesis_pipeline", "thesis_direction_image"]


@dataclass(frozen=True)
class ThesisResult:
    """What :func:`thesis_pipeline` found.

    Attributes
    ----------
    vp : (float, float) or None
        The VP in input-image pixels (None when no intersection was kept; the thesis then
        falls back to its EKF state).
    vp_resized : (int, int) or None
        The VP in the resized image's pixels, as the thesis computes it.
    segments : (N, 4) float64
        All ``HoughLinesP`` segments, in input-image pixels.
    segments_resized : (N, 4) int32
        The same in the resized image, as OpenCV returned them.
    kept : (N,) bool
        Segments that passed the angle and length filter.
    estimate : VPEstimate
        The VP rule's result (resized coordinates).
    size : (int, int)
        The resized (width, height).
    """

    vp: tuple | None
    vp_resized: tuple | None
    segments: np.ndarray
    segments_resized: np.ndarray
    kept: np.ndarray
    estimate: VPEstimate
    size: tuple


def _resize_width(img: np.ndarray, width: int) -> np.ndarray:
    """``imutils.resize(img, width=width)``: aspect kept, height truncated, INTER_AREA."""
    h, w = img.shape[:2]
    height = int(h * (width / float(w)))
    if width < 1 or height < 1:
        raise ValueError(f"`r` makes the image empty: {w}x{h} -> {width}x{height}")
    return cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)


def thesis_direction_image(gray: np.ndarray) -> np.ndarray:
    """Steps 2 (blurs) to 4 on a uint8 gray image: the uint8 direction image fed to Hough.

    Returns all zeros when the image has no vertical gradient at all (the listing would
    divide 0 by 0 there).
    """
    g = cv2.medianBlur(gray, 7)
    g = cv2.GaussianBlur(g, (9, 9), 0)
    sy = np.absolute(cv2.Sobel(g, cv2.CV_64F, 0, 1, ksize=3))
    sx = np.absolute(cv2.Sobel(g, cv2.CV_64F, 1, 0, ksize=3))
    my, mx = sy.max(), sx.max()
    if my == 0:
        return np.zeros(gray.shape, np.uint8)
    sy8 = np.uint8(sy / my * 255)
    sx8 = np.uint8(sx / mx * 255) if mx > 0 else np.zeros(gray.shape, np.uint8)
    # numpy promotes uint8 inputs of arctan2 to float16, in Python 2's numpy as in today's;
    # the result is the same edge set (|gy|8u >= 10) either way, kept as written
    directions = np.arctan2(sy8, sx8)
    y_thr = sy8.copy()
    y_thr[y_thr > 30] = 255  # the listing's "fine tuning": changes nothing below 10
    directions[y_thr < 10] = -np.pi
    normalized = ((directions * 180 / np.pi) + 180) / 360
    return np.uint8(normalized * 255)


def thesis_pipeline(
    frame_bgr: Any,
    *,
    r: float = 1.0,
    threshold: int = 250,
    min_line_length: int | None = None,
    max_line_gap: int = 2,
    hough_call: str = "keywords",
    arithmetic: str = "python2",
) -> ThesisResult:
    """The thesis's VP measurement of one frame, exactly as written, on OpenCV.

    Parameters
    ----------
    frame_bgr : (H, W, 3) uint8 BGR, or (H, W) uint8 gray
    r : float
        The thesis's resolution factor (``width = int(W r)``); 1 keeps the size.
    threshold, min_line_length, max_line_gap : int
        ``HoughLinesP`` parameters; defaults are the thesis's: 250, ``int(100 r)``, 2.
    hough_call : {"keywords", "positional"}
        ``"keywords"``: the parameters above (what the thesis means). ``"positional"``: what
        the listing's positional call really passes (``minLineLength=max_line_gap``,
        ``maxLineGap=0``); see the module notes.
    arithmetic : {"python2", "float"}
        The VP rule's arithmetic (see :func:`vpaccel.vp.vp_thesis`).

    Returns
    -------
    ThesisResult

    Notes
    -----
    The VP is integer-valued in the resized image (``int()`` of the medians: thesis
    chapter 3 and Appendix B, ``HoughDetect_May13``), scaled back to the input's pixels.

    Examples
    --------
    >>> import numpy as np, cv2
    >>> img = np.zeros((360, 640, 3), np.uint8)
    >>> for x in (0, 160, 480, 639):
    ...     _ = cv2.line(img, (x, 359), (320, 120), (255, 255, 255), 3)
    >>> res = thesis_pipeline(img)
    >>> res.vp is not None and abs(res.vp[0] - 320) < 10 and abs(res.vp[1] - 120) < 10
    True
    """
    info = check_image(frame_bgr, "frame_bgr", dtypes=(np.uint8,), channels=(1, 3))
    r = check_number(r, "r")
    if not 0 < r <= 8:
        raise ValueError(f"`r` must be in (0, 8]; got {r}")
    call = check_choice(hough_call, "hough_call", ("keywords", "positional"))
    W, H = info.w, info.h
    img = _resize_width(frame_bgr, int(W * r))
    h_r, w_r = img.shape[:2]
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
    edges = thesis_direction_image(gray)

    mll = int(100 * r) if min_line_length is None else int(min_line_length)
    if call == "keywords":
        segs = cv2.HoughLinesP(edges, 1, np.pi / 180, int(threshold), minLineLength=mll,
                               maxLineGap=int(max_line_gap))
    else:
        segs = cv2.HoughLinesP(edges, 1, np.pi / 180, int(threshold), minLineLength=int(max_line_gap),
                               maxLineGap=0)
    # OpenCV 4 gives (N, 1, 4), OpenCV 5 (N, 4), no line None
    segs = np.zeros((0, 4), np.int32) if segs is None else np.asarray(segs).reshape(-1, 4)

    sx, sy = W / float(w_r), H / float(h_r)
    scale = np.array([sx, sy, sx, sy])
    seg_in = (segs.astype(np.float64) + 0.5) * scale - 0.5
    est = vp_thesis(segs, arithmetic=arithmetic) if len(segs) else VPEstimate(
        None, None, np.zeros(0, bool), 0.0, method="thesis")
    if est.vp is None:
        vp = vp_r = None
    else:
        vp_r = (int(est.vp[0]), int(est.vp[1])) if arithmetic == "python2" else est.vp
        vp = ((est.vp[0] + 0.5) * sx - 0.5, (est.vp[1] + 0.5) * sy - 0.5)
    return ThesisResult(vp, vp_r, seg_in, segs.astype(np.int32), est.inliers, est, (w_r, h_r))
