"""The thesis's pipeline as written (vpaccel.reference.thesis) and the accuracy harness.

References: OpenCV called the way the listing calls it (Appendix B ``HoughDetect``), the
analytic VP of lines drawn through a known point, and the listing's own arithmetic worked
by hand where it matters.
"""

import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

from vpaccel.reference.thesis import ThesisResult, thesis_direction_image, thesis_pipeline

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
YUD = os.path.join(ROOT, "..", "shared", "data", "yud-train")


def corridor_sketch(w=640, h=360, vp=(331, 141), thickness=2):
    """White lines on black from the image border to ``vp`` (the thesis's steepness band)."""
    img = np.zeros((h, w, 3), np.uint8)
    ends = [(0, h - 1), (150, h - 1), (470, h - 1), (w - 1, h - 1), (0, 20), (w - 1, 10)]
    for e in ends:
        cv2.line(img, e, vp, (255, 255, 255), thickness, cv2.LINE_AA)
    return img


def test_pipeline_finds_drawn_vp():
    vp = (331, 141)
    res = thesis_pipeline(corridor_sketch(vp=vp))
    assert isinstance(res, ThesisResult)
    assert res.vp is not None
    # HoughLinesP finds both borders of each line, blurred by the 7x7 median and 9x9 Gaussian;
    # the medians of consecutive intersections land within a few pixels (2 when written)
    assert abs(res.vp[0] - vp[0]) < 5 and abs(res.vp[1] - vp[1]) < 5
    assert res.kept.sum() >= 4 and len(res.segments) == len(res.kept)
    assert res.size == (640, 360)
    assert all(isinstance(t, int) for t in res.vp_resized)  # int() of the medians, as written


def test_pipeline_resolution_factor_maps_back():
    """At r = 0.5 the rule runs on a 320x180 image (minLineLength 50) and the VP is mapped
    back to input pixels: x_in = (x_r + 0.5) * 2 - 0.5."""
    vp = (331, 141)
    img = corridor_sketch(w=1280, h=720, vp=(2 * vp[0], 2 * vp[1]), thickness=4)
    res = thesis_pipeline(img, r=0.5)
    assert res.size == (640, 360)
    assert res.vp is not None
    xr, yr = res.vp_resized
    assert res.vp == ((xr + 0.5) * 2 - 0.5, (yr + 0.5) * 2 - 0.5)
    assert abs(res.vp[0] - 2 * vp[0]) < 10 and abs(res.vp[1] - 2 * vp[1]) < 10
    assert np.allclose(res.segments, (res.segments_resized + 0.5) * 2 - 0.5)


def test_resize_is_imutils_width():
    img = np.zeros((481, 641, 3), np.uint8)
    res = thesis_pipeline(img, r=0.3)
    # imutils.resize(width=int(641 * 0.3) = 192): height int(481 * 192 / 641) = 144
    assert res.size == (192, 144)


def test_edges_are_vertical_gradient_over_10():
    """The direction image is non-zero exactly where |gy|8u >= 10 (step 5 of the notes)."""
    rng = np.random.default_rng(7)
    gray = cv2.GaussianBlur(rng.integers(0, 256, (120, 160), dtype=np.uint8), (0, 0), 2)
    cv2.line(gray, (0, 30), (159, 90), 255, 2)
    d = thesis_direction_image(gray)
    g = cv2.GaussianBlur(cv2.medianBlur(gray, 7), (9, 9), 0)
    sy = np.abs(cv2.Sobel(g, cv2.CV_64F, 0, 1, ksize=3))
    sy8 = np.uint8(sy / sy.max() * 255)
    assert np.array_equal(d > 0, sy8 >= 10)
    assert d.dtype == np.uint8 and d[d > 0].min() >= 127  # arctan2 in [0, pi/2] -> 127..191


def test_positional_call_is_what_the_listing_ran():
    """The listing's cv2.HoughLinesP(img, 1, pi/180, 250, minLineLength, maxLineGap) passes
    minLineLength as the output array: OpenCV runs minLineLength=maxLineGap, maxLineGap=0."""
    img = corridor_sketch()
    edges = thesis_direction_image(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
    literal = cv2.HoughLinesP(edges, 1, np.pi / 180, 250, 100, 2)
    literal = np.zeros((0, 4), np.int32) if literal is None else literal.reshape(-1, 4)
    res = thesis_pipeline(img, hough_call="positional")
    assert np.array_equal(res.segments_resized, literal)
    meant = cv2.HoughLinesP(edges, 1, np.pi / 180, 250, minLineLength=100, maxLineGap=2).reshape(-1, 4)
    assert np.array_equal(thesis_pipeline(img).segments_resized, meant)


def test_rule_matches_vp_thesis_on_its_segments():
    from vpaccel.vp import vp_thesis

    res = thesis_pipeline(corridor_sketch())
    est = vp_thesis(res.segments_resized, arithmetic="python2")
    assert (est.vp[0], est.vp[1]) == res.vp_resized
    assert np.array_equal(est.inliers, res.kept)


@pytest.mark.parametrize("shape", [(360, 640, 3), (360, 640), (1, 1, 3), (7, 5)])
def test_blank_and_tiny_frames_give_no_vp(shape):
    res = thesis_pipeline(np.zeros(shape, np.uint8))
    assert res.vp is None and res.vp_resized is None
    assert res.segments.shape == (0, 4) and res.kept.shape == (0,)


def test_noise_frame_does_not_raise():
    rng = np.random.default_rng(3)
    res = thesis_pipeline(rng.integers(0, 256, (180, 320, 3), dtype=np.uint8))
    assert res.vp is None or all(np.isfinite(res.vp))


@pytest.mark.parametrize(
    "args, kwargs, exc, name",
    [
        ((np.zeros((10, 10, 3), np.float64),), {}, TypeError, "frame_bgr"),
        ((np.zeros((10, 10, 2), np.uint8),), {}, ValueError, "frame_bgr"),
        (([[1, 2], [3, 4]],), {}, TypeError, "frame_bgr"),
        ((np.zeros((10, 10, 3), np.uint8),), {"r": 0.0}, ValueError, "r"),
        ((np.zeros((10, 10, 3), np.uint8),), {"r": "1"}, TypeError, "r"),
        ((np.zeros((10, 10, 3), np.uint8),), {"hough_call": "named"}, ValueError, "hough_call"),
        ((np.zeros((10, 10, 3), np.uint8),), {"r": 0.01}, ValueError, "r"),
    ],
)
def test_bad_input(args, kwargs, exc, name):
    with pytest.raises(exc, match=f"`{name}`"):
        thesis_pipeline(*args, **kwargs)


def test_on_a_yud_photo():
    """A corridor photo of YUD: the thesis's rule lands within 3 degrees (a regression test
    of today's behaviour, 1.4 degrees when written)."""
    if not os.path.isdir(YUD):
        pytest.skip("no YUD data")
    from vpaccel.datasets import yud_images

    item = yud_images(YUD, ids=["P1040788"])[0]
    res = thesis_pipeline(item.load())
    assert res.vp is not None and item.error_deg(res.vp) < 3.0


# ----------------------------------------------------------------------------- the harness


def test_eval_accuracy_smoke(tmp_path):
    """The evaluation script runs end to end on two YUD images and writes JSON and Markdown."""
    if not os.path.isdir(YUD):
        pytest.skip("no YUD data")
    out, md = tmp_path / "r.json", tmp_path / "r.md"
    proc = subprocess.run(
        [sys.executable, os.path.join(ROOT, "bench", "eval_accuracy.py"), YUD, "--limit", "2",
         "--methods", "thesis-opencv,ref-lsd-robust", "--out", str(out), "--markdown", str(md)],
        capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    import json

    rep = json.loads(out.read_text())
    for m in ("thesis-opencv", "ref-lsd-robust"):
        s = rep["yud"]["methods"][m]["all"]
        assert s["n"] == 2 and 0 <= s["within_3deg"] <= 1
    text = md.read_text()
    assert "| thesis-opencv | all (2) |" in text and "| ref-lsd-robust |" in text


def test_eval_accuracy_rejects_unknown_method():
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "eval_accuracy.py"), "-",
                           "--methods", "nope"], capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode != 0 and "unknown method" in proc.stderr
