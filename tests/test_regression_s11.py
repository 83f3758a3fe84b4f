"""Regression tests for the findings of session 11's hostile review (N1-N3), each failing
before its fix."""

from __future__ import annotations

import numpy as np
import pytest

from vpaccel.camera import Camera, Pose
from vpaccel.detector import Detector
from vpaccel.sim import Corridor, render_frame

H, W = 96, 160


def _road():
    return render_frame(Corridor(seed=3), Camera.ardrone2(W, H), Pose(x=1, y=0, z=1.1, yaw=0), device="cpu",
                        supersample=1).image


def _same(a, b):
    assert a.vp == b.vp and a.sigma_px == b.sigma_px and a.confidence == b.confidence
    assert np.array_equal(a.lines, b.lines) and np.array_equal(a.inliers, b.inliers)
    assert len(a.inliers) == len(a.lines)


@pytest.mark.parametrize("at", [0, 1])
def test_n1_a_submitted_frame_whose_points_overflow_keeps_its_own_vp(at):
    """N1: a submitted frame whose edge pixels overflowed the point list had its VP made
    (in its result()) from the next submitted frame's segments: another frame's VP, with
    more inliers than lines. The redone Hough stage now makes its device VP at once."""
    road = _road()
    noise = np.random.default_rng(1).integers(0, 256, (H, W, 3), dtype=np.uint8)  # overflows the list
    frames = [road, noise, road] if at else [noise, road, road]
    plain = Detector((H, W, 3), backend="warp", device="cpu", graph=False)
    want = [plain.detect(f) for f in frames]
    det = Detector((H, W, 3), backend="warp", device="cpu", graph=True)
    handles = [det.submit(f) for f in frames]
    for h, w in zip(handles, want):
        _same(h.result(), w)


def test_n2_directions_of_normals_beyond_the_float_range_of_their_length():
    """N2: a normal of finite entries whose length overflows (1.5e308, 1.5e308) was counted
    at angle 0 (its hypot was inf, so it became (0, 0)); it is the 45-degree direction."""
    from vpaccel.confidence import directions

    assert directions([[1.5e308, 1.5e308], [1.0, 1.0]]) == 1
    assert directions([[1.5e308, 1.5e308], [1.0, 0.0]]) == 2
    assert directions([[-1.7e308, 1.7e308], [-1.0, 1.0], [1.0, 1.0]]) == 2


def test_n3_an_empty_batch_of_the_wrong_shape_is_refused():
    """N3: an empty batch of frames of another shape returned [] where a non-empty one is
    refused; both are refused now, and an empty batch of the right shape gives []."""
    det = Detector((H, W, 3), backend="warp", device="cpu")
    for bad in (np.zeros((0, 5, 5, 3), np.uint8), np.zeros((0, H, W), np.uint8), np.zeros((0, W, H, 3), np.float32),
                np.zeros((), np.uint8), np.zeros((0,), np.uint8)):  # (and arrays of too few axes to have rows)
        with pytest.raises(ValueError, match="`frames` must be"):
            det.detect_batch(bad)
        with pytest.raises(ValueError, match="`frames` must be"):
            det.submit_batch(bad)
    assert det.detect_batch(np.zeros((0, H, W, 3), np.uint8)) == []
    gray = Detector((H, W), backend="warp", device="cpu")
    assert gray.detect_batch(np.zeros((0, H, W), np.uint8)) == []
    assert gray.detect_batch(np.zeros((0, H, W, 1), np.uint8)) == []
