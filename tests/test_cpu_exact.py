"""Shortcuts of the CPU path for real photos (many edge points) against the routes they
skip: the segments' sub-pixel offsets of the pairs' points against those of every point
(the votes' and peaks' compiled loops: ``tests/test_hough_loops.py``)."""

import cv2
import numpy as np
import pytest

import vpaccel.reference.hough as rh
import vpaccel.reference.imgproc as ri
import vpaccel.reference.segments as rs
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


def test_subpixel_offsets_of_some_points_equal_those_of_all(noisy_points, rng):
    ep, _, gx, gy = noisy_points
    sx, sy = rs._subpixel(ep.points, ep.grads, gx, gy)
    pick = rng.integers(0, ep.count, 5000)
    tx, ty = rs._subpixel(ep.points[pick], ep.grads[pick], gx, gy)
    np.testing.assert_array_equal(tx, sx[pick])
    np.testing.assert_array_equal(ty, sy[pick])
