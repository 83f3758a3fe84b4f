"""corridor_pose: heading and pitch from the VP, offset and height from the boundary lines.

References: the renderer's exact projections (``Camera.project``, ``ground_truth``) and
rendered frames of ``vpaccel.sim``; nothing here uses the code under test to make its answer.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpaccel.camera import Camera, Pose
from vpaccel.geometry import (CorridorPose, calibrate_vp_offset, corridor_pose, rotation_from_vp,
                              undistort_segments)

W, H = 1.5, 2.5
CAM = Camera.ardrone2(640, 360)


def _edge_segments(cam, pose, y_e, z_e, *, start=0.6, stop=12.0, pieces=1, distort=False, gaps=None):
    """Image segments of the 3-D line (X, y_e, z_e), X from pose.x + start to pose.x + stop."""
    xs = np.linspace(pose.x + start, pose.x + stop, pieces * 8 + 1)
    pts = np.stack([xs, np.full_like(xs, y_e), np.full_like(xs, z_e)], axis=1)
    uv = cam.project(pts, pose, distort=distort)
    inside = (uv[:, 0] > -0.5) & (uv[:, 0] < cam.width - 0.5) & (uv[:, 1] > -0.5) & (uv[:, 1] < cam.height - 0.5)
    uv = uv[inside]
    segs = []
    step = max(1, (len(uv) - 1) // pieces)
    for i in range(0, len(uv) - step, step):
        if gaps is None or (i // step) % 2 == 0:
            segs.append(np.r_[uv[i], uv[i + step]])
    return segs


def _corners(cam, pose, *, skip=(), **kw):
    segs = []
    for name, (y_e, z_e) in {"floor_left": (W / 2, 0.0), "floor_right": (-W / 2, 0.0),
                             "ceiling_left": (W / 2, H), "ceiling_right": (-W / 2, H)}.items():
        if name not in skip:
            segs += _edge_segments(cam, pose, y_e, z_e, **kw)
    return segs


POSES = [Pose(3.0, 0.45, 1.0), Pose(4.0, -0.3, 1.4, yaw=0.1, pitch=0.05), Pose(6.0, 0.1, 0.6, yaw=-0.2, pitch=-0.1),
         Pose(2.0, -0.55, 1.9, yaw=0.05, pitch=0.12, roll=0.04), Pose(5.0, 0.0, 1.0)]


@pytest.mark.parametrize("pose", POSES)
def test_rotation_from_vp_inverts_the_projection(pose):
    vp = CAM.vanishing_point(pose=pose)
    h, p, R = rotation_from_vp(vp, CAM.K, roll=pose.roll)
    assert h == pytest.approx(pose.yaw, abs=1e-12)
    assert p == pytest.approx(pose.pitch, abs=1e-12)
    assert np.allclose(R, pose.R, atol=1e-12)


@pytest.mark.parametrize("pose", POSES)
def test_exact_lines_give_the_exact_pose(pose):
    segs = np.array(_corners(CAM, pose))
    r = corridor_pose(segs, CAM, width=W, vp=CAM.vanishing_point(pose=pose), roll=pose.roll)
    assert isinstance(r, CorridorPose)
    assert r.heading == pytest.approx(pose.yaw, abs=1e-9) and r.pitch == pytest.approx(pose.pitch, abs=1e-9)
    assert r.offset == pytest.approx(pose.y, abs=1e-6)
    assert r.offset_ratio == pytest.approx(pose.y / W, abs=1e-6)
    assert r.height == pytest.approx(pose.z, abs=1e-6)
    assert r.ceiling == pytest.approx(H, abs=1e-5)
    assert sorted(r.lines) == ["ceiling_left", "ceiling_right", "floor_left", "floor_right"]
    assert 0 < r.offset_std < 0.05 and 0 < r.height_std < 0.1 and r.heading_std > 0


def test_without_a_width_only_the_ratio():
    pose = POSES[1]
    r = corridor_pose(np.array(_corners(CAM, pose)), CAM, vp=CAM.vanishing_point(pose=pose))
    assert r.offset_ratio == pytest.approx(pose.y / W, abs=1e-6)
    assert r.offset is None and r.height is None and r.offset_std is None
    assert r.ceiling == pytest.approx(H / W, abs=1e-5)  # in widths


def test_distorted_lines_are_undistorted_not_the_image():
    cam = Camera.ardrone2(640, 360, k1=-0.25, k2=0.05)
    pose = POSES[1]
    segs = np.array(_corners(cam, pose, pieces=12, distort=True))
    vp_obs = cam.distort(cam.vanishing_point(pose=pose))[0]
    r = corridor_pose(segs, cam, width=W, vp=vp_obs)
    assert r.offset == pytest.approx(pose.y, abs=5e-3)
    assert r.height == pytest.approx(pose.z, abs=5e-3)
    assert r.heading == pytest.approx(pose.yaw, abs=1e-9)
    # the same through OpenCV's (K, dist) form
    r2 = corridor_pose(segs, (cam.K, cam.dist), width=W, vp=vp_obs)
    assert r2.offset == pytest.approx(r.offset, abs=1e-9)
    # ignoring the distortion is measurably worse
    r3 = corridor_pose(segs, cam.K, width=W, vp=vp_obs)
    assert r3 is None or r3.offset is None or abs(r3.offset - pose.y) > 3 * abs(r.offset - pose.y)


def test_undistort_segments_straightens_a_curved_edge():
    cam = Camera.ardrone2(640, 360, k1=-0.3)
    pose = POSES[0]
    pts = cam.project(np.array([[pose.x + 1.5, W / 2, 0.0], [pose.x + 4.0, W / 2, 0.0]]), pose)
    ideal = cam.project(np.array([[pose.x + 1.5, W / 2, 0.0], [pose.x + 4.0, W / 2, 0.0]]), pose, distort=False)
    u = undistort_segments(np.r_[pts[0], pts[1]][None], cam)[0]
    line = np.cross(np.r_[ideal[0], 1], np.r_[ideal[1], 1])
    line /= np.hypot(*line[:2])
    assert abs(line @ np.r_[u[:2], 1]) < 0.5 and abs(line @ np.r_[u[2:], 1]) < 0.5


def _distractors(cam, pose, skip=()):
    """Lines parallel to the corridor that are not its boundaries: skirting tops (0.1 m),
    door tops (2.0 m, broken), floor seams (0.3 m from the walls), ceiling-light edges.

    Where a floor edge is missing, its wall's skirting top and floor seam are left out too:
    three edges fit any camera position exactly, so a lone stand-in for the missing one
    cannot be told from it by one frame's geometry (the altimeter or the previous pose can:
    ``test_an_altimeter_settles_a_stand_in``).
    """
    segs = []
    for y_e, side in ((W / 2, "left"), (-W / 2, "right")):
        if f"floor_{side}" not in skip:
            segs += _edge_segments(cam, pose, y_e, 0.10, pieces=1)
            segs += _edge_segments(cam, pose, y_e - math.copysign(0.3, y_e), 0.0, pieces=3, gaps=True)
        segs += _edge_segments(cam, pose, y_e, 2.0, pieces=6, gaps=True)
    for y_e in (0.3, -0.3):
        segs += _edge_segments(cam, pose, y_e, H, pieces=5, gaps=True)
    return segs


@pytest.mark.parametrize("pose", POSES[:4])
@pytest.mark.parametrize("skip", [(), ("ceiling_left", "ceiling_right"), ("floor_right",), ("ceiling_left",)])
def test_boundary_choice_is_robust_to_parallel_lines_and_missing_edges(pose, skip):
    rng = np.random.default_rng(0)
    corners = _corners(CAM, pose, skip=skip, pieces=2)  # each edge in two long pieces
    others = _distractors(CAM, pose, skip)
    # and random lines of other directions (doors' verticals, tiles' cross seams)
    p = rng.uniform([0, 0], [640, 360], size=(15, 2))
    a = rng.uniform(0, np.pi, 15)
    junk = [np.r_[q, q + 40 * np.array([math.cos(t), math.sin(t)])] for q, t in zip(p, a)]
    segs = np.array(corners + others + junk)
    segs = segs[rng.permutation(len(segs))]
    r = corridor_pose(segs, CAM, width=W, vp=CAM.vanishing_point(pose=pose), roll=pose.roll)
    assert r.offset is not None
    assert r.offset == pytest.approx(pose.y, abs=0.01)
    if not {"floor_left", "floor_right"} & set(skip):
        assert r.height == pytest.approx(pose.z, abs=0.01)


def test_an_altimeter_settles_a_stand_in():
    """Floor-right edge missing, a floor seam 0.3 m from that wall in its place: the three
    remaining edges plus the seam fit a wrong pose exactly; the measured height does not."""
    pose = POSES[0]
    segs = _corners(CAM, pose, skip=("floor_right",), pieces=2)
    segs += _edge_segments(CAM, pose, -W / 2 + 0.3, 0.0, pieces=3, gaps=True)
    vp = CAM.vanishing_point(pose=pose)
    r = corridor_pose(np.array(segs), CAM, width=W, vp=vp, altitude=pose.z, altitude_std=0.02)
    assert r.offset == pytest.approx(pose.y, abs=0.01)
    prior = corridor_pose(np.array(_corners(CAM, pose)), CAM, width=W, vp=vp)
    r = corridor_pose(np.array(segs), CAM, width=W, vp=vp, prior=prior, prior_std=0.02)
    assert r.offset == pytest.approx(pose.y, abs=0.01)


def test_one_line_and_the_altimeter_fix_the_offset():
    pose = POSES[0]
    segs = np.array(_corners(CAM, pose, skip=("floor_right", "ceiling_left", "ceiling_right")))
    vp = CAM.vanishing_point(pose=pose)
    r = corridor_pose(segs, CAM, width=W, vp=vp)
    assert r.offset is None  # one edge: the offset is not determined
    r = corridor_pose(segs, CAM, width=W, vp=vp, altitude=pose.z, altitude_std=0.01)
    assert r.offset == pytest.approx(pose.y, abs=1e-3)


def test_full_line_detections_give_angles_only():
    from vpaccel.detector import Detection

    pose = POSES[1]
    vp = CAM.vanishing_point(pose=pose)
    det = Detection(vp=tuple(vp), lines=np.array([[1.0, 0.0, -10.0]]), votes=np.array([300]),
                    inliers=np.array([True]), confidence=0.5, sigma_px=0.5)
    r = corridor_pose(det, CAM, width=W)
    assert r.heading == pytest.approx(pose.yaw, abs=1e-9) and r.offset is None


def test_regression_junk_segments_are_refused():
    """Regression (hostile s7 #12): ``segments="junk"`` in a hand-built Detection raised
    AttributeError ("'str' object has no attribute 'endpoints'") from corridor_pose."""
    from vpaccel.detector import Detection

    vp = CAM.vanishing_point(pose=POSES[1])
    det = Detection(vp=tuple(vp), lines=np.array([[1.0, 0.0, -10.0]]), votes=np.array([300]),
                    inliers=np.array([True]), confidence=0.5, sigma_px=0.5, segments="junk")
    with pytest.raises(TypeError, match=r"`detection`'s `segments` must be None or a vpaccel Segments .*got str"):
        corridor_pose(det, CAM, width=W)


def test_no_vp_no_pose_and_no_lines_no_offset():
    assert corridor_pose(np.zeros((0, 4)), CAM, vp=(np.inf, 10.0)) is None
    r = corridor_pose(np.zeros((0, 4)), CAM, vp=(400.0, 150.0))
    assert r.offset_ratio is None and r.offset is None and r.height is None
    assert r.heading > 0  # the VP right of the centre: the camera looks left of the axis


@pytest.fixture(scope="module")
def rendered():
    pytest.importorskip("warp")
    from vpaccel.detector import Detector
    from vpaccel.sim import Corridor, render_frame

    cam = Camera.ardrone2(480, 270)
    cor = Corridor()
    poses = [Pose(3.0, 0.0, 1.0), Pose(3.0, 0.4, 1.0, yaw=0.05), Pose(4.0, -0.35, 1.3, pitch=0.04)]
    det = Detector((270, 480, 3), backend="reference", camera=cam.K)
    return cam, [(p, det.detect(render_frame(cor, cam, p, device="cpu", supersample=2).image)) for p in poses]


def test_rendered_frames(rendered):
    """Renders of the default corridor (doors, skirting boards 7-13 cm, tiles, lights)."""
    cam, items = rendered
    for pose, det in items:
        r = corridor_pose(det, cam, width=W)
        assert r is not None and r.offset is not None
        assert math.degrees(abs(r.heading - pose.yaw)) < 0.3
        assert math.degrees(abs(r.pitch - pose.pitch)) < 0.3
        assert r.offset == pytest.approx(pose.y, abs=0.03)
        # the skirting board's top edge may stand in for the floor edge: within 15 cm
        assert r.height == pytest.approx(pose.z, abs=0.15)


def test_thesis_calibration_recovers_a_linear_factor():
    rng = np.random.default_rng(3)
    off = np.linspace(-0.6, 0.6, 13)
    vx = 320.0 + 150.0 * off + rng.normal(0, 0.5, off.size)  # 1.5 px per cm
    cal = calibrate_vp_offset(vx, off)
    assert cal.px_per_m == pytest.approx(150.0, rel=0.02)
    assert cal.vx0 == pytest.approx(320.0, abs=0.5)
    assert cal.offset((320.0 + 150.0 * 0.25, 100.0)) == pytest.approx(0.25, abs=0.01)
    assert cal.residual_std < 0.01 and cal.n == 13
    with pytest.raises(ValueError, match="offsets"):
        calibrate_vp_offset([1.0, 2.0], [0.1, 0.1])
    with pytest.raises(ValueError, match="vp_x"):
        calibrate_vp_offset([1.0, 2.0, 3.0], [0.1, 0.2])


def test_regression_calibration_is_finite_or_refused():
    """Regression (hostile s7 #6, #12): huge finite values gave ``residual_std=inf``, and a
    constant ``vp_x`` gave ``px_per_m=1.2e-13`` (a calibration that cannot be inverted)."""
    with pytest.raises(ValueError, match=r"`vp_x` must lie within \+-1e\+07 px; got 1e\+300"):
        calibrate_vp_offset([1e300, -1e300, 0], [1e300, 0, 1])
    with pytest.raises(ValueError, match=r"`offsets` must lie within \+-10000 m; got 1e\+300"):
        calibrate_vp_offset([1.0, 2.0, 3.0], [1e300, 0, 1])
    with pytest.raises(ValueError, match=r"`offsets` must hold at least two .* 1e-06 m apart"):
        calibrate_vp_offset([1.0, 2.0], [0.0, 1e-300])
    for vx, off in (([1e7, -1e7, 0.0], [1e4, -1e4, 0.0]), ([1e7, -1e7, 0.0], [1e-6, 0.0, 5e-7]),
                    ([0.0, 1e-300, 0.0], [0.0, 1.0, 2.0]), ([-1e7, 1e7, -1e7], [1e4, 0.0, -1e4])):
        cal = calibrate_vp_offset(vx, off)
        assert all(math.isfinite(v) for v in (cal.px_per_m, cal.vx0, cal.residual_std)), cal
    cal = calibrate_vp_offset([100.0, 100.0, 100.0], [0.1, 0.2, 0.3])
    assert cal.px_per_m == 0.0 and cal.vx0 == 100.0 and cal.residual_std == pytest.approx(np.std([0.1, 0.2, 0.3]))
    with pytest.raises(ValueError, match="px_per_m = 0"):
        cal.offset(100.0)


def test_bad_arguments():
    segs = np.array(_corners(CAM, POSES[0]))
    with pytest.raises(ValueError, match="camera"):
        corridor_pose(segs, np.eye(2))
    with pytest.raises(ValueError, match="width"):
        corridor_pose(segs, CAM, width=-1.0)
    with pytest.raises(ValueError, match="altitude"):
        corridor_pose(segs, CAM, altitude=1.0)
    with pytest.raises(ValueError, match="vp"):
        corridor_pose(segs, CAM, vp=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="segments"):
        corridor_pose(np.zeros((3, 3)), CAM, vp=(320.0, 180.0))
