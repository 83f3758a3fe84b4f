"""``vpaccel.cpu_votes``: the CPU path's votes counted by a Warp CPU kernel give the
twins' counts (those of their compiled loop), peaks, lines and detections bit for bit, and
leave ``import vpaccel`` and the twins Warp-free."""

import subprocess
import sys

import cv2
import numpy as np
import pytest

import vpaccel
import vpaccel.cpu_votes as cpu_votes
import vpaccel.hough as vh
import vpaccel.reference.hough as rh
import vpaccel.reference.imgproc as ri
from vpaccel.camera import Camera, Pose
from vpaccel.sim import Corridor, render_frame

pytest.importorskip("warp")


@pytest.fixture
def warp_votes():
    cpu_votes.enable()
    yield
    cpu_votes.disable()


@pytest.fixture(scope="module")
def frame():
    cam = Camera.ardrone2(576, 324)
    return render_frame(Corridor(seed=11), cam, Pose(x=2.0, y=-0.3, z=1.1, yaw=-0.15, pitch=0.02), device="cpu").image


def _points(image, threshold=40.0):
    gray = cv2.GaussianBlur(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), (5, 5), 0)
    gx, gy = cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1)
    return rh.compact_edges(ri.nms_edges(gx, gy, threshold=threshold), gx=gx, gy=gy), gray.shape


def _chain_peaks(ep, shape, t, radius, gate=4.0):
    geo = vh.dual_geometry(shape)
    return rh._dual_peaks(ep.points, ep.grads, geo, vh._gate_sin2(gate), gate, t, radius, 100, 4096, "parabola")


def _assert_same_peaks(a, b):
    for x, y in zip(a, b):
        assert x.count == y.count
        for p, q in zip(x[:4], y[:4]):
            np.testing.assert_array_equal(p, q)


def test_enable_and_disable():
    assert not cpu_votes.enabled()
    cpu_votes.enable()
    try:
        assert cpu_votes.enabled() and rh._COUNTER is not None
    finally:
        cpu_votes.disable()
    assert not cpu_votes.enabled() and rh._COUNTER is None


def _padded_counts(ep, geo, pad, sin2, gate):
    """Every vote's flat index by the kernel's integer formula (``_votes_space``, no bin
    table), counted into the padded layout of both spaces."""
    out = []
    for s in (0, 1):
        R, C = geo.shape(s)
        rows, cols = np.divmod(rh._votes_space(ep.points, ep.grads, geo, s, sin2, gate).astype(np.int64), C)
        acc = np.zeros((R + 2 * pad, C + 2 * pad), np.int64)
        np.add.at(acc, (rows + pad, cols + pad), 1)
        out.append(acc.ravel())
    return np.concatenate(out)


def test_counts_equal_the_bin_formula(frame, warp_votes):
    ep, shape = _points(frame)
    geo = vh.dual_geometry(shape)
    sin2 = vh._gate_sin2(4.0)
    want = _padded_counts(ep, geo, 2, sin2, 4.0)
    for t in (1, 7, 25):
        acc, at = rh._counted(ep.points, ep.grads, geo, 2, sin2, 4.0, t)
        np.testing.assert_array_equal(acc, want)
        np.testing.assert_array_equal(at, np.flatnonzero(want >= t))
    assert want.max() > 25


@pytest.mark.parametrize("radius", [0, 1, 2, 3])
def test_chain_peaks_equal_numpy(frame, radius):
    ep, shape = _points(frame)
    for t in (3, 25):
        want = _chain_peaks(ep, shape, t, radius)
        cpu_votes.enable()
        try:
            got = _chain_peaks(ep, shape, t, radius)
        finally:
            cpu_votes.disable()
        _assert_same_peaks(got, want)


def test_int32_counts_beyond_32767_votes(rng):
    """Over 2^15 points a cell may get more votes than int16 holds: int32 counts."""
    h, w = 480, 640
    n = 70000
    idx = rng.choice(h * w, n, replace=False)
    pts = np.stack([idx % w, idx // w], axis=1).astype(np.int32)
    # one gradient for all: every point votes in the same few slopes, some cells get thousands
    grads = np.tile(np.array([[3.0, 200.0]], np.float32), (n, 1))
    pts[:40000, 1] = 100  # 40,000 points on one row: a cell with some 40,000 votes
    ep = vh.EdgePoints(pts, grads, n)
    want = _chain_peaks(ep, (h, w), 20, 2)
    cpu_votes.enable()
    try:
        got = _chain_peaks(ep, (h, w), 20, 2)
    finally:
        cpu_votes.disable()
    _assert_same_peaks(got, want)
    assert max(int(p.votes.max()) for p in want if p.votes.size) > 2**15


def test_extra_gate_pairs_are_counted(frame, monkeypatch, warp_votes):
    """The gate's extra (point, slope) pairs (none from Sobel gradients) are added beside
    the kernel's intervals: here the last slope of every third interval moved there."""
    real = rh._gate_lookup

    def split(gu, gv, K, sin2, gate_deg):
        klo, khi, pi, pk = real(gu, gv, K, sin2, gate_deg)
        moved = np.flatnonzero(khi >= klo)[::3]
        pk2 = khi[moved].copy()
        khi = khi.copy()
        khi[moved] -= 1
        return klo, khi, np.concatenate([pi, moved]), np.concatenate([pk, pk2])

    ep, shape = _points(frame)
    cpu_votes.disable()
    want = _chain_peaks(ep, shape, 20, 2)
    cpu_votes.enable()
    monkeypatch.setattr(rh, "_gate_lookup", split)
    _assert_same_peaks(_chain_peaks(ep, shape, 20, 2), want)


def test_detections_equal_numpy(frame):
    img = frame.copy()
    noisy = np.clip(img.astype(np.int16) + np.random.default_rng(3).integers(-8, 9, img.shape), 0, 255)
    frames = [img, noisy.astype(np.uint8)]
    det = vpaccel.Detector(img.shape, backend="reference")
    want = [det.run(f).data for f in frames]
    cpu_votes.enable()
    try:
        got = [det.run(f).data for f in frames]
    finally:
        cpu_votes.disable()
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a["lines"].lines, b["lines"].lines)
        np.testing.assert_array_equal(a["segments"].lines, b["segments"].lines)
        assert a["vp"].vp == b["vp"].vp


def test_import_vpaccel_and_twins_stay_warp_free():
    code = ("import sys, vpaccel, vpaccel.reference, vpaccel.cpu_votes, vpaccel.stages; "
            "assert 'warp' not in sys.modules, 'warp imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_threads_get_the_serial_answers(frame, warp_votes):
    """Kernel launches from several threads at once (the pool of vpaccel.detect)."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(5)
    frames = [np.clip(frame.astype(np.int16) + rng.integers(-6, 7, frame.shape), 0, 255).astype(np.uint8)
              for _ in range(6)]
    want = [vpaccel.detect(f, backend="reference").vp for f in frames]
    with ThreadPoolExecutor(4) as ex:
        got = list(ex.map(lambda f: vpaccel.detect(f, backend="reference").vp, frames * 4))
    assert got == want * 4
    assert sum(v is not None for v in want) >= 4
