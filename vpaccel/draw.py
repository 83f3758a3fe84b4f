"""Overlays: a Detection (and optionally the ground truth) drawn on a frame (OpenCV, host)."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

__all__ = ["line_endpoints", "draw_detection"]


def line_endpoints(line, width: int, height: int):
    """The two points where ``a x + b y + c = 0`` crosses the image border, or None."""
    a, b, c = (float(v) for v in line)
    pts = []
    if abs(b) > 1e-12:
        for x in (0.0, width - 1.0):
            y = -(a * x + c) / b
            if 0 <= y <= height - 1:
                pts.append((x, y))
    if abs(a) > 1e-12:
        for y in (0.0, height - 1.0):
            x = -(b * y + c) / a
            if 0 <= x <= width - 1:
                pts.append((x, y))
    if len(pts) < 2:
        return None
    pts.sort()
    return pts[0], pts[-1]


def _pt(p) -> tuple[int, int]:
    return int(round(p[0])), int(round(p[1]))


def draw_detection(image: np.ndarray, detection: Any, *, truth_vp=None, truth_lines=None) -> np.ndarray:
    """A BGR copy of ``image`` with the lines (green inliers, red others), the VP (yellow)
    and, when given, the true VP (blue ring) and true lines (blue)."""
    out = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    h, w = out.shape[:2]
    for line in () if truth_lines is None else truth_lines:
        ends = line_endpoints(line, w, h)
        if ends:
            cv2.line(out, _pt(ends[0]), _pt(ends[1]), (255, 128, 0), 1, cv2.LINE_AA)
    for line, ok in zip(detection.lines, detection.inliers):
        ends = line_endpoints(line, w, h)
        if ends:
            cv2.line(out, _pt(ends[0]), _pt(ends[1]), (0, 200, 0) if ok else (0, 0, 255), 1, cv2.LINE_AA)
    if truth_vp is not None and np.all(np.isfinite(truth_vp)):
        cv2.circle(out, _pt(truth_vp), 7, (255, 128, 0), 2, cv2.LINE_AA)
    if detection.vp is not None:
        cv2.drawMarker(out, _pt(detection.vp), (0, 255, 255), cv2.MARKER_CROSS, 14, 2, cv2.LINE_AA)
    return out
