"""The fast CPU twins (``vpaccel.reference.hough``, ``reference.imgproc.nms_edges``):
their shortcuts against brute force written here, and against the Warp kernels.

* gradient gate: each point's slope interval (analytic, float32 test only at its ends)
  against the kernel's float32 test on every slope, evaluated here;
* the chain's counted votes and peaks against dense accumulators and the Warp chain;
* the refinement's candidate pairs against the moments of every (line, point) pair;
* the vectorized line merge against :func:`vpaccel.hough.lines_from_peaks`;
* ``nms_edges`` against the Warp kernel, including the tie that ``cv2.magnitude`` broke.
"""

import math

import cv2
import numpy as np
import pytest

import vpaccel.hough as vh
import vpaccel.imgproc as vi
import vpaccel.reference.hough as rh
import vpaccel.reference.imgproc as ri
from vpaccel.camera import Camera, Pose
from vpaccel.sim import Corridor, render_frame


def _gate_all(gu, gv, K, sin2):
    """The kernel's gate (kernels/hough.py ``_gate``) on every slope, float32 (n, 2K+1)."""
    kf = np.arange(-K, K + 1).astype(np.float32)[None, :]
    gu, gv = gu[:, None], gv[:, None]
    big = np.float32(K)
    t = gu * big + gv * kf
    return ~(t * t > np.float32(sin2) * ((gu * gu + gv * gv) * (big * big + kf * kf)))


def _gradients(rng, n, K, gate, kind):
    if kind == "sobel":  # integer gradients of 8-bit images
        return rng.integers(-1020, 1021, (n, 2)).astype(np.float32)
    if kind == "scales":  # tiny to huge, some under/overflowing float32 squares
        return (rng.normal(size=(n, 2)) * 10.0 ** rng.integers(-25, 25, (n, 1))).astype(np.float32)
    if kind == "edges":  # normal to a slope at the gate's edge, within 1e-7 rad
        t = np.arctan(rng.integers(-K, K + 1, n) / K) + np.deg2rad(gate) * rng.choice([-1, 1], n)
        t += rng.normal(size=n) * 1e-7
        return (np.stack([-np.sin(t), np.cos(t)], 1) * rng.uniform(1, 500, (n, 1))).astype(np.float32)
    g = rng.integers(-3, 4, (n, 2)).astype(np.float32)  # small, many zeros and exact ties
    return g


@pytest.mark.parametrize("K", [1, 7, 64, 256, 1024])
@pytest.mark.parametrize("gate", [0.01, 0.5, 4.0, 30.0, 40.0, 60.0])
def test_gate_intervals_equal_every_slope_tested(rng, K, gate):
    sin2 = vh._gate_sin2(gate)
    k = np.arange(-K, K + 1)
    for kind in ("sobel", "scales", "edges", "small"):
        g = _gradients(rng, 400 if K <= 256 else 150, K, gate, kind)
        for gu, gv in ((g[:, 0], g[:, 1]), (g[:, 1], g[:, 0])):
            with np.errstate(over="ignore", invalid="ignore"):
                want = _gate_all(gu, gv, K, sin2)
                klo, khi, pi, pk = rh._gate_ranges(gu, gv, K, sin2, gate)
            got = (k[None, :] >= klo[:, None]) & (k[None, :] <= khi[:, None])
            assert not got[pi, pk + K].any()  # extra pairs never repeat the interval's
            got[pi, pk + K] = True
            np.testing.assert_array_equal(got, want, err_msg=f"{kind} K={K} gate={gate}")


def _brute_votes(pts, grads, geo, sin2):
    """Every (point, slope) tested by the float32 gate and binned here: the dual
    accumulators (shallow, steep) in int64."""
    K = geo.slopes
    out = []
    for space in (0, 1):
        u, v = (pts[:, 0], pts[:, 1]) if space == 0 else (pts[:, 1], pts[:, 0])
        gu, gv = (grads[:, 0], grads[:, 1]) if space == 0 else (grads[:, 1], grads[:, 0])
        with np.errstate(over="ignore", invalid="ignore"):
            ok = _gate_all(gu, gv, K, sin2)
        i, j = np.nonzero(ok)
        k = j - K
        ui, vi = u[i].astype(np.int64), v[i].astype(np.int64)
        b = (vi * K - k * (ui - geo.centre(space)) + geo.offset(space)) // geo.step
        acc = np.zeros(geo.shape(space), np.int64)
        keep = (b >= 0) & (b < acc.shape[1])
        np.add.at(acc, (j[keep], b[keep]), 1)
        out.append(acc)
    return out


@pytest.mark.parametrize("busy", [False, True])
@pytest.mark.parametrize("K,gate", [(7, 30.0), (64, 4.0), (256, 4.0), (256, 0.5), (256, 40.0), (64, 60.0),
                                    (256, 0.001)])
def test_gated_kernel_votes_equal_every_slope_tested(device, rng, monkeypatch, K, gate, busy):
    """The vote kernel tests only the gate's padded analytic span per point; its votes
    equal those of testing every slope, for gradients at the gate's edges, tiny, huge
    (squares that under- or overflow float32) and zero, with one thread per (point, space)
    (``busy``, a batch's launch) or several."""
    if busy:
        monkeypatch.setattr(vh, "_VOTE_BUSY", 0)
    shape = (90, 130)
    kinds = [_gradients(rng, 300, K, gate, kind) for kind in ("sobel", "scales", "edges", "small")]
    special = np.array([[0, 0], [1e-30, 0], [1e-44, 1e-44], [3e38, -3e38], [1e20, 1], [0, 5], [5, 0], [1, 1],
                        [1, -1]], np.float32)  # (`grads` must be finite: hough_dual refuses NaN and inf)
    grads = np.concatenate(kinds + [special])
    n = len(grads)
    pts = np.stack([rng.integers(0, shape[1], n), rng.integers(0, shape[0], n)], axis=1).astype(np.int32)
    dv = vh.hough_dual(pts, shape, grads=grads, slope_steps=K, gate_deg=gate, device=device)
    want = _brute_votes(pts, grads, dv.geometry, vh._gate_sin2(gate))
    np.testing.assert_array_equal(dv.shallow, want[0])
    np.testing.assert_array_equal(dv.steep, want[1])


def test_gate_intervals_need_no_extra_tests_for_sobel_gradients(rng):
    g = rng.integers(-1020, 1021, (5000, 2)).astype(np.float32)
    _, _, pi, _ = rh._gate_ranges(g[:, 0], g[:, 1], 256, vh._gate_sin2(4.0), 4.0)
    assert pi.size == 0  # the fast path covers the default preset entirely


@pytest.fixture(scope="module")
def frame_points():
    cam = Camera.ardrone2(576, 324)
    f = render_frame(Corridor(seed=5), cam, Pose(x=2.5, y=0.2, z=1.2, yaw=0.1, pitch=0.05), device="cpu")
    gray = cv2.GaussianBlur(cv2.cvtColor(f.image, cv2.COLOR_RGB2GRAY), (5, 5), 0)
    gx, gy = cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1)
    edges = ri.nms_edges(gx, gy, threshold=60.0)
    return rh.compact_edges(edges, gx=gx, gy=gy), edges.shape, gx, gy


@pytest.mark.parametrize("radius", [0, 1, 2, 3])
def test_chain_peaks_equal_dense_peaks(frame_points, radius):
    """The chain's peaks, from the votes counted with the cells over the threshold listed,
    equal the public ops' on dense accumulators."""
    ep, shape, _, _ = frame_points
    geo = vh.dual_geometry(shape)
    sin2 = vh._gate_sin2(4.0)
    for t in (3, 25):
        chain = rh._dual_peaks(ep.points, ep.grads, geo, sin2, 4.0, t, radius, 100, 4096, "parabola")
        dv = rh.hough_dual(ep, shape, gate_deg=4.0)
        dense = [rh.hough_peaks(a, threshold=t, radius=radius, max_peaks=100) for a in (dv.shallow, dv.steep)]
        for a, b in zip(chain, dense):
            assert a.count == b.count
            for x, y in zip(a[:4], b[:4]):
                np.testing.assert_array_equal(x, y)


def test_sparse_chain_equals_warp_chain_on_a_rendered_frame(device, frame_points):
    ep, shape, _, _ = frame_points
    kw = dict(gate_deg=4.0, threshold=25, radius=2, max_lines=48)
    a = vh.hough_lines(ep, shape, device=device, **kw)
    b = rh.hough_lines(ep, shape, **kw)
    np.testing.assert_array_equal(a.lines, b.lines)
    np.testing.assert_array_equal(a.votes, b.votes)
    np.testing.assert_array_equal(a.support, b.support)
    assert b.lines.shape[0] > 20


def test_chain_dense_fallback_equals_the_counted_votes(monkeypatch, frame_points):
    """Where the bins are no table's, the chain counts every vote's flat index by
    ``np.bincount`` into dense accumulators: forced on a geometry whose bins are, the same
    lines."""
    ep, shape, _, _ = frame_points
    kw = dict(gate_deg=4.0, threshold=15, max_lines=128, refine=False)
    counted = rh.hough_lines(ep, shape, **kw)
    monkeypatch.setattr(rh, "_layout", lambda geo, pad: None)
    dense = rh.hough_lines(ep, shape, **kw)
    np.testing.assert_array_equal(counted.lines, dense.lines)
    np.testing.assert_array_equal(counted.votes, dense.votes)
    assert counted.lines.shape[0] > 40


def _moments_every_pair(abc, pts, grads, tol, cos2, wscale):
    """kernels/peaks.py ``line_moments`` on the full (line, point) grid, float64 tests,
    Python-integer sums."""
    x, y = pts[:, 0].astype(np.float64), pts[:, 1].astype(np.float64)
    d = abc[:, 0:1] * x + abc[:, 1:2] * y + abc[:, 2:3]
    ok = np.abs(d) <= tol
    w = np.ones(ok.shape, np.int64)
    if grads is not None:
        gx, gy = grads[:, 0].astype(np.float64), grads[:, 1].astype(np.float64)
        gn = gx * abc[:, 0:1] + gy * abc[:, 1:2]
        ok &= ~(gn * gn < cos2 * (gx * gx + gy * gy))
        if wscale > 0:
            w = np.rint(np.abs(gn) * wscale).astype(np.int64)
            ok &= w > 0
    out = np.zeros((abc.shape[0], 6), np.int64)
    px, py = pts[:, 0].astype(np.int64), pts[:, 1].astype(np.int64)
    for i in range(abc.shape[0]):
        ww = w[i][ok[i]]
        xx, yy = px[ok[i]], py[ok[i]]
        out[i] = [ww.sum(), (ww * xx).sum(), (ww * yy).sum(), (ww * xx * xx).sum(), (ww * xx * yy).sum(),
                  (ww * yy * yy).sum()]
    return out


def test_refinement_candidates_give_every_pairs_moments(rng, frame_points):
    ep, shape, _, _ = frame_points
    lines = rh.hough_lines(ep, shape, gate_deg=4.0, threshold=25, max_lines=40, refine=False).lines
    cos2 = math.cos(math.radians(20.0)) ** 2
    for grads, wscale in ((ep.grads, 1.0), (ep.grads, 0.0), (None, 0.0)):
        ref = rh._Refiner(ep.points, grads, 2.0, cos2 if grads is not None else 0.0, wscale)
        abc = lines
        for step in range(6):  # small moves reuse the candidates, large ones rebuild them
            want = _moments_every_pair(abc, ep.points, grads, 2.0, cos2 if grads is not None else 0.0, wscale)
            np.testing.assert_array_equal(ref.moments(abc), want)
            move = rng.normal(size=abc.shape) * ([0.002, 0.002, 1.0] if step % 2 else [0.02, 0.02, 6.0])
            abc = vh._canonical(abc + move)


def _merge_loop(abc, votes, shape, merge_deg, merge_px, max_lines):
    """The greedy duplicate removal written as the plain loop (strongest first)."""
    order = np.argsort(-votes, kind="stable")
    abc, votes = abc[order], votes[order]
    cx, cy = (shape[1] - 1) / 2.0, (shape[0] - 1) / 2.0
    rc = abc[:, 0] * cx + abc[:, 1] * cy + abc[:, 2]
    cos_tol = math.cos(math.radians(merge_deg))
    keep = []
    for i in range(abc.shape[0]):
        if keep:
            kk = np.asarray(keep)
            dot = abc[kk, 0] * abc[i, 0] + abc[kk, 1] * abc[i, 1]
            sign = np.where(dot < 0, -1.0, 1.0)
            if ((np.abs(dot) >= cos_tol) & (np.abs(rc[kk] - sign * rc[i]) < merge_px)).any():
                continue
        keep.append(i)
        if max_lines is not None and len(keep) >= max_lines:
            break
    kk = np.asarray(keep, dtype=np.int64)
    return abc[kk], votes[kk]


def test_line_merge_equals_the_loop(rng):
    for trial in range(60):
        geo = vh.dual_geometry((int(rng.integers(20, 300)), int(rng.integers(20, 500))), slope_steps=64)
        peaks = []
        for s in (0, 1):
            R, C = geo.shape(s)
            n = int(rng.integers(0, 80))
            rows, cols = rng.uniform(0, R - 1, n), rng.uniform(0, C - 1, n)
            k = n // 2  # near-duplicates of the first half
            rows[k:2 * k] = np.clip(rows[:k] + rng.normal(size=k), 0, R - 1)
            cols[k:2 * k] = np.clip(cols[:k] + rng.normal(size=k), 0, C - 1)
            cells = np.stack([np.round(rows), np.round(cols)], 1).astype(np.int64)
            peaks.append(vh.Peaks(cells, rows, cols, rng.integers(1, 30, n), n))
        kw = dict(max_lines=[None, 3, 40][trial % 3], merge_deg=float(rng.choice([1.0, 5.0])),
                  merge_px=float(rng.choice([2.0, 20.0])))
        got = vh.lines_from_peaks(tuple(peaks), geo, **kw)
        parts = [geo.lines(s, p.rows, p.cols).reshape(-1, 3) for s, p in enumerate(peaks)]
        abc, votes = np.concatenate(parts), np.concatenate([p.votes for p in peaks]).astype(np.int64)
        if len(abc):
            abc, votes = _merge_loop(abc, votes, (geo.height, geo.width), kw["merge_deg"], kw["merge_px"],
                                     kw["max_lines"])
        np.testing.assert_array_equal(got.lines, abc)
        np.testing.assert_array_equal(got.votes, votes)


def test_nms_edges_tie_equals_the_kernel(device):
    """Two neighbours across the edge with the same gradient: the first in raster order of
    the pair is not the edge, the one before the tie is (the kernel's float32 sqrt).
    ``cv2.magnitude`` gives 93.72299 in a run of equal gradients and 93.723 for a lone
    one, which moved this edge pixel."""
    gx = np.zeros((5, 64), np.float32)
    gy = np.zeros((5, 64), np.float32)
    gx[2, :], gy[2, :] = -72.0, 60.0  # opposite signs: the neighbour ahead is (y - 1, x + 1)
    gx[1, 31], gy[1, 31] = -72.0, 60.0
    a = _host(vi.nms_edges(gx, gy, threshold=60.0, device=device))
    b = ri.nms_edges(gx, gy, threshold=60.0)
    np.testing.assert_array_equal(a, b)
    assert b[2, 30] == 255 and b[1, 31] == 0


def _host(x):
    return x.numpy() if hasattr(x, "numpy") and not isinstance(x, np.ndarray) else x


def test_nms_edges_equals_the_kernel(device, rng, frame_points):
    _, _, gx, gy = frame_points
    cases = [(gx, gy), ((rng.normal(size=(61, 83)) * 100).astype(np.float32),
                        (rng.normal(size=(61, 83)) * 100).astype(np.float32))]
    for a, b in cases:
        for thr in (0.0, 30.0, 60.0):
            np.testing.assert_array_equal(_host(vi.nms_edges(a, b, threshold=thr, device=device)),
                                          ri.nms_edges(a, b, threshold=thr))


@pytest.mark.parametrize("bad,match", [
    ((np.full((4, 5), np.nan, np.float32), np.zeros((4, 5), np.float32)), "`gx` must hold finite values"),
    ((np.zeros((4, 5), np.float32), np.full((4, 5), np.inf, np.float32)), "`gy` must hold finite values"),
    ((np.zeros((4, 5), np.float32), np.zeros((4, 6), np.float32)), "`gx` and `gy` must have one shape"),
])
def test_nms_edges_bad_input_names_the_argument(bad, match):
    with pytest.raises(ValueError, match=match):
        ri.nms_edges(*bad)


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (7, 1), (2, 2), (3, 40), (17, 5)])
def test_nms_edges_equals_the_kernel_on_thin_images(device, rng, shape):
    """Every pixel on the border (the twin's replicated one-pixel frame), small integer
    gradients with many exact ties, every sector."""
    for _ in range(5):
        a = rng.integers(-3, 4, shape).astype(np.float32)
        b = rng.integers(-3, 4, shape).astype(np.float32)
        for thr in (0.0, 1.0, 2.5):
            np.testing.assert_array_equal(_host(vi.nms_edges(a, b, threshold=thr, device=device)),
                                          ri.nms_edges(a, b, threshold=thr))


def _passing(klo, khi, pi, pk, K):
    k = np.arange(-K, K + 1)
    got = (k[None, :] >= klo[:, None]) & (k[None, :] <= khi[:, None])
    got[pi, pk + K] = True
    return got


@pytest.mark.parametrize("K,gate", [(256, 4.0), (64, 10.0), (256, 0.5)])
def test_gate_lookup_equals_the_computed_intervals(rng, K, gate):
    """The look-up table of integer gradients (filled row by row over calls, symmetric in
    the signs) gives every point the slopes of :func:`_gate_ranges`; other gradients are
    computed."""
    sin2 = vh._gate_sin2(gate)
    cases = [rng.integers(-1020, 1021, (3000, 2)), rng.integers(-40, 41, (3000, 2)),
             np.array([[0, 0], [0, 7], [-7, 0], [1020, -1020], [-1020, 1], [3, -3], [-3, 3]])]
    for g in cases + [rng.integers(-1020, 1021, (500, 2)) + 0.5, rng.normal(size=(300, 2)) * 1e3]:
        g = g.astype(np.float32)
        for gu, gv in ((g[:, 0], g[:, 1]), (g[:, 1], g[:, 0])):
            want = _passing(*rh._gate_ranges(gu, gv, K, sin2, gate), K)
            np.testing.assert_array_equal(_passing(*rh._gate_lookup(gu, gv, K, sin2, gate), K), want)


def test_line_merge_equals_the_loop_across_the_wrap_and_wide_windows(rng):
    """Lines near 0 and pi (the same direction, opposite normals), chains of near-equal
    lines, windows from 0.5 to 60 degrees: the compiled merge gives the plain loop's
    answer."""
    from vpaccel.core.hough import _canonical, _merge_lines

    for trial in range(80):
        n = int(rng.integers(1, 300))
        t = np.concatenate([rng.uniform(0, 0.03, n // 3), rng.uniform(np.pi - 0.03, np.pi, n // 3),
                            rng.uniform(0, np.pi, n - 2 * (n // 3))])
        r = rng.uniform(-50, 50, n)
        if trial % 2:  # chains: each line a small step from the one before
            t = np.mod(np.cumsum(rng.normal(0, 0.01, n)), np.pi)
            r = np.cumsum(rng.normal(0, 0.8, n))
        abc = _canonical(np.stack([np.cos(t), np.sin(t), -r], axis=1))
        votes = rng.integers(1, 20, n)
        kw = dict(merge_deg=float(rng.choice([0.5, 1.0, 5.0, 60.0])), merge_px=float(rng.choice([2.0, 10.0])),
                  max_lines=[None, 5, 50][trial % 3])
        got = _merge_lines(abc, votes, (200, 300), kw["merge_deg"], kw["merge_px"], kw["max_lines"])
        want = _merge_loop(abc, votes, (200, 300), kw["merge_deg"], kw["merge_px"], kw["max_lines"])
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
