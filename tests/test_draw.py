"""vpaccel.draw: segments, the VP and its ellipse, the legend, on every input layout."""

import numpy as np
import pytest

from vpaccel.detector import Detection
from vpaccel.draw import GREEN, RED, YELLOW, draw_detection, line_endpoints
from vpaccel.segments import Segments


def _detection(vp=(120.0, 60.0), sigma=2.0, with_segments=True):
    ends = np.array([[20.0, 110.0, 100.0, 70.0], [220.0, 110.0, 140.0, 70.0], [10.0, 20.0, 60.0, 20.0]])
    d = ends[:, 2:] - ends[:, :2]
    n = np.column_stack([d[:, 1], -d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
    lines = np.column_stack([n, -(n * ends[:, :2]).sum(1)])
    segs = None
    if with_segments:
        k = len(ends)
        segs = Segments(lines, ends, np.hypot(d[:, 0], d[:, 1]), np.full(k, 40), np.full(k, 40), np.zeros(k),
                        np.arange(k))
    return Detection(vp=vp, lines=lines, votes=np.full(3, 40), inliers=np.array([True, True, False]),
                     confidence=0.9, sigma_px=sigma, segments=segs)


def _near(img, x, y, colour, r=1):
    patch = img[y - r:y + r + 1, x - r:x + r + 1].reshape(-1, 3).astype(int)
    return (np.abs(patch - np.array(colour)).sum(1) < 90).any()


def test_segments_not_infinite_lines():
    img = np.full((120, 240, 3), 40, np.uint8)
    out = draw_detection(img, _detection(), legend=False)
    assert _near(out, 60, 90, GREEN)      # midpoint of an inlier segment
    assert _near(out, 35, 20, RED)        # the outlier segment
    assert not _near(out, 200, 20, RED)   # its line beyond the segment is not drawn
    assert (img == 40).all()              # the input is not touched


def test_lines_without_segments_are_clipped_to_the_frame():
    out = draw_detection(np.zeros((120, 240, 3), np.uint8), _detection(with_segments=False), legend=False)
    assert _near(out, 200, 20, RED)
    assert line_endpoints((0.0, 1.0, -20.0), 240, 120) == ((0.0, 20.0), (239.0, 20.0))
    assert line_endpoints((0.0, 1.0, 500.0), 240, 120) is None


@pytest.mark.parametrize("vp", [(120.0, 60.0), (150.0, 100.0)])  # on its lines (ellipse), off them (circle)
def test_vp_cross_and_uncertainty_ellipse(vp):
    img = np.zeros((200, 300, 3), np.uint8)
    out = draw_detection(img, _detection(vp=vp, sigma=12.0), legend=False)
    x, y = int(vp[0]), int(vp[1])
    assert _near(out, x, y, YELLOW)
    yellow = np.all(np.abs(out.astype(int) - np.array(YELLOW)) < 90, axis=2)
    ys, xs = np.nonzero(yellow)
    r = np.hypot(xs - x, ys - y)
    assert ((r > 8) & (r <= 2 * 12 + 2)).sum() > 20  # the ellipse: worst axis 2 sigma = 24 px
    assert not ((r > 2 * 12 + 3) & (r < 60)).any()   # nothing yellow beyond it


def test_vp_outside_gets_an_arrow_at_the_border():
    out = draw_detection(np.zeros((120, 240, 3), np.uint8), _detection(vp=(600.0, 60.0)), legend=False)
    yellow = np.all(np.abs(out.astype(int) - np.array(YELLOW)) < 90, axis=2)
    ys, xs = np.nonzero(yellow)
    assert len(xs) > 10 and xs.max() >= 230 and xs.min() > 180 and abs(ys.mean() - 60) < 8


def test_legend_avoids_the_vp():
    img = np.full((120, 240, 3), 200, np.uint8)
    top_left = draw_detection(img, _detection(vp=(100.0, 60.0)))
    assert top_left[2:8, 2:30].mean() < 120
    det = _detection(vp=(10.0, 10.0))
    moved = draw_detection(img, det)
    assert moved[2:8, 40:60].mean() > 150 and moved[2:8, -30:-2].mean() < 120


@pytest.mark.parametrize("shape", [(120, 240), (120, 240, 1), (120, 240, 4)])
def test_any_layout_gives_bgr(shape):
    out = draw_detection(np.zeros(shape, np.uint8), _detection())
    assert out.shape == (120, 240, 3) and out.dtype == np.uint8


def test_no_vp():
    det = _detection()
    det = Detection(vp=None, lines=det.lines, votes=det.votes, inliers=np.zeros(3, bool), confidence=0.0)
    out = draw_detection(np.zeros((120, 240, 3), np.uint8), det)
    assert out.shape == (120, 240, 3)


@pytest.mark.parametrize("segs, exc, what", [("junk", TypeError, "vpaccel Segments"),
                                             (type("S", (), {"endpoints": np.zeros((2, 3))})(), ValueError, "endpoints")])
def test_regression_bad_segments_are_named(segs, exc, what):
    """Hostile review 2026-12-22: a hand-built Detection with ``segments="junk"`` raised
    AttributeError from inside the drawing."""
    import dataclasses

    det = dataclasses.replace(_detection(), segments=segs)
    with pytest.raises(exc, match=rf"detection\.segments.*{what}|{what}.*detection\.segments"):
        draw_detection(np.zeros((120, 240, 3), np.uint8), det)
