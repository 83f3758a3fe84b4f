"""vpaccel.confidence: the calibrated confidence and sigma_px.

References not written here: a Monte Carlo of noisy lines (the empirical spread of their
least-squares intersection) for the covariance, and rendered corridors with exact ground
truth for the meaning of the confidence.
"""

import math

import numpy as np
import pytest

from vpaccel.confidence import MODEL, TOLERANCE_PX, calibrate, features, vp_quality, work_scale


def _lines_through(vp, angles_deg, offsets=None):
    a = np.radians(angles_deg)
    n = np.column_stack([np.sin(a), -np.cos(a)])
    c = -(n @ np.asarray(vp, float))
    if offsets is not None:
        c = c + offsets
    return np.column_stack([n, c])


ANGLES = [15, 35, 60, 80, 100, 125, 150, 170]


def test_no_vp_is_zero():
    q = vp_quality(None, _lines_through((10, 10), ANGLES))
    assert q.confidence == 0.0 and q.sigma_px is None and q.cov is None
    assert vp_quality((np.nan, 3.0), _lines_through((10, 10), ANGLES)).confidence == 0.0


def test_covariance_matches_a_monte_carlo(rng):
    """The lines' offsets get N(0, 1 px) noise; over many draws the least-squares
    intersection spreads as the covariance (before the calibrated factor) predicts."""
    vp = np.array([300.0, 160.0])
    est, pred = [], []
    for _ in range(600):
        L = _lines_through(vp, ANGLES, rng.normal(0, 1.0, len(ANGLES)))
        A, b = L[:, :2], -L[:, 2]
        v = np.linalg.lstsq(A, b, rcond=None)[0]
        _, sup, cov = features(v, L, work_scale=1.0)
        assert sup.sum() >= 6
        est.append(v)
        pred.append(cov)
    emp = np.cov(np.array(est).T)
    mean_pred = np.mean(pred, axis=0)
    ev_emp, ev_pred = np.linalg.eigvalsh(emp), np.linalg.eigvalsh(mean_pred)
    # lines beyond the 2 px support band are dropped now and then: a loose match
    assert ev_pred == pytest.approx(ev_emp, rel=0.3)


def test_confidence_grows_with_support_and_falls_with_noise(rng):
    vp = (250.0, 140.0)
    few = vp_quality(vp, _lines_through(vp, ANGLES[:3])).confidence
    many = vp_quality(vp, _lines_through(vp, ANGLES)).confidence
    noisy = vp_quality(vp, _lines_through(vp, ANGLES, rng.normal(0, 1.5, len(ANGLES)))).confidence
    assert few < many and noisy < many
    far = vp_quality((20.0, 300.0), _lines_through(vp, ANGLES)).confidence  # lines miss it
    assert far < 0.05


def test_thesis_rule_is_trusted_less_for_the_same_geometry():
    vp = (250.0, 140.0)
    L = _lines_through(vp, ANGLES)
    assert vp_quality(vp, L, thesis=True).confidence < vp_quality(vp, L).confidence


def test_work_scale():
    assert work_scale("default", (324, 576)) == 1.0
    assert work_scale("default", (720, 1280)) == pytest.approx(0.5)
    assert work_scale("thesis", (720, 1280)) == 1.0


def test_scale_changes_pixels_not_meaning():
    """The same frame at twice the size (lines scaled) gets the same confidence on a
    preset that works at a fixed width, and twice the sigma in input pixels."""
    vp = np.array([250.0, 140.0])
    L = _lines_through(vp, ANGLES, np.linspace(-0.5, 0.5, len(ANGLES)))
    L2 = L.copy()
    L2[:, 2] *= 2
    q1 = vp_quality(vp, L, work_scale=1.0)
    q2 = vp_quality(2 * vp, L2, work_scale=0.5)
    assert q2.confidence == pytest.approx(q1.confidence)
    assert q2.sigma_px == pytest.approx(2 * q1.sigma_px)


def test_model_is_complete():
    assert len(MODEL["weights"]) == len(MODEL["names"]) and MODEL["sigma_factor"] > 0
    assert TOLERANCE_PX == 3.0


def test_detect_reports_the_calibrated_values():
    import vpaccel
    from vpaccel.camera import Camera
    from vpaccel.sim import Corridor, render_frame
    from vpaccel.camera import Pose

    frame = render_frame(Corridor(seed=3), Camera.ardrone2(576, 324), Pose(x=3.0, z=1.0), device="cpu")
    img = np.ascontiguousarray(np.asarray(frame.image)[..., :3])
    for preset in ("default", "thesis"):
        d = vpaccel.detect(img, preset=preset, backend="reference")
        assert 0.0 <= d.confidence <= 1.0
        q = vp_quality(d.vp, d.lines, d.votes, work_scale=work_scale(preset, img.shape), thesis=preset == "thesis")
        assert d.confidence == pytest.approx(q.confidence) and d.sigma_px == q.sigma_px
        assert calibrate(d, work_scale=work_scale(preset, img.shape)).confidence == pytest.approx(d.confidence)
    d = vpaccel.detect(img, preset="default", backend="reference")
    err = math.hypot(d.vp[0] - frame.truth.vp[0], d.vp[1] - frame.truth.vp[1])
    # a clean render found to well under 3 px is trusted, as the calibration says it should be
    assert err < TOLERANCE_PX and d.confidence > 0.7


def test_near_share_counts_the_lines_passing_2_to_10_px_away():
    vp = (200.0, 120.0)
    offsets = np.array([0.0, 0.5, -1.5, 3.0, -6.0, 9.5, 12.0, -40.0])  # signed distances, px
    L = _lines_through(vp, ANGLES, offsets)
    names = list(MODEL["names"])
    x, sup, _ = features(vp, L)
    assert len(x) == len(names) and sup.tolist() == [True, True, True, False, False, False, False, False]
    assert x[names.index("near_share")] == pytest.approx(3 / 8)  # 3.0, -6.0 and 9.5 px
    # at the working size: half the input's pixels, so the same lines are nearer
    x2, sup2, _ = features(vp, L, work_scale=0.5)
    assert sup2.sum() == 4 and x2[names.index("near_share")] == pytest.approx(3 / 8)  # 3->1.5 supports; 12->6 near


def test_the_batch_directions_count_equals_each_frames():
    """``_count_directions_batch`` (a batch's frames in one compiled call, as the detector's
    batches use it) gives each frame's ``_count_directions``: frames with no lines, with
    lines of a = b = 0, with every line through the VP, and random clutter."""
    from vpaccel.confidence import _count_directions, _count_directions_batch

    rng = np.random.default_rng(11)
    frames, vps = [], []
    for f in range(40):
        n = int(rng.integers(0, 60)) if f % 7 else 0
        vp = (float(rng.uniform(0, 576)), float(rng.uniform(0, 324)))
        t = rng.uniform(0, np.pi, n)
        a, b = np.cos(t), np.sin(t)
        c = -(a * vp[0] + b * vp[1]) + rng.normal(0, 3.0, n) * (f % 3)
        lines = np.column_stack([a, b, c]) * rng.uniform(0.5, 4.0, (n, 1))
        if n > 2 and f % 5 == 0:
            lines[1, :2] = 0.0
        frames.append(lines.reshape(-1, 3))
        vps.append(vp)
    want = [_count_directions(x, v, 0.5) for x, v in zip(frames, vps)]
    assert _count_directions_batch(frames, vps, 0.5) == want
    assert len(set(want)) > 3  # (the frames differ)
    assert _count_directions_batch([], [], 0.5) == []
