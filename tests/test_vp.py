"""Vanishing-point estimators (vpaccel.vp) and the YUD reader (vpaccel.datasets).

References are analytic: lines drawn through a known point (or a known Manhattan frame of
directions seen by a known camera), hand-computed intersections for the thesis's rule,
and YUD's ground truth recomputed from its .mat files with scipy.
"""

import math
import os

import numpy as np
import pytest

from vpaccel.vp import VPEstimate, segments_to_lines, vp_robust, vp_thesis

SHAPE = (480, 640)
YUD = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "yud-train")


def lines_through(vp, angles, *, rng=None, noise_px=0.0, noise_deg=0.0, dist=(60.0, 400.0)):
    """Unit lines through ``vp`` at ``angles`` (radians), each anchored at a point on it.

    Returns lines (N, 3) and the anchors (N, 2); noise moves the anchor across the line and
    turns the line about it.
    """
    angles = np.asarray(angles, np.float64)
    n = len(angles)
    d = np.linspace(dist[0], dist[1], n) if rng is None else rng.uniform(dist[0], dist[1], n)
    anchor = np.asarray(vp, np.float64) + d[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
    th = angles.copy()
    if noise_deg:
        th = th + np.radians(rng.normal(0.0, noise_deg, n))
    normal = np.column_stack([np.sin(th), -np.cos(th)])
    if noise_px:
        anchor = anchor + normal * rng.normal(0.0, noise_px, n)[:, None]
    c = -(normal * anchor).sum(axis=1)
    return np.column_stack([normal, c]), anchor


def random_lines(rng, n, shape=SHAPE):
    th = rng.uniform(0, np.pi, n)
    p = rng.uniform([0, 0], [shape[1], shape[0]], (n, 2))
    nrm = np.column_stack([np.sin(th), -np.cos(th)])
    return np.column_stack([nrm, -(nrm * p).sum(axis=1)])


def assert_sane(est: VPEstimate, n: int):
    assert isinstance(est, VPEstimate)
    assert 0.0 <= est.confidence <= 1.0 and math.isfinite(est.confidence)
    assert est.inliers.shape == (n,) and est.inliers.dtype == bool
    if est.vp is not None:
        assert all(math.isfinite(t) for t in est.vp)
    if est.vp_h is not None:
        assert np.isfinite(est.vp_h).all() and abs(np.linalg.norm(est.vp_h) - 1) < 1e-12


# ----------------------------------------------------------------------------- robust: accuracy


@pytest.mark.parametrize("vp", [(331.3, 187.7), (12.25, 470.5), (-250.0, 240.0), (900.0, -300.0)])
def test_exact_lines_recover_vp(vp, rng):
    lines, _ = lines_through(vp, rng.uniform(0, np.pi, 12), rng=rng)
    with np.errstate(all="raise"):
        est = vp_robust(lines, target="dominant", image_shape=SHAPE)
    assert est.vp is not None
    assert np.hypot(est.vp[0] - vp[0], est.vp[1] - vp[1]) < 1e-6
    assert est.inliers.all() and est.confidence > 0.9
    assert_sane(est, 12)


def test_noisy_lines_with_outliers_within_0p1_px(rng):
    """40 lines through the VP (anchor noise 0.05 px, angle noise 0.02 deg) and 20 outliers."""
    vp = (301.7, 203.2)
    for _ in range(5):
        good, anchors = lines_through(vp, rng.uniform(0.05, np.pi - 0.05, 40), rng=rng, noise_px=0.05,
                                      noise_deg=0.02)
        bad = random_lines(rng, 20)
        lines = np.vstack([good, bad])
        votes = np.concatenate([rng.uniform(50, 150, 40), rng.uniform(50, 150, 20)])
        order = rng.permutation(60)
        est = vp_robust(lines[order], votes[order], image_shape=SHAPE)
        assert est.vp is not None
        assert np.hypot(est.vp[0] - vp[0], est.vp[1] - vp[1]) < 0.1
        inl = est.inliers[np.argsort(order)]
        assert inl[:40].sum() >= 38 and inl[40:].sum() <= 3
        assert est.sigma_px is not None and est.sigma_px < 1.0


def test_anchor_points_are_used(rng):
    """Given the lines' own anchors, residuals are angular from there: same VP, no harm."""
    vp = (250.0, 150.0)
    lines, anchors = lines_through(vp, rng.uniform(0.1, 3.0, 15), rng=rng, noise_px=0.05, noise_deg=0.02)
    a = vp_robust(lines, points=anchors, image_shape=SHAPE)
    b = vp_robust(lines, image_shape=SHAPE)
    assert np.hypot(a.vp[0] - vp[0], a.vp[1] - vp[1]) < 0.1
    assert np.hypot(b.vp[0] - vp[0], b.vp[1] - vp[1]) < 0.1


def test_vp_far_outside_image(rng):
    vp = (20000.0, 260.0)  # nearly parallel lines, a far but finite VP
    lines, _ = lines_through(vp, np.pi + np.radians(np.linspace(-1.2, 1.2, 9)), dist=(19600, 20200))
    with np.errstate(all="raise"):
        est = vp_robust(lines, target="dominant", image_shape=SHAPE)
    assert est.vp is not None and not est.at_infinity
    assert abs(est.vp[0] - vp[0]) / vp[0] < 1e-6 and abs(est.vp[1] - vp[1]) < 1e-3
    # a VP that far is outside the forward region
    assert vp_robust(lines, target="forward", image_shape=SHAPE).vp is None


def test_votes_pick_the_heavier_family(rng):
    a, _ = lines_through((200.0, 200.0), rng.uniform(0.1, 3.0, 6), rng=rng)
    b, _ = lines_through((450.0, 260.0), rng.uniform(0.1, 3.0, 6), rng=rng)
    lines = np.vstack([a, b])
    votes = np.r_[np.full(6, 10.0), np.full(6, 100.0)]
    est = vp_robust(lines, votes, target="dominant", image_shape=SHAPE)
    assert np.hypot(est.vp[0] - 450, est.vp[1] - 260) < 1e-6
    assert est.inliers[6:].all() and not est.inliers[:6].any()
    est = vp_robust(lines, votes[::-1].copy(), target="dominant", image_shape=SHAPE)
    assert np.hypot(est.vp[0] - 200, est.vp[1] - 200) < 1e-6


# ----------------------------------------------------------------------------- robust: Manhattan, camera


def _manhattan_scene(rng, R, K, counts, noise_deg=0.0):
    """Lines toward the three VPs of rotation R (columns: directions) seen by K."""
    lines, truth = [], []
    for j, n in enumerate(counts):
        v = K @ R[:, j]
        truth.append(v)
        for _ in range(n):
            # a 3-D line of direction R[:, j] through a random point in front of the camera
            p = np.array([rng.uniform(-2, 2), rng.uniform(-1.5, 1.5), rng.uniform(3, 8)])
            q = p + 0.5 * R[:, j]
            a, b = K @ p, K @ q
            l = np.cross(a, b)
            l = l / np.hypot(l[0], l[1])
            if noise_deg:
                # turn the line about its image point of p
                x0 = a[:2] / a[2]
                th = math.atan2(-l[0], l[1]) + math.radians(rng.normal(0, noise_deg))
                nrm = np.array([math.sin(th), -math.cos(th)])
                l = np.array([nrm[0], nrm[1], -(nrm @ x0)])
            lines.append(l)
    return np.array(lines), truth


def _rot(yaw, pitch, roll):
    from vpaccel.camera import rotation_body_to_world  # any orthonormal matrix will do

    return rotation_body_to_world(math.radians(yaw), math.radians(pitch), math.radians(roll))


@pytest.mark.parametrize("angles", [(10, 5, 3), (-35, 2, -4), (40, -8, 10)])
def test_camera_forward_is_the_vp_nearest_the_axis(angles, rng):
    K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
    R = _rot(*angles)
    # the forward VP has the fewest lines: the choice is geometric, not by support
    counts = [6, 14, 10]
    lines, truth = _manhattan_scene(rng, R, K, counts)
    est = vp_robust(lines, camera=K, image_shape=SHAPE)
    z = [abs(R[2, j]) for j in range(3)]
    f = int(np.argmax(z))
    want = truth[f][:2] / truth[f][2]
    assert est.vp is not None
    assert np.hypot(est.vp[0] - want[0], est.vp[1] - want[1]) < 1e-6
    assert est.sigma_angle is not None and est.sigma_angle >= 0
    # which lines are inliers: exactly that family
    fam = np.repeat(np.arange(3), counts)
    assert est.inliers[fam == f].all()


def test_camera_accepts_k_like_objects(rng):
    from vpaccel.camera import Camera

    cam = Camera.from_hfov(640, 480, 70.0)
    lines, _ = lines_through((330.0, 230.0), rng.uniform(0.1, 3.0, 10), rng=rng)
    a = vp_robust(lines, camera=cam)
    b = vp_robust(lines, camera=cam.K)
    assert a.vp == b.vp and np.hypot(a.vp[0] - 330, a.vp[1] - 230) < 1e-6


# ----------------------------------------------------------------------------- robust: degenerate input


def test_no_lines():
    for x in (np.zeros((0, 3)), [], None):
        est = vp_robust(x, image_shape=SHAPE)
        assert est.vp is None and est.confidence == 0.0 and est.inliers.shape == (0,)


def test_one_line():
    est = vp_robust([[0.6, 0.8, -100.0]], image_shape=SHAPE)
    assert est.vp is None and est.confidence == 0.0
    assert_sane(est, 1)


def test_two_lines_meet_with_zero_confidence():
    lines, _ = lines_through((300.0, 200.0), [0.5, 2.0])
    est = vp_robust(lines, image_shape=SHAPE)
    assert np.hypot(est.vp[0] - 300, est.vp[1] - 200) < 1e-9
    assert est.confidence == 0.0  # two lines always meet: no evidence


@pytest.mark.parametrize("target", ["dominant", "forward"])
def test_all_parallel_lines_no_overflow(target):
    th = 0.3
    nrm = np.array([math.sin(th), -math.cos(th)])
    lines = np.column_stack([np.tile(nrm, (12, 1)), np.arange(12) * 25.0 - 100.0])
    with np.errstate(all="raise"):
        est = vp_robust(lines, target=target, image_shape=SHAPE)
    assert est.vp is None
    assert_sane(est, 12)
    if target == "dominant":
        # the direction at infinity is kept
        assert est.at_infinity and abs(est.vp_h[2]) < 1e-9
        assert abs(abs(est.vp_h[:2] @ np.array([math.cos(th), math.sin(th)])) - 1) < 1e-9


def test_nearly_parallel_lines_no_overflow():
    nrm = np.array([0.0, 1.0])
    lines = np.column_stack([np.tile(nrm, (6, 1)), -np.arange(6) * 30.0])
    lines[:, 0] = np.arange(6) * 1e-14  # meet about 1e15 px away
    lines[:, :2] /= np.linalg.norm(lines[:, :2], axis=1, keepdims=True)
    with np.errstate(all="raise"):
        est = vp_robust(lines, target="dominant", image_shape=SHAPE)
    assert_sane(est, 6)
    assert est.vp is None or max(abs(est.vp[0]), abs(est.vp[1])) < 1e8


def test_random_lines_low_confidence(rng):
    for _ in range(10):
        est = vp_robust(random_lines(rng, 30), rng.uniform(50, 150, 30), image_shape=SHAPE)
        assert_sane(est, 30)
        assert est.vp is None or est.confidence < 0.3


def test_identical_lines_and_zero_votes():
    l = np.array([[0.6, 0.8, -300.0]] * 5)
    est = vp_robust(l, image_shape=SHAPE)
    assert est.vp is None
    lines, _ = lines_through((300.0, 200.0), [0.3, 1.0, 2.0, 2.7])
    est = vp_robust(lines, [0, 0, 0, 0], image_shape=SHAPE)
    assert est.vp is None and est.confidence == 0.0


def test_deterministic(rng):
    good, _ = lines_through((301.7, 203.2), rng.uniform(0, np.pi, 30), rng=rng, noise_px=0.3, noise_deg=0.2)
    lines = np.vstack([good, random_lines(rng, 30)])
    votes = rng.integers(20, 200, 60)
    a = vp_robust(lines, votes, image_shape=SHAPE)
    for _ in range(3):
        b = vp_robust(lines.copy(), votes.copy(), image_shape=SHAPE)
        assert a.vp == b.vp and a.confidence == b.confidence
        assert np.array_equal(a.inliers, b.inliers) and np.array_equal(a.vp_h, b.vp_h)


@pytest.mark.parametrize("vp", [(301.7, 203.2), (900.0, -300.0)])
def test_answer_is_the_svd_irls_fixed_point(vp, rng):
    # The documented refinement, written out with the SVD of the stacked weighted lines
    # (not the normal-matrix eigenvector the implementation uses): one more step at the
    # answer must not move it.
    good, anchor = lines_through(vp, rng.uniform(0, np.pi, 25), rng=rng, noise_px=0.4, noise_deg=0.2)
    bad = random_lines(rng, 8)
    lines = np.vstack([good, bad])
    points = np.vstack([anchor, -(bad[:, 2:3] * bad[:, :2])])
    votes = rng.uniform(20, 200, len(lines))
    est = vp_robust(lines, votes, points=points, image_shape=SHAPE, target="dominant", n_vps=1)
    assert est.vp is not None and np.hypot(*(np.array(est.vp) - vp)) < 2.0
    h, w = SHAPE
    cx, cy, scale = (w - 1) / 2.0, (h - 1) / 2.0, max(h, w) / 2.0
    X, Y, W = est.vp_h
    v = np.array([(X - cx * W) / scale, (Y - cy * W) / scale, W])
    v /= np.linalg.norm(v)
    Ln = np.column_stack([lines[:, :2], (lines[:, 0] * cx + lines[:, 1] * cy + lines[:, 2]) / scale])
    Pn = (points - [cx, cy]) / scale
    sk = np.sqrt((v[2] * 1.5 / scale) ** 2 + ((v[:2] - v[2] * Pn) ** 2).sum(axis=1) * math.radians(0.5) ** 2)
    r = Ln @ v / sk / est.info["scale"]
    omega = votes / votes.max() * np.clip(1.0 - (r / 4.685) ** 2, 0.0, None) ** 2
    v_svd = np.linalg.svd(Ln * (np.sqrt(omega) / sk)[:, None])[2][-1]
    v_svd = v_svd if v_svd @ v >= 0 else -v_svd
    assert np.linalg.norm(v_svd - v) < 1e-9


def test_many_lines_use_the_strongest_for_pairs(rng):
    good, _ = lines_through((320.0, 200.0), rng.uniform(0, np.pi, 60), rng=rng)
    lines = np.vstack([good, random_lines(rng, 140)])
    votes = np.r_[np.full(60, 100.0), np.full(140, 10.0)]
    est = vp_robust(lines, votes, image_shape=SHAPE, max_pair_lines=20)
    assert np.hypot(est.vp[0] - 320, est.vp[1] - 200) < 1e-6


def test_unnormalised_and_segment_lines():
    segs = np.array([[0, 0, 100, 50], [0, 200, 100, 150], [0, 100, 200, 100.0]])
    l = segments_to_lines(segs)
    assert np.allclose(np.hypot(l[:, 0], l[:, 1]), 1)
    assert np.allclose((l[:, :2] * segs[:, :2]).sum(1) + l[:, 2], 0)
    est = vp_robust(l * 7.0, target="dominant", image_shape=SHAPE)
    assert np.hypot(est.vp[0] - 200, est.vp[1] - 100) < 1e-9
    assert segments_to_lines(np.zeros((0, 4))).shape == (0, 3)
    assert (segments_to_lines([[5, 5, 5, 5]]) == 0).all()  # degenerate segment


# ----------------------------------------------------------------------------- robust: bad input


@pytest.mark.parametrize(
    "kwargs, exc, name",
    [
        ({"lines": np.zeros((3, 2))}, ValueError, "lines"),
        ({"lines": np.full((3, 3), np.nan)}, ValueError, "lines"),
        ({"lines": "abc"}, TypeError, "lines"),
        ({"lines": np.ones((3, 3)), "votes": [1, 2]}, ValueError, "votes"),
        ({"lines": np.ones((3, 3)), "votes": [1, -2, 3]}, ValueError, "votes"),
        ({"lines": np.ones((3, 3)), "votes": "x"}, TypeError, "votes"),
        ({"lines": np.ones((3, 3)), "target": "up"}, ValueError, "target"),
        ({"lines": np.ones((3, 3)), "target": "forward"}, ValueError, "target"),
        ({"lines": np.ones((3, 3)), "camera": np.eye(2)}, ValueError, "camera"),
        ({"lines": np.ones((3, 3)), "image_shape": (0, 5)}, ValueError, "image_shape"),
        ({"lines": np.ones((3, 3)), "points": np.zeros((2, 2))}, ValueError, "points"),
        ({"lines": np.ones((3, 3)), "sigma_px": -1.0}, ValueError, "sigma_px"),
        ({"lines": np.ones((3, 3)), "chi": True}, TypeError, "chi"),
        ({"lines": np.ones((3, 3)), "max_pair_lines": 1}, ValueError, "max_pair_lines"),
    ],
)
def test_robust_bad_input(kwargs, exc, name):
    with pytest.raises(exc, match=f"`{name}`"):
        vp_robust(**kwargs)


# ----------------------------------------------------------------------------- thesis rule


HAND = np.array([
    [0, 0, 100, 100],      # y = x                     kept
    [0, 200, 100, 100],    # y = 200 - x               kept (theta = -pi/4)
    [0, 10, 100, 12],      # |theta| = 0.02 < 0.2      dropped
    [0, 60, 100, 110],     # y = x / 2 + 60            kept
    [300, 0, 300, 100],    # vertical (x1 == x2)       dropped
    [0, -300, 100, -100],  # y = 2 x - 300             kept
    [0, -100, 100, -200],  # y = -x - 100              kept
    [100, 100, 0, 0],      # theta = -3pi/4: |theta| > 1.3, dropped (endpoint order matters)
    [0, 0, 10, 10],        # length 14 < 20            dropped
], np.float64)


def test_thesis_rule_hand_example():
    """Kept: y=x, y=200-x, y=x/2+60, y=2x-300, y=-x-100. Consecutive intersections:
    (100, 100), (93.33, 106.67), (240, 180), (66.67, -166.67) -> the last has y < 0.
    Medians: x = 100, y = 106.67."""
    est = vp_thesis(HAND)
    assert est.inliers.tolist() == [True, True, False, True, False, True, True, False, False]
    assert est.info["n_intersections"] == 3
    assert est.vp[0] == pytest.approx(100.0, abs=1e-9)
    assert est.vp[1] == pytest.approx(320.0 / 3.0, abs=1e-9)
    assert est.method == "thesis" and est.confidence == pytest.approx(3 / 5)


def test_thesis_rule_on_lines_uses_line_angles():
    """Lines have no endpoint order: the same kept set except the reversed diagonal."""
    est = vp_thesis(segments_to_lines(HAND[[0, 1, 3, 5, 6]]))
    assert est.vp[0] == pytest.approx(100.0, abs=1e-9) and est.vp[1] == pytest.approx(320.0 / 3.0, abs=1e-9)
    rev = vp_thesis(segments_to_lines(HAND[[7]]))
    assert rev.inliers.tolist() == [True]  # a line at 45 degrees is kept whatever its endpoints


def test_thesis_rule_python2_integer_semantics():
    """Hand-computed. Slopes 0.25 and 0.7 floor-divide to the same integer (-1): Python 2
    drops their intersection, float keeps (66.67, 16.67). Slopes 0.25 and 1.5 (exact in
    float, so the extended end points are exact): lines (500, -2000, 0) and
    (3000, -2000, -154000), intersection (308e6, 77e6, 5e6) -> (61.6, 15.4), floored to
    (61, 15) by the integer division."""
    same = np.array([[0, 0, 100, 25], [0, -30, 100, 40]], np.float64)
    assert vp_thesis(same).vp == pytest.approx((200 / 3, 50 / 3))
    assert vp_thesis(same, arithmetic="python2").vp is None
    diff = np.array([[0, 0, 100, 25], [0, -77, 100, 73]], np.float64)
    assert vp_thesis(diff).vp == pytest.approx((61.6, 15.4))
    assert vp_thesis(diff, arithmetic="python2").vp == (61.0, 15.0)


def test_thesis_rule_degenerate():
    for x in (np.zeros((0, 4)), None, [[0, 0, 100, 5]], [[0, 0, 100, 100]]):
        est = vp_thesis(x)
        assert est.vp is None and est.confidence == 0.0
    # parallel kept lines: no intersection
    est = vp_thesis([[0, 0, 100, 100], [0, 50, 100, 150]])
    assert est.vp is None
    # an intersection at x < 0 only (y = x/2 + 100 and y = x + 150 meet at (-100, 50))
    assert vp_thesis([[0, 100, 100, 150], [0, 150, 100, 250]]).vp is None


def test_thesis_rule_bad_input():
    with pytest.raises(ValueError, match="`lines_or_segments`"):
        vp_thesis(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="`arithmetic`"):
        vp_thesis(HAND, arithmetic="int")
    with pytest.raises(ValueError, match="`arithmetic='python2'`"):
        vp_thesis(segments_to_lines(HAND), arithmetic="python2")


# ----------------------------------------------------------------------------- YUD reader


@pytest.fixture(scope="module")
def yud():
    if not os.path.isdir(YUD):
        pytest.skip(f"no YUD data at {YUD}")
    from vpaccel.datasets import yud_images

    return yud_images(YUD, ids=["P1040788", "P1020177"])


def test_yud_reader_against_scipy(yud):
    from scipy.io import loadmat

    from vpaccel.datasets import YUD_CORRIDORS

    cam = loadmat(os.path.join(YUD, "cameraParameters.mat"))
    f = float(cam["focal"][0, 0] / cam["pixelSize"][0, 0])
    pp = cam["pp"][0] - 1.0
    assert [i.id for i in yud] == ["P1020177", "P1040788"]
    for item in yud:
        vp = loadmat(os.path.join(YUD, item.id, f"{item.id}GroundTruthVP_CamParams.mat"))["vp"]
        k = int(np.argmax(np.abs(vp[2])))
        p = np.array([[f, 0, pp[0]], [0, f, pp[1]], [0, 0, 1]]) @ np.diag([1, -1, 1]) @ vp[:, k]
        assert item.forward == k
        assert np.allclose(item.forward_vp, p[:2] / p[2], atol=1e-9)
        assert item.corridor == (item.id in YUD_CORRIDORS)
        assert item.error_deg(item.forward_vp) < 1e-5
        assert item.error_deg(None) == math.inf
        # one focal length sideways from the principal point, on the axis: 45 degrees off
        img = item.load()
        assert img.shape == (480, 640, 3) and img.dtype == np.uint8


def test_angular_error():
    from vpaccel.datasets import angular_error_deg

    K = np.array([[500.0, 0, 300], [0, 500.0, 200], [0, 0, 1]])
    assert angular_error_deg((800.0, 200.0), [0, 0, 1], K) == pytest.approx(45.0)
    assert angular_error_deg((300.0, 200.0), [0, 0, -1], K) == pytest.approx(0.0)  # sign ignored
    assert angular_error_deg([1.0, 0.0, 0.0], [1, 0, 0], K) == pytest.approx(0.0)  # at infinity


def test_yud_reader_bad_folder(tmp_path):
    from vpaccel.datasets import yud_images

    with pytest.raises(FileNotFoundError, match="`root`"):
        yud_images(str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError, match="`root`"):
        yud_images(str(tmp_path))
    with pytest.raises(TypeError, match="`root`"):
        yud_images(3)


# ----------------------------------------------------------------------------- degenerate, with a camera


K_TEST = np.array([[400.0, 0, 319.5], [0, 400.0, 239.5], [0, 0, 1]])


def test_degenerate_inputs_with_camera(rng):
    """The Manhattan path sees the same degenerate inputs: None or low confidence, no NaN."""
    with np.errstate(all="raise"):
        assert vp_robust(np.zeros((0, 3)), camera=K_TEST).vp is None
        assert vp_robust([[0.6, 0.8, -100.0]], camera=K_TEST).vp is None
        th = 0.3
        nrm = np.array([math.sin(th), -math.cos(th)])
        par = np.column_stack([np.tile(nrm, (12, 1)), np.arange(12) * 25.0 - 100.0])
        est = vp_robust(par, camera=K_TEST, image_shape=SHAPE)
        assert_sane(est, 12)
        assert est.vp is None or est.confidence < 0.3
    for _ in range(10):
        est = vp_robust(random_lines(rng, 30), rng.uniform(50, 150, 30), camera=K_TEST, image_shape=SHAPE)
        assert_sane(est, 30)
        assert est.vp is None or est.confidence < 0.3


def test_camera_exact_lines_within_0p1_px(rng):
    """Lines through one point (no Manhattan partner) with a camera: the point, exactly."""
    vp = (350.25, 210.75)
    good, _ = lines_through(vp, rng.uniform(0.05, np.pi - 0.05, 20), rng=rng)
    lines = np.vstack([good, random_lines(rng, 8)])
    est = vp_robust(lines, camera=K_TEST, image_shape=SHAPE)
    assert np.hypot(est.vp[0] - vp[0], est.vp[1] - vp[1]) < 1e-6
