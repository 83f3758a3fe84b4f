"""The front end's cost per frame on one CPU core: the VP tracker and the corridor geometry.

The tracker must stay well under 0.1 ms a frame so that it never limits the detector's
rate (issue 9). Each case feeds a fixed, seeded frame shaped like the default preset's
output on a rendered corridor at 0.2 Mpx (60 segments, 25 of them through the VP, the
rest of other directions), warms up outside the timed region, and checks its answer after
timing. pytest-benchmark group: ``front``.

    pytest bench/test_track.py --benchmark-group-by=group -q
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpaccel.camera import Camera, Pose
from vpaccel.detect import Detection
from vpaccel.segments import Segments
from vpaccel.track import VPTracker

W, H = 596, 336
CAM = Camera.ardrone2(W, H)
VP = (W - 1) / 2.0, (H - 1) / 2.0


def _detection(seed: int = 0, n_good: int = 25, n_bad: int = 35) -> Detection:
    rng = np.random.default_rng(seed)
    segs = []
    for _ in range(n_good):
        p = rng.uniform([0, 0], [W - 1, H - 1])
        while math.hypot(*(p - VP)) < 40:
            p = rng.uniform([0, 0], [W - 1, H - 1])
        a = math.atan2(VP[1] - p[1], VP[0] - p[0]) + rng.normal(0, 0.003)
        L = rng.uniform(15, 120)
        u = np.array([math.cos(a), math.sin(a)])
        segs.append(np.r_[p - 0.5 * L * u, p + 0.5 * L * u])
    for _ in range(n_bad):
        p = rng.uniform([0, 0], [W - 1, H - 1])
        a = rng.uniform(0, math.pi)
        L = rng.uniform(15, 60)
        u = np.array([math.cos(a), math.sin(a)])
        segs.append(np.r_[p - 0.5 * L * u, p + 0.5 * L * u])
    e = np.array(segs)
    p1 = np.c_[e[:, :2], np.ones(len(e))]
    p2 = np.c_[e[:, 2:], np.ones(len(e))]
    lines = np.cross(p1, p2)
    lines /= np.hypot(lines[:, 0], lines[:, 1])[:, None]
    lengths = np.hypot(e[:, 2] - e[:, 0], e[:, 3] - e[:, 1])
    n = len(e)
    seg = Segments(lines, e, lengths, lengths.astype(np.int64), lengths.astype(np.int64), np.full(n, 0.3),
                   np.arange(n))
    return Detection(vp=VP, lines=lines, votes=lengths.astype(np.int64), inliers=np.ones(n, bool), confidence=0.9,
                     sigma_px=0.4, segments=seg)


FRAMES = [_detection(seed) for seed in range(8)]


def _run_tracker(benchmark, mode):
    trk = VPTracker((H, W), mode=mode, camera=CAM)
    for d in FRAMES * 4:  # converge, outside the timed region
        trk.step(d)
    it = iter(range(10 ** 9))

    def one():
        return trk.step(FRAMES[next(it) % len(FRAMES)])

    u = benchmark(one)
    assert math.hypot(u.vp[0] - VP[0], u.vp[1] - VP[1]) < 1.5
    return u


@pytest.mark.benchmark(group="front")
def test_tracker_default_step(benchmark):
    """predict + update of the default filter on a 60-segment frame."""
    u = _run_tracker(benchmark, "default")
    assert u.used >= 15 and u.rejected >= 25


@pytest.mark.benchmark(group="front")
def test_tracker_thesis_step(benchmark):
    """The thesis's sequential EKF (Python loop over the kept lines)."""
    _run_tracker(benchmark, "thesis")


@pytest.mark.benchmark(group="front")
def test_tracker_predict_only(benchmark):
    """A frame without lines: the prediction alone."""
    trk = VPTracker((H, W), camera=CAM)
    trk.step(FRAMES[0])
    u = benchmark(trk.step, None)
    assert u.used == 0 and np.isfinite(trk.P).all()


@pytest.mark.benchmark(group="front")
def test_corridor_pose(benchmark):
    """Heading, pitch, offset and height from the four boundary lines of an exact view."""
    from vpaccel.geometry import corridor_pose

    pose = Pose(3.0, 0.3, 1.1)
    segs = []
    for y_e, z_e in ((0.75, 0.0), (-0.75, 0.0), (0.75, 2.5), (-0.75, 2.5)):
        pts = np.array([[pose.x + 1.0, y_e, z_e], [pose.x + 8.0, y_e, z_e]])
        uv = CAM.project(pts, pose)
        segs.append(np.r_[uv[0], uv[1]])
    det = _detection(1)
    seg_all = np.vstack([det.segments.endpoints, np.array(segs)])
    vp = CAM.vanishing_point(pose=pose)
    r = benchmark(corridor_pose, seg_all, CAM, width=1.5, vp=vp)
    assert abs(r.offset - pose.y) < 0.01 and abs(r.height - pose.z) < 0.01
