"""Overlays: a Detection drawn on its frame (OpenCV, host).

:func:`draw_detection` draws the fitted segments (green: inliers of the VP, red: the
others; presets without segments draw their lines clipped to the frame), the VP as a
cross inside its uncertainty ellipse (2 sigma, from :func:`vpaccel.confidence.vp_quality`;
an arrow at the border when it lies outside the frame),
optionally the ground truth (blue), and a legend: VP, confidence, sigma, frame time and
detection time.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._checks import check_flag, check_int, check_number, check_point, check_sigma, check_text, describe, real_array

__all__ = ["line_endpoints", "draw_detection", "draw_legend", "legend_lines"]

# BGR
GREEN, RED, YELLOW, BLUE, WHITE = (0, 200, 0), (0, 0, 255), (0, 255, 255), (255, 128, 0), (255, 255, 255)


def line_endpoints(line, width: int, height: int):
    """The two points where ``a x + b y + c = 0`` crosses the image border, or None."""
    a, b, c = (float(v) for v in real_array(line, "line", shape=((3,),), what="a line (a, b, c)"))
    width, height = check_int(width, "width", lo=1, hi=2**31), check_int(height, "height", lo=1, hi=2**31)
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
    big = 1 << 20  # cv2's drawing takes int32 coordinates; far points are clipped by it anyway
    return int(round(min(max(p[0], -big), big))), int(round(min(max(p[1], -big), big)))


def _check_canvas(image: Any, name: str) -> np.ndarray:
    """A drawable uint8 image: (H, W) or (H, W, 1|3|4), not empty."""
    want = f"`{name}` must be an (H, W) or (H, W, 1|3|4) uint8 numpy array"
    if not isinstance(image, np.ndarray):
        raise TypeError(f"{want}; got {describe(image)}")
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (1, 3, 4)) or 0 in image.shape:
        raise ValueError(f"{want}; got shape {image.shape}")
    if image.dtype != np.uint8:
        raise TypeError(f"{want}; got dtype {image.dtype}")
    return image


def _check_detection(detection: Any) -> None:
    """What drawing reads of a Detection: a VP (None or finite), lines and their flags."""
    if not all(hasattr(detection, a) for a in ("vp", "lines", "votes", "inliers", "confidence")):
        raise TypeError(f"`detection` must be a Detection (vp, lines, votes, inliers, confidence); got {describe(detection)}")
    if detection.vp is not None:
        check_point(detection.vp, "detection.vp")
    lines = real_array(detection.lines, "detection.lines", shape=((None, 3),))
    if np.shape(detection.inliers) != (len(lines),):
        raise ValueError(f"`detection.inliers` must be ({len(lines)},), one flag per line; got shape "
                         f"{np.shape(detection.inliers)}")
    check_number(detection.confidence, "detection.confidence", lo=0.0, hi=1.0)
    segs = getattr(detection, "segments", None)
    if segs is not None:
        ends = getattr(segs, "endpoints", None)
        if ends is None:
            raise TypeError(f"`detection.segments` must be None or a vpaccel Segments (endpoints); got {describe(segs)}")
        real_array(ends, "detection.segments.endpoints", shape=((None, 4),))


def _as_bgr(image: np.ndarray) -> np.ndarray:
    import cv2

    img = _check_canvas(image, "image")
    if img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 1):
        return cv2.cvtColor(np.ascontiguousarray(img.reshape(img.shape[:2])), cv2.COLOR_GRAY2BGR)
    if img.shape[2] == 4:
        return cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_BGRA2BGR)
    return np.ascontiguousarray(img).copy()


def _draw_lines(out, detection, thick: int) -> None:
    import cv2

    h, w = out.shape[:2]
    inl = np.asarray(detection.inliers, bool)
    segs = getattr(detection, "segments", None)
    if segs is not None and len(segs.endpoints) == len(inl):
        for (x1, y1, x2, y2), ok in zip(segs.endpoints, inl):
            cv2.line(out, _pt((x1, y1)), _pt((x2, y2)), GREEN if ok else RED, thick, cv2.LINE_AA)
        return
    for line, ok in zip(detection.lines, inl):
        ends = line_endpoints(line, w, h)
        if ends:
            cv2.line(out, _pt(ends[0]), _pt(ends[1]), GREEN if ok else RED, 1, cv2.LINE_AA)


def _draw_vp(out, vp, cov, thick: int) -> None:
    import cv2

    h, w = out.shape[:2]
    if not (0 <= vp[0] < w and 0 <= vp[1] < h):  # outside: an arrow at the border points to it
        c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
        d = np.array(vp, np.float64) - c
        t = min((c[0] - 6) / max(abs(d[0]), 1e-9), (c[1] - 6) / max(abs(d[1]), 1e-9))
        tip = c + d * t
        tail = tip - d / np.linalg.norm(d) * max(20, min(h, w) // 8)
        cv2.arrowedLine(out, _pt(tail), _pt(tip), YELLOW, thick + 1, cv2.LINE_AA, tipLength=0.35)
        return

    if cov is not None and np.all(np.isfinite(cov)):
        ev, evec = np.linalg.eigh(np.asarray(cov, np.float64))
        ax = [max(1, int(round(2.0 * math.sqrt(max(e, 0.0))))) for e in ev]  # 2 sigma
        if max(ax) < 4 * max(out.shape):
            ang = math.degrees(math.atan2(evec[1, 0], evec[0, 0]))
            cv2.ellipse(out, _pt(vp), (ax[0], ax[1]), ang, 0, 360, YELLOW, 1, cv2.LINE_AA)
    cv2.drawMarker(out, _pt(vp), YELLOW, cv2.MARKER_CROSS, 10 + 4 * thick, thick + 1, cv2.LINE_AA)


def draw_legend(out: np.ndarray, lines: list[str], *, avoid=None) -> np.ndarray:
    """Write ``lines`` in a darkened box (in place) in the first corner of ``out`` (top-left,
    top-right, bottom-left, bottom-right) that does not cover the point ``avoid``."""
    import cv2

    _check_canvas(out, "out")
    if not (out.flags.writeable and out.flags.c_contiguous):
        raise ValueError("`out` must be a writable C-contiguous array (the legend is drawn in place); "
                         "pass np.ascontiguousarray(out) and use what comes back")
    if not isinstance(lines, (list, tuple)) or not all(isinstance(t, str) for t in lines):
        raise TypeError(f"`lines` must be a list of str; got {describe(lines)}")
    avoid = check_point(avoid, "avoid", optional=True)
    if not lines:
        return out
    h, w = out.shape[:2]
    scale = max(0.35, min(1.0, w / 1200))
    sizes = [cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0] for t in lines]
    lh = max(s[1] for s in sizes) + int(8 * scale) + 2
    bw, bh = min(w, max(s[0] for s in sizes) + 10), min(h, lh * len(lines) + 6)
    corners = [(0, 0), (w - bw, 0), (0, h - bh), (w - bw, h - bh)]
    x0, y0 = corners[0]
    if avoid is not None:
        for cx, cy in corners:
            if not (cx - 8 <= avoid[0] <= cx + bw + 8 and cy - 8 <= avoid[1] <= cy + bh + 8):
                x0, y0 = cx, cy
                break
    sub = out[y0:y0 + bh, x0:x0 + bw]
    sub[:] = (sub * 0.35).astype(out.dtype)  # darken, so that the text reads on any background
    for i, t in enumerate(lines):
        cv2.putText(out, t, (x0 + 5, y0 + (i + 1) * lh), cv2.FONT_HERSHEY_SIMPLEX, scale, WHITE, 1, cv2.LINE_AA)
    return out


def legend_lines(detection: Any, *, time_s: float | None = None, ms: float | None = None,
                 label: str | None = None) -> list[str]:
    """The legend's text: VP and sigma, confidence, frame time, detection time."""
    _check_detection(detection)
    time_s = None if time_s is None else check_number(time_s, "time_s", finite=False)
    ms = None if ms is None else check_number(ms, "ms", finite=False)
    label = check_text(label, "label", optional=True)
    vp = detection.vp
    sig = check_sigma(getattr(detection, "sigma_px", None), "detection` `sigma_px")
    first = "no VP" if vp is None else f"VP ({vp[0]:.1f}, {vp[1]:.1f})" + (f" +-{sig:.1f} px" if sig else "")
    out = [first, f"confidence {detection.confidence:.2f} (P err<3px)"]
    timing = []
    if time_s is not None:
        timing.append(f"t {time_s:.2f} s")
    if ms is not None:
        timing.append(f"{ms:.1f} ms")
    if timing:
        out.append("  ".join(timing))
    if label:
        out.insert(0, label)
    return out


def draw_detection(image: np.ndarray, detection: Any, *, truth_vp=None, truth_lines=None,
                   time_s: float | None = None, ms: float | None = None, label: str | None = None,
                   legend: bool = True) -> np.ndarray:
    """A BGR copy of ``image`` with ``detection`` drawn on it.

    Parameters
    ----------
    image : (H, W), (H, W, 1|3|4) uint8
    detection : Detection
    truth_vp, truth_lines : optional ground truth (blue ring and lines)
    time_s : frame time in the stream (legend), ms : detection time (legend)
    label : a first legend line (e.g. the frame name); legend : draw the legend
    """
    from .confidence import vp_quality

    _check_detection(detection)
    legend = check_flag(legend, "legend")
    if truth_vp is not None:
        truth_vp = real_array(truth_vp, "truth_vp", shape=((2,),), finite=False, what="(x, y) or None")
    if truth_lines is not None:
        truth_lines = real_array(truth_lines, "truth_lines", shape=((None, 3),), what="(N, 3) lines")
    out = _as_bgr(image)
    h, w = out.shape[:2]
    thick = 1 if max(h, w) < 900 else 2
    import cv2

    for line in () if truth_lines is None else truth_lines:
        ends = line_endpoints(line, w, h)
        if ends:
            cv2.line(out, _pt(ends[0]), _pt(ends[1]), BLUE, 1, cv2.LINE_AA)
    _draw_lines(out, detection, thick)
    if truth_vp is not None and np.all(np.isfinite(truth_vp)):
        cv2.circle(out, _pt(truth_vp), 7, BLUE, 2, cv2.LINE_AA)
    if detection.vp is not None:
        cov = vp_quality(detection.vp, detection.lines, detection.votes).cov
        sig = check_sigma(getattr(detection, "sigma_px", None), "detection` `sigma_px")
        if cov is not None and sig:  # the ellipse's shape, the detection's own worst-axis sigma
            cov = cov * (sig ** 2 / max(float(np.linalg.eigvalsh(cov)[-1]), 1e-12))
        elif sig:  # no shape known: a circle of the detection's sigma
            cov = np.eye(2) * sig ** 2
        _draw_vp(out, detection.vp, cov, thick)
    if legend:
        draw_legend(out, legend_lines(detection, time_s=time_s, ms=ms, label=label), avoid=detection.vp)
    return out
