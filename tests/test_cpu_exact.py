"""Shortcuts of the CPU path for real photos (many edge points) against the routes they
skip: the peaks' four-neighbour cut against the window test alone, the intp vote list
against the int32 one. (The segments' loops: ``tests/test_segment_loops.py``.)"""

import cv2
import numpy as np
import pytest

import vpaccel.hough as vh
import vpaccel.reference.hough as rh
import vpaccel.reference.imgproc as ri
from vpaccel.camera import Camera, Pose
from vpaccel.sim import Corridor, render_frame
from vpaccel.sim.effects import Effects


@pytest.fixture(scope="module")
def noisy_points():
    """Edge points of a noisy, blurred, JPEG-compressed render (many cells over the
    threshold, like a photo)."""
    cam = Camera.ardrone2(576, 324)
    fx = Effects(noise_sigma=8.0, noise_seed=2, motion_length=3.0, motion_angle=30.0, jpeg_quality=50)
    img = render_frame(Corridor(seed=5), cam, Pose(x=2.5, y=0.2, z=1.2, yaw=0.1, pitch=0.05), effects=fx,
                       device="cpu").image
    gray = cv2.GaussianBlur(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), (5, 5), 0)
    gx, gy = cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1)
    return rh.compact_edges(ri.nms_edges(gx, gy, threshold=20.0), gx=gx, gy=gy), gray.shape, gx, gy


@pytest.mark.parametrize("dense_share", [0.0, 1e9])  # counted (dense) and sorted (sparse) votes
@pytest.mark.parametrize("radius", [1, 2, 3])
def test_cross_cut_keeps_the_window_tests_peaks(monkeypatch, noisy_points, radius, dense_share):
    ep, shape, _, _ = noisy_points
    geo = vh.dual_geometry(shape)
    sin2 = vh._gate_sin2(4.0)
    monkeypatch.setattr(rh, "_DENSE_SHARE", dense_share)
    got = {}
    for cut in (0, 10**9):  # the cut on every candidate list, and never
        monkeypatch.setattr(rh, "_CROSS_MIN", cut)
        got[cut] = rh._dual_peaks(ep.points, ep.grads, geo, sin2, 4.0, 5, radius, 300, 4096, "parabola")
    assert sum(p.count for p in got[0]) > 100
    for a, b in zip(got[0], got[10**9]):
        assert a.count == b.count
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)


def test_wide_vote_list_equals_the_int32_one(noisy_points):
    ep, shape, _, _ = noisy_points
    geo = vh.dual_geometry(shape)
    sin2 = vh._gate_sin2(4.0)
    table = rh._bin_table(geo, 2)
    narrow = rh._votes_table(ep.points, ep.grads, geo, table, sin2, 4.0, wide_at=np.inf)
    wide = rh._votes_table(ep.points, ep.grads, geo, table, sin2, 4.0, wide_at=0.0)
    assert narrow.dtype == np.int32 and wide.dtype == np.intp and narrow.size > 10000
    np.testing.assert_array_equal(narrow, wide)
