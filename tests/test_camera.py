"""vpaccel.camera against independent computations: OpenCV's projectPoints and
undistortPoints, scipy's rotations, and plain geometry."""

import math
import re

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vpaccel.camera import (
    CAM_FROM_BODY,
    Camera,
    Pose,
    dehomogenize,
    intersect_lines,
    line_through,
    normalize_line,
    point_line_distance,
)


def random_pose(rng, spread=0.3):
    return Pose(
        x=float(rng.uniform(1, 10)), y=float(rng.uniform(-0.6, 0.6)), z=float(rng.uniform(0.3, 2.2)),
        yaw=float(rng.uniform(-spread, spread)), pitch=float(rng.uniform(-spread, spread)),
        roll=float(rng.uniform(-spread, spread)),
    )


def cv_project(cam, pose, pts, dist=True):
    """OpenCV's projection with R from scipy (independent of Pose.R)."""
    r_wb = Rotation.from_euler("ZYX", [pose.yaw, pose.pitch, pose.roll]).as_matrix()
    r = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]], float) @ r_wb.T
    t = -r @ np.array([pose.x, pose.y, pose.z])
    rvec, _ = cv2.Rodrigues(r)
    k = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]], float)
    d = np.array([cam.k1, cam.k2, 0, 0, 0], float) if dist else np.zeros(5)
    uv, _ = cv2.projectPoints(np.asarray(pts, float).reshape(-1, 1, 3), rvec, t, k, d)
    return uv.reshape(-1, 2)


# ----------------------------------------------------------------------------- intrinsics


def test_ardrone2_intrinsics():
    cam = Camera.ardrone2()
    assert (cam.width, cam.height) == (640, 360)
    assert cam.fx == cam.fy
    assert cam.fx == pytest.approx(320 / math.tan(math.radians(46)), rel=1e-12)
    assert (cam.cx, cam.cy) == (319.5, 179.5)
    assert cam.hfov_deg == pytest.approx(92.0, abs=1e-9)
    np.testing.assert_array_equal(cam.K, [[cam.fx, 0, 319.5], [0, cam.fx, 179.5], [0, 0, 1]])
    assert Camera.ardrone2(576).shape == (324, 576)
    assert Camera.ardrone2(576, 324).size == (576, 324)


def test_hfov_spans_the_pixel_edges():
    cam = Camera.from_hfov(100, 50, 90.0)
    # the left edge of pixel 0 (x = -0.5) and the right edge of pixel 99 (x = 99.5) are at +-45 deg
    assert math.degrees(math.atan((99.5 - cam.cx) / cam.fx)) == pytest.approx(45.0, abs=1e-12)
    assert math.degrees(math.atan((-0.5 - cam.cx) / cam.fx)) == pytest.approx(-45.0, abs=1e-12)


def test_resized_keeps_pixel_centre_convention():
    cam = Camera.ardrone2(640, 360)
    small = cam.resized(320, 180)
    pose = Pose(x=1.0, y=0.1, z=1.0, yaw=0.1)
    pts = np.array([[5.0, 0.7, 0.0], [9.0, -0.6, 2.4], [4.0, 0.0, 1.0]])
    big = cam.project(pts, pose)
    # the pixel of a point scales about the image's corner (-0.5, -0.5)
    np.testing.assert_allclose(small.project(pts, pose), (big + 0.5) * 0.5 - 0.5, atol=1e-9)


# ----------------------------------------------------------------------------- rotations


def test_rotation_matches_scipy_and_opencv_axes(rng):
    for _ in range(20):
        p = random_pose(rng, spread=3.0)
        r_wb = Rotation.from_euler("ZYX", [p.yaw, p.pitch, p.roll]).as_matrix()
        np.testing.assert_allclose(p.R_wb, r_wb, atol=1e-13)
        np.testing.assert_allclose(p.R, CAM_FROM_BODY @ r_wb.T, atol=1e-13)
        np.testing.assert_allclose(p.R @ p.R.T, np.eye(3), atol=1e-13)
        assert np.linalg.det(p.R) == pytest.approx(1.0, abs=1e-12)


def test_angle_signs():
    # optical axis (camera z) and image axes (x right, y down) in world coordinates
    level = Pose()
    np.testing.assert_allclose(level.R[2], [1, 0, 0], atol=1e-15)  # looks down the corridor
    np.testing.assert_allclose(level.R[0], [0, -1, 0], atol=1e-15)  # image right = world -Y
    np.testing.assert_allclose(level.R[1], [0, 0, -1], atol=1e-15)  # image down = world -Z
    assert Pose(yaw=0.3).R[2][1] > 0  # yaw > 0 looks left (+Y)
    assert Pose(pitch=0.3).R[2][2] < 0  # pitch > 0 looks down
    assert Pose(roll=0.3).R[0][2] < 0  # roll > 0: the image's right side goes down


def test_pose_transforms_invert(rng):
    p = random_pose(rng)
    pts = rng.normal(size=(10, 3))
    np.testing.assert_allclose(p.camera_to_world(p.world_to_camera(pts)), pts, atol=1e-12)
    np.testing.assert_allclose(p.world_to_camera(p.position), [[0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(p.Rt[:, 3], p.t)
    q = Pose.from_degrees(1, 2, 3, 10, 20, 30)
    assert (q.yaw, q.pitch, q.roll) == pytest.approx(tuple(math.radians(a) for a in (10, 20, 30)))
    assert p.replace(x=0.5).x == 0.5


# ----------------------------------------------------------------------------- projection


@pytest.mark.parametrize("k1,k2", [(0.0, 0.0), (-0.2, 0.05), (0.1, -0.02)])
def test_project_matches_opencv(rng, k1, k2):
    cam = Camera.ardrone2(576, 324, k1=k1, k2=k2)
    for _ in range(5):
        pose = random_pose(rng)
        pts = pose.position + rng.uniform([1, -2, -2], [15, 2, 2], size=(50, 3))
        # keep the points in front of the camera
        pts = pts[pose.world_to_camera(pts)[:, 2] > 0.5]
        np.testing.assert_allclose(cam.project(pts, pose), cv_project(cam, pose, pts), atol=1e-7)
        np.testing.assert_allclose(cam.project(pts, pose, distort=False), cv_project(cam, pose, pts, dist=False),
                                   atol=1e-7)


def test_points_behind_the_camera_are_nan():
    cam = Camera.ardrone2(64, 36)
    uv = cam.project([[-1.0, 0.0, 1.0], [2.0, 0.0, 1.0], [0.0, 0.5, 1.0]], Pose(x=0.0, z=1.0))
    assert np.isnan(uv[0]).all() and np.isnan(uv[2]).all()
    np.testing.assert_allclose(uv[1], [cam.cx, cam.cy])


@pytest.mark.parametrize("k1,k2", [(-0.25, 0.06), (0.15, 0.01)])
def test_undistort_inverts_distort_and_matches_opencv(rng, k1, k2):
    cam = Camera.ardrone2(576, 324, k1=k1, k2=k2)
    ideal = rng.uniform([0, 0], [575, 323], size=(200, 2))
    obs = cam.distort(ideal)
    np.testing.assert_allclose(cam.undistort(obs), ideal, atol=1e-8)
    cv = cv2.undistortPoints(obs.reshape(-1, 1, 2), cam.K, cam.dist, P=cam.K,
                             criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)).reshape(-1, 2)
    np.testing.assert_allclose(cam.undistort(obs), cv, atol=1e-5)


def test_regression_undistort_beyond_the_fold_is_nan(rng):
    """A strong barrel lens (k1 = -0.5) folds back at r = 1/sqrt(1.5): observed radii over
    the fold's have no ideal point. They came back as finite points that distort to
    somewhere else (602 px off; hostile retest N7); now NaN, and the rest still invert."""
    cam = Camera(576, 324, 300, 300, 288, 162, k1=-0.5)
    assert cam.fold_radius() == pytest.approx(1.0 / np.sqrt(1.5), rel=1e-12)
    r_max = cam.fold_radius() * (1 - 0.5 * cam.fold_radius() ** 2)  # the largest observed radius
    obs = rng.uniform([0, 0], [575, 323], size=(400, 2))
    rd = np.hypot((obs[:, 0] - cam.cx) / cam.fx, (obs[:, 1] - cam.cy) / cam.fy)
    out = cam.undistort(obs)
    beyond = rd > r_max
    assert beyond.any() and (~beyond).any()
    assert np.isnan(out[beyond]).all() and np.isfinite(out[~beyond]).all()
    np.testing.assert_allclose(cam.distort(out[~beyond]), obs[~beyond], atol=1e-7)
    # the ideal points found lie inside the fold (the lens's own branch)
    ri = np.hypot((out[~beyond, 0] - cam.cx) / cam.fx, (out[~beyond, 1] - cam.cy) / cam.fy)
    assert (ri <= cam.fold_radius() + 1e-12).all()
    # no fold: a pincushion lens, and a barrel whose k2 keeps r_d monotonic
    assert Camera.ardrone2(576, 324, k1=0.15, k2=0.01).fold_radius() == np.inf
    assert Camera.ardrone2(576, 324, k1=-0.1, k2=0.01).fold_radius() == np.inf
    assert Camera.ardrone2(576, 324, k1=-0.1).fold_radius() == pytest.approx(np.sqrt(10 / 3))


def test_pixel_rays_project_back(rng):
    cam = Camera.ardrone2(320, 180, k1=-0.1)
    pose = random_pose(rng)
    px = rng.uniform([0, 0], [319, 179], size=(20, 2))
    rays = cam.pixel_rays(px, pose)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0)
    np.testing.assert_allclose(cam.project(pose.position + 3.0 * rays, pose), px, atol=1e-7)


# ----------------------------------------------------------------------------- VP and lines


def test_vanishing_point_is_where_parallel_lines_meet(rng):
    cam = Camera.ardrone2(576, 324)
    for _ in range(10):
        pose = random_pose(rng)
        d = np.array([1.0, 0.0, 0.0]) + rng.normal(scale=0.1, size=3)
        vp = cam.vanishing_point(d, pose)
        lines = []
        for _k in range(3):
            p0 = pose.position + rng.normal(size=3) + [2.0, 0, 0]
            uv = cv_project(cam, pose, [p0 + s * d for s in (0.0, 5.0)], dist=False)
            lines.append(line_through(uv[0], uv[1]))
        for a, b in ((0, 1), (1, 2)):
            np.testing.assert_allclose(dehomogenize(intersect_lines(lines[a], lines[b])), vp, atol=1e-6)
        # far points along d converge to it
        far = cam.project(pose.position + 1e9 * d, pose, distort=False)[0]
        np.testing.assert_allclose(far, vp, atol=1e-4)


def test_vanishing_point_at_infinity_and_behind():
    cam = Camera.ardrone2(64, 36)
    side = Pose(yaw=math.pi / 2)  # looking at the left wall: the corridor is parallel to the image
    h = cam.vanishing_point_h([1, 0, 0], side)
    assert abs(h[2]) < 1e-12
    vp = cam.vanishing_point([1, 0, 0], side)
    assert abs(vp[0]) > 1e12  # cos(pi / 2) is 6e-17, not 0
    assert np.isinf(dehomogenize([h[0], h[1], 0.0])[0])
    back = Pose(yaw=math.pi)
    assert cam.vanishing_point_h([1, 0, 0], back)[2] < 0
    np.testing.assert_allclose(cam.vanishing_point([1, 0, 0], back), [cam.cx, cam.cy], atol=1e-9)


def test_image_line_contains_projected_points(rng):
    cam = Camera.ardrone2(576, 324)
    for _ in range(10):
        pose = random_pose(rng)
        p0 = np.array([0.0, float(rng.uniform(-1, 1)), float(rng.uniform(0, 2.5))])
        d = np.array([1.0, 0.0, 0.0])
        line = cam.image_line(p0, d, pose)
        assert line[0] ** 2 + line[1] ** 2 == pytest.approx(1.0, abs=1e-15)
        pts = [p0 + s * d for s in np.linspace(pose.x + 0.5, 40, 30)]
        uv = cv_project(cam, pose, pts, dist=False)
        assert np.abs(point_line_distance(uv, line)).max() < 1e-7


def test_line_helpers():
    l = line_through((0, 0), (10, 0))  # y = 0
    np.testing.assert_allclose(l, [0, 1, 0], atol=1e-15)
    l2 = line_through((3, 5), (3, -5))  # x = 3
    np.testing.assert_allclose(l2, [1, 0, -3])
    np.testing.assert_allclose(dehomogenize(intersect_lines(l, l2)), [3, 0])
    np.testing.assert_allclose(normalize_line([-3, -4, 10]), [0.6, 0.8, -2.0])
    np.testing.assert_allclose(point_line_distance([[3, 7]], l), [7])
    inf = dehomogenize([1.0, -2.0, 0.0])
    assert inf[0] == np.inf and inf[1] == -np.inf


# ----------------------------------------------------------------------------- bad arguments


@pytest.mark.parametrize(
    "kwargs,exc,name",
    [
        (dict(width=0, height=10, fx=1, fy=1, cx=0, cy=0), ValueError, "width"),
        (dict(width=10.5, height=10, fx=1, fy=1, cx=0, cy=0), TypeError, "width"),
        (dict(width=10, height=10, fx=-1, fy=1, cx=0, cy=0), ValueError, "fx"),
        (dict(width=10, height=10, fx=1, fy=1, cx=float("nan"), cy=0), ValueError, "cx"),
        (dict(width=10, height=10, fx=1, fy=1, cx=0, cy=0, k1="a"), TypeError, "k1"),
    ],
)
def test_camera_bad_arguments(kwargs, exc, name):
    with pytest.raises(exc, match=f"`{name}`"):
        Camera(**kwargs)


def test_from_hfov_bad_fov():
    with pytest.raises(ValueError, match="`hfov_deg`"):
        Camera.from_hfov(64, 36, 180.0)
    with pytest.raises(TypeError, match="`width`"):
        Camera.ardrone2("640")


@pytest.mark.parametrize("name,value,exc", [("x", "1", TypeError), ("yaw", float("inf"), ValueError),
                                            ("z", True, TypeError)])
def test_pose_bad_arguments(name, value, exc):
    with pytest.raises(exc, match=f"`{name}`"):
        Pose(**{name: value})


def test_geometry_bad_arguments():
    cam = Camera.ardrone2(64, 36)
    with pytest.raises(ValueError, match="`direction`"):
        cam.vanishing_point_h([0, 0, 0], Pose())
    with pytest.raises(ValueError, match="`points`"):
        cam.project(np.zeros((3, 2)), Pose())
    with pytest.raises(ValueError, match="`p` and `q`"):
        line_through((1, 1), (1, 1))
    with pytest.raises(ValueError, match="`line`"):
        normalize_line([0, 0, 1])
    with pytest.raises(TypeError, match="`pose`"):
        cam.vanishing_point([1, 0, 0])


# ----------------------------------------------------------------------------- argument checks


@pytest.mark.parametrize("fn,args,name", [
    (normalize_line, ((0.0, 1.0, float("inf")),), "line"),
    (normalize_line, ((1.0, 2.0),), "line"),
    (normalize_line, ("abc",), "line"),
    (line_through, ((0, 0), None), "q"),
    (line_through, (("a", "b"), (1, 1)), "p"),
    (intersect_lines, ((1, 0, 0), (1, 2)), "l2"),
    (intersect_lines, ((1, 0, float("nan")), (0, 1, 0)), "l1"),
    (dehomogenize, ([1, 2],), "h"),
    (point_line_distance, ([[0, 0], [1, float("nan")]], (1, 0, 0)), "points"),
    (point_line_distance, ("", (1, 0, 0)), "points"),
])
def test_geometry_helpers_name_their_bad_argument(fn, args, name):
    with pytest.raises((ValueError, TypeError), match=f"`{name}`"):
        fn(*args)


def test_rotation_checks_its_angles():
    from vpaccel.camera import rotation_body_to_world

    with pytest.raises(TypeError, match="`yaw`"):
        rotation_body_to_world(None, 0.0, 0.0)
    with pytest.raises(ValueError, match="`roll`"):
        rotation_body_to_world(0.0, 0.0, float("nan"))
    np.testing.assert_allclose(rotation_body_to_world(0, 0, 0), np.eye(3))


def test_camera_matrix_of_every_form():
    from vpaccel.camera import camera_matrix

    cam = Camera.ardrone2(576, 324)
    want = cam.K
    for form in (cam, cam.K, cam.K.tolist(), (cam.fx, cam.cx, cam.cy), (cam.fx, cam.fy, cam.cx, cam.cy)):
        np.testing.assert_array_equal(camera_matrix(form), want)
    assert camera_matrix(None) is None
    k = camera_matrix(cam.K)
    k[0, 0] = 1.0  # a copy: the caller's matrix is not changed
    assert cam.K[0, 0] != 1.0

    class WithMethod:
        def K(self):
            return want

    np.testing.assert_array_equal(camera_matrix(WithMethod()), want)
    with pytest.raises(ValueError, match="`intrinsics`"):
        camera_matrix(np.zeros((3, 3)), "intrinsics")


@pytest.mark.parametrize("bad, kind, words", [
    ([1j, 2.0, 3.0], TypeError, "of real numbers; got values of dtype complex128"),
    ([[1.0, 2.0], [3.0]], ValueError, "got a ragged sequence"),
])
def test_vectors_and_cameras_refuse_alike(bad, kind, words):
    # One helper (camera._real_array) answers for both the camera argument and the
    # geometry functions' vectors: the same error type and wording, each naming its argument.
    from vpaccel.camera import camera_matrix, normalize_line

    with pytest.raises(kind, match=r"^`camera` .*" + re.escape(words)):
        camera_matrix(bad)
    with pytest.raises(kind, match=r"^`line` .*" + re.escape(words)):
        normalize_line(bad)
