"""VPTracker: convergence, following, outliers, outages, consistency, the thesis's exact EKF."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpaccel.camera import Camera
from vpaccel.track import TrackUpdate, VPTracker, wrap_half_pi

SHAPE = (360, 640)


def _segments(vp, rng, n=12, *, angle_noise=0.0, length=(40.0, 120.0)):
    """Segments whose lines pass through ``vp`` (plus angle noise), spread over the image."""
    vp = np.asarray(vp, dtype=np.float64)
    out = []
    while len(out) < n:
        p = rng.uniform([0, 0], [SHAPE[1] - 1, SHAPE[0] - 1])
        d = vp - p
        if np.hypot(*d) < 60:
            continue
        a = math.atan2(d[1], d[0]) + rng.normal(0.0, angle_noise)
        L = rng.uniform(*length)
        u = np.array([math.cos(a), math.sin(a)])
        out.append(np.r_[p - 0.5 * L * u, p + 0.5 * L * u])
    return np.array(out)


def _random_lines(rng, n):
    """Segments of random directions: outliers for the VP."""
    p = rng.uniform([0, 0], [SHAPE[1] - 1, SHAPE[0] - 1], size=(n, 2))
    a = rng.uniform(0, np.pi, n)
    L = rng.uniform(40, 120, n)
    u = np.stack([np.cos(a), np.sin(a)], axis=1)
    return np.hstack([p - 0.5 * L[:, None] * u, p + 0.5 * L[:, None] * u])


def test_wrap_half_pi():
    a = np.array([0.0, math.pi / 2, -math.pi / 2, math.pi, 3.0, -3.0, 1.6])
    w = wrap_half_pi(a)
    assert np.all(w > -math.pi / 2 - 1e-12) and np.all(w <= math.pi / 2 + 1e-12)
    assert np.allclose(np.sin(2 * w), np.sin(2 * a))  # same line direction modulo pi
    assert wrap_half_pi(-math.pi / 2) == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("mode, frames", [("default", 10), ("thesis", 80)])
def test_converges_from_the_centre_to_a_fixed_vp(mode, frames):
    """The thesis's filter gets there slowly (its R grows with the gap to the measurement)."""
    rng = np.random.default_rng(1)
    vp = (430.0, 140.0)
    trk = VPTracker(SHAPE, mode=mode)
    assert trk.vp == ((SHAPE[1] - 1) / 2, (SHAPE[0] - 1) / 2)
    for _ in range(frames):
        u = trk.step(_segments(vp, rng, angle_noise=0.003))
    assert isinstance(u, TrackUpdate)
    assert np.hypot(*(np.array(trk.vp) - vp)) < 1.5
    assert u.used > 0


def test_follows_a_moving_vp():
    rng = np.random.default_rng(2)
    trk = VPTracker(SHAPE, dt=1 / 30)
    errs = []
    for k in range(150):
        vp = (200.0 + 2.0 * k, 170.0 + 20 * math.sin(k / 20))  # 60 px/s sideways
        trk.step(_segments(vp, rng, angle_noise=0.003))
        if k >= 30:
            errs.append(np.hypot(*(np.array(trk.vp) - vp)))
    assert max(errs) < 6.0
    assert np.median(errs) < 3.0


def test_yaw_rate_input_leads_the_vp():
    cam = Camera.ardrone2(640, 360)
    trk = VPTracker(SHAPE, camera=cam, x0=(cam.cx, cam.cy), p0=0.01)
    trk.predict(dt=0.1, yaw_rate=0.5)
    # at the principal point the VP moves fx * yaw_rate * dt to the right (yaw > 0 looks left)
    assert trk.vp[0] - cam.cx == pytest.approx(cam.fx * 0.5 * 0.1)
    assert trk.x_prior[0] == trk.x[0]
    with pytest.raises(ValueError, match="camera"):
        VPTracker(SHAPE).predict(yaw_rate=0.1)
    # nose down: the VP moves up by fy * pitch_rate * dt at the principal point
    trk2 = VPTracker(SHAPE, camera=cam, x0=(cam.cx, cam.cy), p0=0.01)
    trk2.predict(dt=0.1, pitch_rate=0.2)
    assert cam.cy - trk2.vp[1] == pytest.approx(cam.fy * 0.2 * 0.1)


def test_yaw_rate_input_follows_a_turn_without_lag():
    """A turn at 0.3 rad/s (the VP moves about 100 px/s at 640 px): fed the IMU's yaw rate,
    the filter leads with the prediction; without it, it lags behind the lines."""
    cam = Camera.ardrone2(640, 360)
    rate, dt = 0.3, 1 / 30
    errs = {}
    for use in (True, False):
        rng = np.random.default_rng(10)
        trk = VPTracker(SHAPE, camera=cam, dt=dt)
        yaw, e = -0.2, []
        for k in range(60):
            yaw += rate * dt
            vp = (cam.cx + cam.fx * math.tan(yaw), cam.cy)  # level camera: pure heading
            trk.step(_segments(vp, rng, angle_noise=0.003), yaw_rate=rate if use else None)
            if k >= 15:
                e.append(trk.vp[0] - vp[0])
        errs[use] = np.array(e)
    assert np.abs(errs[True]).max() < 1.0
    assert np.abs(errs[True]).mean() < 0.5 * np.abs(errs[False]).mean()


def test_rejects_outlier_lines():
    rng = np.random.default_rng(3)
    vp = (300.0, 190.0)
    clean = VPTracker(SHAPE)
    dirty = VPTracker(SHAPE)
    rejected = 0
    for _ in range(40):
        good = _segments(vp, rng, angle_noise=0.003)
        bad = _random_lines(rng, 8)  # 40% of the lines point elsewhere
        clean.step(good)
        u = dirty.step(np.vstack([bad[:4], good, bad[4:]]))
        rejected += u.rejected
    assert np.hypot(*(np.array(dirty.vp) - vp)) < 1.5
    assert np.hypot(*(np.array(dirty.vp) - np.array(clean.vp))) < 1.5
    assert rejected > 40 * 8 * 0.8


def test_one_bad_line_does_not_reset_the_covariance():
    rng = np.random.default_rng(4)
    trk = VPTracker(SHAPE)
    for _ in range(10):
        trk.step(_segments((320, 180), rng, angle_noise=0.003))
    P = trk.P.copy()
    u = trk.step(np.vstack([_segments((320, 180), rng, angle_noise=0.003), [[0, 300, 600, 310]]]))
    assert u.rejected >= 1
    assert np.trace(trk.P) < 2 * np.trace(P)


def test_survives_100_frames_without_lines_and_recovers():
    rng = np.random.default_rng(5)
    trk = VPTracker(SHAPE)
    for _ in range(10):
        trk.step(_segments((350, 170), rng, angle_noise=0.003))
    ceiling = (0.5 * SHAPE[1]) ** 2
    for k in range(100):
        u = trk.step(None if k % 2 else np.zeros((0, 4)))
        assert np.isfinite(trk.x).all() and np.isfinite(trk.P).all()
        assert u.used == 0 and u.nis == ()
        assert max(np.linalg.eigvalsh(trk.P)) <= ceiling * (1 + 1e-9)
    assert trk.vp == pytest.approx((350, 170), abs=1.0)  # predict-only frames keep the state
    for _ in range(10):
        trk.step(_segments((250, 200), rng, angle_noise=0.003))
    assert np.hypot(*(np.array(trk.vp) - (250, 200))) < 2.0


def test_process_noise_is_a_density():
    """A frame-rate change does not retune the filter: 1 s of prediction gives one P."""
    a = VPTracker(SHAPE, dt=1 / 30, x0=(320, 180), p0=0.01)
    b = VPTracker(SHAPE, dt=1 / 60, x0=(320, 180), p0=0.01)
    for _ in range(30):
        a.predict()
    for _ in range(60):
        b.predict()
    assert np.allclose(a.P, b.P)


def test_nis_is_chi_square_when_the_noise_matches():
    """The filter is consistent: the mean NIS of lines with the modelled noise is about 1."""
    rng = np.random.default_rng(6)
    trk = VPTracker(SHAPE, sigma_px=0.0, sigma_perp=0.0, sigma_angle=0.004, q=1e-12)
    nis = []
    for k in range(200):
        u = trk.step(_segments((330, 170), rng, n=10, angle_noise=0.004))
        if k > 20:
            nis.extend(u.nis)
    assert len(nis) > 1500
    assert 0.8 < np.mean(nis) < 1.25
    assert trk.nis == list(u.nis)


def test_joseph_form_keeps_the_covariance_symmetric_positive():
    rng = np.random.default_rng(7)
    trk = VPTracker(SHAPE)
    for _ in range(50):
        trk.step(_segments((320, 150), rng, angle_noise=0.002))
        assert np.allclose(trk.P, trk.P.T)
        assert np.all(np.linalg.eigvalsh(trk.P) > 0)
    assert np.array_equal(trk.x_post, trk.x) and np.array_equal(trk.P_post, trk.P)


def test_raw_lines_and_points_are_accepted():
    rng = np.random.default_rng(8)
    segs = _segments((380, 160), rng, angle_noise=0.002)
    p1, p2 = segs[:, :2], segs[:, 2:]
    lines = np.cross(np.c_[p1, np.ones(len(p1))], np.c_[p2, np.ones(len(p2))])
    a, b, c = VPTracker(SHAPE), VPTracker(SHAPE), VPTracker(SHAPE)
    for _ in range(20):
        a.step(segs)
        b.step((lines, 0.5 * (p1 + p2)))
        c.step(lines)  # full lines: the chord through the image stands for the segment
    for t in (a, b, c):
        assert np.hypot(*(np.array(t.vp) - (380, 160))) < 1.5


def _thesis_reference(x, P, lines, m):
    """The thesis's EKF function (Appendix B) transcribed with numpy matrices."""
    x = np.array(x, dtype=np.float64).reshape(2, 1)
    P = np.array(P, dtype=np.float64)
    count = 0
    for x1, y1 in lines:
        theta = np.arctan2(m[1] - y1, m[0] - x1)
        h_theta = np.arctan2(x[1, 0] - y1, x[0, 0] - x1)
        y = theta - h_theta
        d2 = (x[0, 0] - x1) ** 2 + (x[1, 0] - y1) ** 2
        H = np.array([[-(x[1, 0] - y1) / d2, (x[0, 0] - x1) / d2]])
        omega = abs(m[0] - x[0, 0])
        R = np.array([[((omega / 3.0 * np.pi) % (np.pi - 0.01)) ** 2 + 0.01]]) if omega > 3 else np.array([[0.01]])
        gate = 1 if count < 5 else 0.2
        if abs(y) < gate:
            count += 1
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            x = x + K * y
            P = (np.eye(2) - K @ H) @ P
        else:
            P = np.array([[1250.0, 0.0], [0.0, 1250.0]])
    return x.ravel(), P


def test_thesis_mode_matches_a_hand_computed_update():
    """One line from (0, 0), state (320, 180), P = 1000 I, measured VP (330, 180): by hand."""
    trk = VPTracker(SHAPE, mode="thesis", x0=(320.0, 180.0))
    seg = np.array([[0.0, 0.0, 165.0, 90.0]])  # kept: |theta| = 0.4996 rad, length 188
    import vpaccel.track as T

    m = T.as_lines(seg, SHAPE)
    m.vp = (330.0, 180.0)
    trk._update_thesis(m)  # the frame's measurement given directly
    # by hand: y = atan2(180, 330) - atan2(180, 320); d^2 = 320^2 + 180^2 = 134800;
    # H = (-180, 320) / 134800; w = 10 > 3: R = ((10 pi / 3) mod (pi - 0.01))^2 + 0.01
    y = math.atan2(180, 330) - math.atan2(180, 320)
    H = np.array([-180.0, 320.0]) / 134800.0
    R = math.fmod(10 * math.pi / 3, math.pi - 0.01) ** 2 + 0.01
    S = 1000.0 * H @ H + R
    K = 1000.0 * H / S
    assert trk.x == pytest.approx(np.array([320.0, 180.0]) + K * y, abs=1e-12)
    assert trk.P == pytest.approx(1000.0 * (np.eye(2) - np.outer(K, H)), abs=1e-9)


def test_thesis_mode_matches_the_listing_over_a_sequence():
    rng = np.random.default_rng(9)
    trk = VPTracker(SHAPE, mode="thesis")
    x, P = np.array(trk.x), np.array(trk.P)
    import vpaccel.track as T

    resets = 0
    for k in range(12):
        segs = np.vstack([_segments((400, 150), rng, n=8, angle_noise=0.01), _random_lines(rng, 3)])
        m = T.as_lines(segs, SHAPE)
        keep = trk._thesis_kept(m)
        meas = (400 + rng.normal(0, 5), 150 + rng.normal(0, 5))
        m.vp = meas
        used, rej, _, _ = trk._update_thesis(m)
        resets += rej
        x, P = _thesis_reference(x, P, m.start[keep], meas)
        assert trk.x == pytest.approx(x, abs=1e-9)
        assert trk.P == pytest.approx(P, rel=1e-9, abs=1e-9)
    assert resets > 0  # the sequence exercised the covariance reset


def test_thesis_mode_keeps_the_state_without_intersections():
    trk = VPTracker(SHAPE, mode="thesis")
    x, P = trk.x.copy(), trk.P.copy()
    u = trk.step(np.array([[0.0, 10.0, 600.0, 12.0]]))  # one near-horizontal line: filtered, no VP
    assert u.used == 0 and np.array_equal(trk.x, x) and np.array_equal(trk.P, P)
    trk.predict(dt=5.0)  # no process noise in the thesis
    assert np.array_equal(trk.P, P)


def test_vp_measurement_mode_smooths_and_gates_the_detections_vp():
    from vpaccel.detector import Detection

    rng = np.random.default_rng(11)
    trk = VPTracker(SHAPE, measurement="vp", q=1e-8)
    lines = np.array([[1.0, 0.0, -100.0]])
    errs = []
    for k in range(60):
        vp = (400.0 + rng.normal(0, 0.5), 150.0 + rng.normal(0, 0.5))
        if k == 40:
            vp = (100.0, 300.0)  # one wild detection
        det = Detection(vp=vp, lines=lines, votes=np.array([100]), inliers=np.array([True]), confidence=0.9,
                        sigma_px=0.5)
        u = trk.step(det)
        if k == 40:
            assert u.used == 0  # gated
        if k > 10:
            errs.append(np.hypot(trk.vp[0] - 400.0, trk.vp[1] - 150.0))
    assert max(errs) < 0.5 and np.median(errs) < 0.25  # smoother than one detection (0.7 px)
    # bare lines have no VP of their own: the line model stands in
    u = trk.step(_segments((400.0, 150.0), rng, angle_noise=0.003))
    assert u.used > 0 and len(u.nis) == u.used


def test_bad_arguments():
    with pytest.raises(ValueError, match="mode"):
        VPTracker(SHAPE, mode="fancy")
    with pytest.raises(ValueError, match="measurement"):
        VPTracker(SHAPE, measurement="points")
    with pytest.raises(ValueError, match="image_shape"):
        VPTracker((0, 10))
    with pytest.raises(TypeError, match="image_shape"):
        VPTracker(5)
    with pytest.raises(TypeError, match="unknown tuning"):
        VPTracker(SHAPE, q_noise=1.0)
    with pytest.raises(ValueError, match="x0"):
        VPTracker(SHAPE, x0=(1.0, np.nan))
    with pytest.raises(ValueError, match="dt"):
        VPTracker(SHAPE, dt=0)
    trk = VPTracker(SHAPE)
    with pytest.raises(ValueError, match="measurement"):
        trk.update(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="measurement"):
        trk.update(np.array([[0.0, 0.0, 0.0]]))


def _detection(rng, vp=(300.0, 170.0)):
    """A Detection of segments through ``vp`` (as the detector gives it)."""
    from vpaccel.core.segments import Segments
    from vpaccel.detector import Detection

    ends = _segments(vp, rng)
    p1, p2 = np.c_[ends[:, :2], np.ones(len(ends))], np.c_[ends[:, 2:], np.ones(len(ends))]
    lines = np.cross(p1, p2)
    lines /= np.hypot(lines[:, 0], lines[:, 1])[:, None]
    n = len(ends)
    seg = Segments(lines, ends, np.hypot(*(ends[:, 2:] - ends[:, :2]).T), np.full(n, 50), np.full(n, 50),
                   np.zeros(n), np.arange(n))
    return Detection(vp=vp, lines=lines, votes=np.full(n, 50), inliers=np.ones(n, bool), confidence=0.9,
                     sigma_px=0.5, segments=seg)


@pytest.mark.parametrize("mode", ["default", "thesis"])
def test_regression_huge_finite_inputs_never_give_inf(mode, rng):
    """Regression (hostile s7 #6): finite but huge segments (1e200) gave vp=(inf, inf), and a
    huge yaw rate drove the VP to 9e300 and then inf. Such inputs are refused with a
    ValueError naming the argument and the range; accepted ones keep the state finite."""
    import warnings

    cam = Camera.ardrone2(SHAPE[1], SHAPE[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (no overflow RuntimeWarning either)
        trk = VPTracker(SHAPE, mode=mode, camera=cam)
        for bad in (np.array([[0, 0, 1e200, 1e200], [0, 1e200, 1e200, 0]]),
                    np.array([[1.0, 0.0, -1e200], [0.0, 1.0, -1e200]])):
            with pytest.raises(ValueError, match=r"`measurement`.*within \+-1e\+08 px; got 1e\+200"):
                trk.step(bad)
        with pytest.raises(ValueError, match=r"`measurement`.*points.*1e\+08"):
            trk.step((np.array([[1.0, 0.0, -10.0]]), np.array([[10.0, 1e300]])))
        with pytest.raises(ValueError, match=r"`x0` must lie within"):
            VPTracker(SHAPE, x0=(1e300, 0.0))
        for name in ("yaw_rate", "pitch_rate"):
            with pytest.raises(ValueError, match=rf"`{name}` must be in \[-1000, 1000\]; got 1e\+300"):
                trk.step(None, **{name: 1e300})
        # the largest rates accepted, over a long outage and a huge dt: finite, then it recovers
        for _ in range(200):
            trk.step(None, dt=1e300, yaw_rate=1e3, pitch_rate=-1e3)
        assert np.isfinite(trk.x).all() and np.isfinite(trk.P).all()
        assert np.all(np.abs(trk.x) <= 1e8)
        segs = _segments((300.0, 170.0), rng)
        for _ in range(10):
            u = trk.step(segs)
        assert np.isfinite(u.vp).all() and np.isfinite(u.vp_cov).all()
        if mode == "default":
            assert abs(u.vp[0] - 300.0) < 1.0 and abs(u.vp[1] - 170.0) < 1.0
        # near-parallel segments meet far away: the state is held, finite
        far = np.array([[0.0, 10.0, 600.0, 10.0 + 1e-7], [0.0, 300.0, 600.0, 300.0 - 1e-7]])
        u = VPTracker(SHAPE, mode=mode).step(far)
        assert np.isfinite(u.vp).all() and np.isfinite(u.vp_cov).all()


def test_regression_lines_outside_the_image_are_not_measured():
    """Regression: a line parallel to an image axis outside the image (x = 1000 in a
    640-wide frame) was taken as crossing it."""
    u = VPTracker(SHAPE).step(np.array([[1.0, 0.0, -1000.0], [0.0, 1.0, -1000.0]]))
    assert u.used == 0 and u.measured is None and u.vp == ((SHAPE[1] - 1) / 2, (SHAPE[0] - 1) / 2)


def test_regression_hand_built_detections_are_checked(rng):
    """Regression (hostile s7 #12): a Detection edited to a NaN VP steered the filter to
    (379.8, 22470.1), and ``segments="junk"`` raised AttributeError from inside it."""
    import dataclasses

    det = _detection(rng)
    good = VPTracker(SHAPE).step(det)
    assert abs(good.vp[0] - 300.0) < 1.0
    for mode in ("default", "thesis"):
        trk = VPTracker(SHAPE, mode=mode)
        for vp in ((math.nan, 1.0), (math.inf, 1.0), "junk", (1.0, 2.0, 3.0)):
            with pytest.raises(ValueError, match="`measurement` Detection's `vp` must be None or a finite"):
                trk.step(dataclasses.replace(det, vp=vp))
        with pytest.raises(ValueError, match=r"`measurement` VP must lie within"):
            trk.step(dataclasses.replace(det, vp=(1e300, 1.0)))
        with pytest.raises(TypeError, match="`measurement` Detection's `segments` must be None or a vpaccel Segments"):
            trk.step(dataclasses.replace(det, segments="junk"))
        with pytest.raises(TypeError, match="`measurement`"):
            trk.step(dataclasses.replace(det, segments=None, lines="junk"))
        with pytest.raises(ValueError, match="`measurement` Detection's segments must have"):
            trk.step(dataclasses.replace(det, segments=det.segments._replace(lengths=det.segments.lengths[:2])))
        assert trk.frames == 0  # nothing was applied
    assert VPTracker(SHAPE).step(dataclasses.replace(det, vp=None)).vp is not None
